"""ExcavatorTruckLoadingEnv: API contracts, determinism, bad input, physics errors, rendering."""

from __future__ import annotations

import inspect
import math
import re

import gymnasium as gym
from gymnasium.utils.env_checker import data_equivalence
import numpy as np
import pytest

import sa_gym  # noqa: F401  (registers the ids)
from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
from sa_gym.envs.excavator.phases import KEY_POSE_NAMES, PHASES

ENV_ID = "sa_gym/ExcavatorTruckLoading-v0"


def _rollout(env, seed, n, action_seed=0, scale=1.0):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(scale * rng.uniform(-1, 1, 4))
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


def test_registered_with_time_limit():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 3000
    assert isinstance(env.unwrapped, ExcavatorTruckLoadingEnv)
    assert env.unwrapped.n_cycles == 2
    env.close()


# Gymnasium's and SB3's checkers run on every id in tests/envs/test_every_id.py.


def test_spaces_are_a_flat_dict_of_float32_boxes():
    env = ExcavatorTruckLoadingEnv()
    space = env.observation_space
    assert isinstance(space, gym.spaces.Dict)
    assert list(space.spaces) == sorted(["actuator_pos", "bucket_angle", "bucket_fill",
                                         "end_effector", "joint_pos", "joint_vel", "truck_load"])
    for key, box in space.spaces.items():
        assert isinstance(box, gym.spaces.Box) and box.dtype == np.float32, key
        assert np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high)), key
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)


def test_observations_stay_in_their_space_under_full_lever_random_control():
    env = ExcavatorTruckLoadingEnv()
    for obs, _, _ in _rollout(env, seed=3, n=600, scale=3.0):  # out-of-range levers are clipped
        assert env.observation_space.contains(obs), {k: v for k, v in obs.items()}


def test_reward_equals_the_sum_of_its_terms():
    env = ExcavatorTruckLoadingEnv()
    for _, r, info in _rollout(env, seed=1, n=300)[1:]:
        assert r == sum(info["reward_terms"].values())
        assert list(info["reward_terms"]) == ["dig", "load", "spill", "collision", "control",
                                              "success"]


def test_info_carries_the_ground_truth_and_counters():
    env = ExcavatorTruckLoadingEnv()
    _, info = env.reset(seed=0)
    assert info["phase"] == "lower" and info["phase"] in PHASES and info["cycle"] == 0
    assert info["key_poses"].shape == (6, 4) and info["key_pose_names"] == KEY_POSE_NAMES
    np.testing.assert_array_equal(info["target_joint_pos"], info["key_poses"][PHASES.index("lower")])
    for key in ("completion_time", "actions", "erroneous_actions", "cycle_times",
                "cycle_actions", "cycle_erroneous"):
        assert key in info["counters"]
    assert info["collision"] is False and info["contacts"] == {"ground": False, "truck": False}
    assert not info["success"]


def test_two_envs_with_the_same_seed_roll_out_identically():
    a = _rollout(ExcavatorTruckLoadingEnv(), seed=7, n=250)
    b = _rollout(ExcavatorTruckLoadingEnv(), seed=7, n=250)
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        assert ra == rb
        assert data_equivalence(ia, ib)


def test_the_seed_varies_the_scene():
    env = ExcavatorTruckLoadingEnv()
    _, i1 = env.reset(seed=1)
    _, i2 = env.reset(seed=2)
    assert not np.allclose(i1["key_poses"], i2["key_poses"])
    fixed = ExcavatorTruckLoadingEnv(randomize_scene=False, start_noise=0.0)
    o1, _ = fixed.reset(seed=1)
    o2, _ = fixed.reset(seed=2)
    np.testing.assert_array_equal(o1["joint_pos"], o2["joint_pos"])


