"""Excavator model (MJCF hygiene, kinematics, cylinders) and the pure soil/phase/counter modules."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from sa_gym.envs.excavator.counters import (
    CounterConfig,
    PerformanceCounters,
    lever_onsets,
    onset_is_erroneous,
)
from sa_gym.envs.excavator.model import (
    ARM_COLLISION_GEOMS,
    CYLINDER_NAMES,
    JOINT_NAMES,
    TRUCK_COLLISION_GEOMS,
    ExcavatorGeometry,
    HydraulicsParams,
    ModelParams,
    SceneLayout,
    actuator_bounds,
    actuator_positions,
    build_model,
    cylinder_length,
    end_effector_pose,
    joint_angles_from_pose,
    planar_arm,
)
from sa_gym.envs.excavator.phases import (
    DIG,
    DUMP,
    LIFT,
    LOWER,
    SWING_BACK,
    SWING_TO_TRUCK,
    PhaseParams,
    key_poses_joint,
    key_poses_task,
    next_phase,
)
from sa_gym.envs.excavator.soil import (
    BedRegion,
    SoilParams,
    SoilState,
    holding_capacity,
    mouth_normal,
    pile_surface,
    soil_step,
)
from sa_gym.paths import asset_path

OBJ = mujoco.mjtObj


def _bundled_models():
    return {
        "excavator.xml": mujoco.MjModel.from_xml_path(str(asset_path("excavator", "excavator.xml"))),
        "scene.xml": mujoco.MjModel.from_xml_path(str(asset_path("excavator", "scene.xml"))),
        "built_default": build_model(),
        "built_variant": build_model(ModelParams(
            geometry=ExcavatorGeometry(boom_length=0.52, stick_length=0.22),
            layout=SceneLayout(truck_pos=(0.1, 0.55), truck_yaw=0.3, pile_height=0.12),
            timestep=0.01,
        )),
    }


# --------------------------------------------------------------------------- MJCF hygiene


@pytest.mark.parametrize("name", ["excavator.xml", "scene.xml", "built_default", "built_variant"])
def test_model_steps_one_second_of_random_control_without_warnings(name):
    m = _bundled_models()[name]
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    mujoco.mj_forward(m, d)
    for _ in range(int(round(1.0 / m.opt.timestep))):
        d.ctrl[:] = rng.uniform(-1, 1, m.nu)
        mujoco.mj_step(m, d)
    assert [d.warning[i].number for i in range(len(d.warning))] == [0] * len(d.warning)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


@pytest.mark.parametrize("name", ["excavator.xml", "scene.xml", "built_variant"])
def test_every_element_is_named(name):
    m = _bundled_models()[name]
    for obj, count in ((OBJ.mjOBJ_BODY, m.nbody), (OBJ.mjOBJ_GEOM, m.ngeom),
                       (OBJ.mjOBJ_JOINT, m.njnt), (OBJ.mjOBJ_ACTUATOR, m.nu),
                       (OBJ.mjOBJ_SITE, m.nsite), (OBJ.mjOBJ_TENDON, m.ntendon)):
        start = 1 if obj == OBJ.mjOBJ_BODY else 0  # body 0 is the world
        for i in range(start, count):
            assert mujoco.mj_id2name(m, obj, i), f"unnamed {obj} #{i} in {name}"


def test_visual_and_collision_classes():
    m = build_model()
    world = {"ground", *TRUCK_COLLISION_GEOMS}
    for i in range(m.ngeom):
        name = mujoco.mj_id2name(m, OBJ.mjOBJ_GEOM, i)
        pair = (m.geom_contype[i], m.geom_conaffinity[i])
        if name in ARM_COLLISION_GEOMS:  # collide only with the world, never with each other
            assert pair == (1, 2) and m.geom_group[i] == 3, name
        elif name in world:
            assert pair == (2, 1), name
        else:  # visual only
            assert pair == (0, 0) and m.geom_group[i] == 2, name


def test_default_parameters_reproduce_the_raw_scene_file():
    raw = mujoco.MjModel.from_xml_path(str(asset_path("excavator", "scene.xml")))
    built = build_model()
    for field in ("body_pos", "body_quat", "geom_pos", "geom_size", "site_pos", "jnt_range",
                  "dof_armature", "actuator_gainprm", "actuator_biasprm", "actuator_dynprm",
                  "actuator_forcerange"):
        np.testing.assert_allclose(getattr(built, field), getattr(raw, field), atol=1e-12,
                                   err_msg=field)
    assert built.opt.timestep == raw.opt.timestep == ModelParams().timestep


# --------------------------------------------------------------------------- kinematics


def _random_q(rng, geom):
    r = geom.joint_ranges
    return rng.uniform(r[:, 0], r[:, 1])


def test_forward_kinematics_match_mujoco_sites():
    geom = ExcavatorGeometry()
    m = build_model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = _random_q(rng, geom)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        pin, tip = d.site("bucket_pin").xpos, d.site("bucket_tip").xpos
        h, r, theta, beta = end_effector_pose(q, geom)
        assert h == pytest.approx(pin[2], abs=1e-12)
        assert r == pytest.approx(math.hypot(pin[0], pin[1]), abs=1e-12)
        assert math.cos(theta) == pytest.approx(pin[0] / r, abs=1e-9)
        rt, ht = planar_arm(q, geom)[2:4]
        assert ht == pytest.approx(tip[2], abs=1e-12)
        assert rt == pytest.approx(math.hypot(tip[0], tip[1]), abs=1e-12)
        # bucket angle = angle of pin -> edge to the horizontal, measured in the arm plane
        assert math.atan2(tip[2] - pin[2], rt - r) == pytest.approx(
            math.atan2(math.sin(beta), math.cos(beta)), abs=1e-9)


def test_positive_lever_directions_are_boom_up_stick_out_bucket_open():
    geom = ExcavatorGeometry()
    q = np.array([0.0, 0.3, -1.5, -1.5])
    h0, r0, _, b0 = end_effector_pose(q, geom)
    assert end_effector_pose(q + [0, 0.1, 0, 0], geom)[0] > h0  # boom up raises the pin
    assert end_effector_pose(q + [0, 0, 0.1, 0], geom)[1] > r0  # stick out: pin further out
    assert end_effector_pose(q + [0, 0, 0, 0.1], geom)[3] > b0  # bucket angle grows: opens


def test_inverse_kinematics_round_trip():
    geom = ExcavatorGeometry()
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = _random_q(rng, geom)
        q[2] = min(q[2], -0.05)  # the IK branch has the stick below the boom
        np.testing.assert_allclose(joint_angles_from_pose(*end_effector_pose(q, geom), geom), q,
                                   atol=1e-9)


def test_cylinder_lengths_equal_mujoco_spatial_tendons():
    """The triangle formula against MuJoCo's own site-to-site tendon lengths."""
    geom = ExcavatorGeometry()
    m = build_model()
    d = mujoco.MjData(m)
    ids = [m.tendon(n).id for n in CYLINDER_NAMES]
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = _random_q(rng, geom)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(actuator_positions(q, geom)[1:], d.ten_length[ids], atol=1e-12)


