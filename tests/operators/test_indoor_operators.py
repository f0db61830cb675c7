"""Scripted indoor operators: success on every task, align-then-approach, variety, determinism."""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import sa_gym  # noqa: F401  (registers the ids)
from sa_gym.envs.indoor.env import IndoorTeleopEnv
from sa_gym.operators import (
    TASK_OPERATORS,
    HumanProfile,
    IndoorOperator,
    ObjectInspectionOperator,
    make_operator,
    rollout,
)

TASK_IDS = {
    "DC": "sa_gym/DoorwayCrossing-v0",
    "OI": "sa_gym/ObjectInspection-v0",
    "WF": "sa_gym/WallFollowing-v0",
    "OB": "sa_gym/ObjectBypass-v0",
    "WI": "sa_gym/WallInspection-v0",
    "RD": "sa_gym/RobotDocking-v0",
    "GC": "sa_gym/GapCrossing-v0",
}
SMOKE_SEEDS = range(4)


@pytest.fixture(scope="module")
def envs():
    made = {t: gym.make(i) for t, i in TASK_IDS.items()}
    yield made
    for e in made.values():
        e.close()


# -- success ---------------------------------------------------------------------------------
@pytest.mark.parametrize("task", list(TASK_IDS))
def test_expert_smoke_succeeds_without_collisions(envs, task):
    env = envs[task]
    op = make_operator(env, "expert")
    for s in SMOKE_SEEDS:
        r = rollout(env, op, seed=s)
        assert r["success"], f"{task} seed {s}: expert failed after {r['steps']} steps in phase {op.phase!r}"
        assert r["collisions"] == 0, f"{task} seed {s}: {r['collisions']} collision steps"


def _sweep(env, profile, n):
    op = make_operator(env, profile)
    res = [rollout(env, op, seed=s) for s in range(n)]
    return (float(np.mean([r["success"] for r in res])), float(np.mean([r["steps"] for r in res])),
            float(np.mean([r["collisions"] for r in res])))


@pytest.mark.slow
def test_expert_success_rate_and_novice_table(envs):
    """Expert >= 95 % on every task over 50 seeded episodes; the novice is worse or slower."""
    rows = []
    for task, env in envs.items():
        for profile in ("expert", "novice"):
            rows.append((task, profile, *_sweep(env, profile, 50)))
    print("\ntask profile  success  mean_steps  collisions/episode")
    for task, profile, sr, steps, col in rows:
        print(f"{task:4s} {profile:7s} {sr:7.2f} {steps:11.1f} {col:10.2f}")
    table = {(t, p): (sr, st, c) for t, p, sr, st, c in rows}
    for task in envs:
        e_sr, e_steps, _ = table[(task, "expert")]
        n_sr, n_steps, _ = table[(task, "novice")]
        assert e_sr >= 0.95, f"{task}: expert success {e_sr:.2f} < 0.95"
        assert n_sr < e_sr or n_steps > 1.1 * e_steps, f"{task}: novice ({n_sr}, {n_steps}) not worse than expert"


def test_random_task_env_every_task_with_one_operator():
    env = gym.make("sa_gym/IndoorTeleop-v0")
    op = make_operator(env, "expert")
    assert type(op) is IndoorOperator
    for task in ("DC", "OI", "WF", "OB"):
        r = rollout(env, op, seed=3, options={"task": task})
        assert r["success"] and op.task == task
    env.close()
    env = IndoorTeleopEnv("cluttered")
    op = make_operator(env, "expert")
    for task in ("WI", "RD", "GC"):
        assert rollout(env, op, seed=3, options={"task": task})["success"]


# -- how the paper's demonstrator drives -------------------------------------------------------
def _episode(env, op, seed, options=None):
    """Per step: phase, ideal command, info before the step, obs before the step."""
    obs, info = env.reset(seed=seed, options=options)
    op.reset(seed=seed)
    steps = []
    done = False
    while not done:
        u = op.act(obs, info)
        steps.append((op.phase, op.last_ideal.copy(), info, obs))
        obs, _, term, trunc, info = env.step(u)
        done = term or trunc
    return steps, info