@pytest.mark.parametrize("action, match", [
    (np.zeros(3), r"Expected \(4,\), found \(3,\)"),
    (np.zeros((2, 4)), r"Expected \(4,\), found \(2, 4\)"),
    (np.array([0.0, np.nan, 0.0, 0.0]), "NaN or inf"),
    (np.array([0.0, 0.0, np.inf, 0.0]), "NaN or inf"),
])
def test_bad_actions_raise(action, match):
    env = ExcavatorTruckLoadingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_out_of_range_actions_are_clipped():
    a, b = ExcavatorTruckLoadingEnv(), ExcavatorTruckLoadingEnv()
    a.reset(seed=4)
    b.reset(seed=4)
    for _ in range(20):
        oa, ra, *_ = a.step(np.array([5.0, -3.0, 1.5, -1.2]))
        ob, rb, *_ = b.step(np.array([1.0, -1.0, 1.0, -1.0]))
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])
    assert ra == rb


def test_a_physics_blow_up_truncates_with_a_valid_observation():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    env.unwrapped.data.qvel[:] = np.nan
    obs, r, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
    assert trunc and not term
    assert "physics_error" in info and "non-finite" in info["physics_error"]
    assert all(np.all(np.isfinite(v)) for v in obs.values())
    assert env.observation_space.contains(obs)
    assert math.isfinite(r) and r == sum(info["reward_terms"].values())
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4, dtype=np.float32))
    obs, info = env.reset(seed=1)
    assert "physics_error" not in info


def test_mujoco_reset_inside_the_step_is_reported():
    """NaN in ``qacc`` makes MuJoCo reset the data in ``mj_step``: still a physics error."""
    env = ExcavatorTruckLoadingEnv()
    env.reset(seed=0)
    env.data.qfrc_applied[1] = 1e30  # explodes the acceleration inside the step
    obs, _, _, trunc, info = env.step(np.zeros(4))
    assert trunc and "physics_error" in info
    assert env.observation_space.contains(obs)


def test_driving_the_bucket_into_the_ground_is_a_collision_and_an_error():
    env = ExcavatorTruckLoadingEnv(randomize_scene=False)
    env.reset(seed=0)
    touched = False
    for _ in range(60):  # boom down, stick in: through the pile into the ground
        _, r, _, _, info = env.step(np.array([0.0, -1.0, -0.3, 0.0]))
        if info["contacts"]["ground"]:
            touched = True
            assert info["collision"] is True
            assert info["reward_terms"]["collision"] < 0
            break
    assert touched
    assert info["counters"]["collisions"] == 1 and info["counters"]["erroneous_actions"] >= 1


def test_pouring_soil_back_onto_the_pile_takes_back_its_dig_reward():
    """dig reward = net soil dug: what is poured back onto the pile is subtracted, so digging
    and pouring back cannot be farmed (it is neither a spill nor a load)."""
    env = ExcavatorTruckLoadingEnv(randomize_scene=False)
    env.reset(seed=0)  # the arm starts above the pile
    env.soil.fill = 1.0
    dig = 0.0
    for _ in range(30):  # open the bucket over the pile
        _, r, _, _, info = env.step(np.array([0.0, 0.0, 0.0, 1.0]))
        dig += info["reward_terms"]["dig"]
    returned = env.soil.returned
    assert returned > 0.5 and info["spilled"] == 0.0 and info["truck_load"] == 0.0
    assert dig == pytest.approx(-returned, rel=1e-12)


def test_opening_a_loaded_bucket_away_from_the_truck_spills():
    env = ExcavatorTruckLoadingEnv(randomize_scene=False)
    env.reset(seed=0)
    for _ in range(25):  # swing right, away from pile and truck, and raise the boom
        env.step(np.array([-1.0, 0.5, 0.0, -1.0]))
    env.soil.fill = 1.0
    spills = 0
    for _ in range(30):
        _, r, _, _, info = env.step(np.array([0.0, 0.0, 0.0, 1.0]))
        spills += info["spill"]
    assert spills == 1 and info["counters"]["spills"] == 1
    assert info["spilled"] > 0.5 and info["truck_load"] == 0.0


