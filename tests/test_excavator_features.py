"""Excavator feature maps (the paper's pose -> actuator positions; pose -> lever / joint velocity directions)."""

import numpy as np
import pytest

from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
from sa_gym.envs.excavator.model import HydraulicsParams
from sa_gym.features import EXCAVATOR_JOINT_SPEED, excavator_features, excavator_pose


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


def test_velocity_map_is_the_joint_velocity_direction_in_full_lever_units():
    assert EXCAVATOR_JOINT_SPEED == tuple(HydraulicsParams().max_speed)
    env = ExcavatorTruckLoadingEnv()
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, -0.3, 0.0, 0.2], dtype=np.float32))
    v = np.asarray(obs["joint_vel"], dtype=float) / np.array([0.9, 0.6, 0.7, 1.2])
    assert np.linalg.norm(v) > 0.05  # the arm moves: a unit direction
    X, Y = excavator_features(obs, feature_map="velocity")
    np.testing.assert_allclose(Y, v / np.linalg.norm(v))
    np.testing.assert_allclose(np.linalg.norm(Y), 1.0)
    np.testing.assert_allclose(X, excavator_pose(obs) / np.array([0.1, 0.1, 0.5, 0.5]))
    # below the floor the direction shrinks towards zero; the action is not needed
    slow = dict(obs, joint_vel=0.01 * np.asarray(obs["joint_vel"]))
    _, Ys = excavator_features(slow, None, feature_map="velocity", velocity_floor=0.5)
    np.testing.assert_allclose(Ys, 0.01 * v / 0.5)
    # recorded arrays (n, 4) give the same rows as single steps
    rec = {k: np.stack([np.asarray(obs[k]), np.asarray(slow[k])]) for k in obs}
    _, Yr = excavator_features(rec, feature_map="velocity", velocity_floor=0.5)
    np.testing.assert_allclose(Yr[1], Ys)


def test_velocity_map_errors():
    obs, _ = ExcavatorTruckLoadingEnv().reset(seed=0)
    with pytest.raises(ValueError, match="velocity_floor=0"):
        excavator_features(obs, feature_map="velocity", velocity_floor=0)
    with pytest.raises(ValueError, match="needs obs\\['joint_vel'\\]"):
        excavator_features({k: v for k, v in obs.items() if k != "joint_vel"}, feature_map="velocity")
    with pytest.raises(ValueError, match="joint_speed"):
        excavator_features(obs, feature_map="velocity", joint_speed=(1.0, 0.0, 1.0, 1.0))
