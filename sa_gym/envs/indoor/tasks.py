"""The seven contextual task types of Gao et al. 2016: success tests and reward potentials.

Pure functions of (task state, target component, robot pose): :func:`init_task` at reset,
:func:`update_task` every control step. Each task returns a progress *potential* phi (metres;
the environment rewards its increase) and a success flag.

=====  ==================  =======================================================================
code   task                success (defaults of :class:`TaskParams`)
=====  ==================  =======================================================================
DC     Doorway Crossing    the robot centre crossed the doorway's line *through the opening* and
                           is ``cross_margin`` (0.5 m) beyond it
OI     Object Inspection   circled the object by ``inspect_angle`` (360 deg, either direction)
                           while within ``inspect_band`` of its surface and facing it
                           (heading within ``facing_tolerance`` of the nearest surface point)
WF     Wall Following      travelled ``follow_distance`` (2 m) along the wall within
                           ``follow_band`` of its surface
OB     Object Bypass       reached the far side of the object: within ``bypass_radius`` of the
                           point beyond it, opposite the start
WI     Wall Inspection     as WF, while facing the wall
RD     Robot Docking       at rest under the table: centre within ``dock_position_tol``, heading
                           aligned with the table's long axis (either way) within
                           ``dock_yaw_tol``, speed below ``dock_speed_tol``
GC     Gap Crossing        as DC, through the gap between two objects
=====  ==================  =======================================================================

Distances to an object or wall are those of the robot *centre* to the surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sa_gym.envs._params import real, reals, set_fields
from sa_gym.envs.indoor.semantics import Component

TASK_NAMES: dict[str, str] = {
    "DC": "doorway_crossing",
    "OI": "object_inspection",
    "WF": "wall_following",
    "OB": "object_bypass",
    "WI": "wall_inspection",
    "RD": "robot_docking",
    "GC": "gap_crossing",
}
#: the component type each task acts on
TASK_TARGET_TYPE: dict[str, str] = {
    "DC": "doorway",
    "OI": "object",
    "WF": "wall",
    "OB": "object",
    "WI": "wall",
    "RD": "docking",
    "GC": "gap",
}
TASK_CODES: tuple[str, ...] = tuple(TASK_NAMES)


def task_code(task: str) -> str:
    """Normalise ``"DC"``, ``"dc"`` or ``"doorway_crossing"`` to the two-letter code."""
    t = str(task).strip()
    if t.upper() in TASK_NAMES:
        return t.upper()
    for code, name in TASK_NAMES.items():
        if t.lower() in (name, name.replace("_", " "), name.replace("_", "")):
            return code
    raise ValueError(
        f"task={task!r} is not a task type; use one of {list(TASK_NAMES)} "
        f"or their names {list(TASK_NAMES.values())}"
    )


@dataclass(frozen=True)
class TaskParams:
    """Thresholds of the success tests (metres, radians, m/s)."""

    cross_margin: float = 0.5
    inspect_band: tuple[float, float] = (0.45, 1.3)
    inspect_angle: float = 2.0 * math.pi
    facing_tolerance: float = math.pi / 4.0
    follow_band: tuple[float, float] = (0.35, 1.1)
    follow_distance: float = 2.0
    bypass_clearance: float = 0.8
    bypass_radius: float = 0.5
    dock_position_tol: float = 0.1
    dock_yaw_tol: float = 0.15
    dock_speed_tol: float = 0.05

    def __post_init__(self) -> None:
        pos = {"low": 0.0, "low_open": True, "high": 100.0}  # metres, radians (inspect_angle), m/s
        checked = {n: real(f"TaskParams.{n}", getattr(self, n), **pos)
                   for n in ("cross_margin", "inspect_angle", "follow_distance", "bypass_clearance",
                             "bypass_radius", "dock_position_tol", "dock_speed_tol")}
        checked["facing_tolerance"] = real("TaskParams.facing_tolerance", self.facing_tolerance, low=0.0,
                                           high=math.pi, low_open=True, fix="radians")
        checked["dock_yaw_tol"] = real("TaskParams.dock_yaw_tol", self.dock_yaw_tol, low=0.0,
                                       high=math.pi / 2, low_open=True, fix="radians (heading mod pi)")
        for n in ("inspect_band", "follow_band"):
            band = reals(f"TaskParams.{n}", getattr(self, n), 2, low=0.0, high=100.0, fix="metres")
            if not band[0] < band[1]:
                raise ValueError(f"TaskParams.{n}={getattr(self, n)!r} must be (near, far) distances "
                                 "from the surface with near < far")
            checked[n] = band
        set_fields(self, **checked)


class TaskState(NamedTuple):
    """What a task remembers between steps (immutable; :func:`update_task` returns a new one)."""

    task: str
    target: str
    start_side: float = 0.0  # DC/GC: sign of the start position along the crossing normal
    goal: tuple[float, float] = (0.0, 0.0)  # DC/GC/OB: the point beyond the target
    ref: float = 0.0  # OI: last polar angle about the object; WF/WI: last position along the wall
    progress: float = 0.0  # OI: signed angle circled in band; WF/WI: signed distance travelled
    through_opening: bool = False  # DC/GC: the last side change happened inside the opening
    success: bool = False


def _object_center(comp: Component) -> np.ndarray:
    return np.asarray(comp.shape.center, dtype=float)


def init_task(task: str, comp: Component, pose: np.ndarray, params: TaskParams) -> TaskState:
    """The state of ``task`` on ``comp`` for a robot starting at ``pose = (x, y, yaw)``."""
    p = np.asarray(pose[:2], dtype=float)
    st = TaskState(task=task, target=comp.id)
    if task in ("DC", "GC"):
        c, n = np.asarray(comp.point), np.asarray(comp.normal)
        side = 1.0 if float(n @ (p - c)) >= 0.0 else -1.0
        goal = c - side * n * (params.cross_margin + 0.3)
        return st._replace(start_side=side, goal=tuple(goal.tolist()))
    if task == "OI":
        d = p - _object_center(comp)
        return st._replace(ref=math.atan2(d[1], d[0]))
    if task in ("WF", "WI"):
        return st._replace(ref=float(np.asarray(comp.axis) @ (p - np.asarray(comp.shape.center))))
    if task == "OB":
        c = _object_center(comp)
        u = c - p
        u = u / max(np.linalg.norm(u), 1e-9)
        goal = c + u * (comp.shape.radius + params.bypass_clearance)
        return st._replace(goal=tuple(goal.tolist()))
    return st


def _angle_diff(a: float, b: float) -> float:
    """a - b wrapped to [-pi, pi)."""
    return (a - b + math.pi) % (2.0 * math.pi) - math.pi


def _facing(qx: float, qy: float, pose, tol: float) -> bool:
    """Is the heading within ``tol`` of the direction to the point (qx, qy)?"""
    return abs(_angle_diff(math.atan2(qy - pose[1], qx - pose[0]), pose[2])) <= tol


def _band_violation(dist: float, band: tuple[float, float]) -> float:
    return max(0.0, band[0] - dist) + max(0.0, dist - band[1])


def update_task(
    state: TaskState, comp: Component, pose: np.ndarray, speed: float, params: TaskParams
) -> tuple[TaskState, float, bool]:
    """Advance ``state`` to the robot's new ``pose``; return (state, potential phi, success).

    ``speed`` is the robot's planar speed (m/s), used by docking's at-rest test. ``phi`` is in
    metres and increases as the task advances; success is sticky.
    """
    x, y = float(pose[0]), float(pose[1])
    task = state.task
    if task in ("DC", "GC"):
        dx, dy = x - comp.point[0], y - comp.point[1]
        s = comp.normal[0] * dx + comp.normal[1] * dy
        side = 1.0 if s >= 0.0 else -1.0
        through = state.through_opening
        prev_side = state.ref if state.ref != 0.0 else state.start_side
        if side != prev_side:  # changed sides this step: inside the opening?
            lateral = comp.axis[0] * dx + comp.axis[1] * dy
            through = side != state.start_side and abs(lateral) <= comp.width / 2.0
        success = state.success or (through and side != state.start_side and abs(s) >= params.cross_margin)
        phi = -math.hypot(x - state.goal[0], y - state.goal[1])
        # the positional constructor (NamedTuple._replace costs twice as much, every step)
        return (TaskState(task, state.target, state.start_side, state.goal, side, state.progress, through, success),
                phi, success)
    if task == "OI":
        cx, cy = comp.shape.center
        ang = math.atan2(y - cy, x - cx)
        dist, qx, qy = comp.shape.query(x, y)
        engaged = _band_violation(dist, params.inspect_band) == 0.0 and _facing(qx, qy, pose, params.facing_tolerance)
        progress = state.progress + (_angle_diff(ang, state.ref) if engaged else 0.0)
        success = state.success or abs(progress) >= params.inspect_angle - 1e-9
        ring = comp.shape.radius + sum(params.inspect_band) / 2.0
        phi = -_band_violation(dist, params.inspect_band) + ring * abs(progress)
        return (TaskState(task, state.target, state.start_side, state.goal, ang, progress, state.through_opening,
                          success), phi, success)
    if task in ("WF", "WI"):
        s = comp.axis[0] * (x - comp.shape.center[0]) + comp.axis[1] * (y - comp.shape.center[1])
        dist, qx, qy = comp.shape.query(x, y)
        engaged = _band_violation(dist, params.follow_band) == 0.0 and abs(s) <= comp.length / 2.0
        if task == "WI":
            engaged = engaged and _facing(qx, qy, pose, params.facing_tolerance)
        progress = state.progress + ((s - state.ref) if engaged else 0.0)
        success = state.success or abs(progress) >= params.follow_distance - 1e-9
        phi = -_band_violation(dist, params.follow_band) + abs(progress)
        return (TaskState(task, state.target, state.start_side, state.goal, s, progress, state.through_opening,
                          success), phi, success)
    if task == "OB":
        dist = math.hypot(x - state.goal[0], y - state.goal[1])
        success = state.success or dist <= params.bypass_radius
        return (state if success == state.success else state._replace(success=success)), -dist, success
    if task == "RD":
        err = math.hypot(x - comp.point[0], y - comp.point[1])
        yaw_err = abs(_angle_diff(2.0 * float(pose[2]), 2.0 * comp.yaw)) / 2.0  # heading mod pi
        success = state.success or (
            err <= params.dock_position_tol and yaw_err <= params.dock_yaw_tol and speed <= params.dock_speed_tol
        )
        return (state if success == state.success else state._replace(success=success)), -err - 0.3 * yaw_err, success
    raise ValueError(f"unknown task code {task!r}")