def test_cylinders_are_monotonic_with_a_realistic_stroke():
    geom = ExcavatorGeometry()
    rng = geom.joint_ranges
    mounts = [(geom.boom_cylinder_base, geom.boom_cylinder_rod),
              (geom.stick_cylinder_base, geom.stick_cylinder_rod),
              (geom.bucket_cylinder_base, geom.bucket_cylinder_rod)]
    lo, hi = actuator_bounds(geom)
    for j, (base, rod) in enumerate(mounts, start=1):
        lengths = np.array([cylinder_length(x, base, rod) for x in np.linspace(*rng[j], 300)])
        steps = np.diff(lengths)
        assert np.all(steps > 0) or np.all(steps < 0), JOINT_NAMES[j]
        assert 1.3 < lengths.max() / lengths.min() < 1.85, JOINT_NAMES[j]
        assert lo[j] == pytest.approx(lengths.min(), rel=1e-4)
        assert hi[j] == pytest.approx(lengths.max(), rel=1e-4)


def test_proportions_are_a_one_fourteenth_345_class_machine():
    geom = ExcavatorGeometry()
    assert geom.boom_length * 14 == pytest.approx(6.9, rel=0.02)
    assert geom.stick_length * 14 == pytest.approx(3.35, rel=0.02)
    assert SoilParams().bucket_capacity * 14**3 == pytest.approx(2.3, rel=0.02)


