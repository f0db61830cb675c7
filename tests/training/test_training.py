"""sa_gym.training: recipes, vec envs with guidance registries, train/evaluate, resume, retention, CLI."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import sa_gym  # noqa: F401
import sa_gym.training as T
from sa_gym.cli import add_train_parser
from sa_gym.training import recipes as recipes_mod

pytest.importorskip("stable_baselines3")

EXC = "sa_gym/ExcavatorTruckLoading-v0"


def tiny(name: str = "ppo_excavator_1cycle", **changes) -> T.Recipe:
    """A recipe shrunk to a few hundred steps (2 envs x 32 steps per rollout)."""
    base = dict(n_envs=2, hyperparameters={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
                eval_every=64, eval_episodes=2, max_episode_steps=40, total_timesteps=128)
    base.update(changes)
    return T.load_recipe(name).replace(**base)


class StandInHint(gym.Wrapper):
    """Stand-in guidance: obs['hint'] = the env's target pose (mode 'pose') or zeros ('none').
    Every emitted hint is logged in ``LOG`` so a test can see what reached the agent."""

    LOG: list = []
    SEEDS: list = []

    def __init__(self, env, mode: str = "pose"):
        super().__init__(env)
        if mode not in ("pose", "none"):
            raise ValueError(f"mode={mode!r}")
        self.mode = mode
        self.observation_space = spaces.Dict({**env.observation_space.spaces,
                                              "hint": spaces.Box(-20.0, 20.0, (4,), np.float32)})

    def _emit(self, obs, info):
        hint = np.zeros(4, np.float32) if self.mode == "none" else np.asarray(info["target_pose"], np.float32)
        StandInHint.LOG.append(hint.copy())
        return {**obs, "hint": hint}

    def reset(self, **kwargs):
        StandInHint.SEEDS.append(kwargs.get("seed"))
        obs, info = self.env.reset(**kwargs)
        return self._emit(obs, info), info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return self._emit(obs, info), r, term, trunc, info


@pytest.fixture
def stand_in(monkeypatch):
    monkeypatch.setitem(T.GUIDANCE_WRAPPERS, "stand_in",
                        T.WrapperFactory("stand_in", StandInHint, retention_kwargs={"mode": "none"}))
    StandInHint.LOG.clear()
    StandInHint.SEEDS.clear()
    return "stand_in"


@pytest.fixture(scope="module")
def exc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exc")
    summary = T.train(tiny(), seeds=(0,), out_dir=out, progress=False)
    return out, summary


# ------------------------------------------------------------------------------ recipes
def test_bundled_recipes_load_and_document_every_field():
    fields = {f for f in T.Recipe.__dataclass_fields__ if f != "source"}
    names = T.available_recipes()
    assert {"ppo_excavator", "ppo_excavator_1cycle", "ppo_excavator_1cycle_shaped", "ppo_indoor"} <= set(names)
    for name in names:
        path = next(d / f"{name}.json" for d in T.recipe_dirs() if (d / f"{name}.json").exists())
        raw = json.loads(path.read_text())
        assert not [k for k in raw if k.startswith("_")], name  # fields are documented in Recipe
        assert set(k for k in raw if not k.startswith("_")) == fields, name
        rec = T.load_recipe(name)
        assert rec.name == name == path.stem
        assert T.load_recipe(path) == rec  # by path too
        gym.spec(rec.env_id)  # a registered id
        kwargs = recipes_mod.algorithm_kwargs(rec)  # hyperparameters are PPO arguments
        assert "policy_kwargs" in kwargs
    # the excavator guidance study must not hand the target pose to the unguided agent
    assert not T.load_recipe("ppo_excavator").intent_observation
    assert not T.load_recipe("ppo_excavator_1cycle").intent_observation
    assert not T.load_recipe("ppo_excavator_bc").intent_observation
    assert T.load_recipe("ppo_indoor").intent_observation


def test_installed_recipes_come_first(tmp_path, monkeypatch):
    """sa_gym/agents (the wheel's copy) is searched before the checkout's agents/."""
    pkg = tmp_path / "sa_gym"
    (pkg / "agents").mkdir(parents=True)
    (tmp_path / "agents").mkdir()
    (pkg / "agents" / "r.json").write_text(json.dumps({"name": "r", "n_envs": 3}))
    (tmp_path / "agents" / "r.json").write_text(json.dumps({"name": "r", "n_envs": 7}))
    (tmp_path / "agents" / "only_checkout.json").write_text(json.dumps({"name": "only_checkout"}))
    monkeypatch.setattr(recipes_mod, "_PACKAGE_DIR", pkg)
    assert T.recipe_dirs() == [pkg / "agents", tmp_path / "agents"]
    assert T.load_recipe("r").n_envs == 3
    assert T.load_recipe("only_checkout").name == "only_checkout"
    assert T.available_recipes() == ["only_checkout", "r"]


def test_bad_recipes_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match=r"unknown recipe 'nope'.*ppo_excavator"):
        T.load_recipe("nope")
    with pytest.raises(ValueError, match="does not exist"):
        T.load_recipe(tmp_path / "missing.json")
    with pytest.raises(ValueError, match=r"unknown fields \['lr'\]"):
        T.load_recipe({"name": "x", "lr": 1e-3})
    with pytest.raises(ValueError, match="algorithm='SAC' is not supported"):
        T.load_recipe({"name": "x", "algorithm": "SAC"})
    with pytest.raises(ValueError, match=r"hyperparameters \['seed'\] are set by sa_gym.training"):
        T.load_recipe({"name": "x", "hyperparameters": {"seed": 3}})
    with pytest.raises(ValueError, match="n_envs=0 must be a positive integer"):
        T.load_recipe({"name": "x", "n_envs": 0})
    with pytest.raises(ValueError, match="success_threshold=1.5"):
        T.load_recipe({"name": "x", "success_threshold": 1.5})
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        T.load_recipe(bad)
    with pytest.raises(ValueError, match=r"hyperparameters \['n_step'\] are not PPO arguments"):
        T.train(tiny(hyperparameters={"n_step": 32}), seeds=(0,), out_dir=tmp_path / "r", progress=False)
    assert not (tmp_path / "r").exists()  # refused before any work


def test_bad_wrapper_and_seed_input(tmp_path):
    with pytest.raises(ValueError, match=r"guidance='oracle' is not registered; use one of \['hint', 'none'\]"):
        T.make_env(EXC, guidance="oracle")
    with pytest.raises(ValueError, match=r"assistance='x' is not registered; use one of \['blend', 'none'\]"):
        T.make_vec_env(EXC, 1, 0, assistance="x")
    with pytest.raises(ValueError, match="guidance='none' builds no wrapper"):
        T.make_env(EXC, wrapper_kwargs={"mode": "none"})
    with pytest.raises(ValueError, match="env_id='sa_gym/Nope-v0' is not registered"):
        T.make_env("sa_gym/Nope-v0")
    with pytest.raises(ValueError, match="guidance='oracle' is not registered"):
        T.train(tiny(), guidance="oracle", seeds=(0,), out_dir=tmp_path / "g", progress=False)
    with pytest.raises(ValueError, match=r"seeds=5 must be a sequence of seeds, e\.g\. range\(5\)"):
        T.train(tiny(), seeds=5, out_dir=tmp_path / "s", progress=False)
    with pytest.raises(ValueError, match="contains duplicates"):
        T.train(tiny(), seeds=(1, 1), out_dir=tmp_path / "s", progress=False)
    with pytest.raises(ValueError, match="already registered"):
        T.register_guidance("hint", StandInHint)


def test_make_vec_env_wrappers_and_seeding():
    venv = T.make_vec_env(EXC, 3, 10, env_kwargs={"n_cycles": 1}, max_episode_steps=25)
    obs = venv.reset()
    assert obs["joint_pos"].shape == (3, 4)
    # env i is seeded seed + i: same start as a plain env reset with that seed
    for i in range(3):
        ref, _ = gym.make(EXC, n_cycles=1).reset(seed=10 + i)
        np.testing.assert_array_equal(obs["joint_pos"][i], ref["joint_pos"])
    assert venv.get_attr("spec")[0].max_episode_steps == 25
    for _ in range(25):
        obs, _, dones, infos = venv.step(np.zeros((3, 4), np.float32))
    assert dones.all() and all("episode" in i and "success" in i["episode"] for i in infos)  # Monitor
    venv.close()
    env = T.make_env("sa_gym/DoorwayCrossing-v0", intent_observation=True, monitor=False)
    assert {"intent_task", "intent_target", "laser"} <= set(env.observation_space.spaces)


# ------------------------------------------------------------------------------ pure helpers
def test_fig8_metrics_and_steps_to_threshold():
    def counters(t, a, wd, c, s, ct, ca, ce):
        return {"completion_time": t, "actions": a, "erroneous_actions": wd + c + s, "wrong_direction": wd,
                "collisions": c, "spills": s, "cycle_times": ct, "cycle_actions": ca, "cycle_erroneous": ce}

    recs = [{"counters": counters(50.0, 20, 3, 1, 0, (25.0, 25.0), (10, 10), (2, 2))},
            {"counters": counters(None, 40, 9, 2, 1, (30.0,), (15,), (6,))}]
    f = T.fig8_metrics(recs)
    assert f["completion_time"] == [50.0, None] and f["n_actions"] == [20, 40] and f["n_errors"] == [4, 12]
    assert f["per_cycle"]["completion_time"] == [[25.0, 25.0], [30.0]]
    assert f["mean"] == {"completion_time": 50.0, "completed": 1, "n_actions": 30.0, "n_errors": 8.0,
                         "cycles_completed": 1.5}
    assert T.fig8_metrics([{"return": 1.0}]) is None
    rows = [{"timesteps": 0, "success_rate": 0.0}, {"timesteps": 64, "success_rate": 0.5},
            {"timesteps": 128, "success_rate": 1.0}]
    assert T.steps_to_threshold(rows, 0.5) == 64 and T.steps_to_threshold(rows, 0.9) == 128
    assert T.steps_to_threshold(rows[:2], 0.9) is None


def test_run_episodes_does_not_depend_on_batching():
    def make():
        return T.make_env(EXC, env_kwargs={"n_cycles": 1}, max_episode_steps=30, monitor=False)

    def predict(obs):  # a deterministic feedback policy
        return np.tanh(np.c_[-obs["joint_pos"][:, :2], obs["joint_vel"][:, 2:]]).astype(np.float32)

    seeds = [5, 6, 7, 8, 9]
    one = T.run_episodes(predict, make, seeds, batch_size=1)
    three = T.run_episodes(predict, make, seeds, batch_size=3)
    assert [r["seed"] for r in one] == seeds
    assert one == three
    assert len({r["return"] for r in one}) > 1  # the seeds really differ
    with pytest.raises(ValueError, match="seeds must not be empty"):
        T.run_episodes(predict, make, [])


def test_phase_shaping_is_potential_based():
    """sum_t gamma^t F_t = gamma^T Phi(s_T) - Phi(s_0) (Ng et al. 1999), reward == sum(terms)."""
    from sa_gym.operators.excavator import ExcavatorExpert
    from sa_gym.training.shaping import PhaseProgressShaping

    gamma = 0.9
    env = PhaseProgressShaping(gym.make(EXC, n_cycles=1, max_episode_steps=150), gamma=gamma)
    op = ExcavatorExpert()
    obs, info = env.reset(seed=4)
    op.reset(seed=4)
    phi0 = env.potential(obs, info)
    disc, t, phases = 0.0, 0, set()
    while True:
        obs, r, term, trunc, info = env.step(op.act(obs, info))
        assert r == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        disc += gamma ** t * info["reward_terms"]["shaping"]
        phases.add(info["phase_index"])
        t += 1
        if term or trunc:
            break
    assert term and info["success"] and len(phases) == 6  # the expert went through every phase
    assert disc == pytest.approx(-phi0, abs=1e-9)  # terminal potential 0
    env.reset(seed=4)
    gained = sum(env.step(np.array([0.0, -1.0, 0.0, 0.0], np.float32))[1] for _ in range(5))
    assert np.isfinite(gained)
    with pytest.raises(ValueError, match="gamma=1.5 is out of range"):
        PhaseProgressShaping(gym.make(EXC), gamma=1.5)
    with pytest.raises(ValueError, match="reward_shaping='dense' is not known"):
        T.load_recipe({"name": "x", "reward_shaping": "dense"})


# ------------------------------------------------------------------------------ train / evaluate
def test_excavator_end_to_end(exc_run):
    out, summary = exc_run
    seed_dir = out / "seed_0"
    for name in ("model.zip", "model.json", "curve.json", "curve.csv", "result.json", "logs/progress.csv"):
        assert (seed_dir / name).is_file(), name
    assert (out / "summary.json").is_file() and (out / "config.json").is_file()
    assert not list(out.rglob("*.tmp"))  # atomic writes leave no temporaries
    curve = json.loads((seed_dir / "curve.json").read_text())
    assert [r["timesteps"] for r in curve] == [0, 64, 128]
    assert len((seed_dir / "curve.csv").read_text().strip().splitlines()) == 1 + len(curve)
    res = summary["seeds"]["0"]
    assert res["num_timesteps"] == 128 and res["curve"] == curve
    # the final curve point is the saved model: evaluating the file reproduces it exactly
    ev = T.evaluate(seed_dir / "model.zip", episodes=2)
    assert ev["env_id"] == EXC and ev["guidance"] == "none" and ev["retention"] == []
    assert ev["seeds"] == [T.EVAL_SEED_BASE, T.EVAL_SEED_BASE + 1]
    assert ev["returns"] == res["final"]["returns"] and ev["success_rate"] == curve[-1]["success_rate"]
    assert all(n == 40 for n in ev["lengths"])  # the recipe's time limit came from model.json
    f = ev["fig8"]
    assert len(f["n_actions"]) == 2 and len(f["per_cycle"]["n_errors"]) == 2
    for k in range(2):
        assert f["n_errors"][k] == f["wrong_direction"][k] + f["collisions"][k] + f["spills"][k]
    agg = summary["aggregate"]
    assert agg["curve"]["timesteps"] == [0, 64, 128] and agg["final_success_rate"]["n"] == 1
    assert T.format_summary(summary).count("\n") == 3


def test_same_seed_same_curve_other_seed_other_curve(exc_run, tmp_path):
    out, summary = exc_run
    again = T.train(tiny(), seeds=(0, 1), out_dir=tmp_path, progress=False)
    assert again["seeds"]["0"]["curve"] == summary["seeds"]["0"]["curve"]  # bitwise, CPU, one thread
    assert again["seeds"]["1"]["curve"] != again["seeds"]["0"]["curve"]
    import zipfile

    def params(path):
        with zipfile.ZipFile(path) as zf:
            return zf.read("policy.pth")

    assert params(tmp_path / "seed_0" / "model.zip") == params(out / "seed_0" / "model.zip")


def test_resume_skips_finished_seeds_and_refuses_other_settings(exc_run):
    out, _ = exc_run
    model = out / "seed_0" / "model.zip"
    before = (model.stat().st_mtime_ns, model.read_bytes())
    s = T.train(tiny(), seeds=(0,), out_dir=out, progress=False)
    assert s["seeds"]["0"]["skipped"] is True
    assert (model.stat().st_mtime_ns, model.read_bytes()) == before
    # a reworded description is no other setting
    assert T.train(tiny(description="reworded"), seeds=(0,), out_dir=out, progress=False)["seeds"]["0"]["skipped"]
    with pytest.raises(ValueError, match=r"holds a run with other settings \(recipe"):
        T.train(tiny(total_timesteps=256), seeds=(0,), out_dir=out, progress=False)
    with pytest.raises(ValueError, match="other settings.*guidance"):
        T.train(tiny(), guidance="hint", seeds=(0,), out_dir=out, progress=False)


def test_recorded_paths_exist_and_follow_record_dir(exc_run, tmp_path):
    import shutil

    out, summary = exc_run
    res = summary["seeds"]["0"]
    assert Path(summary["out_dir"]) == out and Path(res["model"]).is_file() and Path(res["logs"]).is_dir()
    # a run resumed in a scratch folder that is moved into place afterwards records the final folder
    scratch, final = tmp_path / "scratch", tmp_path / "final"
    shutil.copytree(out, scratch)
    s = T.train(tiny(), seeds=(0,), out_dir=scratch, record_dir=final, progress=False)
    os.replace(scratch, final)
    for data in (s, json.loads((final / "summary.json").read_text())):
        r = data["seeds"]["0"]
        assert r["skipped"] and data["out_dir"] == str(final)
        assert r["model"] == str(final / "seed_0" / "model.zip") and Path(r["model"]).is_file()
        assert r["logs"] == str(final / "seed_0" / "logs") and Path(r["logs"]).is_dir()


def test_second_train_on_one_out_dir_is_refused(exc_run):
    from sa_gym._lock import DirectoryBusyError, lock_directory

    out, _ = exc_run
    with lock_directory(out, command="sa-gym train excavator"):
        with pytest.raises(DirectoryBusyError, match=rf"PID {os.getpid()} .*sa-gym train excavator"):
            T.train(tiny(), seeds=(0,), out_dir=out, progress=False)
    assert T.train(tiny(), seeds=(0,), out_dir=out, progress=False)["seeds"]["0"]["skipped"]


def test_interrupted_seed_is_retrained(tmp_path):
    """A seed folder without model.zip (a run killed mid-seed) is trained again from scratch."""
    T.train(tiny(), seeds=(0,), out_dir=tmp_path, progress=False)
    ref = json.loads((tmp_path / "seed_0" / "curve.json").read_text())
    os.remove(tmp_path / "seed_0" / "model.zip")
    (tmp_path / "seed_0" / "curve.json").write_text("[]")
    s = T.train(tiny(), seeds=(0,), out_dir=tmp_path, progress=False)
    assert "skipped" not in s["seeds"]["0"]
    assert json.loads((tmp_path / "seed_0" / "curve.json").read_text()) == ref


def test_shaped_recipe_reports_the_env_return(tmp_path):
    rec = tiny("ppo_excavator_1cycle_shaped", total_timesteps=64,
               hyperparameters={"n_steps": 32, "batch_size": 32, "n_epochs": 1, "gamma": 0.995})
    s = T.train(rec, seeds=(0,), out_dir=tmp_path, progress=False)
    final = s["seeds"]["0"]["final"]
    assert "mean_env_return" in final and final["mean_env_return"] != final["mean_return"]
    settings = json.loads((tmp_path / "seed_0" / "model.json").read_text())
    assert settings["reward_shaping"] == "phase_progress" and settings["shaping_kwargs"] == {"gamma": 0.995}  # PPO's gamma
    ev = T.evaluate(tmp_path / "seed_0", episodes=2)
    assert ev["returns"] == final["returns"]  # shaped like in training (same gamma)
    plain = T.evaluate(tmp_path / "seed_0", episodes=2, reward_shaping="none")
    assert "mean_env_return" not in plain and plain["mean_return"] == pytest.approx(final["mean_env_return"])
    assert plain["successes"] == final["successes"]


def test_indoor_end_to_end(tmp_path):
    s = T.train(tiny("ppo_indoor"), seeds=(3,), out_dir=tmp_path, progress=False)
    res = s["seeds"]["3"]
    assert [r["timesteps"] for r in res["curve"]] == [0, 64, 128]
    assert "fig8" not in res["final"] and "mean_task_progress" in res["curve"][0]
    ev = T.evaluate(tmp_path / "seed_3", seeds=[11, 12, 13])
    assert ev["env_id"] == "sa_gym/DoorwayCrossing-v0" and ev["episodes"] == 3
    assert 0.0 <= ev["success_rate"] <= 1.0 and "fig8" not in ev
    # an agent that plays the human needs its intent: without it the spaces differ
    with pytest.raises(ValueError, match=r"expects observation keys \['intent_target', 'intent_task'\]"):
        T.evaluate(tmp_path / "seed_3", intent_observation=False, episodes=1)


def test_retention_with_a_stand_in_guidance(stand_in, tmp_path):
    s = T.train(tiny(), guidance=stand_in, seeds=(0,), out_dir=tmp_path, progress=False)
    res = s["seeds"]["0"]
    assert res["retention"]["retention"] == ["guidance"]
    assert res["retention"]["wrapper_kwargs"] == {"mode": "none"}
    assert s["aggregate"]["retention_success_rate"]["n"] == 1
    # evaluate(guided model, guidance="none") runs the wrapper in its retention mode ...
    StandInHint.LOG.clear()
    ev = T.evaluate(tmp_path / "seed_0", guidance="none", episodes=2)
    assert ev["guidance"] == stand_in and ev["retention"] == ["guidance"]
    assert ev["returns"] == res["retention"]["returns"]
    assert StandInHint.LOG and not np.any(StandInHint.LOG)  # ... and the agent saw only zeros
    StandInHint.LOG.clear()
    guided = T.evaluate(tmp_path / "seed_0", episodes=2)  # default: the guidance it was trained with
    assert guided["guidance"] == stand_in and guided["retention"] == []
    assert np.any(StandInHint.LOG) and guided["returns"] == res["final"]["returns"]
    # a guidance without a retention mode cannot be switched off: a clear error
    T.GUIDANCE_WRAPPERS[stand_in] = T.WrapperFactory(stand_in, StandInHint)
    with pytest.raises(ValueError, match=r"expects observation keys \['hint'\] the env lacks"):
        T.evaluate(tmp_path / "seed_0", guidance="none", episodes=1)
    # and an unguided model cannot be evaluated with a hint key it never saw
    unguided = T.train(tiny(), seeds=(0,), out_dir=tmp_path / "plain", progress=False)
    assert "retention" not in unguided["seeds"]["0"]
    with pytest.raises(ValueError, match="trained without guidance: evaluate it with guidance='none'"):
        T.evaluate(tmp_path / "plain" / "seed_0", guidance=stand_in, episodes=1)


def test_one_seed_drives_training_envs_and_evaluation_uses_fixed_seeds(stand_in, tmp_path):
    T.train(tiny(total_timesteps=64), guidance=stand_in, seeds=(2,), out_dir=tmp_path, progress=False,
            retention=False)
    seeded = [s for s in StandInHint.SEEDS if s is not None]
    # training envs i = 0, 1 of seed 2 start at 1000 * 2 + i; evaluations at EVAL_SEED_BASE + k
    assert sorted(set(seeded)) == [2000, 2001, T.EVAL_SEED_BASE, T.EVAL_SEED_BASE + 1]


def test_real_hint_wrapper_trains_and_retention_zeroes_it(tmp_path):
    """The registry's "hint" factory: SubgoalHintWrapper with the default learned structure."""
    s = T.train(tiny(total_timesteps=64), guidance="hint", seeds=(0,), out_dir=tmp_path, progress=False)
    res = s["seeds"]["0"]
    assert res["retention"]["wrapper_kwargs"] == {"mode": "none"}
    env = T.make_env(EXC, guidance="hint", wrapper_kwargs={"mode": "none"}, monitor=False)
    obs, _ = env.reset(seed=0)
    assert obs["hint"].shape == (9,) and not obs["hint"].any()
    ev = T.evaluate(tmp_path / "seed_0", guidance="none", episodes=2)
    assert ev["guidance"] == "hint" and ev["wrapper_kwargs"] == {"mode": "none"}
    assert ev["returns"] == res["retention"]["returns"]


# ------------------------------------------------------------------------------ CLI
def test_blend_without_a_recognizer_fits_the_default_one(monkeypatch):
    """assistance='blend' with no recogniser uses sa_gym.training.default_recognizer (expert
    doorway-crossing demonstrations; here 2 per task to keep the test short)."""
    from sa_gym.training import envs as envs_mod
    from sa_gym.wrappers import AssistanceWrapper

    small = envs_mod.default_recognizer(n_episodes=2)
    assert small is envs_mod.default_recognizer(n_episodes=2)  # cached per process
    assert small.n_clusters_ >= 2
    monkeypatch.setattr(envs_mod, "default_recognizer", lambda: small)
    env = T.make_env("sa_gym/DoorwayCrossing-v0", assistance="blend", monitor=False)
    wrapper = env
    while not isinstance(wrapper, AssistanceWrapper):
        wrapper = wrapper.env
    assert wrapper.recognizer is small
    obs, _ = env.reset(seed=0)
    assert "assist" in obs


def test_cli_train(tmp_path, capsys):
    recipe = tmp_path / "tiny.json"
    recipe.write_text(json.dumps(tiny(total_timesteps=64).to_dict()))
    parser = argparse.ArgumentParser(prog="sa-gym")
    add_train_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["train", str(recipe), "--seed-list", "2", "--out", str(tmp_path / "o"),
                              "--eval-episodes", "1", "--no-progress"])
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "| 2 | 64 |" in printed and "summary.json" in printed
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert list(summary["seeds"]) == ["2"] and summary["seeds"]["2"]["final"]["episodes"] == 1
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "excavator", "--guidance", "oracle"])
    args = parser.parse_args(["train", "excavator", "--seeds", "2", "--seed-list", "0,1"])
    with pytest.raises(ValueError, match="either --seeds N or --seed-list"):
        args.func(args)
    args = parser.parse_args(["train", "indoor", "--recognizer", str(tmp_path / "r.pkl")])
    with pytest.raises(ValueError, match="--recognizer is for --assistance blend"):
        args.func(args)
    args = parser.parse_args(["train", "nope_recipe", "--out", str(tmp_path / "n")])
    with pytest.raises(ValueError, match="unknown recipe 'nope_recipe'"):
        args.func(args)
    assert Path(tmp_path / "o" / "seed_2" / "model.zip").is_file()


def test_the_steps_of_train_give_its_result(exc_run, tmp_path):
    """plan_training -> train_seed -> summarize_training, called one by one, give what
    train() gives (the same seed's curve, bit for bit on CPU with one thread)."""
    out, summary = exc_run
    with pytest.raises(ValueError, match="guidance='oracle' is not registered"):
        T.plan_training(tiny(), guidance="oracle")
    with pytest.raises(ValueError, match="vec_env='vector' must be one of .*'auto'"):
        T.plan_training(tiny(), vec_env="vector")
    assert not any(tmp_path.iterdir())  # refused before any file
    plan = T.plan_training(tiny(), seeds=(0,))
    assert plan.seeds == (0,) and plan.run_config() == json.loads((out / "config.json").read_text())
    res = T.train_seed(plan, 0, tmp_path / "seed_0", progress=False)
    assert res["curve"] == summary["seeds"]["0"]["curve"] and (tmp_path / "seed_0" / "model.zip").is_file()
    assert T.train_seed(plan, 0, tmp_path / "seed_0", progress=False)["skipped"] is True
    s = T.summarize_training(plan, {0: res}, tmp_path, ["csv"])
    assert s["aggregate"] == summary["aggregate"] and s["seeds"]["0"]["curve"] == res["curve"]