def test_render_rgb_array_and_close():
    env = gym.make(ENV_ID, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 0
    assert env.unwrapped._renderer is not None
    env.close()
    assert env.unwrapped._renderer is None
    assert ExcavatorTruckLoadingEnv().render() is None


@pytest.mark.parametrize("kwargs, match", [
    ({"n_cycles": 0}, "n_cycles"),
    ({"load_per_cycle": 2.0}, "load_per_cycle"),
    ({"control_dt": 0.1, "timestep": 0.03}, "multiple of timestep"),
    ({"render_mode": "human"}, "render_mode"),
    ({"camera": "top"}, "camera"),
])
def test_bad_constructor_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ExcavatorTruckLoadingEnv(**kwargs)


def test_docstring_argument_table_matches_the_signature():
    doc = ExcavatorTruckLoadingEnv.__doc__
    sig = inspect.signature(ExcavatorTruckLoadingEnv.__init__).parameters
    rows = re.findall(r"^\s*\| `(\w+)`\s*\|[^|]*\|\s*`([^`]*)`\s*\|", doc, flags=re.M)
    assert len(rows) >= 9
    assert sig["width"].default == sig["height"].default == 480
    assert "| `width`, `height`      | int         | `480`" in doc
    # the reward defaults quoted in the Rewards section
    for name, text in (("w_dig", "(default 1)"), ("w_load", "(default 10)"),
                       ("w_spill", "(default 5)"), ("w_collision", "(0.1)"),
                       ("w_control", "(0.001)"), ("success_bonus", "(10)")):
        assert text in doc and float(text.strip("()").split()[-1]) == sig[name].default, name
    for name, default in rows:
        assert name in sig, name
        value = sig[name].default
        assert default in (repr(value), str(value), f'"{value}"'), (name, default, value)


def test_pickled_env_continues_identically():
    import pickle

    env = ExcavatorTruckLoadingEnv()
    env.reset(seed=4)
    for _ in range(5):
        env.step(np.array([0.5, 0.2, -0.3, 0.4]))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        a = env.step(np.array([0.6, -0.3, 0.4, -0.5]))
        b = clone.step(np.array([0.6, -0.3, 0.4, -0.5]))
        for k in a[0]:
            np.testing.assert_array_equal(a[0][k], b[0][k])
        assert a[1] == b[1] and gym.utils.env_checker.data_equivalence(a[4], b[4])
    clone.data.qfrc_applied[1] = 1e30  # the rebuilt warning views still catch a MuJoCo reset
    assert "MuJoCo warning" in clone.step(np.zeros(4))[4]["physics_error"]


def test_dt_is_the_control_period_so_latency_in_seconds_works():
    from sa_gym.wrappers import CommandLatency, DemonstrationRecorder

    env = gym.make("sa_gym/ExcavatorTruckLoading-v0", control_dt=0.1)
    assert env.unwrapped.dt == 0.1
    rec = DemonstrationRecorder(CommandLatency(env, delay_s=0.3))
    rec.reset(seed=0)
    seen = []
    for k in range(5):
        _, _, _, _, info = rec.step(np.full(4, 0.1 * (k + 1)))
        seen.append(info["command_age"])
    assert seen == [-1, -1, -1, 3, 3]  # 0.3 s = 3 steps of 0.1 s
    rec.close()


def test_start_noise_of_negative_zero_is_zero():
    """``start_noise=-0.0`` passes the ``>= 0`` check; it must act as 0 (numpy's uniform refuses
    the bounds ``(0.0, -0.0)``)."""
    a, b = ExcavatorTruckLoadingEnv(start_noise=-0.0), ExcavatorTruckLoadingEnv(start_noise=0.0)
    assert math.copysign(1.0, a.start_noise) == 1.0
    assert np.array_equal(a.reset(seed=0)[0]["joint_pos"], b.reset(seed=0)[0]["joint_pos"])
