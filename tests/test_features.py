"""Task features q = (x_eta, y_eta, theta, v_x, v_y, v_omega) (Gao et al. 2016, Sec. 3.2)."""

import math
import subprocess
import sys

import numpy as np
import pytest

from sa_gym.data import Episode
from sa_gym.features import TASK_FEATURE_NAMES, input_angle, task_feature, task_features


def _reference_theta(r, u):
    """Independent formula: unsigned angle from arccos of the normalised dot product, sign
    from the z component of the 3D cross product r x u."""
    r3 = np.array([r[0], r[1], 0.0])
    u3 = np.array([u[0], u[1], 0.0])
    c = np.dot(r3, u3) / (np.linalg.norm(r3) * np.linalg.norm(u3))
    ang = math.acos(max(-1.0, min(1.0, c)))
    z = np.cross(r3, u3)[2]
    return -ang if z < 0 else ang


@pytest.mark.parametrize(
    "r, u, expected",
    [
        ((1.0, 0.0), (0.0, 1.0, 0.0), math.pi / 2),  # input to the left of the target: CCW positive
        ((1.0, 0.0), (0.0, -1.0, 0.3), -math.pi / 2),
        ((1.0, 0.0), (1.0, 0.0, -1.0), 0.0),  # straight at the target
        ((1.0, 0.0), (-1.0, 0.0, 0.0), math.pi),  # straight away: +pi, never -pi
        ((1.0, 0.0), (-1.0, -0.0, 0.0), math.pi),
        ((0.0, 2.0), (-0.5, 0.0, 0.0), math.pi / 2),
        ((1.0, 1.0), (0.0, 1.0, 0.0), math.pi / 4),
        ((-1.0, 0.0), (0.0, 0.0, 1.0), 0.0),  # zero translational input -> 0 by convention
    ],
)
def test_theta_known_geometry(r, u, expected):
    q = task_feature(r, u)
    assert q.shape == (6,)
    assert q[2] == pytest.approx(expected, abs=1e-12)
    np.testing.assert_array_equal(q[:2], r)
    np.testing.assert_array_equal(q[3:], u)


def test_theta_matches_independent_formula_and_is_rotation_invariant():
    rng = np.random.default_rng(0)
    r = rng.normal(size=(200, 2)) * 3
    u = rng.uniform(-1, 1, size=(200, 3))
    theta = task_feature(r, u)[:, 2]
    ref = np.array([_reference_theta(a, b) for a, b in zip(r, u)])
    np.testing.assert_allclose(theta, ref, atol=1e-9)
    assert np.all(theta > -math.pi) and np.all(theta <= math.pi)
    # rotating the robot frame rotates r and u_xy together: theta unchanged
    phi = 0.7
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    u_rot = u.copy()
    u_rot[:, :2] = u[:, :2] @ rot.T
    np.testing.assert_allclose(task_feature(r @ rot.T, u_rot)[:, 2], theta, atol=1e-9)


def test_zero_input_convention_and_eps_parameter():
    r = np.array([1.0, 0.0])
    tiny = np.array([0.0, 1e-4, 0.0])  # a 90-degree input, but tiny
    assert task_feature(r, tiny, eps=1e-3)[2] == 0.0
    assert task_feature(r, tiny, eps=1e-6)[2] == pytest.approx(math.pi / 2)
    assert task_feature((0.0, 0.0), (0.0, 1.0, 0.0))[2] == 0.0  # robot on the target point
    assert input_angle(r, (0.0, 1.0)) == pytest.approx(math.pi / 2)


