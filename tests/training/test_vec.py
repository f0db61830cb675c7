"""The SB3 adapter over the native vector envs (``make_vec_env(..., vec_env="native")``): the
same observations, rewards, dones, ``terminal_observation`` and ``TimeLimit.truncated`` as a
``DummyVecEnv`` of ``gym.make`` envs with the same seeds, and PPO trains on it."""

from __future__ import annotations

import numpy as np
import pytest

import sa_gym  # noqa: F401
from sa_gym.training.envs import make_vec_env


def _same_obs(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]) for k in a)


_SHAPED = {"reward_shaping": "phase_progress", "shaping_kwargs": {"gamma": 0.995}}


@pytest.mark.parametrize("env_id, steps, guidance, extra", [
    ("sa_gym/IndoorTeleop-v0", 150, "none", {}),
    ("sa_gym/ExcavatorTruckLoading-v0", 80, "none", {}),
    ("sa_gym/ExcavatorTruckLoading-v0", 80, "hint", {}),
    # the bundled recipes' stacks: ppo_excavator_bc (shaping + hints), ppo_indoor (intent)
    ("sa_gym/ExcavatorTruckLoading-v0", 80, "hint", _SHAPED),
    ("sa_gym/ExcavatorTruckLoading-v0", 80, "none", {**_SHAPED, "intent_observation": True}),
    ("sa_gym/DoorwayCrossing-v0", 150, "none", {"intent_observation": True}),
])
def test_native_adapter_steps_and_resets_as_dummy_vec_env(env_id, steps, guidance, extra):
    native = make_vec_env(env_id, 3, seed=4, guidance=guidance, vec_env="native", max_episode_steps=25, **extra)
    dummy = make_vec_env(env_id, 3, seed=4, guidance=guidance, vec_env="dummy", max_episode_steps=25, **extra)
    assert _same_obs(native.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    done_seen = 0
    for t in range(steps):
        actions = rng.uniform(-1.0, 1.0, (3, *native.action_space.shape)).astype(np.float32)
        obs, rew, done, infos = native.step(actions)
        robs, rrew, rdone, rinfos = dummy.step(actions)
        assert _same_obs(obs, robs), t
        assert rew.dtype == rrew.dtype and np.array_equal(rew, rrew), t
        assert np.array_equal(done, rdone), t
        for i, (a, b) in enumerate(zip(infos, rinfos)):
            assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"], (t, i)
            assert ("terminal_observation" in a) == ("terminal_observation" in b), (t, i)
            if "terminal_observation" in b:
                assert _same_obs(a["terminal_observation"], b["terminal_observation"]), (t, i)
            assert ("episode" in a) == ("episode" in b), (t, i)
            if "episode" in b:
                assert a["episode"]["l"] == b["episode"]["l"] and a["success"] == b["success"]
                assert a["episode"]["r"] == b["episode"]["r"]  # NativeVecMonitor sums as Monitor does
        done_seen += int(done.sum())
    assert done_seen >= 3 * 2
    native.close()
    dummy.close()


def test_ppo_trains_on_the_native_backend_exactly_as_on_dummy_vec_env():
    """Same seeds, same data, same updates: after a few hundred steps with hints and
    autoresets, the PPO parameters are bit-identical on both backends."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    params, episodes = [], []
    try:
        for backend in ("native", "dummy"):
            venv = make_vec_env("sa_gym/ExcavatorTruckLoading-v0", 4, seed=3, guidance="hint", vec_env=backend,
                                max_episode_steps=30)
            model = PPO("MultiInputPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
            model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<time> folder in the temp dir
            venv.seed(3)  # the constructor re-seeded the envs with the model's seed
            model.learn(total_timesteps=512)
            assert model.num_timesteps >= 512
            params.append([p.detach().clone() for p in model.policy.parameters()])
            episodes.append([e["l"] for e in model.ep_info_buffer])
            venv.close()
    finally:
        torch.set_num_threads(threads)
    assert len(episodes[0]) >= 4 and episodes[0] == episodes[1]  # episodes ended through the adapter's resets
    assert all(torch.equal(a, b) for a, b in zip(*params))


def test_native_backend_refuses_single_env_wrappers(monkeypatch):
    from sa_gym.training import envs as T

    monkeypatch.setitem(T.GUIDANCE_WRAPPERS, "plain", T.WrapperFactory("plain", lambda env: env))
    with pytest.raises(ValueError, match=r"vec_env='native' has vector versions of the built-in guidance='hint' "
                                         r"and assistance='blend', "
                                         r"the intent observation and reward_shaping in \['phase_progress'\] only, "
                                         r"but \[\"guidance='plain'\"\]"):
        make_vec_env("sa_gym/IndoorTeleop-v0", 2, vec_env="native", guidance="plain")
    assert not T.native_supported("sa_gym/IndoorTeleop-v0", guidance="plain")
    auto = make_vec_env("sa_gym/IndoorTeleop-v0", 2, guidance="plain")  # the default falls back to DummyVecEnv
    assert type(auto).__name__ == "DummyVecEnv"
    auto.close()
    assert T.native_supported("sa_gym/DoorwayCrossing-v0", intent_observation=True, assistance="blend")
    assert T.native_supported("sa_gym/ExcavatorTruckLoading-v0", guidance="hint", reward_shaping="phase_progress")
    with pytest.raises(ValueError, match="guidance='none' builds no wrapper"):
        make_vec_env("sa_gym/IndoorTeleop-v0", 2, vec_env="native", wrapper_kwargs={"mode": "pose"})


def test_a_replaced_built_in_wrapper_trains_on_single_envs(monkeypatch):
    """``register_guidance("hint", ..., replace=True)``: the native backend's vector hint is the
    built-in one's, so the replaced name is a single-env wrapper (training and evaluation
    envs then get the same wrapper)."""
    from sa_gym.training import envs as T

    monkeypatch.setitem(T.GUIDANCE_WRAPPERS, "hint", T.WrapperFactory("hint", lambda env, **kw: env))
    assert not T.native_supported("sa_gym/ExcavatorTruckLoading-v0", guidance="hint")
    with pytest.raises(ValueError, match=r"\[\"guidance='hint'\"\] ask for single-env wrappers \(or replaced built-in"):
        make_vec_env("sa_gym/ExcavatorTruckLoading-v0", 2, vec_env="native", guidance="hint")
    auto = make_vec_env("sa_gym/ExcavatorTruckLoading-v0", 2, guidance="hint")
    assert type(auto).__name__ == "DummyVecEnv"
    auto.close()
    with pytest.raises(ValueError, match="must be 'dummy', 'subproc', 'native' or 'auto'"):
        make_vec_env("sa_gym/IndoorTeleop-v0", 2, vec_env="threads")


def test_native_backend_with_batched_assistance_follows_dummy_vec_env():
    """assistance='blend' on the native backend (VectorAssistance): the same dones and, to
    1e-6 (float32 observations; the batched recognition differs by ~1e-13), the same data."""
    from sa_gym.assist import TaskRecognizer

    rng = np.random.default_rng(0)
    labels = np.repeat([0, 1, 2], 100)
    recognizer = TaskRecognizer(random_state=0).fit(rng.normal(size=(300, 6)) + 1.5 * labels[:, None],
                                                    cluster_labels=labels)
    kwargs = dict(assistance="blend", assistance_kwargs={"recognizer": recognizer}, max_episode_steps=25)
    native = make_vec_env("sa_gym/IndoorTeleop-v0", 3, seed=2, vec_env="native", **kwargs)
    dummy = make_vec_env("sa_gym/IndoorTeleop-v0", 3, seed=2, vec_env="dummy", **kwargs)
    obs, robs = native.reset(), dummy.reset()
    assert obs.keys() == robs.keys() and all(np.allclose(obs[k], robs[k], rtol=0, atol=1e-6) for k in obs)
    for t in range(60):
        actions = rng.uniform(-1.0, 1.0, (3, 3)).astype(np.float32)
        (obs, rew, done, _), (robs, rrew, rdone, _) = native.step(actions), dummy.step(actions)
        assert all(np.allclose(obs[k], robs[k], rtol=0, atol=1e-6) for k in obs), t
        assert np.allclose(rew, rrew, rtol=0, atol=1e-6) and np.array_equal(done, rdone), t
    native.close()
    dummy.close()


def test_auto_picks_native_where_it_can():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sa_gym.training.envs import native_supported
    from sa_gym.training.vec import NativeVecEnv

    assert native_supported("sa_gym/ExcavatorTruckLoading-v0", guidance="hint")
    assert native_supported("sa_gym/IndoorTeleop-v0", intent_observation=True)
    assert not native_supported("CartPole-v1")
    auto = make_vec_env("sa_gym/IndoorTeleop-v0", 2)  # the default is "auto"
    assert isinstance(auto.venv, NativeVecEnv)
    auto.close()
    auto = make_vec_env("CartPole-v1", 2)
    assert isinstance(auto, DummyVecEnv)
    auto.close()



@pytest.mark.parametrize("env_id, shaping, intent", [("sa_gym/ExcavatorTruckLoading-v0", True, True),
                                                     ("sa_gym/ExcavatorTruckLoading-v0", True, False),
                                                     ("sa_gym/DoorwayCrossing-v0", False, True)])
def test_vector_shaping_and_intent_follow_the_single_wrappers_through_partial_resets(env_id, shaping, intent):
    """Env i of the vector wrappers gives what the single wrappers give one env, through the
    vector env's next-step autoresets (episodes of 13 steps) and masked resets of one env
    mid-episode, so the envs' episodes are out of step with each other."""
    import gymnasium as gym

    from sa_gym.training.envs import make_env
    from sa_gym.training.shaping import VectorPhaseProgressShaping
    from sa_gym.wrappers import VectorIntentObservation

    n, limit, seed = 3, 13, 5
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=limit)
    if shaping:
        venv = VectorPhaseProgressShaping(venv, gamma=0.995)
    if intent:
        venv = VectorIntentObservation(venv)
    singles = [make_env(env_id, max_episode_steps=limit, reward_shaping="phase_progress" if shaping else None,
                        shaping_kwargs={"gamma": 0.995} if shaping else None, intent_observation=intent,
                        monitor=False) for _ in range(n)]
    assert venv.single_observation_space == singles[0].observation_space
    obs, _ = venv.reset(seed=seed)
    ref = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]

    def same(obs, ref, where):
        for i in range(n):
            for k, v in ref[i].items():
                assert np.array_equal(obs[k][i], v), (where, i, k)

    same(obs, ref, "reset")
    rng = np.random.default_rng(0)
    autoreset = np.zeros(n, bool)
    partial = 0
    for t in range(60):
        if t in (7, 20, 33):  # one env starts a new episode, the others go on
            i = t % n
            obs, _ = venv.reset(options={"reset_mask": np.arange(n) == i})
            ref[i] = singles[i].reset()[0]
            autoreset[i] = False
            same(obs, ref, ("masked reset", t))
        actions = rng.uniform(-1.0, 1.0, (n, *venv.single_action_space.shape))
        obs, rew, term, trunc, info = venv.step(actions)
        for i in range(n):
            if autoreset[i]:  # the vector env started env i's next episode in this step
                ref[i] = singles[i].reset()[0]
                assert rew[i] == 0.0 and not term[i] and not trunc[i], (t, i)
                if shaping:
                    assert not info["reward_terms"]["_shaping"][i]
                continue
            ref[i], r, te, tr, single_info = singles[i].step(actions[i])
            assert (rew[i], term[i], trunc[i]) == (r, te, tr), (t, i)
            if shaping:
                assert info["reward_terms"]["_shaping"][i]
                assert info["reward_terms"]["shaping"][i] == single_info["reward_terms"]["shaping"], (t, i)
        same(obs, ref, t)
        partial += int(0 < (term | trunc).sum() < n)
        autoreset = term | trunc
    assert partial >= 3  # episodes ended out of step
    venv.close()


