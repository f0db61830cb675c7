"""Recipe files against the Recipe dataclass: keys are fields, every field is documented once
(in ``Recipe``'s docstring), and documentation keys change no run's settings."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

import sa_gym.training as T

#: the documentation block the bundled files used to carry (a comment: keys starting with ``_``)
OLD_DOC = {"name": "recipe name (the file stem)", "n_envs": "parallel environments of the training VecEnv"}


def _bundled_files():
    return {name: next(d / f"{name}.json" for d in T.recipe_dirs() if (d / f"{name}.json").is_file())
            for name in T.available_recipes()}


def _documented_fields() -> list[str]:
    """The names in the ``Attributes:`` section of ``Recipe``'s docstring."""
    doc = T.Recipe.__doc__ or ""
    assert "Attributes:" in doc, "Recipe's docstring has no Attributes: section"
    section = doc.split("Attributes:", 1)[1]
    return re.findall(r"^ {8}(\w+): \S", section, flags=re.MULTILINE)


def test_every_key_of_every_bundled_recipe_is_a_recipe_field():
    fields = {f.name for f in dataclasses.fields(T.Recipe)} - {"source"}
    files = _bundled_files()
    assert {"ppo_excavator", "ppo_excavator_bc", "ppo_indoor"} <= set(files)
    for path in files.values():
        raw = json.loads(path.read_text(encoding="utf-8"))
        unknown = sorted(set(raw) - fields)  # comment keys included: the fields are documented in Recipe
        assert not unknown, f"{path.name}: keys {unknown} are not Recipe fields"


def test_every_recipe_field_is_documented_once_in_the_recipe_docstring():
    documented = _documented_fields()
    fields = [f.name for f in dataclasses.fields(T.Recipe)]
    assert sorted(documented) == sorted(set(documented)), f"documented twice: {documented}"
    assert set(fields) - set(documented) == set(), "Recipe fields without documentation"
    assert set(documented) - set(fields) == set(), "documentation of fields Recipe does not have"


def test_documented_fields_parser_sees_a_missing_field(monkeypatch):
    """The documentation check can fail: drop one field's entry and it is found missing."""
    doc = T.Recipe.__doc__
    monkeypatch.setattr(T.Recipe, "__doc__", re.sub(r"^ {8}torch_threads: .*$", "", doc, flags=re.MULTILINE))
    assert "torch_threads" not in _documented_fields()
    assert "n_envs" in _documented_fields()


@pytest.mark.parametrize("name", ["ppo_excavator", "ppo_excavator_bc", "ppo_indoor"])
def test_a_documentation_key_does_not_change_the_recipe_a_run_records(name, tmp_path):
    """``train`` records ``recipe.to_dict()`` in ``config.json`` and resumes only when it is
    unchanged: a file with the old ``_doc`` block gives the same one as the bundled file."""
    raw = json.loads(_bundled_files()[name].read_text(encoding="utf-8"))
    with_doc = tmp_path / f"{name}.json"
    with_doc.write_text(json.dumps({"_doc": OLD_DOC, **raw}), encoding="utf-8")
    assert T.load_recipe(with_doc).to_dict() == T.load_recipe(name).to_dict()
    assert "_doc" not in T.load_recipe(with_doc).to_dict()


@pytest.mark.slow  # trains one tiny seed (~10-20 s on 2 shared cores)
def test_a_run_made_from_a_recipe_with_a_doc_block_resumes_without_it(tmp_path):
    pytest.importorskip("stable_baselines3")
    base = T.load_recipe("ppo_excavator_1cycle").replace(
        n_envs=2, hyperparameters={"n_steps": 32, "batch_size": 32, "n_epochs": 1}, eval_every=64,
        eval_episodes=1, max_episode_steps=40, total_timesteps=64).to_dict()
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    old.write_text(json.dumps({"_doc": OLD_DOC, **base}), encoding="utf-8")
    new.write_text(json.dumps(base), encoding="utf-8")
    out = tmp_path / "run"
    first = T.train(old, seeds=(0,), out_dir=out, progress=False)
    assert "skipped" not in first["seeds"]["0"]
    assert T.train(new, seeds=(0,), out_dir=out, progress=False)["seeds"]["0"]["skipped"] is True
    with pytest.raises(ValueError, match="other settings"):  # a real change is still refused
        T.train(T.load_recipe(new).replace(total_timesteps=128), seeds=(0,), out_dir=out, progress=False)
