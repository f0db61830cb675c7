"""The one episode loop (sa_gym.operators.base.play_episode), on a tiny fake env."""

from __future__ import annotations

import numpy as np
import pytest

from sa_gym.operators.base import EpisodeEnd, play_episode, rollout


class _CountingEnv:
    """Terminates after ``length`` steps (or truncates, with ``truncate``); obs is the step."""

    def __init__(self, length: int, truncate: bool = False):
        self.length, self.truncate = length, truncate
        self.actions: list = []

    def reset(self, seed=None, options=None):
        self.t = 0
        self.actions = []
        return self.t, {"seed": seed}

    def step(self, action):
        self.actions.append(np.array(action))
        self.t += 1
        end = self.t >= self.length
        info = {"collision": self.t == 2, "success": end and not self.truncate}
        return self.t, 0.5, end and not self.truncate, end and self.truncate, info


class _EchoOperator:
    """Commands the observation it sees (so each action names its step)."""

    def reset(self, seed=None):
        self.seed = seed

    def act(self, obs, info):
        return np.array([float(obs), 0.0, 0.0], dtype=np.float32)


def test_play_episode_steps_to_the_end_and_calls_on_step_after_every_step():
    env, op = _CountingEnv(5), _EchoOperator()
    obs, info = env.reset(seed=3)
    seen = []
    end = play_episode(env, op, obs, info, on_step=lambda a, o, r, te, tr, i: seen.append((float(a[0]), o, te, tr)))
    assert end == EpisodeEnd(5, end.info, 5, True, False) and end.info["success"]
    assert seen == [(0.0, 1, False, False), (1.0, 2, False, False), (2.0, 3, False, False), (3.0, 4, False, False),
                    (4.0, 5, True, False)]
    assert [float(a[0]) for a in env.actions] == [0.0, 1.0, 2.0, 3.0, 4.0]  # the actions sent, in order


def test_play_episode_truncation_and_max_steps():
    env = _CountingEnv(4, truncate=True)
    end = play_episode(env, _EchoOperator(), *env.reset())
    assert (end.steps, end.terminated, end.truncated) == (4, False, True)
    env = _CountingEnv(10)
    end = play_episode(env, _EchoOperator(), *env.reset(), max_steps=3)
    assert (end.steps, end.obs, end.terminated, end.truncated) == (3, 3, False, False)
    for bad in (0, -1, 2.5, True, "3"):
        with pytest.raises(ValueError, match=r"max_steps=.* must be None or a positive integer"):
            play_episode(env, _EchoOperator(), *env.reset(), max_steps=bad)


def test_rollout_is_the_loop_with_resets_and_a_summary():
    env, op = _CountingEnv(5), _EchoOperator()
    r = rollout(env, op, seed=7, record_commands=True)
    assert op.seed == 7
    assert {k: v for k, v in r.items() if k != "commands"} == {"success": True, "steps": 5, "collisions": 1,
                                                                 "return": 2.5, "truncated": False}
    np.testing.assert_array_equal(r["commands"][:, 0], [0.0, 1.0, 2.0, 3.0, 4.0])
    assert r["commands"].shape == (5, 3)