@pytest.mark.parametrize("task", ["OI", "WF", "WI", "OB"])
def test_aligns_with_the_target_before_translating(envs, task):
    env = envs[task]
    op = make_operator(env, "ideal")
    for seed in range(3):
        steps, _ = _episode(env, op, seed)
        assert steps[0][0] == "align"
        first_move = next(k for k, (_, u, _, _) in enumerate(steps) if np.hypot(u[0], u[1]) > 1e-9)
        assert all(ph == "align" for ph, *_ in steps[:first_move])
        tp = steps[first_move][2]["intent"]["target_point"]  # robot frame
        assert abs(math.atan2(tp[1], tp[0])) < op.gains.align_tolerance + 0.02
        if first_move > 0:
            assert abs(steps[0][1][2]) > 0  # it was turning


@pytest.mark.parametrize("task", ["DC", "GC", "RD"])
def test_aligns_with_the_opening_before_crossing(envs, task):
    env = envs[task]
    op = make_operator(env, "ideal")
    for seed in range(3):
        steps, info = _episode(env, op, seed)
        phases = [ph for ph, *_ in steps]
        final = "dock" if task == "RD" else "cross"
        k = phases.index(final)
        assert phases[0] == "align" and "approach" in phases[:k]
        comp = env.unwrapped.semantic_map.components[env.unwrapped.semantic_map.index[info["intent"]["target"]]]
        direction = np.asarray(comp.axis if task == "RD" else comp.normal)
        yaw = float(steps[k][3]["pose"][2])
        heading = np.array([math.cos(yaw), math.sin(yaw)])
        assert abs(abs(float(heading @ direction)) - 1.0) < 0.01  # facing along the normal / axis
        assert all(np.hypot(*u[:2]) == 0 for ph, u, *_ in steps[k - 3:k] if ph == "align")


def test_variants_both_occur_and_are_what_they_say(envs):
    seen = {"OI": set(), "WF": set(), "WI": set(), "OB": set()}
    for task in seen:
        env = envs[task]
        op = make_operator(env, "ideal")
        for seed in range(8):
            steps, info = _episode(env, op, seed)
            seen[task].add(op.variant)
            main = [s for s in steps if s[0] in ("inspect", "follow", "bypass")][5:]
            assert main, f"{task} seed {seed}: never reached its main phase"
            if task == "OI":  # accumulated polar angle: positive counter-clockwise
                assert np.sign(info["task_progress"]) == (1 if op.variant == "ccw" else -1)
            elif task in ("WF", "OB"):  # the target on the robot's left (y > 0) or right
                ys = np.array([s[2]["intent"]["target_point"][1] for s in main])
                assert np.all(np.sign(ys) == (1 if op.variant == "left" else -1))
            else:  # WI: strafing to the robot's left (v_y > 0) or right
                vy = np.array([s[1][1] for s in main])
                assert np.mean(np.sign(vy) == (1 if op.variant == "left" else -1)) > 0.95
    assert seen == {"OI": {"cw", "ccw"}, "WF": {"left", "right"}, "WI": {"left", "right"}, "OB": {"left", "right"}}


# -- determinism and hygiene ------------------------------------------------------------------
def test_same_seed_same_commands_different_seed_different():
    def commands(seed, profile="novice"):
        env = gym.make(TASK_IDS["OI"])
        op = make_operator(env, profile)
        out = rollout(env, op, seed=seed, record_commands=True)["commands"]
        env.close()
        return out

    a, b, c = commands(5), commands(5), commands(6)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_operator_acts_from_copies_and_pickles(envs):
    env = envs["WF"]
    op = make_operator(env, "expert", seed=1)
    obs, info = env.reset(seed=2)
    op.reset(seed=2)
    clone = pickle.loads(pickle.dumps(op))
    clone.reset(seed=2)
    for _ in range(40):
        u = op.act(copy.deepcopy(obs), copy.deepcopy(info))
        np.testing.assert_array_equal(u, clone.act(obs, info))
        assert u.dtype == np.float32 and u.shape == (3,) and np.all(np.abs(u) <= 1)
        obs, *_, info = env.step(u)
    assert len(pickle.dumps(op)) < 200_000  # map knowledge only, no simulator


def test_laser_brake_filter_limits_motion_towards_obstacles(envs):
    op = make_operator(envs["DC"], "ideal")
    g = op.gains
    angles = op.knowledge.beam_angles
    laser = np.full(angles.shape, 10.0)
    front = int(np.argmin(np.abs(angles)))
    laser[front] = g.robot_radius + 0.10  # 0.1 m of clearance straight ahead
    v = op.brake(np.array([0.3, 0.2]), laser)
    allowed = g.brake_gain * (0.10 - g.stop_clearance)
    assert v[0] == pytest.approx(allowed) and v[1] == pytest.approx(0.2)  # sideways untouched
    np.testing.assert_array_equal(op.brake(np.array([-0.3, 0.0]), laser), [-0.3, 0.0])  # backing off is free
    laser[front] = g.robot_radius + 0.01  # inside stop_clearance: pushed away
    assert op.brake(np.zeros(2), laser)[0] < 0