@pytest.mark.parametrize("kwargs, match", [
    ({"boom_length": -0.1}, "boom_length"),
    ({"stick_range": (0.0, -1.0)}, "stick_range"),
    ({"boom_cylinder_rod": (0.1, float("nan"))}, "boom_cylinder_rod"),
])
def test_bad_geometry_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ExcavatorGeometry(**kwargs)


def test_bad_hydraulics_layout_and_timestep_are_refused():
    with pytest.raises(ValueError, match="max_speed"):
        HydraulicsParams(max_speed=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="lag"):
        HydraulicsParams(lag=0.0)
    with pytest.raises(ValueError, match="bed_top"):
        SceneLayout(bed_floor=0.3, bed_top=0.2)
    with pytest.raises(ValueError, match="timestep"):
        ModelParams(timestep=0.2)


# --------------------------------------------------------------------------- key poses


@pytest.mark.parametrize("seed", range(8))
def test_key_poses_are_reachable_within_the_joint_ranges(seed):
    rng = np.random.default_rng(seed)
    geom = ExcavatorGeometry()
    lay = replace(SceneLayout(),
                  pile_height=0.14 + rng.uniform(-0.03, 0.01),  # incl. a pile lowered by digging
                  pile_distance=0.5 + rng.uniform(-0.02, 0.02),
                  pile_angle=rng.uniform(-0.08, 0.08),
                  truck_pos=(rng.uniform(-0.02, 0.02), 0.5 + rng.uniform(-0.02, 0.02)))
    task = key_poses_task(geom, lay, lay.pile_height, PhaseParams())
    raw = np.array([joint_angles_from_pose(*row, geom) for row in task])
    r = geom.joint_ranges
    assert np.all(raw >= r[:, 0]) and np.all(raw <= r[:, 1])
    np.testing.assert_allclose(key_poses_joint(geom, task), raw)
    # the pin reaches the task-space poses it was asked for
    for row, q in zip(task, raw):
        np.testing.assert_allclose(end_effector_pose(q, geom), row, atol=1e-9)
    # carry height clears the bed walls with the curled bucket hanging below the pin
    assert task[2, 0] - geom.bucket_length > lay.bed_top


# --------------------------------------------------------------------------- soil


def _state(**kw):
    s = SoilState(pile_x=0.5, pile_y=0.0, pile_radius=0.26, pile_height=0.14)
    for k, v in kw.items():
        setattr(s, k, v)
    return s


BED = BedRegion(0.0, 0.5, 0.0, 0.17, 0.09, 0.12, 0.21)


def test_pile_is_a_half_ellipsoid_whose_height_follows_its_volume():
    s = _state()
    assert pile_surface(s, 0.5, 0.0) == pytest.approx(0.14)
    assert pile_surface(s, 0.5 + 0.13, 0.0) == pytest.approx(0.14 * math.sqrt(1 - 0.25))
    assert pile_surface(s, 0.5 + 0.3, 0.0) == 0.0
    assert s.pile_volume == pytest.approx(2 / 3 * math.pi * 0.26**2 * 0.14)
    s.set_pile_volume(s.pile_volume / 2)
    assert s.pile_height == pytest.approx(0.07)


def test_digging_moves_volume_from_the_pile_into_the_bucket():
    p = SoilParams()
    s = _state()
    v0 = s.pile_volume
    beta = -math.pi / 2  # edge down: mouth faces the cab (-x)
    n = mouth_normal(beta, 0.0)
    assert n == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)
    prev = (0.62, 0.0, 0.10)
    tip = (0.60, 0.0, 0.10)  # 2 cm toward the mouth, 3-4 cm deep
    depth = pile_surface(s, *tip[:2]) - tip[2]
    f = soil_step(s, p, BED, tip, prev, (0.6, 0, 0.15), beta, 0.0, 0.1)
    expected = p.bucket_width * min(depth, p.max_cut_depth) * 0.02 / p.bucket_capacity
    assert f.in_soil and f.dug == pytest.approx(expected)
    assert s.fill == pytest.approx(expected)
    assert v0 - s.pile_volume == pytest.approx(expected * p.bucket_capacity)


@pytest.mark.parametrize("move", [(0.02, 0.0, 0.0),  # backwards: away from the mouth
                                  (-0.01, 0.02, 0.0)])  # mostly sideways: attack angle > 60 deg
