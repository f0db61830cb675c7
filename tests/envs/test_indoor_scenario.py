"""Scenarios as data: JSON loading and validation, the random generator, the MuJoCo model."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from sa_gym.envs.indoor.model import build_model
from sa_gym.envs.indoor.scenario import (
    bundled_scenarios,
    load_scenario,
    random_scenario,
    save_scenario,
    scenario_from_dict,
)
from sa_gym.paths import asset_path

SCENARIOS = ["office", "cluttered"]


def test_bundled_scenarios_present():
    assert set(SCENARIOS) <= set(bundled_scenarios())


@pytest.mark.parametrize("name", SCENARIOS)
def test_bundled_scenarios_match_the_paper_figures(name):
    sc = load_scenario(name)
    if name == "office":  # Fig. 1: several rooms, doorways, objects, wall segments
        assert len(sc.doorways) >= 3 and len(sc.objects) >= 5 and len(sc.wall_pieces()) >= 10
    else:  # Fig. 3: gaps, a docking table, objects, walls
        assert len(sc.gaps) >= 2 and len(sc.docking_tables) == 1 and len(sc.objects) >= 4


def _model_names(m):
    for objtype, n in ((mujoco.mjtObj.mjOBJ_BODY, m.nbody), (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
                       (mujoco.mjtObj.mjOBJ_JOINT, m.njnt), (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)):
        for i in range(n):
            yield objtype, i, mujoco.mj_id2name(m, objtype, i)


@pytest.mark.parametrize("scenario", [*SCENARIOS, "random"])
def test_model_compiles_names_everything_and_steps_without_warning(scenario):
    sc = random_scenario(seed=4) if scenario == "random" else load_scenario(scenario)
    m = build_model(sc)
    unnamed = [(t, i) for t, i, name in _model_names(m) if not name and not (t == mujoco.mjtObj.mjOBJ_BODY and i == 0)]
    assert not unnamed, f"unnamed elements: {unnamed}"
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    steps = int(round(1.0 / m.opt.timestep))
    for _ in range(steps):  # 1 s of random control
        d.ctrl[:] = rng.uniform(m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
        mujoco.mj_step(m, d)
    assert [w.number for w in d.warning] == [0] * len(d.warning)
    assert np.all(np.isfinite(d.qpos))


def test_robot_mjcf_loads_on_its_own():
    m = mujoco.MjModel.from_xml_path(str(asset_path("indoor", "scene.xml")))
    assert m.nu == 3 and {m.joint(i).name for i in range(m.njnt)} == {"robot_x", "robot_y", "robot_yaw"}


def test_build_model_is_pure():
    sc = load_scenario("office")
    a, b = build_model(sc), build_model(sc)
    np.testing.assert_array_equal(a.geom_pos, b.geom_pos)
    np.testing.assert_array_equal(a.geom_size, b.geom_size)


def test_doorway_cuts_wall_into_pieces():
    sc = load_scenario("office")
    pieces = {w.id: w for w in sc.wall_pieces()}
    assert {"mid_v/0", "mid_v/1", "mid_v/2"} <= set(pieces)
    np.testing.assert_allclose(pieces["mid_v/0"].end, (6.0, 2.0))
    np.testing.assert_allclose(pieces["mid_v/1"].start, (6.0, 3.0))


def _office_dict():
    return json.loads(asset_path("indoor", "scenarios", "office.json").read_text())


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d["doorways"][0].update(wall="nope"), r"doorways\[0\]\.wall='nope'"),
        (lambda d: d["doorways"][0].update(width=0.3), r"doorways\[0\]\.width=0.3"),
        (lambda d: d["doorways"][0].update(offset=9.8), r"doorways\[0\]\.offset=9.8"),
        (lambda d: d["objects"][0].update(shape="sphere"), r"objects\[0\]\.shape='sphere'"),
        (lambda d: d["objects"][1].update(radius=-1.0), r"objects\[1\]\.radius=-1.0"),
        (lambda d: d["objects"][0].update(pos=[99.0, 1.0]), r"objects\[0\]\.pos"),
        (lambda d: d["walls"][0].update(thickness=5.0), r"walls\[0\]\.thickness=5.0"),
        (lambda d: d["walls"][0].update(colour="red"), r"unknown field\(s\) \['colour'\] in walls\[0\]"),
        (lambda d: d.update(bounds=[0, 0, -1, 5]), r"bounds"),
        (lambda d: d["objects"].append(dict(d["objects"][0])), r"objects\[7\]\.id='desk'.*unique"),
        (lambda d: d.pop("name"), r"missing required field 'name'"),
        (lambda d: d.update(docking_tables=[{"id": "t", "pos": [3, 3], "size": [0.2, 0.2]}]),
         r"docking_tables\[0\]\.size"),
        (lambda d: d.update(gaps=[{"id": "g", "objects": ["desk", "ghost"]}]), r"gaps\[0\]\.objects"),
    ],
)
def test_invalid_scenario_names_field_and_value(mutate, match):
    d = _office_dict()
    mutate(d)
    with pytest.raises(ValueError, match=match):
        scenario_from_dict(d)


def test_too_narrow_gap_is_rejected():
    d = json.loads(asset_path("indoor", "scenarios", "cluttered.json").read_text())
    d["objects"][1]["pos"] = [2.0, 3.2]  # pillars 0.2 m apart
    with pytest.raises(ValueError, match=r"gaps\[0\]\.objects.*wide"):
        scenario_from_dict(d)


def test_invalid_json_file_and_unknown_name(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_scenario(bad)
    with pytest.raises(ValueError, match="scenario='mars'.*bundled"):
        load_scenario("mars")
    with pytest.raises(FileNotFoundError):
        load_scenario(tmp_path / "missing.json")


def test_save_load_round_trip(tmp_path):
    sc = load_scenario("cluttered")
    path = save_scenario(sc, tmp_path / "c.json")
    assert load_scenario(path) == sc
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_scenario_is_seeded_valid_and_usable(seed):
    from sa_gym.envs.indoor import IndoorTeleopEnv

    a, b = random_scenario(seed), random_scenario(seed)
    assert a == b and a != random_scenario(seed + 10)
    assert a.doorways and len(a.objects) >= 3
    env = IndoorTeleopEnv(scenario=a)
    assert "DC" in env.available_tasks
    env.reset(seed=seed)


def test_random_scenario_rejects_tiny_rooms():
    with pytest.raises(ValueError, match="size"):
        random_scenario(0, size=(3.0, 3.0))
