"""The soak logic (sa_gym.soak, scripts/soak.py) at a tiny N."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sa_gym.soak import SoakResult, all_finite, format_results, soak, soak_many

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("env_id", ["sa_gym/IndoorTeleop-v0", "sa_gym/ExcavatorTruckLoading-v0"])
def test_soak_runs_both_policies_with_resets_and_samples_rss(env_id):
    lines: list[str] = []
    r = soak(env_id, steps=300, every=100, warmup=100, seed=3, progress=False, report=lines.append,
             env_kwargs={"max_episode_steps": 40})
    assert r.steps == 300 and sum(r.steps_by_policy.values()) == 300
    assert r.steps_by_policy["random"] > 0 and r.steps_by_policy["scripted"] > 0
    assert r.episodes >= 300 // 40
    assert r.problems == 0, r.examples
    assert [s for s, _ in r.rss_samples] == [100, 200, 300] and len(lines) == 3
    assert r.rss_warmup_mb == r.rss_samples[0][1] > 0 and r.rss_mb_per_100k is not None
    assert [s for s, _ in r.anon_samples] == [100, 200, 300] and r.anon_mb_per_100k is not None
    assert 0 < r.anon_warmup_mb <= r.rss_warmup_mb + 1.0  # sampled a moment later: allow a little growth
    assert "warm-up done" in lines[0] and "since 100" in lines[1]
    assert lines[-1].endswith("non-finite obs/reward/info 0/0/0, out of space 0, physics errors 0, exceptions 0")


class _FaultyEnv(gym.Env):
    """Emits one fault of each kind on fixed steps of a 10-step episode."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2), {}

    def step(self, action):
        self.t += 1
        obs, reward, info = np.zeros(2), 0.0, {"nested": {"x": np.ones(3)}, "name": "ok"}
        if self.t == 2:
            obs = np.array([np.nan, 0.0])          # non-finite and (NaN) outside the Box
        if self.t == 3:
            obs = np.array([5.0, 0.0])             # finite but outside the Box
        if self.t == 4:
            reward = float("inf")
        if self.t == 5:
            info["nested"]["x"] = np.array([0.0, -np.inf, 0.0])
        if self.t == 6:
            info["physics_error"] = "mjWARN_BADQACC"
        if self.t == 7:
            raise RuntimeError("simulated crash")  # the episode restarts
        return obs, reward, False, self.t >= 10, info


def test_soak_counts_every_kind_of_fault():
    # 14 steps: episode 1 runs steps 1-7 (7 raises), episode 2 steps 1-7 again.
    r = soak("faulty", steps=14, every=7, warmup=7, policies=("random",), progress=False, report=None,
             make_env=_FaultyEnv)
    assert [s for s, _ in r.rss_samples] == [8]  # step 7 raised: sampled at the next step; 14 raised too
    assert (r.nonfinite_obs, r.out_of_space, r.nonfinite_reward, r.nonfinite_info) == (2, 4, 2, 2)
    assert (r.physics_errors, r.exceptions, r.episodes) == (2, 2, 2)
    assert r.problems == 14
    assert r.examples["exceptions"][0] == "step 7: env: RuntimeError: simulated crash"
    assert r.examples["physics_errors"] == ["step 6: mjWARN_BADQACC", "step 13: mjWARN_BADQACC"]


def test_soak_records_operator_exceptions(monkeypatch):
    class Crashing:
        def reset(self, seed=None):
            pass

        def act(self, obs, info):
            raise ZeroDivisionError("operator bug")

    import sa_gym.operators as ops

    monkeypatch.setattr(ops, "make_operator", lambda env, profile="expert": Crashing())
    r = soak("sa_gym/RobotDocking-v0", steps=4, warmup=1, every=1, policies=("scripted",), progress=False,
             report=None)
    assert (r.exceptions, r.episodes) == (4, 4) and r.rss_samples == []  # no step completed
    assert r.examples["exceptions"][0] == "step 1: operator: ZeroDivisionError: operator bug"


