"""Semantic components and the seven task success tests, as pure functions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sa_gym.envs.indoor.geometry import Box2D, Disc2D
from sa_gym.envs.indoor.scenario import load_scenario, random_scenario
from sa_gym.envs.indoor.semantics import SemanticMap, to_robot_frame
from sa_gym.envs.indoor.tasks import TaskParams, init_task, task_code, update_task

P = TaskParams()


def _run(task, comp, poses, speed=0.0):
    st = init_task(task, comp, np.asarray(poses[0]), P)
    ok = False
    for pose in poses:
        st, phi, ok = update_task(st, comp, np.asarray(pose, float), speed, P)
    return st, phi, ok


@pytest.fixture(scope="module")
def office():
    return SemanticMap(load_scenario("office"))


@pytest.fixture(scope="module")
def cluttered():
    return SemanticMap(load_scenario("cluttered"))


def _comp(sm, cid):
    return sm.components[sm.index[cid]]


def test_component_target_points(office, cluttered):
    np.testing.assert_allclose(office.target_point_map("door_sw", np.zeros(2)), (6.0, 2.5))
    # cylinder "bin" at (1.8, 8.2), r 0.3: nearest surface point towards (1.8, 6.0)
    np.testing.assert_allclose(office.target_point_map("bin", np.array([1.8, 6.0])), (1.8, 7.9))
    # wall piece south_w (y = 0, thickness 0.15): surface at y = 0.075
    np.testing.assert_allclose(office.target_point_map("south_w", np.array([2.0, 3.0])), (2.0, 0.075))
    np.testing.assert_allclose(cluttered.target_point_map("table", np.zeros(2)), (8.3, 6.4))
    np.testing.assert_allclose(cluttered.target_point_map("gap_crates", np.zeros(2)), (5.75, 2.0))


@pytest.mark.parametrize("name", ["office", "cluttered"])
def test_vectorised_target_points_equal_scalar_geometry(name):
    sm = SemanticMap(load_scenario(name))
    rng = np.random.default_rng(0)
    for p in rng.uniform((0, 0), (14, 10), size=(300, 2)):
        fast = sm.target_points_map(p)
        for i, c in enumerate(sm.components):
            ref = c.point if c.point is not None else c.shape.nearest_point(p)
            np.testing.assert_allclose(fast[i], ref, atol=1e-12)
            if c.shape is not None:
                sd, qx, qy = c.shape.query(*p)
                np.testing.assert_allclose((qx, qy), ref, atol=1e-12)
                np.testing.assert_allclose(sd, c.shape.signed_distance(p), atol=1e-12)


@pytest.mark.parametrize("scenario", ["office", "cluttered", 3, 17])
def test_one_target_point_is_its_row_of_all_target_points_exactly(scenario):
    """The step computes only its target's point; it must be the very number the candidates'
    row gives, from everywhere: open floor, inside footprints (the nearest-face branch) and on
    surfaces (the branch for a zero distance)."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else random_scenario(seed=scenario)
    sm = SemanticMap(sc)
    rng = np.random.default_rng(7)
    xmin, ymin, xmax, ymax = sc.bounds
    pts = list(rng.uniform((xmin - 1.0, ymin - 1.0), (xmax + 1.0, ymax + 1.0), size=(400, 2)))
    for c in sm.components:
        if c.shape is not None:
            centre = np.asarray(c.shape.center)
            pts += [centre, *(centre + rng.normal(0.0, 0.05, size=(20, 2)))]
            pts += list(c.shape.nearest_point(rng.uniform((xmin, ymin), (xmax, ymax), size=(20, 2))))
    on_surface = inside = 0
    for p in pts:
        rows = sm.target_points_map(p)
        for k, c in enumerate(sm.components):
            got = sm.target_point_xy(k, float(p[0]), float(p[1]))
            assert type(got[0]) is float and got == tuple(rows[k].tolist()), (scenario, c.id, p)
            if c.shape is not None:
                sd = float(c.shape.signed_distance(p))
                on_surface += abs(sd) < 1e-9
                inside += sd < -1e-9
    assert on_surface > 20 and inside > 20  # both branches were taken


def test_task_state_fields_are_the_ones_update_task_builds():
    """update_task builds its TaskState positionally (the per-step fast path): a field added,
    removed or moved must be added, removed or moved there too."""
    from sa_gym.envs.indoor.tasks import TaskState

    assert TaskState._fields == ("task", "target", "start_side", "goal", "ref", "progress", "through_opening",
                                 "success")


def test_robot_frame_transform():
    pts = np.array([[1.0, 1.0], [0.0, 2.0]])
    out = to_robot_frame(pts, np.array([0.0, 1.0, math.pi / 2]))
    np.testing.assert_allclose(out, [[0.0, -1.0], [1.0, 0.0]], atol=1e-12)


