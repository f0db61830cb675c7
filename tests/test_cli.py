"""The `sa-gym` command line."""

from __future__ import annotations

import re

import pytest

from sa_gym.cli import format_table, main


def test_envs_lists_every_registered_id(capsys):
    import sa_gym

    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    for env_id in sa_gym.ENV_IDS:
        assert env_id in out


def test_random_rollout_prints_summary(capsys, tmp_path):
    frame = tmp_path / "f.png"
    rc = main(["rollout", "sa_gym/GapCrossing-v0", "--policy", "random", "--episodes", "2",
               "--max-steps", "20", "--no-progress", "--save-frame", str(frame)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "2 episodes: success rate" in out and "| seed |" in out
    assert frame.stat().st_size > 1000


def test_rollout_errors_are_clear(capsys):
    assert main(["rollout", "sa_gym/Nope-v0", "--policy", "random"]) == 2
    assert "not registered" in capsys.readouterr().err
    assert main(["rollout", "sa_gym/IndoorTeleop-v0", "--policy", "random", "--episodes", "0"]) == 2
    assert "episodes=0" in capsys.readouterr().err


def test_unknown_subcommand_exits_with_usage():
    with pytest.raises(SystemExit) as exc:
        main(["fly"])
    assert exc.value.code == 2


def test_format_table():
    t = format_table(("a", "bb"), [("1", "2"), ("333", "4")])
    assert t.splitlines()[0] == "| a   | bb |" and t.splitlines()[3] == "| 333 | 4  |"


def test_collect_writes_a_dataset(capsys, tmp_path):
    pytest.importorskip("sa_gym.operators")
    out = tmp_path / "d.npz"
    rc = main(["collect", "--scenario", "cluttered", "--tasks", "GC", "--episodes", "1", "--out", str(out),
               "--no-progress"])
    assert rc == 0 and out.is_file()
    assert "1 episodes" in capsys.readouterr().out
    assert main(["collect", "--out", str(tmp_path / "d.txt")]) == 2
    assert "must end in .npz" in capsys.readouterr().err


def test_map_draws_a_png(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "office.png"
    assert main(["map", "office", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"


def test_scripted_rollouts_succeed_on_both_envs():
    from sa_gym.rollout import run_rollouts

    for env_id in ("sa_gym/DoorwayCrossing-v0", "sa_gym/ExcavatorTruckLoading-v0"):
        results = run_rollouts(env_id, episodes=1, seed=0, policy="scripted", progress=False)
        assert results[0].success and results[0].collisions == 0 and not results[0].physics_error


def _argparse_users() -> list[str]:
    """Modules of the package, other than the command line, that import argparse or build a
    parser (``add_parser`` / ``add_subparsers`` / ``ArgumentParser``)."""
    import ast
    from pathlib import Path

    import sa_gym

    root = Path(sa_gym.__file__).parent
    found = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).as_posix()
        if rel in ("sa_gym/cli.py", "sa_gym/__main__.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else
                     [node.attr] if isinstance(node, ast.Attribute) else [])
            if any(n == "argparse" or n in ("add_parser", "add_subparsers", "ArgumentParser") for n in names):
                found.append(f"{rel}:{node.lineno}")
                break
    return found


def test_every_parser_is_built_in_the_command_line_module():
    """One way to build the command line: no library module parses arguments."""
    assert _argparse_users() == []


def test_every_command_is_registered_with_a_handler():
    from sa_gym import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == {"envs", "rollout", "collect", "map", "evaluate", "train", "assist-eval",
                                "reproduce", "bench", "study", "teleop", "replay"}
    for name, p in sub.choices.items():
        assert p.get_default("func").__module__ == "sa_gym.cli", name


def test_evaluate_segmentation_calls_the_study_with_its_seeds(monkeypatch, tmp_path, capsys):
    from sa_gym.evaluation import segmentation as sg

    seen = {}

    def fake(out_dir, config, **kw):
        seen.update(kw, out_dir=out_dir, config=config)
        return {"fake": True}

    monkeypatch.setattr(sg, "evaluate_segmentation", fake)
    monkeypatch.setattr(sg, "format_markdown", lambda res: "segmentation report")
    assert main(["evaluate", "segmentation", "--out", str(tmp_path), "--seed", "4", "--quick", "--no-progress"]) == 0
    assert seen == {"out_dir": str(tmp_path), "config": "quick", "eval_seed": 5, "tuning_seed": 4, "progress": False}
    out = capsys.readouterr().out
    assert "segmentation report" in out and str(tmp_path / "segmentation.json") in out


@pytest.mark.parametrize("value, match", [("{bad", "--env-kwargs '{bad' is not valid JSON"),
                                          ("[1]", "--env-kwargs '\\[1\\]' must be a JSON object")])
def test_train_env_kwargs_errors_name_the_option(value, match, capsys, tmp_path):
    assert main(["train", "excavator", "--env-kwargs", value, "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err) and "Traceback" not in err


def test_study_run_and_report_from_the_command_line(tmp_path, capsys):
    import json

    from sa_gym import cli

    proto = tmp_path / "tiny.json"
    proto.write_text(json.dumps({
        "name": "tiny-cli", "env": "sa_gym/ExcavatorTruckLoading-v0", "max_episode_steps": 30,
        "conditions": [{"name": "cards", "hints": "oracle"}, {"name": "none"}], "trials_per_condition": 1}),
        encoding="utf-8")
    out = tmp_path / "study"
    for pid in ("P1", "P2"):
        assert cli.main(["study", "run", str(proto), "--participant", pid, "--simulated", "--out", str(out),
                         "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "participant P1: order none -> cards; complete" in printed
    assert "participant P2: order cards -> none; complete" in printed
    assert cli.main(["study", "report", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "cards_vs_none" in text and (out / "report.json").exists()
    assert cli.main(["study", "run", str(proto), "--participant", "P3", "--simulated", "expert",
                     "--out", str(out)]) == 2
    assert "simulated profile 'expert'" in capsys.readouterr().err


def test_bench_writes_its_figures_and_the_machine_to_json(capsys, tmp_path):
    import json

    import sa_gym

    out = tmp_path / "sub" / "bench.json"
    assert main(["bench", "--seconds", "0.05", "--no-references", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["benchmark"] == "envs" and data["settings"] == {"seconds": 0.05, "include_references": False}
    assert [r["env_id"] for r in data["rows"]] == list(sa_gym.ENV_IDS)
    assert all(r["steps_per_s"] > 0 and f"{r['steps_per_s']:,.0f}" in printed for r in data["rows"])
    machine = data["machine"]
    assert machine["cpu"] and machine["available_cores"] >= 1 and "mujoco" in machine["versions"]


@pytest.mark.parametrize("args,message", [
    (["--seconds", "0"], "--seconds=0.0 must be in (0, 3600]"),
    (["--seconds", "nan"], "--seconds=nan must be a finite number"),
    (["--seconds", "-1", "--vector"], "--seconds=-1.0 must be in (0, 3600]"),
])
def test_bench_refuses_bad_settings_before_measuring(capsys, tmp_path, args, message):
    earlier = tmp_path / "bench.json"
    earlier.write_text("{}")
    assert main(["bench", "--no-references", *args, "--out", str(earlier)]) == 2
    assert message in capsys.readouterr().err
    assert earlier.read_text() == "{}"  # the earlier figures are kept
    assert main(["bench", "--out", str(tmp_path / "bench.txt")]) == 2
    assert "must be a .json file name" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.json"]


def test_bench_checks_out_before_measuring(capsys, tmp_path, monkeypatch):
    import sa_gym.bench

    measured = []
    monkeypatch.setattr(sa_gym.bench, "bench_envs", lambda **kw: measured.append(kw) or [])
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    (tmp_path / "d.json").mkdir()
    for out, message in ((blocker / "x.json", "is a file, not a folder"),
                         (tmp_path / "d.json", "is a folder; pass a .json file inside it"),
                         (f"{tmp_path}/e.json/", "is a folder"),
                         (tmp_path / "f.txt", "must be a .json file name")):
        assert main(["bench", "--no-references", "--out", str(out)]) == 2
        assert message in capsys.readouterr().err, out
    assert measured == []  # refused before any measuring
    assert main(["bench", "--no-references", "--out", str(tmp_path / "new" / "ok.json")]) == 0
    assert len(measured) == 1 and (tmp_path / "new" / "ok.json").exists()


def test_bench_skips_reference_envs_that_are_not_installed(capsys, monkeypatch):
    """A base install has no imageio (gymnasium's MuJoCo envs) nor gymnasium-robotics: the
    benchmark measures ours, names the references it skipped and how to add them."""
    import importlib

    import sa_gym.bench.envs as bench_envs_module

    real_import = importlib.import_module

    def no_mujoco_envs(name, *args):
        if name.startswith("gymnasium.envs.mujoco"):
            raise ModuleNotFoundError("No module named 'imageio'")
        return real_import(name, *args)

    monkeypatch.setattr(bench_envs_module.importlib, "import_module", no_mujoco_envs)
    assert main(["bench", "--seconds", "0.05"]) == 0
    out = capsys.readouterr().out
    assert "Reacher-v5" in out and "Ant-v5" in out and 'pip install "sa_gym[bench]"' in out
    assert "| Reacher-v5" not in out and "| sa_gym/IndoorTeleop-v0" in out
