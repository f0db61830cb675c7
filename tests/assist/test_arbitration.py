"""Arbitration policies (alpha from confidence / entropy), blending, and the laser safety layer
checked against the scripted operators' braking filter."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import sa_gym  # noqa: F401
from sa_gym.assist.arbitration import (
    ARBITRATION_POLICIES,
    ConfidenceAlpha,
    EntropyGated,
    FixedAlpha,
    LaserSafety,
    NoAssistance,
    blend,
    make_policy,
)


def test_policies():
    assert NoAssistance()(1.0, 0.0) == 0.0
    assert FixedAlpha(0.3)(0.0, 1.0) == 0.3
    c = ConfidenceAlpha(alpha_max=0.8, low=0.4, high=0.9, measure="probability")
    assert c(0.2, 0.0) == 0.0 and c(0.4, 0.0) == 0.0
    assert c(0.65, 0.0) == pytest.approx(0.4)  # half way up the ramp
    assert c(0.9, 0.0) == pytest.approx(0.8) and c(1.0, 0.0) == pytest.approx(0.8)
    # monotone in the confidence
    vals = [c(x, 0.0) for x in np.linspace(0, 1, 21)]
    assert all(b >= a for a, b in zip(vals, vals[1:]))
    e = ConfidenceAlpha(alpha_max=1.0, low=0.0, high=1.0, measure="entropy")
    assert e(0.99, 0.25) == pytest.approx(0.75)
    d = ConfidenceAlpha()  # the tuned default: a ramp of 1 - H from 0.2 to 0.5, up to 0.6
    assert d(1.0, 0.8) == 0.0 and d(0.0, 0.5) == pytest.approx(0.6) and d(0.0, 0.65) == pytest.approx(0.3)
    g = EntropyGated(base=FixedAlpha(0.7), threshold=0.4)
    assert g(0.9, 0.4) == 0.7 and g(0.9, 0.41) == 0.0
    assert EntropyGated(base=c, threshold=0.5)(0.65, 0.1) == pytest.approx(0.4)


def test_make_policy_and_errors():
    for name, cls in ARBITRATION_POLICIES.items():
        assert isinstance(make_policy(name), cls)
    assert make_policy("fixed", alpha=0.2)(0, 0) == 0.2
    p = ConfidenceAlpha()
    assert make_policy(p) is p
    with pytest.raises(ValueError, match="arbitration='bold' is not a policy"):
        make_policy("bold")
    with pytest.raises(TypeError, match="must be a policy name or a callable"):
        make_policy(3.0)
    with pytest.raises(ValueError, match="alpha=1.5 must be in"):
        FixedAlpha(1.5)
    with pytest.raises(ValueError, match="high=0.3 must exceed low=0.5"):
        ConfidenceAlpha(low=0.5, high=0.3)
    with pytest.raises(ValueError, match="measure='std'"):
        ConfidenceAlpha(measure="std")
    with pytest.raises(ValueError, match="brake_gain=-1"):
        LaserSafety(brake_gain=-1)


def test_blend():
    uh, ua = np.array([0.3, -0.2, 0.9]), np.array([-1.0, 0.5, 0.1])
    out = blend(uh, ua, 0.0)
    assert out.tobytes() == uh.tobytes()
    np.testing.assert_allclose(blend(uh, ua, 1.0), ua)
    np.testing.assert_allclose(blend(uh, ua, 0.25), 0.75 * uh + 0.25 * ua)
    with pytest.raises(ValueError, match="alpha=-0.1"):
        blend(uh, ua, -0.1)


def test_policies_pickle():
    for p in (NoAssistance(), FixedAlpha(0.4), ConfidenceAlpha(0.7), EntropyGated(ConfidenceAlpha()), LaserSafety()):
        q = pickle.loads(pickle.dumps(p))
        assert q == p


def _ring(n=180, r=10.0):
    return np.full(n, r), -math.pi + 2 * math.pi * np.arange(n) / n


def test_safety_geometry():
    s = LaserSafety(robot_radius=0.25, horizon=0.45, brake_gain=1.2, stop_clearance=0.04, max_linear_speed=0.5)
    laser, ang = _ring()
    u = np.array([1.0, 0.0, 0.5])
    np.testing.assert_array_equal(s(u, laser, ang), u)  # nothing near: unchanged
    laser = laser.copy()
    front = int(np.argmin(np.abs(ang)))
    laser[front] = 0.25 + 0.2  # a wall point 0.2 m ahead of the footprint
    out = s(u, laser, ang)
    assert out[0] * 0.5 == pytest.approx(1.2 * (0.2 - 0.04))  # approach speed limited (m/s)
    assert out[1] == pytest.approx(0.0) and out[2] == 0.5  # rotation untouched
    np.testing.assert_allclose(s(np.array([0.0, 1.0, 0.0]), laser, ang), [0.0, 1.0, 0.0], atol=1e-12)  # along
    np.testing.assert_allclose(s(np.array([-1.0, 0.0, 0.0]), laser, ang), [-1.0, 0.0, 0.0])  # away
    laser[front] = 0.25 + 0.01  # inside stop_clearance: pushed away
    assert s(np.zeros(3), laser, ang)[0] < 0
    slow = LaserSafety(slow_clearance=0.4, min_speed_scale=0.25)
    laser2, _ = _ring()
    laser2[90 + 45] = 0.25 + 0.2  # an obstacle to the left, not in the way
    out = slow(np.array([0.8, 0.0, 0.0]), laser2, ang)
    assert out[0] == pytest.approx(0.8 * 0.5)  # clearance 0.2 / 0.4


def test_safety_equals_the_operators_braking_filter():
    """Reference: sa_gym.operators.indoor.IndoorOperator.brake (m/s, robot frame)."""
    from sa_gym.operators import make_operator

    env = gym.make("sa_gym/IndoorTeleop-v0")
    op = make_operator(env, "expert", seed=0)
    g = op.gains
    s = LaserSafety(robot_radius=g.robot_radius, horizon=g.brake_horizon, brake_gain=g.brake_gain,
                    stop_clearance=g.stop_clearance, max_linear_speed=0.5)
    angles = env.unwrapped.beam_angles
    rng = np.random.default_rng(0)
    for _ in range(50):
        laser = rng.uniform(0.26, 1.5, size=angles.shape)
        u = np.concatenate([rng.uniform(-0.6, 0.6, 2), rng.uniform(-1, 1, 1)])
        want = op.brake(u[:2] * 0.5, laser) / 0.5
        if np.hypot(*want) > 1.0:
            want = want / np.hypot(*want)
        np.testing.assert_allclose(s(u, laser, angles)[:2], np.clip(want, -1, 1), rtol=1e-10, atol=1e-12)
    env.close()