def test_box_and_disc_geometry():
    b = Box2D((0.0, 0.0), 0.0, (1.0, 0.5))
    np.testing.assert_allclose(b.signed_distance(np.array([2.0, 0.0])), 1.0)
    np.testing.assert_allclose(b.signed_distance(np.array([0.0, 0.2])), -0.3)
    np.testing.assert_allclose(b.nearest_point(np.array([0.0, 0.2])), (0.0, 0.5))
    d = Disc2D((1.0, 1.0), 0.5)
    np.testing.assert_allclose(d.nearest_point(np.array([3.0, 1.0])), (1.5, 1.0))


def test_doorway_crossing_only_through_the_opening(office):
    door = _comp(office, "door_sw")  # at (6, 2.5) in the wall x = 6, width 1
    through = [(4.5 + 0.1 * k, 2.5, 0.0) for k in range(25)]
    assert _run("DC", door, through)[2]
    # crossing the same wall line 5 m away (through door_nw) is not crossing door_sw
    elsewhere = [(4.5 + 0.1 * k, 7.5, 0.0) for k in range(25)]
    assert not _run("DC", door, elsewhere)[2]
    # not far enough beyond
    assert not _run("DC", door, [(5.0, 2.5, 0.0), (6.3, 2.5, 0.0)])[2]


def test_object_inspection_needs_a_full_facing_circle(office):
    obj = _comp(office, "bin")  # cylinder at (1.8, 8.2), r 0.3
    c, ring = np.array([1.8, 8.2]), 0.3 + 0.8

    def circle(n, facing=True, sign=1.0):
        out = []
        for k in range(n + 1):
            a = sign * 2 * math.pi * k / 72
            p = c + ring * np.array([math.cos(a), math.sin(a)])
            out.append((p[0], p[1], a + math.pi if facing else a))
        return out

    assert _run("OI", obj, circle(72))[2]
    assert _run("OI", obj, circle(72, sign=-1.0))[2]  # counter- or clockwise
    assert not _run("OI", obj, circle(60))[2]  # 300 degrees is not enough
    assert not _run("OI", obj, circle(72, facing=False))[2]  # looking away


def test_wall_following_and_inspection(office):
    wall = _comp(office, "south_e")  # y = 0 from x = 6 to 14
    along = [(8.0 + 0.1 * k, 0.6, 0.0) for k in range(25)]
    assert _run("WF", wall, along)[2]
    assert not _run("WI", wall, along)[2]  # heading along the wall, not facing it
    facing = [(8.0 + 0.1 * k, 0.6, -math.pi / 2) for k in range(25)]
    assert _run("WI", wall, facing)[2]
    far = [(8.0 + 0.1 * k, 2.0, 0.0) for k in range(25)]
    assert not _run("WF", wall, far)[2]  # outside the band


def test_object_bypass_reaches_far_side(office):
    obj = _comp(office, "desk")  # box at (3, 2), half extents (0.6, 0.35)
    st = init_task("OB", obj, np.array([0.5, 2.0, 0.0]), P)
    goal = np.asarray(st.goal)
    assert goal[0] > 3.0 + 0.6
    path = [(0.5, 2.0, 0.0), (3.0, 3.0, 0.0), (goal[0], goal[1], 0.0)]
    assert _run("OB", obj, path)[2]
    assert not _run("OB", obj, path[:2])[2]


def test_docking_requires_position_alignment_and_rest(cluttered):
    table = _comp(cluttered, "table")  # (8.3, 6.4), yaw 0
    assert _run("RD", table, [(8.32, 6.4, math.pi)], speed=0.0)[2]  # aligned either way
    assert not _run("RD", table, [(8.32, 6.4, 0.5)], speed=0.0)[2]  # misaligned
    assert not _run("RD", table, [(8.32, 6.4, 0.0)], speed=0.2)[2]  # still moving
    assert not _run("RD", table, [(8.6, 6.4, 0.0)], speed=0.0)[2]  # not under the centre


def test_potential_increases_towards_success(cluttered):
    gap = _comp(cluttered, "gap_crates")  # centre (5.75, 2), normal along y
    poses = [(5.75, 0.8 + 0.1 * k, math.pi / 2) for k in range(25)]
    st = init_task("GC", gap, np.asarray(poses[0]), P)
    phis = []
    for pose in poses:
        st, phi, ok = update_task(st, gap, np.asarray(pose), 0.0, P)
        phis.append(phi)
    assert ok and np.all(np.diff(phis[:18]) > 0)


def test_task_codes():
    assert task_code("dc") == "DC" and task_code("wall_following") == "WF"
    with pytest.raises(ValueError, match="task='fly'"):
        task_code("fly")
