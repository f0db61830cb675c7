"""Every setting, option and action of both envs is checked: the error names the setting, its
value and the fix; NumPy scalars are accepted; step/render before reset and step after a
physics error are refused; scenario files are checked when they are loaded."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

from sa_gym.envs.excavator.counters import CounterConfig
from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
from sa_gym.envs.excavator.model import ExcavatorGeometry, HydraulicsParams, ModelParams, SceneLayout
from sa_gym.envs.excavator.phases import PhaseParams
from sa_gym.envs.excavator.soil import SoilParams
from sa_gym.envs.indoor import IndoorTeleopEnv, TaskParams
from sa_gym.envs.indoor.scenario import load_scenario, random_scenario, scenario_from_dict
from sa_gym.paths import asset_path

INDOOR_REALS = ("max_linear_speed", "max_angular_speed", "control_hz", "laser_range", "laser_fov",
                "laser_noise_std", "progress_scale", "collision_penalty", "time_penalty", "success_bonus")
EXCAVATOR_REALS = ("load_per_cycle", "control_dt", "timestep", "start_noise", "w_dig", "w_load", "w_spill",
                   "w_collision", "w_control", "success_bonus")


def _scenario(name):
    return json.loads(asset_path("indoor", "scenarios", f"{name}.json").read_text())


# -- indoor settings -----------------------------------------------------------------------


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", INDOOR_REALS)
def test_indoor_non_finite_settings_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=rf"{name}=.*finite"):
        IndoorTeleopEnv(**{name: value})


@pytest.mark.parametrize("value", ["0.5", True, 1 + 0j, None, [0.5]])
@pytest.mark.parametrize("name", ("max_linear_speed", "laser_noise_std", "time_penalty", "laser_beams", "width"))
def test_indoor_settings_of_the_wrong_kind_are_refused_by_name(name, value):
    with pytest.raises(TypeError, match=rf"{name}=.*must be"):
        IndoorTeleopEnv(**{name: value})


def test_indoor_accepts_numpy_scalars_and_stores_python_numbers():
    env = IndoorTeleopEnv(max_linear_speed=np.float32(0.5), max_angular_speed=np.float64(1.0),
                          control_hz=np.int64(10), laser_beams=np.int32(16), laser_noise_std=np.float16(0.0),
                          spawn_distance=np.array([1.2, 4.0]), time_penalty=np.float32(0.01),
                          width=np.int64(64), height=np.uint16(48))
    assert type(env.max_linear_speed) is float and env.max_linear_speed == 0.5
    assert type(env.width) is int and env.height == 48 and env.n_substeps == 5
    assert env.spawn_distance == (1.2, 4.0) and env.observation_space["laser"].shape == (16,)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("hz", [1000.0, 7.0, 0.001, 100.0, 30.0])
def test_control_hz_must_give_a_whole_number_of_substeps(hz):
    with pytest.raises(ValueError, match=r"control_hz=.*whole number.*50 / k Hz, e\.g\. 50, 25, 16\.67, 12\.5, 10"):
        IndoorTeleopEnv(control_hz=hz)


@pytest.mark.parametrize("hz, n", [(50.0, 1), (25, 2), (50 / 3, 3), (10.0, 5), (1.0, 50)])
def test_valid_control_rates(hz, n):
    env = IndoorTeleopEnv(control_hz=hz)
    assert env.n_substeps == n and env.dt == pytest.approx(1.0 / hz)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"laser_beams": 0}, ValueError, r"laser_beams=0 must be an integer in \[1, 10000\]"),
    ({"laser_beams": 2.5}, ValueError, "laser_beams=2.5"),
    ({"laser_beams": 10**7}, ValueError, "laser_beams"),
    ({"laser_fov": 7.0}, ValueError, r"laser_fov=7\.0 must be in \(0, 6\.28319\]"),
    ({"laser_range": 0.0}, ValueError, "laser_range=0.0"),
    ({"success_bonus": 1e308}, ValueError, r"success_bonus=1e\+308 must be in \[-1e\+06, 1e\+06\]"),
    ({"laser_range": 3.4e38}, ValueError, r"laser_range=3\.4e\+38 must be in \(0, 1000\]"),  # a float32 bound
    ({"laser_noise_std": -0.1}, ValueError, r"laser_noise_std=-0\.1 must be >= 0"),
    ({"spawn_distance": (math.nan, 4.0)}, ValueError, r"spawn_distance\[0\]=nan"),
    ({"spawn_distance": (3.0, 1.0)}, ValueError, r"spawn_distance=\(3\.0, 1\.0\) must be \(min, max\)"),
    ({"spawn_distance": (1.0,)}, ValueError, "spawn_distance=.*must hold 2 numbers"),
    ({"spawn_distance": "far"}, TypeError, "spawn_distance='far'"),
    ({"max_linear_speed": 5.0}, ValueError, r"max_linear_speed=5\.0 m/s is more than the drives deliver.*<= 2\.121"),
    ({"max_angular_speed": 10.0}, ValueError, r"max_angular_speed=10\.0.*<= 6"),
    ({"width": 0}, ValueError, "width=0"),
    ({"height": 10**6}, ValueError, "height=1000000"),
    ({"camera": "top"}, ValueError, r"camera='top' is not supported; use one of \['overview', 'chase'\]"),
    ({"render_mode": "human"}, ValueError, "render_mode='human'"),
    ({"scenario": 5}, TypeError, "scenario=5"),
])
def test_indoor_bad_settings_name_value_and_fix(kwargs, error, match):
    with pytest.raises(error, match=match):
        IndoorTeleopEnv(**kwargs)


def test_task_params_dict_is_converted_and_unknown_keys_are_refused():
    env = gym.make("sa_gym/WallFollowing-v0", task_params={"follow_distance": 1.5, "inspect_band": [0.5, 1.2]})
    assert env.unwrapped.task_params == TaskParams(follow_distance=1.5, inspect_band=(0.5, 1.2))
    with pytest.raises(ValueError, match=r"task_params has unknown field\(s\) \['follow'\].*'follow_distance'"):
        IndoorTeleopEnv(task_params={"follow": 1.5})
    with pytest.raises(TypeError, match="task_params='strict' .*TaskParams"):
        IndoorTeleopEnv(task_params="strict")
    with pytest.raises(ValueError, match=r"task_params: TaskParams\.follow_distance=nan"):
        IndoorTeleopEnv(task_params={"follow_distance": math.nan})


@pytest.mark.parametrize("kwargs, error, match", [
    ({"cross_margin": math.nan}, ValueError, "TaskParams.cross_margin=nan"),
    ({"follow_distance": 0.0}, ValueError, r"TaskParams\.follow_distance=0\.0 must be in \(0, 100\]"),
    ({"dock_yaw_tol": 4.0}, ValueError, "TaskParams.dock_yaw_tol=4.0"),
    ({"facing_tolerance": "wide"}, TypeError, "TaskParams.facing_tolerance='wide'"),
    ({"inspect_band": (1.3, 0.45)}, ValueError, r"TaskParams\.inspect_band=.*near < far"),
    ({"follow_band": (0.3, math.inf)}, ValueError, r"TaskParams\.follow_band\[1\]=inf"),
    ({"inspect_band": (0.0, 1e300)}, ValueError, r"TaskParams\.inspect_band\[1\]=1e\+300 must be in \[0, 100\]"),
])
def test_task_params_are_checked(kwargs, error, match):
    with pytest.raises(error, match=match):
        TaskParams(**kwargs)


def test_task_params_accept_numpy_scalars():
    p = TaskParams(follow_distance=np.float32(1.5), inspect_band=np.array([0.5, 1.0]))
    assert type(p.follow_distance) is float and p.inspect_band == (0.5, 1.0)


# -- indoor reset options, actions, order of calls ------------------------------------------


@pytest.mark.parametrize("pose, error, match", [
    ((3.2, 2.1, 0.0), ValueError, r"start_pose'\]=.*puts the robot.*into 'desk'"),  # on the desk
    ((9.0, 0.1, 0.0), ValueError, r"start_pose'\]=.*into 'south_e'"),  # through the south wall
    ((20.0, 5.0, 0.0), ValueError, r"start_pose'\]=.*outside the bounds"),
    ((3.0, 3.0, math.nan), ValueError, r"start_pose'\]\[2\]=nan"),
    ((3.0, 3.0), ValueError, r"start_pose'\]=.*must hold 3 numbers"),
    (("3", "3", "0"), TypeError, r"start_pose'\]\[0\]='3'"),
])
def test_start_pose_is_checked(pose, error, match):
    env = IndoorTeleopEnv(scenario="office", task="OB")
    with pytest.raises(error, match=match):
        env.reset(seed=0, options={"start_pose": pose})


def test_start_pose_in_free_space_is_used():
    env = IndoorTeleopEnv(scenario="office", task="OB")
    obs, _ = env.reset(seed=0, options={"start_pose": (3.0, 3.0, 0.25)})
    np.testing.assert_allclose(obs["pose"], [3.0, 3.0, 0.25], atol=1e-6)


def test_reset_options_must_be_a_dict():
    env = IndoorTeleopEnv()
    with pytest.raises(TypeError, match=r"options=\[\('task', 'DC'\)\] must be a dict"):
        env.reset(seed=0, options=[("task", "DC")])


@pytest.mark.parametrize("make", [IndoorTeleopEnv, ExcavatorTruckLoadingEnv])
@pytest.mark.parametrize("action, error, match", [
    ("bool", TypeError, "bool"),
    ("complex", TypeError, "complex"),
    ("string", TypeError, "str"),
    ("nan", ValueError, "NaN or inf"),
    ("inf", ValueError, "NaN or inf"),
    ("short", ValueError, r"Action dimension mismatch\. Expected \((3|4),\), found \(2,\)"),
])
def test_actions_are_checked_not_coerced(make, action, error, match):
    env = make()
    env.reset(seed=0)
    n = env.action_space.shape[0]
    bad = {"bool": np.ones(n, dtype=bool), "complex": np.zeros(n, dtype=complex), "string": ["0.1"] * n,
           "nan": [0.0] * (n - 1) + [math.nan], "inf": [math.inf] + [0.0] * (n - 1), "short": np.zeros(2)}
    with pytest.raises(error, match=match):
        env.step(bad[action])


@pytest.mark.parametrize("make", [IndoorTeleopEnv, ExcavatorTruckLoadingEnv])
def test_integer_and_float32_actions_are_accepted(make):
    env = make()
    env.reset(seed=0)
    n = env.action_space.shape[0]
    env.step([1] + [0] * (n - 1))
    obs, *_ = env.step(np.full(n, 0.5, dtype=np.float32))
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("make", [IndoorTeleopEnv, ExcavatorTruckLoadingEnv])
def test_step_and_render_before_reset_are_refused(make):
    env = make(render_mode="rgb_array", width=64, height=48)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(env.action_space.shape))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before render\(\)"):
        env.render()
    env.reset(seed=0)
    assert env.render().shape == (48, 64, 3)
    env.close()


@pytest.mark.parametrize("make", [IndoorTeleopEnv, ExcavatorTruckLoadingEnv])
def test_step_after_a_physics_error_needs_a_reset_and_gets_a_fresh_observation(make):
    env = make()
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape)
    previous, *_ = env.step(zero)
    env.data.qvel[:] = np.nan
    obs, r, term, trunc, info = env.step(zero)
    assert trunc and not term and info["physics_error"] and r == sum(info["reward_terms"].values())
    assert env.observation_space.contains(obs)
    for k in obs:  # the last valid observation, as new arrays (gymnasium: new objects each step)
        np.testing.assert_array_equal(obs[k], previous[k])
        assert obs[k] is not previous[k] and not np.shares_memory(obs[k], previous[k])
    with pytest.raises(RuntimeError, match=r"after a physics error.*call reset\(\)"):
        env.step(zero)
    obs, info = env.reset(seed=1)
    assert "physics_error" not in info
    assert "physics_error" not in env.step(zero)[4]


def test_indoor_mujoco_warning_truncates_then_needs_a_reset():
    env = IndoorTeleopEnv()
    env.reset(seed=0)
    env.data.qfrc_applied[0] = 1e30  # MuJoCo warns (bad qacc) and resets the data inside mj_step
    obs, _, _, trunc, info = env.step(np.zeros(3))
    assert trunc and "MuJoCo warning" in info["physics_error"]
    np.testing.assert_array_equal(info["intent"]["target_point_map"], env._info(
        env._last_pose, collision=False, success=False, terms={})["intent"]["target_point_map"])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))


# -- scenario files ------------------------------------------------------------------------


@pytest.mark.parametrize("mutate, error, match", [
    (lambda d: d["objects"][0].update(yaw=math.nan), ValueError, r"objects\[0\]\.yaw=nan"),
    (lambda d: d.update(bounds=[0, 0, math.inf, 10]), ValueError, r"bounds=\(0, 0, inf, 10\)"),
    (lambda d: d.update(bounds=[0, 0, "14", 10]), ValueError, r"bounds=\(0, 0, '14', 10\)"),
    (lambda d: d["objects"][0].update(height="tall"), ValueError, r"objects\[0\]\.height='tall'"),
    (lambda d: d["objects"][0].update(pos=["1", 2]), ValueError, r"objects\[0\]\.pos"),
    (lambda d: d["objects"][1].update(radius=True), ValueError, r"objects\[1\]\.radius=True"),
    (lambda d: d["walls"][0].update(thickness=None), ValueError, r"walls\[0\]\.thickness=None"),
    (lambda d: d["doorways"][0].update(width="wide"), ValueError, r"doorways\[0\]\.width='wide'"),
    (lambda d: d.update(walls={"id": "w"}), ValueError, "walls must be a list"),
    (lambda d: d["walls"][2].update(end=[14.0, 1.15e17]), ValueError, r"walls\[2\]\.end=.*within \+-1000 m"),
    (lambda d: d.update(bounds=[0, 0, 14, 1.15e17]), ValueError, r"bounds=.*within \+-1000 m"),
    (lambda d: d["objects"][1].update(radius=1e17), ValueError, r"objects\[1\]\.radius=1e\+17 must be <= 1000"),
])
def test_scenario_fields_are_checked_on_load(mutate, error, match):
    d = _scenario("office")
    mutate(d)
    with pytest.raises(error, match=match):
        scenario_from_dict(d)


@pytest.mark.parametrize("mutate, match", [
    (lambda t: t.update(yaw=math.nan), r"docking_tables\[0\]\.yaw=nan"),
    (lambda t: t.update(pos=[30.0, 6.4]), r"docking_tables\[0\]\.pos=\(30\.0, 6\.4\).*inside bounds"),
    (lambda t: t.update(height="0.6"), r"docking_tables\[0\]\.height='0\.6'"),
])
def test_docking_table_is_checked_on_load(mutate, match):
    d = _scenario("cluttered")
    mutate(d["docking_tables"][0])
    with pytest.raises(ValueError, match=match):
        scenario_from_dict(d)


def test_json_nan_literal_is_caught_when_the_file_is_loaded(tmp_path):
    d = _scenario("cluttered")
    d["objects"][0]["yaw"] = math.nan
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(d))  # json writes the NaN literal, and reads it back
    with pytest.raises(ValueError, match=rf"objects\[0\]\.yaw=nan.*{path.name}"):
        IndoorTeleopEnv(scenario=str(path))


def test_non_utf8_scenario_file_names_the_file(tmp_path):
    path = tmp_path / "latin1.json"
    path.write_bytes(json.dumps(_scenario("office")).replace("office", "b\u00fcro").encode("latin-1"))
    with pytest.raises(ValueError, match=rf"{path.name}.*not UTF-8"):
        load_scenario(path)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"size": (math.nan, 8.0)}, ValueError, r"size\[0\]=nan"),
    ({"n_objects": "5"}, TypeError, "n_objects='5'"),
    ({"n_objects": -1}, ValueError, "n_objects=-1"),
    ({"gap": "yes"}, TypeError, "gap='yes'"),
    ({"max_tries": 0}, ValueError, "max_tries=0"),
    ({"seed": True}, TypeError, "seed=True"),
    ({"seed": -1}, ValueError, "seed=-1 must be an integer >= 0"),
    ({"seed": 1.5}, ValueError, "seed=1.5"),
    ({"seed": "a"}, TypeError, "seed='a'"),
])
def test_random_scenario_arguments_are_checked(kwargs, error, match):
    with pytest.raises(error, match=match):
        random_scenario(**{"seed": 0, **kwargs})


def test_a_scenario_dict_is_accepted_as_the_scenario_setting():
    env = IndoorTeleopEnv(scenario=_scenario("cluttered"), task="RD")
    assert env.scenario == load_scenario("cluttered")


def test_a_task_without_a_reachable_start_fails_at_construction():
    # a doorway start must be 0.8 m from the door line: within 0.5 m of it there is none
    with pytest.raises(ValueError, match=r"task='DC': no start pose within spawn_distance=\(0\.0, 0\.5\)"):
        IndoorTeleopEnv(scenario="office", task="DC", spawn_distance=(0.0, 0.5))
    env = IndoorTeleopEnv(scenario="office", spawn_distance=(0.0, 0.5))  # random tasks: DC is left out
    assert "DC" not in env.available_tasks and env.unreachable_targets["DC"]
    assert env.available_tasks and not env.suitable_targets["DC"]
    for seed in range(5):
        assert env.reset(seed=seed)[1]["intent"]["task"] != "DC"


def test_bundled_scenarios_have_every_suitable_target_reachable():
    for name in ("office", "cluttered"):
        assert IndoorTeleopEnv(scenario=name).unreachable_targets == {}


# -- excavator settings --------------------------------------------------------------------


@pytest.mark.parametrize("value", [math.nan, math.inf])
@pytest.mark.parametrize("name", EXCAVATOR_REALS)
def test_excavator_non_finite_settings_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=rf"{name}=.*finite"):
        ExcavatorTruckLoadingEnv(**{name: value})


@pytest.mark.parametrize("kwargs, error, match", [
    ({"n_cycles": 1.5}, ValueError, "n_cycles=1.5 must be an integer >= 1"),
    ({"n_cycles": "2"}, TypeError, "n_cycles='2'"),
    ({"n_cycles": True}, TypeError, "n_cycles=True"),
    ({"control_dt": 1000.0}, ValueError, r"control_dt=1000\.0 must be in \(0, 1\]"),
    ({"control_dt": 0.07}, ValueError, "control_dt=0.07 must be a positive multiple of timestep"),
    ({"timestep": 0.0}, ValueError, "timestep=0.0"),
    ({"w_dig": "1"}, TypeError, "w_dig='1'"),
    ({"w_load": -1e300}, ValueError, r"w_load=-1e\+300 must be in \[-1e\+06, 1e\+06\]"),
    ({"phase_params": {"dig_entry": 1e300}}, ValueError, r"PhaseParams\.dig_entry=1e\+300 must be in \[-100, 100\]"),
    ({"randomize_scene": "no"}, TypeError, "randomize_scene='no' .* must be True or False"),
    ({"terminate_on_success": 1}, TypeError, "terminate_on_success=1"),
    ({"width": 2.5}, ValueError, "width=2.5"),
    ({"camera": None}, ValueError, "camera=None"),
    ({"hydraulics": "fast"}, TypeError, "hydraulics='fast' .*HydraulicsParams"),
    ({"hydraulics": {"speed": 1}}, ValueError, r"hydraulics has unknown field\(s\) \['speed'\].*'max_speed'"),
    ({"hydraulics": {"lag": math.nan}}, ValueError, "hydraulics: HydraulicsParams.lag=nan"),
    ({"layout": {"pile_angle": math.nan}}, ValueError, "layout: SceneLayout.pile_angle=nan"),
    ({"soil": {"hold_tilt": math.nan}}, ValueError, "soil: SoilParams.hold_tilt=nan"),
    ({"phase_params": {"dig_entry": math.inf}}, ValueError, "phase_params: PhaseParams.dig_entry=inf"),
    ({"counter_config": {"joint_tolerance": [0.1, 0.1, math.nan, 0.1]}}, ValueError,
     r"CounterConfig\.joint_tolerance\[2\]=nan"),
    ({"geometry": {"boom_length": "long"}}, TypeError, "ExcavatorGeometry.boom_length='long'"),
    ({"geometry": {"boom_length": 1e-9}}, ValueError,
     r"ExcavatorGeometry\.boom_length=1e-09 must be in \[0\.001, 100\]"),
    ({"layout": {"bed_floor": 0.01}}, ValueError, r"SceneLayout\.bed_floor=0\.01 must be above 0\.02 m"),
    ({"layout": {"pile_height": 0.005}}, ValueError, r"layout=.*with randomize_scene=True.*pile_height=-0\.005"),
])
def test_excavator_bad_settings_name_value_and_fix(kwargs, error, match):
    with pytest.raises(error, match=match):
        ExcavatorTruckLoadingEnv(**kwargs)


def test_excavator_dict_settings_become_their_dataclasses():
    env = gym.make("sa_gym/ExcavatorTruckLoading-v0", hydraulics={"lag": 0.2, "max_speed": [0.8, 0.6, 0.7, 1.0]},
                   layout={"truck_pos": [0.0, 0.55]}).unwrapped
    assert env.hydraulics == HydraulicsParams(lag=0.2, max_speed=(0.8, 0.6, 0.7, 1.0))
    assert env.nominal_layout.truck_pos == (0.0, 0.55)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(env.step(np.zeros(4))[0])


def test_a_layout_at_the_limit_is_fine_without_randomisation():
    env = ExcavatorTruckLoadingEnv(layout={"pile_height": 0.005}, randomize_scene=False)
    assert env.reset(seed=0)[1]["phase"] == "lower"


def test_excavator_accepts_numpy_scalars():
    env = ExcavatorTruckLoadingEnv(n_cycles=np.int64(1), load_per_cycle=np.float32(0.5), w_dig=np.float32(2.0),
                                   control_dt=np.float64(0.1), randomize_scene=np.bool_(False),
                                   hydraulics=HydraulicsParams(max_speed=np.array([0.9, 0.6, 0.7, 1.2])))
    assert env.n_cycles == 1 and type(env.n_cycles) is int and env._w[0] == 2.0
    assert env.hydraulics.max_speed == (0.9, 0.6, 0.7, 1.2) and env.randomize_scene is False
    env.reset(seed=0)


@pytest.mark.parametrize("make, match", [
    (lambda: ExcavatorGeometry(swing_range=(0.0, math.nan)), r"ExcavatorGeometry\.swing_range\[1\]=nan"),
    (lambda: SceneLayout(truck_pos=(0.0, math.inf)), r"SceneLayout\.truck_pos\[1\]=inf"),
    (lambda: SceneLayout(truck_yaw=math.nan), "SceneLayout.truck_yaw=nan"),
    (lambda: ModelParams(timestep=math.nan), "ModelParams.timestep=nan"),
    (lambda: SoilParams(max_attack_angle=math.nan), "SoilParams.max_attack_angle=nan"),
    (lambda: PhaseParams(dig_bucket_angle=math.nan), "PhaseParams.dig_bucket_angle=nan"),
    (lambda: CounterConfig(on_threshold=math.nan), "CounterConfig.on_threshold=nan"),
    (lambda: ExcavatorGeometry(boom_length=1e39), r"ExcavatorGeometry\.boom_length=1e\+39 must be in \[0\.001, 100\]"),
    (lambda: ExcavatorGeometry(swing_range=(-1e39, 1.0)), r"swing_range\[0\]=-1e\+39"),
    (lambda: HydraulicsParams(max_speed=(1e39, 1.0, 1.0, 1.0)), r"HydraulicsParams\.max_speed=.*100"),
])
def test_excavator_parameter_dataclasses_refuse_non_finite_values(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_excavator_reset_options_are_checked():
    env = ExcavatorTruckLoadingEnv()
    with pytest.raises(ValueError, match=r"reset options \['foo'\] are unknown: the excavator takes no reset options"):
        env.reset(seed=0, options={"foo": 1})
    with pytest.raises(TypeError, match="options=1 must be None or a dict"):
        env.reset(seed=0, options=1)
    env.reset(seed=0, options={})
    env.reset(seed=0, options=None)


def test_tiny_rates_and_timesteps_are_refused_by_name():
    """A denormal control rate or timestep would make the substep count 0 or infinite."""
    with pytest.raises(ValueError, match="control_hz=5e-324 must divide the physics rate"):
        IndoorTeleopEnv(control_hz=5e-324)
    with pytest.raises(ValueError, match="control_dt=0.1 must be a positive multiple of timestep=5e-324"):
        ExcavatorTruckLoadingEnv(timestep=5e-324)
    with pytest.raises(ValueError, match="1 to 1000 physics steps"):
        ExcavatorTruckLoadingEnv(timestep=1e-5)
