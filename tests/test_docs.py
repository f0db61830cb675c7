"""The API reference (``mkdocs.yml``, ``docs/api/``) builds without a warning from the
docstrings: one page per layer of ``docs/architecture.md``, every module of the package on
exactly one page, the environment pages made of the env class docstrings' template sections,
and no asset fetched from the network. Needs the ``docs`` extra (part of ``test``)."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import sa_gym

pytest.importorskip("mkdocs", reason="the API reference needs the docs extra: pip install -e '.[docs]'")
pytest.importorskip("mkdocstrings_handlers.python",
                    reason="the API reference needs the docs extra: pip install -e '.[docs]'")

REPO = Path(sa_gym.__file__).resolve().parents[1]
PACKAGE = REPO / "sa_gym"
#: the sections of an env class docstring (the Gymnasium template), in this order
ENV_SECTIONS = ("Description", "Action space", "Observation space", "Rewards", "Starting state",
                "Episode end", "Arguments", "Version history")


def architecture_layers() -> list[str]:
    """The layer names of the drawing in the "Layers" section of ``docs/architecture.md``."""
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("\n## Layers\n", 1)[1]
    drawing = section.split("```", 2)[1]
    return [line.split()[0] for line in drawing.splitlines()[1:] if line and not line[0].isspace()]


def package_modules() -> list[str]:
    names = []
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names.append(".".join(parts))
    return sorted(names)


def env_classes() -> dict[str, type]:
    """``{env id: env class}`` of every registered ``sa_gym`` id."""
    out = {}
    for env_id in sa_gym.ENV_IDS:
        module, name = gym.spec(env_id).entry_point.split(":")
        out[env_id] = getattr(importlib.import_module(module), name)
    return out


def heading_texts(html: str) -> list[str]:
    return [re.sub(r"<[^>]+>", "", h).strip() for h in re.findall(r"<h[1-6][^>]*>(.*?)</h[1-6]>", html, re.DOTALL)]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(REPO / "mkdocs.yml"),
         "--site-dir", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stderr[-4000:]}"
    assert "WARNING" not in proc.stderr, proc.stderr[-4000:]
    return out


def test_architecture_lists_the_layers():
    assert architecture_layers() == ["base", "envs", "operators", "data", "learning", "assist",
                                     "wrappers", "teleop", "bench", "evaluation", "study", "training", "reproduce", "cli"]


def test_a_page_per_layer(site):
    missing = [layer for layer in architecture_layers() if not (site / "api" / f"{layer}.html").is_file()]
    assert not missing, f"no API page for the layers {missing}: add docs/api/<layer>.md and its nav entry"


def test_every_module_on_exactly_one_page(site):
    pages = {p: p.read_text(encoding="utf-8") for p in (site / "api").rglob("*.html")}
    for module in package_modules():
        anchor = f'id="{module}"'
        on = sorted(str(p.relative_to(site)) for p, html in pages.items() if anchor in html)
        assert len(on) == 1, f"{module} is documented on {on or 'no page'}: list its layer in docs/api/"


def test_env_pages_are_the_class_docstrings(site):
    envs = env_classes()
    assert envs, "no registered env"
    pages = {p: p.read_text(encoding="utf-8") for p in (site / "api" / "envs").glob("*.html")}
    for env_id, cls in envs.items():
        qualname = f'id="{cls.__module__}.{cls.__name__}"'
        on = [p for p, html in pages.items() if qualname in html]
        assert len(on) == 1, f"{env_id}: {cls.__name__} is not on one page of docs/api/envs/ ({on})"
        sections = re.findall(r"^## (.+)$", inspect.getdoc(cls), re.MULTILINE)
        lowered = [s.lower() for s in sections]
        missing = [s for s in ENV_SECTIONS if s.lower() not in lowered]
        assert not missing, f"{cls.__name__}'s docstring lacks the template sections {missing}"
        headings = heading_texts(pages[on[0]])
        absent = [s for s in sections if s not in headings]
        assert not absent, f"{on[0].name} lacks the headings {absent} of {cls.__name__}'s docstring"


def test_no_asset_from_the_network(site):
    for page in site.rglob("*.html"):
        html = page.read_text(encoding="utf-8")
        remote = re.findall(r'<(?:script|link|img)\b[^>]*\b(?:src|href)="((?:https?:)?//[^"]+)"', html)
        assert not remote, f"{page.relative_to(site)} loads {remote}: the docs must build and read offline"


def _docstring_extension():
    pytest.importorskip("griffe", reason="the API reference needs the docs extra: pip install -e '.[docs]'")
    path = REPO / "docs" / "hooks" / "griffe_docstrings.py"
    spec = importlib.util.spec_from_file_location("griffe_docstrings", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_grouped_arguments_become_one_entry_each():
    ext = _docstring_extension()
    text = "Run.\n\nArgs:\n    seed, n_envs: shared\n        by both.\n    guidance / assistance:\n        keys.\n\nReturns:\n    a, b: kept"
    assert ext._split_grouped(text) == (
        "Run.\n\nArgs:\n    seed: shared\n        by both.\n    n_envs: shared\n        by both.\n"
        "    guidance:\n        keys.\n    assistance:\n        keys.\n\nReturns:\n    a, b: kept")


def test_roles_and_bracket_pairs_stay_text():
    ext = _docstring_extension()
    assert ext.ROLE.sub(ext._role, ":class:`~sa_gym.data.Episode` and :mod:`sa_gym.cli`") == (
        "``Episode`` and ``sa_gym.cli``")
    assert ext._escape_link_shapes("reproduce [--quick] [--out DIR], ``x[0][1]``, [e; -1][e; -1]") == (
        "reproduce [--quick] \\[--out DIR], ``x[0][1]``, [e; -1]\\[e; -1]")


def test_the_example_ray_cluster_file_is_one_ray_accepts():
    """docs/ray_cluster.yaml goes through Ray's own cluster-config loader (its defaults, its
    schema), installs this package with the Ray extra and starts Ray as docs/scaling.md says."""
    yaml = pytest.importorskip("yaml")
    ray_util = pytest.importorskip("ray.autoscaler._private.util")
    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "docs" / "ray_cluster.yaml").read_text())
    full = ray_util.prepare_config(dict(cfg))
    ray_util.validate_config(full)  # raises on an unknown or misspelled key
    assert full["provider"]["type"] == "local" and full["max_workers"] == len(cfg["provider"]["worker_ips"])
    assert any('-e ".[ray' in c for c in cfg["setup_commands"])
    assert any(c.startswith("ray start --head --port=6379") for c in cfg["head_start_ray_commands"])
    assert "ray start --address=$RAY_HEAD_IP:6379" in cfg["worker_start_ray_commands"]
    assert cfg["file_mounts"] == {"~/.ray/auth_token": "~/.ray/auth_token"}  # one token on every node
    assert "docs/ray_cluster.yaml" in (root / "docs" / "scaling.md").read_text()