def test_train_command_line_chooses_the_training_envs(capsys):
    import argparse

    from sa_gym.cli import add_train_parser

    parser = argparse.ArgumentParser()
    add_train_parser(parser.add_subparsers())
    assert parser.parse_args(["train", "excavator"]).vec_env == "auto"
    assert parser.parse_args(["train", "excavator", "--native"]).vec_env == "native"
    assert parser.parse_args(["train", "excavator", "--subproc"]).vec_env == "subproc"
    assert parser.parse_args(["train", "excavator", "--vec-env", "dummy"]).vec_env == "dummy"
    with pytest.raises(SystemExit):  # two choices of the envs at once
        parser.parse_args(["train", "excavator", "--vec-env", "dummy", "--native"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_make_vec_env_names_settings_that_cannot_apply():
    with pytest.raises(ValueError, match=r"reward_shaping='phase' is not known; use None or one of \['phase_progress'\]"):
        make_vec_env("sa_gym/ExcavatorTruckLoading-v0", 2, reward_shaping="phase")
    with pytest.raises(ValueError, match=r"env_kwargs num_threads=2 is a setting of the native vector env, but "
                                         r"vec_env='dummy' builds single envs"):
        make_vec_env("sa_gym/ExcavatorTruckLoading-v0", 2, vec_env="dummy", env_kwargs={"num_threads": 2})


def test_free_vec_env_gives_ppo_the_spaces_and_episode_ends_without_an_env():
    """The PPO benchmark's ceiling (sa_gym.training.vec.bench_ppo): PPO trains on it, episodes
    end every ``episode_steps`` steps with a terminal observation, and nothing else is stepped."""
    from stable_baselines3 import PPO

    from sa_gym.training.vec import FreeVecEnv

    probe = make_vec_env("sa_gym/ExcavatorTruckLoading-v0", 2, 0, vec_env="native", max_episode_steps=50)
    free = FreeVecEnv(probe, 3)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match=f"episode_steps={bad!r} must be a positive int"):
            FreeVecEnv(probe, bad)
    probe.close()
    assert free.observation_space == probe.observation_space and free.num_envs == 2
    first = free.reset()
    for t in range(1, 7):
        obs, rewards, dones, infos = free.step(np.zeros((2, 4), np.float32))
        assert dones.tolist() == [t % 3 == 0] * 2 and not rewards.any()
        assert all(("terminal_observation" in info) == (t % 3 == 0) for info in infos)
        assert all(np.array_equal(obs[k], first[k]) for k in first)
    model = PPO("MultiInputPolicy", free, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=16)
    assert model.num_timesteps == 16


def test_floor_vec_env_steps_the_native_physics_and_nothing_else():
    """The PPO benchmark's ceiling with the physics: FreeVecEnv's observations and episode ends,
    and at every step the MuJoCo calls of a native vector env of the id."""
    from stable_baselines3 import PPO

    from sa_gym.training.vec import FloorVecEnv

    probe = make_vec_env("sa_gym/ExcavatorTruckLoading-v0", 2, 0, vec_env="native", max_episode_steps=50)
    floor = FloorVecEnv(probe, 3, "sa_gym/ExcavatorTruckLoading-v0", num_threads=1)
    probe.close()
    first = floor.reset()
    batch = floor.floor._vec._batch
    before, k0 = batch.state.copy(), floor.floor.k
    for t in range(1, 4):
        obs, rewards, dones, infos = floor.step(np.zeros((2, 4), np.float32))
        assert dones.tolist() == [t == 3] * 2 and not rewards.any()
        assert all(np.array_equal(obs[k], first[k]) for k in first)
    assert floor.floor.k == k0 + 3 and not np.array_equal(batch.state, before)  # the physics moved
    model = PPO("MultiInputPolicy", floor, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=16)
    assert model.num_timesteps == 16
    floor.close()
