"""IndoorTeleopEnv: API contracts, physics, laser, determinism, bad input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import sa_gym
from sa_gym.envs.indoor import IndoorTeleopEnv
from sa_gym.envs.indoor.scenario import Scenario, Wall

INDOOR_IDS = [i for i in sa_gym.ENV_IDS if "Excavator" not in i]


def _rollout(env, seed, steps=60):
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [(obs, info["intent"]["task"], info["intent"]["target"])]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out.append((obs, r, term, trunc, info["collision"], info["candidates"]["points"].copy()))
        if term or trunc:
            break
    return out


def _assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            if isinstance(u, dict):
                for k in u:
                    np.testing.assert_array_equal(u[k], v[k])
            else:
                np.testing.assert_array_equal(u, v)


# Gymnasium's and SB3's checkers run on every id in tests/envs/test_every_id.py.


@pytest.mark.parametrize("env_id", INDOOR_IDS)
def test_same_seed_same_rollout(env_id):
    _assert_same(_rollout(gym.make(env_id), 7), _rollout(gym.make(env_id), 7))


def test_different_seed_different_episode():
    a = _rollout(gym.make("sa_gym/IndoorTeleop-v0"), 1, steps=3)
    b = _rollout(gym.make("sa_gym/IndoorTeleop-v0"), 2, steps=3)
    assert not np.array_equal(a[0][0]["pose"], b[0][0]["pose"])


@pytest.mark.parametrize("env_id", INDOOR_IDS)
def test_reward_is_exact_sum_of_terms(env_id):
    env = gym.make(env_id)
    env.reset(seed=3)
    env.action_space.seed(3)
    seen = set()
    for _ in range(200):
        _, r, term, trunc, info = env.step(env.action_space.sample())
        assert r == sum(info["reward_terms"].values())
        assert all(abs(v) <= 10.0 for v in info["reward_terms"].values())
        seen |= {k for k, v in info["reward_terms"].items() if v != 0.0}
        if term or trunc:
            env.reset()
    assert {"time", "progress"} <= seen


@pytest.mark.parametrize("env_id", ["sa_gym/IndoorTeleop-v0", "sa_gym/RobotDocking-v0"])
def test_render_rgb_array(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 5  # not a blank frame
    env.close()


def test_registered_ids_and_module_form():
    assert "sa_gym/IndoorTeleop-v0" in gym.registry
    env = gym.make("sa_gym:sa_gym/DoorwayCrossing-v0")
    assert env.unwrapped.task == "DC"
    assert env.spec.max_episode_steps == 600


def _corridor(length=6.0):
    walls = (Wall("left", (0.0, 0.0), (length, 0.0)), Wall("right", (length, 0.0), (length, 3.0)),
             Wall("top", (length, 3.0), (0.0, 3.0)), Wall("back", (0.0, 3.0), (0.0, 0.0)),
             Wall("mid", (1.0, 1.5), (4.0, 1.5)))
    return Scenario("corridor", (0.0, 0.0, length, 3.0), walls)


def test_laser_measures_distance_to_wall():
    env = IndoorTeleopEnv(scenario=_corridor(), task="WF", laser_noise_std=0.0, laser_beams=4)
    obs, _ = env.reset(seed=0, options={"start_pose": (3.0, 0.6, 0.0)})
    # beams at -pi, -pi/2, 0, pi/2 from the heading (+x); wall surfaces at 0.075 m from centres
    np.testing.assert_allclose(obs["laser"], [3.0 - 0.075, 0.6 - 0.075, 3.0 - 0.075, 0.9 - 0.075], atol=1e-5)
    obs, _ = env.reset(seed=0, options={"start_pose": (3.0, 0.6, math.pi / 2)})
    np.testing.assert_allclose(obs["laser"][2], 0.9 - 0.075, atol=1e-5)  # forward now faces the mid wall


def test_a_beam_without_a_return_within_range_reads_the_range_plus_its_noise():
    """Each beam against ``mj_ray`` cast by hand: a hit within ``laser_range`` reads its
    distance plus the noise, no hit and a hit farther both read the range plus the noise, then
    clipped. (``mj_multiRay`` reports some hits beyond its range and drops others, so without
    the rule a far wall would read exactly the range or up to the noise below it by MuJoCo's
    culling.)"""
    import copy

    import mujoco

    env = IndoorTeleopEnv(laser_range=2.0, laser_noise_std=0.05)
    env.reset(seed=3)
    far = 0
    for t in range(12):
        rng = copy.deepcopy(env.np_random)  # the laser noise is the step's only draw
        obs, *_ = env.step(np.array([0.6, 0.3 * (t % 3 - 1), 0.4], np.float32))
        noise = rng.normal(0.0, env.laser_noise_std, len(env.beam_angles))
        x, y, yaw = env._pose()
        pnt, gid = np.array([x, y, env._laser_z]), np.zeros(1, np.int32)
        true = np.array([mujoco.mj_ray(env.model, env.data, pnt, np.array([math.cos(yaw + a), math.sin(yaw + a), 0.0]),
                                       env._geomgroup, 1, env._robot_body, gid) for a in env.beam_angles])
        none = (true < 0.0) | (true > env.laser_range)
        far += int(np.count_nonzero(true > env.laser_range))
        expected = np.clip(np.where(none, env.laser_range, true) + noise, 0.0, env.laser_range)
        np.testing.assert_allclose(obs["laser"], expected.astype(np.float32), rtol=0, atol=1e-5)
    assert far > 100  # walls beyond the range were in view


def test_joystick_is_in_robot_frame_and_scaled():
    env = IndoorTeleopEnv(scenario=_corridor(), task="WF", laser_noise_std=0.0)
    obs, _ = env.reset(seed=0, options={"start_pose": (1.0, 0.75, math.pi / 2)})
    for _ in range(5):  # facing +y: a "left" command (+v_y) moves the robot towards -x
        obs, *_ = env.step(np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(obs["velocity"][:2], [0.0, 0.5], atol=0.02)
    assert obs["pose"][0] < 1.0 - 0.15 and abs(obs["pose"][1] - 0.75) < 0.02


def test_contact_stops_robot_at_wall_and_flags_collision():
    env = IndoorTeleopEnv(scenario=_corridor(), task="WF", laser_noise_std=0.0)
    env.reset(seed=0, options={"start_pose": (3.0, 0.6, -math.pi / 2)})
    collided = False
    for _ in range(30):  # drive straight at the wall at y = 0
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0]))
        collided |= info["collision"]
    assert collided and info["reward_terms"]["collision"] < 0
    assert obs["pose"][1] > 0.25 + 0.075 - 0.02  # the hull did not pass through the wall


def test_bad_actions_raise_and_out_of_range_is_clipped():
    env = gym.make("sa_gym/IndoorTeleop-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"Expected \(3,\), found \(2,\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([np.inf, 0.0, 0.0]))
    obs, *_ = env.step(np.array([5.0, -5.0, 0.5]))
    np.testing.assert_array_equal(obs["last_command"], np.array([1.0, -1.0, 0.5], np.float32))


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64, np.longdouble, np.int64, np.uint8])
def test_every_action_dtype_gives_the_step_of_its_float64_values(dtype):
    """Float actions of shape (3,) are checked and clipped on Python floats, everything else by
    check_action: both give the same step for the same numbers."""
    raw = np.array([1.5, -0.25, -3.0]) if np.dtype(dtype).kind == "f" else np.array([2, 0, 1])
    action = raw.astype(dtype)
    u = np.minimum(np.maximum(action.astype(np.float64), -1.0), 1.0)
    ref, env = (gym.make("sa_gym/IndoorTeleop-v0").unwrapped for _ in range(2))
    ref.reset(seed=4)
    env.reset(seed=4)
    expected = ref.step(u.tolist())  # a list: check_action's path
    got = env.step(action)
    assert got[4]["u_exec"].dtype == np.float64 and got[4]["u_exec"].tolist() == u.tolist()
    for key in got[0]:
        np.testing.assert_array_equal(got[0][key], expected[0][key], strict=True)
    assert got[1:4] == expected[1:4]
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0.0, 0.0, -np.inf], dtype) if np.dtype(dtype).kind == "f" else [0.0, np.nan, 0.0])


def test_step_before_reset_raises():
    env = IndoorTeleopEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))


def test_physics_blowup_truncates_without_nan():
    env = gym.make("sa_gym/IndoorTeleop-v0").unwrapped
    obs0, _ = env.reset(seed=0)
    env.data.qvel[:] = np.nan
    obs, r, term, trunc, info = env.step(np.zeros(3))
    assert trunc and not term and info["physics_error"]
    assert all(np.all(np.isfinite(v)) for v in obs.values())
    assert env.observation_space.contains(obs)


def test_bad_constructor_and_reset_arguments():
    with pytest.raises(ValueError, match="max_linear_speed"):
        IndoorTeleopEnv(max_linear_speed=-1.0)
    with pytest.raises(ValueError, match="task='XX'"):
        IndoorTeleopEnv(task="XX")
    with pytest.raises(ValueError, match="needs a docking component"):
        IndoorTeleopEnv(scenario="office", task="RD")
    with pytest.raises(ValueError, match="render_mode"):
        IndoorTeleopEnv(render_mode="human")
    env = IndoorTeleopEnv(scenario="office", task="DC")
    with pytest.raises(ValueError, match="options\\['target'\\]='desk'"):
        env.reset(seed=0, options={"target": "desk"})
    with pytest.raises(ValueError, match="unknown"):
        env.reset(seed=0, options={"speed": 1})


def test_reset_options_choose_task_and_target():
    env = IndoorTeleopEnv(scenario="cluttered")
    _, info = env.reset(seed=0, options={"task": "robot_docking"})
    assert info["intent"]["task"] == "RD" and info["intent"]["target"] == "table"
    _, info = env.reset(seed=0, options={"task": "GC", "target": "gap_crates"})
    assert info["intent"]["target"] == "gap_crates" and info["intent"]["target_type"] == "gap"
    k = info["candidates"]["ids"].index("gap_crates")
    np.testing.assert_allclose(info["candidates"]["points"][k], info["intent"]["target_point"])


@pytest.mark.parametrize("env_id", INDOOR_IDS)
def test_candidates_are_computed_when_read_and_equal_the_eager_ones(env_id, monkeypatch):
    """A step computes its target's point only; info["candidates"] computes the others when it
    is first read, however late: the same numbers as computing them at that step."""
    env = gym.make(env_id).unwrapped
    calls = []
    every = env.semantic_map.target_points_map
    monkeypatch.setattr(env.semantic_map, "target_points_map", lambda p: calls.append(1) or every(p))
    obs, info = env.reset(seed=3)
    kept = [(info, env._pose(), env.candidates())]
    rng = np.random.default_rng(3)
    for _ in range(120):
        obs, r, term, trunc, info = env.step(rng.uniform(-1.0, 1.0, 3).astype(np.float32))
        kept.append((info, env._pose(), env.candidates()))
        if term or trunc:
            break
    n_eager = len(calls)
    assert n_eager == len(kept)  # the env.candidates() calls above, none of the steps'
    for info, pose, eager in kept:  # read after the episode
        cand = info["candidates"]
        assert list(cand) == ["ids", "types", "points", "distances"]
        for key in cand:
            np.testing.assert_array_equal(cand[key], eager[key], strict=True)
        k = cand["ids"].index(info["intent"]["target"])
        np.testing.assert_array_equal(info["intent"]["target_point"], cand["points"][k], strict=True)
        np.testing.assert_array_equal(info["intent"]["target_point_map"], every(pose[:2])[k], strict=True)
    assert len(calls) == n_eager + len(kept)


def test_random_task_draw_covers_available_tasks():
    env = gym.make("sa_gym/IndoorTeleop-v0")
    tasks = {env.reset(seed=s)[1]["intent"]["task"] for s in range(40)}
    assert tasks == set(env.unwrapped.available_tasks) == {"DC", "OI", "WF", "OB", "WI"}


def test_spawn_respects_distance_and_clearance():
    env = IndoorTeleopEnv(scenario="office", task="OI")
    for s in range(20):
        obs, info = env.reset(seed=s)
        d = float(np.linalg.norm(info["intent"]["target_point"]))
        assert 1.2 - 1e-9 <= d <= 4.0 + 1e-9
        assert obs["laser"].min() > 0.25 + 0.15


def test_observations_stay_in_space_under_random_control():
    env = gym.make("sa_gym/GapCrossing-v0")
    env.reset(seed=5)
    env.action_space.seed(5)
    space = env.observation_space
    for _ in range(300):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        assert space.contains(obs)
        if term or trunc:
            env.reset()


def test_pickled_env_continues_identically():
    import pickle

    env = IndoorTeleopEnv(scenario="office", task="OI")
    env.reset(seed=4)
    for _ in range(5):
        env.step(np.array([0.5, 0.2, 0.3]))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        a = env.step(np.array([0.6, -0.3, 0.4]))
        b = clone.step(np.array([0.6, -0.3, 0.4]))
        for k in a[0]:
            np.testing.assert_array_equal(a[0][k], b[0][k])
        assert a[1] == b[1]
    assert np.abs(clone.data.ctrl).sum() > 0
