"""Teleoperation channel: CommandLatency (delay, jitter, drop) and ObservationDelay."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import sa_gym  # noqa: F401
from sa_gym.wrappers import CommandLatency, ObservationDelay

ENV_ID = "sa_gym/DoorwayCrossing-v0"


def _commands(n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, 3)).astype(np.float32)


def _run(env, commands, seed=3):
    env.reset(seed=seed)
    execs, obs_cmd, infos = [], [], []
    for u in commands:
        obs, _, terminated, truncated, info = env.step(u)
        execs.append(np.asarray(info["u_exec"]))
        obs_cmd.append(obs["last_command"])
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(execs), np.array(obs_cmd), infos


@pytest.mark.parametrize("k", [0, 1, 4])
def test_fixed_delay_executes_the_command_k_steps_earlier(k):
    cmds = _commands(60)
    env = CommandLatency(gym.make(ENV_ID), delay=k)
    execs, obs_cmd, infos = _run(env, cmds)
    n = len(execs)
    expected = np.vstack([np.zeros((k, 3), np.float32), cmds])[:n]
    np.testing.assert_array_equal(execs, expected)
    # the env itself reports the command it executed: the delayed one, not the operator's
    np.testing.assert_allclose(obs_cmd, expected, atol=1e-7)
    for t, info in enumerate(infos):
        np.testing.assert_array_equal(info["u_human"], cmds[t])
        assert info["command_age"] == (k if t >= k else -1)
        assert info["packet_dropped"] is False


def test_delay_in_seconds_uses_the_control_period():
    env = gym.make(ENV_ID)
    assert CommandLatency(env, delay_s=0.3).delay == round(0.3 / env.unwrapped.dt)
    assert CommandLatency(env, jitter_s=0.2).jitter == 2


def test_jitter_keeps_order_and_bounds_and_is_seeded():
    cmds = _commands(200, seed=1)
    env = CommandLatency(gym.make(ENV_ID, max_episode_steps=200), delay=2, jitter=3)
    execs, _, infos = _run(env, cmds, seed=7)
    sent = []
    for t, (u, info) in enumerate(zip(execs, infos)):
        age = info["command_age"]
        if age == -1:
            assert t < 2 + 3 and not u.any()
            continue
        assert 2 <= age <= 2 + 3
        np.testing.assert_array_equal(u, cmds[t - age])
        sent.append(t - age)
    assert np.all(np.diff(sent) >= 0), "an older packet replaced a newer one"
    assert len(set(info["command_age"] for info in infos)) > 2, "jitter had no effect"
    again, _, _ = _run(env, cmds, seed=7)
    np.testing.assert_array_equal(again, execs)
    other, _, _ = _run(env, cmds, seed=8)
    assert not np.array_equal(other, execs)


def test_dropped_packets_hold_the_previous_command():
    cmds = _commands(300, seed=2)
    env = CommandLatency(gym.make(ENV_ID, max_episode_steps=300), drop_prob=0.4)
    execs, _, infos = _run(env, cmds, seed=11)
    dropped = np.array([i["packet_dropped"] for i in infos])
    assert 0.3 < dropped.mean() < 0.5
    for t in range(len(execs)):
        if dropped[t]:
            np.testing.assert_array_equal(execs[t], execs[t - 1] if t else np.zeros(3))
        else:
            np.testing.assert_array_equal(execs[t], cmds[t])


def test_channel_seed_combines_with_the_reset_seed():
    cmds = _commands(80, seed=3)
    a = _run(CommandLatency(gym.make(ENV_ID), jitter=3, drop_prob=0.3, seed=1), cmds, seed=5)[0]
    b = _run(CommandLatency(gym.make(ENV_ID), jitter=3, drop_prob=0.3, seed=2), cmds, seed=5)[0]
    c = _run(CommandLatency(gym.make(ENV_ID), jitter=3, drop_prob=0.3, seed=1), cmds, seed=5)[0]
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(a, c)


class _SetsHumanCommand(gym.Wrapper):
    def step(self, action):
        obs, r, te, tr, info = self.env.step(action)
        info["u_human"] = "set below"
        return obs, r, te, tr, info


def test_keeps_telemetry_set_by_wrappers_below():
    env = CommandLatency(_SetsHumanCommand(gym.make(ENV_ID)), delay=1)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(3, np.float32))
    assert info["u_human"] == "set below"
    np.testing.assert_array_equal(info["u_exec"], np.zeros(3))


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
def test_check_env_passes_on_wrapped_envs():
    check_env(CommandLatency(gym.make(ENV_ID).unwrapped, delay=2, jitter=1, drop_prob=0.1), skip_render_check=True)
    check_env(ObservationDelay(gym.make(ENV_ID).unwrapped, delay=2), skip_render_check=True)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"delay": -1}, "delay=-1 must be a non-negative integer"),
        ({"delay": 1.5}, "delay=1.5 must be a non-negative integer"),
        ({"delay": 2, "delay_s": 0.2}, "give either delay=2"),
        ({"drop_prob": 1.0}, r"drop_prob=1.0 must be a probability in \[0, 1\)"),
        ({"jitter": -2}, "jitter=-2 must be"),
        ({"seed": -3}, "seed=-3 must be"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CommandLatency(gym.make(ENV_ID), **kwargs)


class _DiscreteEnv(gym.Env):
    action_space = spaces.Discrete(3)
    observation_space = spaces.Box(-1, 1, (1,))


def test_refuses_non_box_actions_and_wrong_shapes():
    with pytest.raises(TypeError, match="needs a Box action space"):
        CommandLatency(_DiscreteEnv())
    env = CommandLatency(gym.make(ENV_ID))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"Expected \(3,\), found \(2,\)"):
        env.step(np.zeros(2))


def test_observation_delay_shows_k_step_old_perception():
    k = 3
    cmds = _commands(40, seed=4)
    bare = gym.make(ENV_ID)
    obs0, info0 = bare.reset(seed=9)
    true_obs, true_info = [obs0], [info0]
    for u in cmds:
        o, _, te, tr, i = bare.step(u)
        true_obs.append(o)
        true_info.append(i)
    env = ObservationDelay(gym.make(ENV_ID), delay=k)
    obs, info = env.reset(seed=9)
    np.testing.assert_array_equal(obs["laser"], obs0["laser"])
    for t, u in enumerate(cmds, start=1):
        o, r, te, tr, i = env.step(u)
        src = max(0, t - k)
        np.testing.assert_array_equal(o["pose"], true_obs[src]["pose"])
        np.testing.assert_array_equal(i["intent"]["target_point"], true_info[src]["intent"]["target_point"])
        np.testing.assert_array_equal(i["candidates"]["points"], true_info[src]["candidates"]["points"])
        assert i["task_progress"] == true_info[t]["task_progress"]  # not delayed
    with pytest.raises(ValueError, match="delay=-1"):
        ObservationDelay(gym.make(ENV_ID), delay=-1)


def test_wrappers_pickle_with_their_channel_state():
    import pickle

    cmds = _commands(30, seed=5)
    env = ObservationDelay(CommandLatency(gym.make(ENV_ID), delay=2, jitter=2, drop_prob=0.2), delay=1)
    env.reset(seed=1)
    for u in cmds[:10]:
        env.step(u)
    twin = pickle.loads(pickle.dumps(env))
    assert len(twin._buffer) == 2
    np.testing.assert_array_equal(twin._buffer[0][0]["pose"], env._buffer[0][0]["pose"])
    # (only the channel is compared: the env's own pickling is not under test here)
    for u in cmds[10:]:
        a, b = env.step(u), twin.step(u)
        np.testing.assert_array_equal(a[4]["u_exec"], b[4]["u_exec"])
        assert a[4]["command_age"] == b[4]["command_age"]