def test_vectorised_shapes_candidates_and_trajectories():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(7, 2))
    u = np.array([0.3, -0.4, 0.5])
    q = task_feature(pts, u)
    assert q.shape == (7, 6)
    for m in range(7):
        np.testing.assert_allclose(q[m], task_feature(pts[m], u))
    traj_p, traj_u = rng.normal(size=(5, 2)), rng.uniform(-1, 1, (5, 3))
    q = task_feature(traj_p, traj_u)
    assert q.shape == (5, 6)
    np.testing.assert_allclose(q[3], task_feature(traj_p[3], traj_u[3]))
    q = task_feature(rng.normal(size=(5, 7, 2)), traj_u[:, None, :])
    assert q.shape == (5, 7, 6)
    assert TASK_FEATURE_NAMES == ("x_eta", "y_eta", "theta", "v_x", "v_y", "v_omega")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"target_point": (1.0, 2.0, 3.0), "u": (0, 0, 0)}, "target_point must have a last dimension of 2"),
        ({"target_point": (1.0, 2.0), "u": (0, 0)}, "u must have a last dimension of 3"),
        ({"target_point": (1.0, 2.0), "u": (0, 0, 0), "eps": -1}, "eps=-1 must be"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        task_feature(**kwargs)


# ----------------------------------------------------------------------------------------
def _episode(n, m, seed, ids=None, actions_scale=1.0):
    rng = np.random.default_rng(seed)
    ids = ids or tuple(f"c{k}" for k in range(m))
    points = rng.normal(size=(n + 1, m, 2))
    target = rng.integers(0, m, size=n + 1)
    actions = rng.uniform(-1, 1, size=(n, 3)) * actions_scale
    executed = 0.5 * actions
    return Episode(
        observations={"x": np.zeros((n + 1, 1))},
        actions=actions, executed=executed,
        rewards=np.zeros(n), terminations=np.zeros(n, bool), truncations=np.zeros(n, bool),
        candidates={"points": points, "distances": np.hypot(points[..., 0], points[..., 1])},
        candidate_ids=ids, candidate_types=("object",) * m,
        ground_truth={"task": np.array(["OI"] * (n + 1)), "target": np.array([ids[k] for k in target]),
                      "target_type": np.array(["object"] * (n + 1)),
                      "target_point": points[np.arange(n + 1), target]},
    )


def test_task_features_ground_truth_rows_per_way_point():
    eps = [_episode(4, 3, 0), _episode(6, 3, 1)]
    fs = task_features(eps, "ground_truth")
    assert fs.X.shape == (10, 6)
    np.testing.assert_array_equal(fs.episode, [0] * 4 + [1] * 6)
    np.testing.assert_array_equal(fs.step, [0, 1, 2, 3, 0, 1, 2, 3, 4, 5])
    # way point t of episode 1: target point seen with observation t, command u_t
    ep = eps[1]
    np.testing.assert_allclose(fs.X[4 + 2], task_feature(ep.ground_truth["target_point"][2], ep.actions[2]))
    assert list(fs.labels["task"]) == ["OI"] * 10
    np.testing.assert_array_equal(fs.labels["target"][4:], ep.ground_truth["target"][:6])
    executed = task_features(eps, "ground_truth", command="executed")
    np.testing.assert_allclose(executed.X[:, 3:], 0.5 * fs.X[:, 3:])


def test_task_features_candidates():
    eps = [_episode(4, 3, 0), _episode(2, 3, 1)]
    fs = task_features(eps, "candidates")
    assert fs.X.shape == (6, 3, 6)
    assert fs.candidate_ids == ("c0", "c1", "c2")
    ep = eps[0]
    np.testing.assert_allclose(fs.X[1], task_feature(ep.candidates["points"][1], ep.actions[1]))
    # the hidden target index picks the ground-truth row out of the candidate features
    gt = task_features(eps, "ground_truth")
    np.testing.assert_allclose(fs.X[np.arange(6), fs.labels["target_index"]], gt.X)


def test_task_features_errors():
    with pytest.raises(ValueError, match="targets='all' is not supported"):
        task_features([], "all")
    with pytest.raises(ValueError, match="command='auto' is not supported"):
        task_features([], command="auto")
    mixed = [_episode(2, 3, 0), _episode(2, 2, 1, ids=("a", "b"))]
    with pytest.raises(ValueError, match="different candidate components"):
        task_features(mixed, "candidates")
    assert task_features([], "ground_truth").X.shape == (0, 6)


def test_features_module_imports_no_mujoco():
    code = "import sys, sa_gym.features; assert 'mujoco' not in sys.modules, 'mujoco imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