def test_factory_and_errors(envs):
    env = envs["OI"]
    assert isinstance(make_operator(env, "expert", task="OI"), ObjectInspectionOperator)
    assert set(TASK_OPERATORS) == set(TASK_IDS)
    with pytest.raises(ValueError, match=r"profile='pro' is not an operator profile.*choose one of"):
        make_operator(env, "pro")
    with pytest.raises(TypeError, match=r"no scripted operator for PendulumEnv; supported environments"):
        make_operator(gym.make("Pendulum-v1"))
    with pytest.raises(TypeError, match=r"unknown keyword\(s\) \['speed'\]"):
        make_operator(env, speed=1.0)
    with pytest.raises(ValueError, match=r"IndoorGains heading_gain=-1"):
        make_operator(env, gains={"heading_gain": -1})
    op = make_operator(env, "expert", task="DC")
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"DoorwayCrossingOperator drives tasks \['DC'\], but the intent's task is 'OI'"):
        op.act(obs, info)
    with pytest.raises(ValueError, match=r"needs obs\['pose'\], obs\['laser'\] and info\['intent'\]"):
        make_operator(env).act(obs, {})
    with pytest.raises(ValueError, match=r"seed=-1 must be None or a non-negative integer"):
        make_operator(env).reset(seed=-1)


def test_excavator_dispatch():
    exc = pytest.importorskip("sa_gym.operators.excavator")
    env = gym.make("sa_gym/ExcavatorTruckLoading-v0")
    assert isinstance(make_operator(env, "expert"), exc.ExcavatorExpert)
    assert isinstance(make_operator(env, "beginner"), exc.ExcavatorNovice)
    assert isinstance(make_operator(env, "novice", guided=True), exc.GuidedExcavatorNovice)
    # any other profile: the expert through a HumanChannel (here: 0.3 s = 3 steps of delay)
    op = make_operator(env, HumanProfile(name="late", reaction_delay=0.3), seed=0)
    expert = make_operator(env, "expert", seed=0)
    obs, info = env.reset(seed=0)
    op.reset(seed=0)
    expert.reset(seed=0)
    got, want = [], []
    for _ in range(8):
        got.append(op.act(obs, info))
        want.append(expert.act(obs, info))
        obs, _, _, _, info = env.step(want[-1])
    np.testing.assert_allclose(np.array(got[3:]), np.clip(np.array(want[:5]), -1, 1), atol=1e-6)
    np.testing.assert_array_equal(np.array(got[:3]), 0.0)
    with pytest.raises(ValueError, match=r"not an operator profile for the excavator env; choose one of"):
        make_operator(env, "wizard")
    env.close()


def test_braking_filter_takes_equal_clearances_in_beam_order():
    """Ties are broken by beam index (a stable sort), so the result is the same on every CPU;
    the projection order matters, so the reverse order gives another command."""
    from sa_gym.operators.indoor import brake_velocity

    angles = np.linspace(-1.2, 1.2, 40)  # more beams than numpy's small-array insertion sort
    clear = np.full(40, 0.1)
    gains = {"horizon": 0.45, "brake_gain": 1.2, "stop_clearance": 0.04}

    def in_order(order, v):
        for k in order:
            dk = np.array([math.cos(angles[k]), math.sin(angles[k])])
            allowed = gains["brake_gain"] * (clear[k] - gains["stop_clearance"])
            comp = float(v @ dk)
            if comp > allowed:
                v = v - (comp - allowed) * dk
        return v

    v = np.array([0.4, 0.1])
    got = brake_velocity(v, clear, angles, **gains)
    np.testing.assert_allclose(got, in_order(range(40), v), rtol=0, atol=1e-12)
    assert np.abs(got - in_order(range(39, -1, -1), v)).max() > 0.1
    far = np.full(40, 1.0)  # nothing within the horizon: the command passes unchanged
    np.testing.assert_array_equal(brake_velocity(v, far, angles, **gains), v)
