"""Excavator feature maps (the paper's pose -> actuator positions; pose -> lever directions)."""

import numpy as np
import pytest

from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
from sa_gym.features import excavator_features, excavator_pose


def test_feature_maps_per_step():
    env = ExcavatorTruckLoadingEnv()
    obs, _ = env.reset(seed=0)
    X, Y = excavator_features(obs, feature_map="paper", input_scale=None, output_scale=1.0)
    np.testing.assert_allclose(X, np.r_[obs["end_effector"], obs["bucket_angle"]])
    np.testing.assert_allclose(Y, obs["actuator_pos"])
    u = np.array([0.0, 0.3, -0.4, 0.0])
    _, Yl = excavator_features(obs, u, feature_map="levers")
    np.testing.assert_allclose(Yl, u / 0.5)  # unit direction
    _, Ys = excavator_features(obs, 0.01 * u, feature_map="levers", lever_floor=0.05)
    np.testing.assert_allclose(Ys, 0.01 * u / 0.05)  # small levers shrink towards 0
    Xs, _ = excavator_features(obs, feature_map="paper")
    np.testing.assert_allclose(Xs, excavator_pose(obs) / np.array([0.1, 0.1, 0.5, 0.5]))


def test_feature_map_errors():
    obs, _ = ExcavatorTruckLoadingEnv().reset(seed=0)
    with pytest.raises(ValueError, match="feature_map='x'"):
        excavator_features(obs, feature_map="x")
    with pytest.raises(ValueError, match="needs the action"):
        excavator_features(obs, feature_map="levers")
    with pytest.raises(ValueError, match="end_effector"):
        excavator_pose({"joint_pos": np.zeros(4)})
