"""IntentObservation: the hidden intent as observation, for agents that play the human."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sa_gym  # noqa: F401
from sa_gym.envs.indoor.tasks import TASK_CODES
from sa_gym.wrappers import IntentObservation


@pytest.mark.parametrize("env_id", ["sa_gym/IndoorTeleop-v0", "sa_gym/ExcavatorTruckLoading-v0"])
def test_check_env_and_contents(env_id):
    env = IntentObservation(gym.make(env_id).unwrapped)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the one accepted warning: the checker notes that it is checking a wrapper
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    if "intent" in info:
        assert obs["intent_task"][TASK_CODES.index(info["intent"]["task"])] == 1.0
        np.testing.assert_allclose(obs["intent_target"], info["intent"]["target_point"], rtol=1e-6)
        obs, *_, info = env.step(np.array([0.5, 0.0, 0.2]))
        np.testing.assert_allclose(obs["intent_target"], info["intent"]["target_point"], rtol=1e-6)
    else:
        assert obs["intent_phase"][info["phase_index"]] == 1.0
        np.testing.assert_allclose(obs["intent_target"], info["target_pose"], rtol=1e-6)


def test_rest_of_observation_unchanged():
    a, b = gym.make("sa_gym/GapCrossing-v0"), IntentObservation(gym.make("sa_gym/GapCrossing-v0"))
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])


def test_key_collision_and_unknown_env_raise():
    env = IntentObservation(gym.make("sa_gym/IndoorTeleop-v0"))
    with pytest.raises(ValueError, match="'intent_task' already exists"):
        IntentObservation(env)
    with pytest.raises(TypeError, match="knows the intent"):
        IntentObservation(gym.make("CartPole-v1"))