def test_no_digging_with_a_bad_attack_angle(move):
    s = _state()
    prev = (0.60, 0.0, 0.10)
    tip = tuple(a + b for a, b in zip(prev, move))
    f = soil_step(s, SoilParams(), BED, tip, prev, (0.6, 0, 0.15), -math.pi / 2, 0.0, 0.1)
    assert f.in_soil and f.dug == 0.0 and s.fill == 0.0


def test_a_full_bucket_takes_no_more():
    s = _state(fill=1.0)
    f = soil_step(s, SoilParams(), BED, (0.58, 0, 0.1), (0.6, 0, 0.1), (0.6, 0, 0.15),
                  -math.pi / 2, 0.0, 0.1)
    assert f.dug == 0.0 and s.fill == 1.0


def test_holding_capacity_falls_with_the_mouth_tilt():
    p = SoilParams()
    assert holding_capacity(1.0, p) == 1.0
    assert holding_capacity(math.cos(p.hold_tilt) + 1e-9, p) == 1.0
    assert holding_capacity(math.cos(p.empty_tilt), p) == pytest.approx(0.0, abs=1e-9)
    tilts = np.linspace(0, math.pi, 50)
    caps = [holding_capacity(math.cos(t), p) for t in tilts]
    assert all(a >= b for a, b in zip(caps, caps[1:]))


def _pour(center, fill=0.8, steps=20):
    s = _state(fill=fill)
    p = SoilParams()
    flows = []
    tip = (center[0], center[1], 0.5)  # high above everything: not in the soil
    for _ in range(steps):  # bucket open (edge forward-down): mouth faces down
        flows.append(soil_step(s, p, BED, tip, tip, center, 0.0, 0.0, 0.1))
    return s, flows


def test_opening_over_the_bed_loads_the_truck():
    s, flows = _pour((0.0, 0.5, 0.35))
    assert s.fill == 0.0 and s.truck_load == pytest.approx(0.8)
    assert s.spilled == 0.0 and s.spill_events == 0
    assert max(f.to_truck for f in flows) <= SoilParams().pour_rate * 0.1 + 1e-12


def test_opening_elsewhere_spills_and_counts_one_event():
    s, flows = _pour((0.0, -0.5, 0.35))
    assert s.truck_load == 0.0 and s.spilled == pytest.approx(0.8)
    assert s.spill_events == 1 and sum(f.spill_event for f in flows) == 1


def test_opening_over_the_pile_returns_soil_without_a_spill():
    s0 = _state()
    s, _ = _pour((0.5, 0.0, 0.35))
    assert s.spilled == 0.0 and s.spill_events == 0
    assert s.returned == pytest.approx(0.8)
    assert s.pile_volume - s0.pile_volume == pytest.approx(0.8 * SoilParams().bucket_capacity)


def test_a_dribble_below_the_threshold_is_not_a_spill_event():
    s, _ = _pour((0.0, -0.5, 0.35), fill=0.01)
    assert s.spilled == pytest.approx(0.01) and s.spill_events == 0


def test_bed_footprint_respects_the_truck_yaw():
    bed = BedRegion(0.0, 0.0, math.pi / 2, 0.17, 0.09, 0.12, 0.21)
    assert bed.contains_xy(0.0, 0.15)  # along the rotated length
    assert not bed.contains_xy(0.15, 0.0)


def test_bad_soil_params_are_refused():
    with pytest.raises(ValueError, match="hold_tilt"):
        SoilParams(hold_tilt=2.0, empty_tilt=1.0)
    with pytest.raises(ValueError, match="bucket_capacity"):
        SoilParams(bucket_capacity=0.0)


# --------------------------------------------------------------------------- phases


def _np(phase, **kw):
    args = dict(in_soil=False, fill=0.0, swing_offset=0.0, pouring_to_truck=False,
                reached=False, params=PhaseParams())
    args.update(kw)
    return next_phase(phase, **args)


