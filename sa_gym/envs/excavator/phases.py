"""Ground-truth phases of a truck-loading cycle and their key poses (pure; hidden from learners).

A cycle is the sequence :data:`PHASES` = dig, lift, swing_to_truck, dump, swing_back, lower.
Each phase ends in one of the six key poses :data:`KEY_POSE_NAMES` (the paper's six
"transition poses" of an ideal cycle, its Sec. 4): phase ``i`` heads for key pose ``i``

==================  ============  ==========================================================
phase               key pose      the pose
==================  ============  ==========================================================
``dig``             dig_end       edge in the pile on its near side, bucket curled
``lift``            lifted        over the pile's direction, raised to carry height
``swing_to_truck``  over_truck    over the bed centre at carry height, bucket curled
``dump``            dumped        same place, bucket open
``swing_back``      above_pile    above the dig start, bucket open for digging
``lower``           dig_start     edge entering the pile on its far side
==================  ============  ==========================================================

Carry height puts the bucket pin ``bucket_length + carry_clearance`` above the bed's walls.
Poses are task-space ``(h, r, theta, beta)`` (the paper's input, see
:func:`sa_gym.envs.excavator.model.end_effector_pose`) and joint space (by the closed-form IK).
The dig poses follow the current pile height, so they are recomputed after every cycle.

Transitions (:func:`next_phase`, at most one per step; "reached" = every joint within
``pose_tolerance`` of the phase's key pose; "loaded" = fill >= ``loaded_fill``; "empty" = fill
< ``empty_fill``; swing offsets are measured from the pile direction, positive toward the truck):

- lower -> dig: the edge is in the soil.
- dig -> lift: the edge left the soil (or dig_end is reached) loaded; -> lower if not loaded.
- lift -> swing_to_truck: swung >= ``swing_tolerance`` toward the truck, or lifted reached;
  -> lower if the bucket became empty (spilled).
- swing_to_truck -> dump: pouring into the bed, or over_truck reached; -> swing_back if the
  bucket became empty elsewhere (spilled).
- dump -> swing_back: the bucket is empty. **This completes a cycle.**
- swing_back -> lower: within ``swing_tolerance`` of the pile direction or above_pile reached;
  -> dig if the edge is in the soil.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from sa_gym.envs._params import real, set_fields
from sa_gym.envs.excavator.model import ExcavatorGeometry, SceneLayout, joint_angles_from_pose

PHASES: tuple[str, ...] = ("dig", "lift", "swing_to_truck", "dump", "swing_back", "lower")
KEY_POSE_NAMES: tuple[str, ...] = (
    "dig_end", "lifted", "over_truck", "dumped", "above_pile", "dig_start",
)
DIG, LIFT, SWING_TO_TRUCK, DUMP, SWING_BACK, LOWER = range(6)


@dataclass(frozen=True)
class PhaseParams:
    """Thresholds of the phase machine and the shape of the key poses (SI units)."""

    loaded_fill: float = 0.25
    empty_fill: float = 0.05
    swing_tolerance: float = 0.17  #: rad (about 10 deg)
    pose_tolerance: float = 0.06  #: rad, per joint
    carry_clearance: float = 0.045  #: m between the lowest edge position and the bed walls
    dig_entry: float = 0.5  #: dig start at pile centre + dig_entry * R (far side)
    dig_exit: float = 0.35  #: dig end at pile centre - dig_exit * R (near side)
    dig_entry_depth: float = 0.035  #: m below the surface at dig start
    dig_exit_depth: float = 0.045  #: m below the surface at dig end
    #: m, lowest edge height of the dig poses: the curled bucket's belly reaches ~0.06 m below
    #: its edge, so this keeps the bucket off the ground
    min_edge_height: float = 0.085
    dig_bucket_angle: float = -math.pi / 2 - 0.3  #: bucket angle at dig start (edge down)
    curled_bucket_angle: float = -math.pi + 0.25  #: at dig end (mouth up)
    carry_bucket_angle: float = -math.pi + 0.2
    dump_bucket_angle: float = -math.pi / 2 + 0.6  #: open, mouth facing down-back
    above_pile_rise: float = 0.1  #: m, above_pile pin above the dig_start pin
    above_pile_back: float = 0.03  #: m, above_pile pin closer to the cab than at dig_start

    def __post_init__(self) -> None:
        set_fields(self, **{f.name: real(f"PhaseParams.{f.name}", getattr(self, f.name), low=-100.0, high=100.0,
                                         fix="metres, radians or fill fractions")
                            for f in fields(self)})
        if not (0.0 < self.empty_fill < self.loaded_fill <= 1.0):
            raise ValueError(
                f"PhaseParams: need 0 < empty_fill ({self.empty_fill}) < loaded_fill "
                f"({self.loaded_fill}) <= 1"
            )
        for name in ("swing_tolerance", "pose_tolerance", "carry_clearance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PhaseParams.{name}={v!r} must be positive and finite")


def wrap_angle(a: float) -> float:
    """Wrap to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def key_poses_task(
    geom: ExcavatorGeometry, layout: SceneLayout, pile_height: float, params: PhaseParams
) -> np.ndarray:
    """``(6, 4)`` key poses ``(h, r, theta, beta)`` in :data:`KEY_POSE_NAMES` order."""
    L = geom.bucket_length
    R, dp, th_p = layout.pile_radius, layout.pile_distance, layout.pile_angle
    th_t, dt = layout.truck_angle, layout.truck_distance

    def surface(off: float) -> float:
        return pile_height * math.sqrt(max(0.0, 1.0 - off * off))

    def pin_from_edge(r_edge: float, z_edge: float, beta: float) -> tuple[float, float]:
        return (z_edge - L * math.sin(beta), r_edge - L * math.cos(beta))

    b_dig, b_curl = params.dig_bucket_angle, params.curled_bucket_angle
    z_min = params.min_edge_height
    h_s, r_s = pin_from_edge(dp + params.dig_entry * R,
                             max(surface(params.dig_entry) - params.dig_entry_depth, z_min), b_dig)
    h_e, r_e = pin_from_edge(dp - params.dig_exit * R,
                             max(surface(params.dig_exit) - params.dig_exit_depth, z_min), b_curl)
    h_c = layout.bed_top + L + params.carry_clearance
    h_a, r_a = h_s + params.above_pile_rise, r_s - params.above_pile_back
    return np.array([
        (h_e, r_e, th_p, b_curl),
        (h_c, dt, th_p, params.carry_bucket_angle),
        (h_c, dt, th_t, params.carry_bucket_angle),
        (h_c, dt, th_t, params.dump_bucket_angle),
        (h_a, r_a, th_p, b_dig),
        (h_s, r_s, th_p, b_dig),
    ])