def test_all_finite_walks_nested_values():
    assert all_finite({"a": [1, 2.0, (np.float32(3), "s", None, True)], "b": np.zeros((2, 2))})
    assert all_finite(np.arange(3)) and all_finite(np.array(["nan"]))
    assert not all_finite({"a": [{"b": np.array([1.0, np.nan])}]})
    assert not all_finite((1, float("-inf")))
    assert not all_finite(np.float32("nan"))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"steps": 0}, r"steps=0 must be an integer >= 1"),
    ({"steps": 2.5}, r"steps=2.5 must be an integer >= 1"),
    ({"every": -1}, r"every=-1 must be an integer >= 1"),
    ({"steps": 10, "warmup": 20}, r"warmup=20 must be <= steps=10"),
    ({"policies": "random"}, r"policies='random' must be a non-empty sequence"),
    ({"policies": ("bogus",)}, r"policies=\('bogus',\) must be a non-empty sequence"),
    ({"policies": ()}, r"policies=\(\) must be a non-empty sequence"),
])
def test_soak_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        soak("sa_gym/IndoorTeleop-v0", progress=False, report=None, **kwargs)


def test_soak_rejects_unknown_id():
    with pytest.raises(ValueError, match=r"env_id='sa_gym/Nope-v0' is not registered; see `sa-gym envs`"):
        soak("sa_gym/Nope-v0", steps=10, progress=False)


def test_soak_many_checks_every_id_before_running(tmp_path):
    out = tmp_path / "soak.json"
    with pytest.raises(ValueError, match=r"\['sa_gym/Nope-v0'\] not registered; see `sa-gym envs`"):
        soak_many(["sa_gym/RobotDocking-v0", "sa_gym/Nope-v0"], json_out=out, steps=10, progress=False)
    with pytest.raises(ValueError, match=r"env_ids=\[\]: empty"):
        soak_many([], steps=10)
    with pytest.raises(ValueError, match=r"env_ids='sa_gym/RobotDocking-v0' must be a sequence of ids"):
        soak_many("sa_gym/RobotDocking-v0", steps=10)
    assert not out.exists()


def test_soak_many_writes_json_after_each_id_and_keeps_it_when_interrupted(tmp_path, monkeypatch):
    import sa_gym.soak as soak_mod

    calls = []

    def fake_soak(env_id, **kwargs):
        calls.append(env_id)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return soak(env_id, **kwargs)

    monkeypatch.setattr(soak_mod, "soak", fake_soak)
    out = tmp_path / "soak.json"
    with pytest.raises(KeyboardInterrupt):
        soak_mod.soak_many(["sa_gym/RobotDocking-v0", "sa_gym/GapCrossing-v0"], json_out=out, steps=50, every=25,
                           progress=False, report=None)
    rows = json.loads(out.read_text())
    assert [row["env_id"] for row in rows] == ["sa_gym/RobotDocking-v0"]
    assert rows[0]["steps"] == 50 and rows[0]["problems"] == 0
    back = SoakResult(**{k: v for k, v in rows[0].items() if k != "problems"})
    assert "| sa_gym/RobotDocking-v0 | 50 |" in format_results([back])


def test_soak_script_runs_and_writes_json(tmp_path):
    out = tmp_path / "soak.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "soak.py"), "--ids", "sa_gym/GapCrossing-v0", "--steps", "60",
         "--every", "20", "--seed", "1", "--json", str(out), "--no-progress"],
        capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "| sa_gym/GapCrossing-v0 | 60 |" in proc.stdout and "RSS" in proc.stdout
    assert json.loads(out.read_text())[0]["steps"] == 60


def test_soak_script_reports_bad_arguments_as_usage_errors():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "soak.py"), "--ids", "sa_gym/Nope-v0"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and "not registered; see `sa-gym envs`" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