def test_an_ideal_cycle_visits_the_six_phases_in_order():
    seq = [LOWER]
    seq.append(_np(seq[-1], in_soil=True))
    seq.append(_np(seq[-1], in_soil=True, fill=0.5))  # still digging
    seq.append(_np(seq[-1], fill=0.9))  # edge out, loaded
    seq.append(_np(seq[-1], fill=0.9, swing_offset=0.3))
    seq.append(_np(seq[-1], fill=0.9, swing_offset=1.5, pouring_to_truck=True))
    seq.append(_np(seq[-1], fill=0.5, pouring_to_truck=True))
    seq.append(_np(seq[-1], fill=0.0, swing_offset=1.5))
    seq.append(_np(seq[-1], swing_offset=0.05))
    assert seq == [LOWER, DIG, DIG, LIFT, SWING_TO_TRUCK, DUMP, DUMP, SWING_BACK, LOWER]


def test_phase_failures_and_reached_poses():
    assert _np(DIG, fill=0.1) == LOWER  # left the pile without a load
    assert _np(DIG, in_soil=True, fill=0.9, reached=True) == LIFT
    assert _np(LIFT, fill=0.9, reached=True) == SWING_TO_TRUCK
    assert _np(LIFT, fill=0.9, swing_offset=-0.5) == LIFT  # swinging away from the truck
    assert _np(LIFT, fill=0.01) == LOWER  # spilled everything
    assert _np(SWING_TO_TRUCK, fill=0.9, reached=True) == DUMP
    assert _np(SWING_TO_TRUCK, fill=0.0) == SWING_BACK
    assert _np(SWING_BACK, swing_offset=1.0, in_soil=True) == DIG
    assert _np(LOWER, reached=True) == LOWER  # only the soil starts a dig
    with pytest.raises(ValueError, match="phase"):
        _np(7)


# --------------------------------------------------------------------------- counters


def test_lever_onsets_use_hysteresis_and_count_reversals():
    cfg = CounterConfig(on_threshold=0.2, off_threshold=0.1)
    state = [0, 0, 0, 0]
    seq = [0.0, 0.25, 0.15, 0.5, 0.05, 0.3, -0.3, -0.19, -0.21, 0.0]
    onsets = [lever_onsets([u, 0, 0, 0], state, cfg)[0] for u in seq]
    assert onsets == [0, 1, 0, 0, 0, 1, -1, 0, 0, 0]


def test_erroneous_onset_rule():
    cfg = CounterConfig(joint_tolerance=(0.02, 0.02, 0.02, 0.03))
    q = [0.0, 0.5, -1.0, -1.0]
    target = [0.0, 0.8, -1.0, -1.0]
    nxt = [1.5, 0.8, -1.0, -1.0]
    assert not onset_is_erroneous(1, +1, q, target, nxt, cfg)  # boom up toward the target
    assert onset_is_erroneous(1, -1, q, target, nxt, cfg)  # away from both
    assert not onset_is_erroneous(0, +1, q, target, nxt, cfg)  # swing toward the next pose
    assert onset_is_erroneous(0, -1, q, target, nxt, cfg)
    assert onset_is_erroneous(2, +1, q, target, nxt, cfg)  # joint already at both targets
    assert onset_is_erroneous(3, -1, q, target, nxt, cfg)


def test_performance_counters_per_cycle():
    c = PerformanceCounters()
    q, tgt = [0.0, 0.5, -1.0, -1.0], [0.0, 0.8, -1.0, -1.0]
    c.update([0, 1, 0, 0], q, tgt, tgt, 0, 0, False, False, 0.1)  # right onset
    c.update([0, 1, 0, 0.5], q, tgt, tgt, 1, 0, False, False, 0.1)  # wrong onset + collision
    c.update([0, 0, 0, 0], q, tgt, tgt, 0, 1, True, False, 0.1)  # spill; cycle ends
    c.update([1, 0, 0, 0], q, tgt, tgt, 0, 0, True, True, 0.1)  # wrong onset; cycle; success
    d = c.as_dict()
    assert d["actions"] == 3 and d["wrong_direction"] == 2
    assert d["collisions"] == 1 and d["spills"] == 1 and d["erroneous_actions"] == 4
    assert d["cycle_actions"] == (2, 1) and d["cycle_erroneous"] == (3, 1)
    assert d["cycle_times"] == pytest.approx((0.3, 0.1))
    assert d["completion_time"] == pytest.approx(0.4)
    with pytest.raises(ValueError, match="off_threshold"):
        CounterConfig(on_threshold=0.1, off_threshold=0.2)