def key_poses_joint(geom: ExcavatorGeometry, poses_task: np.ndarray) -> np.ndarray:
    """Joint-space key poses (closed-form IK), clipped to the joint ranges."""
    rng = geom.joint_ranges
    q = np.array([joint_angles_from_pose(*row, geom) for row in poses_task])
    return np.clip(q, rng[:, 0], rng[:, 1])


def pose_reached(q, target, tol: float) -> bool:
    """Every joint within ``tol`` of ``target``."""
    return (abs(q[0] - target[0]) <= tol and abs(q[1] - target[1]) <= tol
            and abs(q[2] - target[2]) <= tol and abs(q[3] - target[3]) <= tol)


def next_phase(
    phase: int,
    *,
    in_soil: bool,
    fill: float,
    swing_offset: float,
    pouring_to_truck: bool,
    reached: bool,
    params: PhaseParams,
) -> int:
    """The phase after one step (see the module docstring for the rules).

    ``swing_offset``: swing angle minus the pile direction, wrapped, positive toward the truck.
    """
    loaded = fill >= params.loaded_fill
    empty = fill < params.empty_fill
    if phase == LOWER:
        return DIG if in_soil else LOWER
    if phase == DIG:
        if not in_soil or reached:
            return LIFT if loaded else (DIG if in_soil else LOWER)
        return DIG
    if phase == LIFT:
        if empty:
            return LOWER
        return SWING_TO_TRUCK if (swing_offset >= params.swing_tolerance or reached) else LIFT
    if phase == SWING_TO_TRUCK:
        if pouring_to_truck or reached:
            return DUMP
        return SWING_BACK if empty else SWING_TO_TRUCK
    if phase == DUMP:
        return SWING_BACK if empty else DUMP
    if phase == SWING_BACK:
        if in_soil:
            return DIG
        return LOWER if (abs(swing_offset) < params.swing_tolerance or reached) else SWING_BACK
    raise ValueError(f"phase={phase!r} is not an index into PHASES (0..5)")
