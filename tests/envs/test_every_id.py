"""The environment contract, checked on every registered id: Gymnasium's and SB3's checkers,
seeded determinism, bad actions and options, pickling mid-episode, rendering, ``dt`` /
``render_fps``, the type of ``info["collision"]`` and stepping before ``reset``."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sa_gym

IDS = sorted(i for i in sa_gym.ENV_IDS)


def _actions(env, n, seed=0):
    space = env.action_space
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def _run(env, actions, seed):
    obs, info = env.reset(seed=seed)
    out = [(obs, info["collision"] if "collision" in info else None)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info["collision"]))
        if term or trunc:
            obs, info = env.reset()
    return out


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    return np.array_equal(np.asarray(a), np.asarray(b))


@pytest.fixture(scope="module", params=IDS)
def env_id(request):
    return request.param


def test_both_checkers_pass(env_id):
    from stable_baselines3.common import env_checker as sb3_checker

    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # render check included: rgb_array only, no window
        sb3_checker.check_env(gym.make(env_id))
    env.close()


def test_contract(env_id):
    env = gym.make(env_id, render_mode="rgb_array").unwrapped
    # dt is the control period, render_fps follows it
    assert env.dt > 0 and env.metadata["render_fps"] == max(1, round(1.0 / env.dt))
    # before reset: step and render refuse with a clear error
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    with pytest.raises(RuntimeError, match="reset"):
        env.render()
    # same seed, same rollout (through the same code path: exact)
    actions = _actions(env, 60)
    first, second = _run(env, actions, seed=3), _run(env, actions, seed=3)
    assert _equal(first, second)
    # info["collision"] is a bool on every env
    assert all(type(step[-1]) is bool for step in first[1:])
    # bad actions and options: clear errors naming what is wrong
    with pytest.raises(ValueError, match="Action dimension mismatch"):
        env.step(np.zeros(env.action_space.shape[0] + 1))
    with pytest.raises(ValueError, match="NaN|finite"):
        env.step(np.full(env.action_space.shape, np.nan))
    with pytest.raises(TypeError):
        env.step(np.ones(env.action_space.shape, dtype=bool))
    with pytest.raises(ValueError, match="no_such_option"):
        env.reset(seed=0, options={"no_such_option": 1})
    # rendering gives an image
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    env.close()


def test_pickled_mid_episode_continues_identically(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=5)
    actions = _actions(env, 30, seed=1)
    for a in actions[:10]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    rest = [env.step(a) for a in actions[10:]]
    rest_clone = [clone.step(a) for a in actions[10:]]
    assert _equal([r[:4] for r in rest], [r[:4] for r in rest_clone])
    env.close()
    clone.close()
