"""Excavator geometry, kinematics and model building (pure: parameters -> MjSpec -> MjModel).

The machine is a 1/14-scale 345-class hydraulic excavator with four joints: ``swing`` (cab
about the vertical axis), ``boom``, ``stick`` (arm) and ``bucket`` hinges. Dimensions are the
approximate published figures of a full-size Caterpillar 345D L (Caterpillar "345D L Hydraulic
Excavator" specification sheet, AEHQ6089; reach boom 6.9 m, R3.35 stick, 2.3 m^3 GD bucket,
bucket tip radius about 1.9 m, track length 5.36 m, gauge 2.75 m, boom foot about 2.0 m above
the ground, house swing speed 6.8 rpm) divided by 14, the scale of the paper's Wedico 345D
model. They are rounded to the millimetre and are meant as "about the proportions", not as a
certified replica:

==========================  ==========  ==========
dimension                   full size   1/14 model
==========================  ==========  ==========
boom (foot pin - tip pin)   6.9 m       0.49 m
stick (tip pin - bucket)    3.35 m      0.24 m
bucket pin - cutting edge   1.9 m       0.136 m
bucket width                1.55 m      0.11 m
boom foot height            2.0 m       0.143 m
boom foot ahead of swing    0.5 m       0.036 m
bucket capacity (heaped)    2.3 m^3     0.84 L
==========================  ==========  ==========

Joint conventions. The base (undercarriage) frame is the world frame: origin on the ground
under the swing axis, x forward, z up. The pitch hinges have axis ``(0, -1, 0)``: a positive
angle turns the link counter-clockwise in the side view, i.e. *boom up*, *stick out* and
*bucket open* are positive. At zero angles boom, stick and the bucket vector (pin -> cutting
edge) all point along +x, so the absolute angles in the arm plane are ``a1 = q_boom``,
``a2 = q_boom + q_stick`` and the **bucket angle** ``beta = q_boom + q_stick + q_bucket``.

The paper's *input* (its Fig. 3) is the end-effector joint -- here the bucket pin at the stick
tip -- in cylindrical coordinates of the base frame, ``(h, r, theta)``, plus the bucket angle;
its *observation* is the actuator positions: the swing motor angle and the lengths of the boom,
stick and bucket cylinders. Each cylinder joins a base point ``A`` fixed in the parent link to a
rod point ``B`` fixed in the child link; with both points given relative to the joint pivot in
the parent frame at zero angle, the law of cosines gives the length

    L(q) = sqrt(|A|^2 + |B|^2 - 2 |A||B| cos(angle(A) - angle(B) - q))

(:func:`cylinder_length`). The bucket cylinder of a real machine drives a four-bar linkage; we
mount it directly on the bucket (one triangle), which limits the bucket range to 160 deg (real
machines reach about 175 deg). The mount points are chosen so that every length is strictly
monotonic over its joint range and the extended/retracted ratio is 1.4-1.8, as for real
cylinders.

Hydraulics: a lever ``u`` in [-1, 1] commands the joint velocity ``vmax * u``; the command is
lagged by a first-order filter with time constant ``tau`` (MuJoCo actuator dynamics
``filterexact``) and tracked by a velocity servo with gain ``kv`` whose torque is limited by the
relief torque. The arm bodies are gravity compensated (``gravcomp``): the cylinders hold the
arm when the levers are released.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import mujoco
import numpy as np

from sa_gym.envs._params import params, real, reals, set_fields
from sa_gym.paths import asset_path

JOINT_NAMES: tuple[str, ...] = ("swing", "boom", "stick", "bucket")
ACTUATOR_NAMES: tuple[str, ...] = ("swing_motor", "boom_valve", "stick_valve", "bucket_valve")
CYLINDER_NAMES: tuple[str, ...] = ("boom_cylinder", "stick_cylinder", "bucket_cylinder")
#: upper limits of lengths (m) and joint speeds (rad/s): beyond them the float32 observation
#: bounds overflow long before the model means anything
MAX_LENGTH = 100.0
MIN_LENGTH = 1e-3  #: shorter links and scene sizes degenerate the model (a geom of zero size)
MAX_SPEED = 100.0
#: geoms of the arm that may collide (all of class ``arm_collision``)
ARM_COLLISION_GEOMS: tuple[str, ...] = ("boom_collision", "stick_collision", "bucket_collision")
#: truck geoms that collide with the arm
TRUCK_COLLISION_GEOMS: tuple[str, ...] = (
    "truck_bed_floor",
    "truck_wall_left",
    "truck_wall_right",
    "truck_wall_front",
    "truck_tailgate",
    "truck_cab",
    "truck_chassis_collision",
)


@dataclass(frozen=True)
class ExcavatorGeometry:
    """Link lengths, joint ranges and cylinder mounts (metres, radians; 1/14 scale).

    Cylinder mount points are ``(x, z)`` in the parent link's frame *relative to the joint
    pivot* (``*_base``) and in the child link's frame relative to the pivot (``*_rod``).
    """

    turntable_height: float = 0.075  #: swing bearing (upper-structure frame) above the ground
    boom_foot_x: float = 0.036  #: boom foot pin ahead of the swing axis
    boom_foot_z: float = 0.143  #: boom foot pin above the ground
    boom_length: float = 0.49
    stick_length: float = 0.24
    bucket_length: float = 0.136  #: bucket pin -> cutting edge
    bucket_width: float = 0.11
    bucket_depth: float = 0.07  #: depth of the bucket belly below the pin-edge line
    swing_range: tuple[float, float] = (-3.14159, 3.14159)
    boom_range: tuple[float, float] = (-0.75, 1.15)
    stick_range: tuple[float, float] = (-2.6, -0.45)
    bucket_range: tuple[float, float] = (-2.55, 0.25)
    boom_cylinder_base: tuple[float, float] = (0.03, -0.06)
    boom_cylinder_rod: tuple[float, float] = (0.2, -0.03)
    stick_cylinder_base: tuple[float, float] = (-0.25, 0.05)
    stick_cylinder_rod: tuple[float, float] = (-0.06, 0.02)
    bucket_cylinder_base: tuple[float, float] = (-0.21, 0.03)
    bucket_cylinder_rod: tuple[float, float] = (-0.0297, 0.0186)

    def __post_init__(self) -> None:
        checked = {}
        for f in fields(self):
            v, name = getattr(self, f.name), f"ExcavatorGeometry.{f.name}"
            if f.name.endswith("_range"):
                lo, hi = reals(name, v, 2, low=-2 * math.pi, high=2 * math.pi, fix="radians")
                if not lo < hi:
                    raise ValueError(f"{name}={v!r} must be a finite (low, high) pair with low < high")
                checked[f.name] = (lo, hi)
            elif f.name.endswith(("_base", "_rod")):
                checked[f.name] = reals(name, v, 2, low=-MAX_LENGTH, high=MAX_LENGTH,
                                        fix="a finite (x, z) pair in metres")
            else:
                checked[f.name] = real(name, v, low=MIN_LENGTH, high=MAX_LENGTH, fix="a length in metres")
        set_fields(self, **checked)

    @property
    def joint_ranges(self) -> np.ndarray:
        """``(4, 2)`` joint ranges in :data:`JOINT_NAMES` order."""
        return np.array([self.swing_range, self.boom_range, self.stick_range, self.bucket_range])


@dataclass(frozen=True)
class HydraulicsParams:
    """Lever -> joint-velocity hydraulics, per joint in :data:`JOINT_NAMES` order.

    ``max_speed`` (rad/s) at full lever: the scaled model's swing (0.9 rad/s) is faster than the
    full-size 0.71 rad/s (6.8 rpm), as RC models are; a full-lever loading cycle takes ~13 s.
    """

    max_speed: tuple[float, ...] = (0.9, 0.6, 0.7, 1.2)
    lag: float = 0.15  #: first-order time constant of the commanded velocity (s)
    servo_gain: tuple[float, ...] = (40.0, 60.0, 40.0, 20.0)  #: kv (N m s / rad)
    relief_torque: tuple[float, ...] = (30.0, 40.0, 25.0, 12.0)  #: torque limit (N m)
    #: reflected inertia of the drives (kg m^2); keeps ``kv * timestep / inertia`` near 1, which
    #: the stiff servo and the joint-limit constraints need to be stable and tight
    armature: tuple[float, ...] = (1.0, 1.0, 0.5, 0.2)

    def __post_init__(self) -> None:
        checked = {}
        for name in ("max_speed", "servo_gain", "relief_torque", "armature"):
            v = getattr(self, name)
            try:
                checked[name] = reals(f"HydraulicsParams.{name}", v, 4, low=0.0, low_open=True,
                                      high=MAX_SPEED if name == "max_speed" else None)
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"HydraulicsParams.{name}={v!r} must be 4 positive finite numbers, one per "
                                f"joint {JOINT_NAMES} ({exc})") from None
        checked["lag"] = real("HydraulicsParams.lag", self.lag, low=0.0, low_open=True,
                              fix="a positive time constant (s)")
        set_fields(self, **checked)


@dataclass(frozen=True)
class SceneLayout:
    """Where the pile and the truck are (world = base frame, metres).

    The pile is a half ellipsoid of ``pile_radius`` and ``pile_height`` centred on the ground
    at distance ``pile_distance`` and swing angle ``pile_angle``; the truck bed centre is at
    ``truck_pos`` (on the ground), its length along ``truck_yaw``; the bed's inner floor and
    wall tops are at the heights below.
    """

    pile_distance: float = 0.5
    pile_angle: float = 0.0
    pile_radius: float = 0.26
    pile_height: float = 0.14
    truck_pos: tuple[float, float] = (0.0, 0.5)
    truck_yaw: float = 0.0
    bed_half_length: float = 0.17  #: inner half length (along the truck)
    bed_half_width: float = 0.09  #: inner half width
    bed_floor: float = 0.12
    bed_top: float = 0.21

    def __post_init__(self) -> None:
        checked = {name: real(f"SceneLayout.{name}", getattr(self, name), low=MIN_LENGTH, high=MAX_LENGTH,
                              fix="metres")
                   for name in ("pile_distance", "pile_radius", "pile_height", "bed_half_length",
                                "bed_half_width", "bed_floor", "bed_top")}
        checked["pile_angle"] = real("SceneLayout.pile_angle", self.pile_angle, fix="radians")
        checked["truck_yaw"] = real("SceneLayout.truck_yaw", self.truck_yaw, fix="radians")
        checked["truck_pos"] = reals("SceneLayout.truck_pos", self.truck_pos, 2, low=-MAX_LENGTH, high=MAX_LENGTH,
                                     fix="(x, y) in metres")
        set_fields(self, **checked)
        if self.bed_floor <= 0.02:
            raise ValueError(f"SceneLayout.bed_floor={self.bed_floor!r} must be above 0.02 m (the truck's chassis "
                             "fills the space under the bed)")
        if self.bed_top <= self.bed_floor:
            raise ValueError(
                f"SceneLayout.bed_top={self.bed_top} must be above bed_floor={self.bed_floor}"
            )

    @property
    def pile_center(self) -> tuple[float, float]:
        return (self.pile_distance * math.cos(self.pile_angle),
                self.pile_distance * math.sin(self.pile_angle))

    @property
    def truck_angle(self) -> float:
        """Swing angle of the bed centre."""
        return math.atan2(self.truck_pos[1], self.truck_pos[0])

    @property
    def truck_distance(self) -> float:
        return math.hypot(self.truck_pos[0], self.truck_pos[1])


@dataclass(frozen=True)
class ModelParams:
    """Everything :func:`build_spec` needs."""

    geometry: ExcavatorGeometry = field(default_factory=ExcavatorGeometry)
    hydraulics: HydraulicsParams = field(default_factory=HydraulicsParams)
    layout: SceneLayout = field(default_factory=SceneLayout)
    timestep: float = 0.02  #: physics step (s); the env steps ``control_dt / timestep`` times

    def __post_init__(self) -> None:
        set_fields(self, timestep=real("ModelParams.timestep", self.timestep, low=0.0, high=0.05,
                                       low_open=True, fix="seconds"))
        for name, cls in (("geometry", ExcavatorGeometry), ("hydraulics", HydraulicsParams),
                          ("layout", SceneLayout)):
            set_fields(self, **{name: params(f"ModelParams.{name}", getattr(self, name), cls)})


# --------------------------------------------------------------------------- kinematics


def cylinder_length(q: float, base: tuple[float, float], rod: tuple[float, float]) -> float:
    """Length of a cylinder between ``base`` (parent) and ``rod`` (child) at joint angle ``q``.

    Law of cosines on the triangle pivot-base-rod: ``L^2 = a^2 + b^2 - 2ab cos(phi_a - phi_b - q)``
    with ``a = |base|``, ``b = |rod|`` and ``phi`` their angles in the side view.
    """
    a = math.hypot(base[0], base[1])
    b = math.hypot(rod[0], rod[1])
    gamma = math.atan2(base[1], base[0]) - math.atan2(rod[1], rod[0]) - q
    return math.sqrt(max(a * a + b * b - 2.0 * a * b * math.cos(gamma), 0.0))


def actuator_positions(q, geom: ExcavatorGeometry) -> tuple[float, float, float, float]:
    """The paper's observation: swing motor angle and the boom, stick, bucket cylinder lengths."""
    return (
        float(q[0]),
        cylinder_length(q[1], geom.boom_cylinder_base, geom.boom_cylinder_rod),
        cylinder_length(q[2], geom.stick_cylinder_base, geom.stick_cylinder_rod),
        cylinder_length(q[3], geom.bucket_cylinder_base, geom.bucket_cylinder_rod),
    )


def actuator_bounds(geom: ExcavatorGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of :func:`actuator_positions` over the joint ranges."""
    rng = geom.joint_ranges
    lo, hi = [rng[0, 0]], [rng[0, 1]]
    for j, (b, r) in enumerate(
        [(geom.boom_cylinder_base, geom.boom_cylinder_rod),
         (geom.stick_cylinder_base, geom.stick_cylinder_rod),
         (geom.bucket_cylinder_base, geom.bucket_cylinder_rod)], start=1):
        vals = [cylinder_length(x, b, r) for x in np.linspace(rng[j, 0], rng[j, 1], 401)]
        lo.append(min(vals))
        hi.append(max(vals))
    return np.array(lo), np.array(hi)


def planar_arm(q, geom: ExcavatorGeometry) -> tuple[float, float, float, float, float]:
    """``(r_pin, h_pin, r_tip, h_tip, beta)`` in the arm plane (radius from the swing axis)."""
    a1 = q[1]
    a2 = a1 + q[2]
    beta = a2 + q[3]
    r_pin = geom.boom_foot_x + geom.boom_length * math.cos(a1) + geom.stick_length * math.cos(a2)
    h_pin = geom.boom_foot_z + geom.boom_length * math.sin(a1) + geom.stick_length * math.sin(a2)
    return (r_pin, h_pin, r_pin + geom.bucket_length * math.cos(beta),
            h_pin + geom.bucket_length * math.sin(beta), beta)


def end_effector_pose(q, geom: ExcavatorGeometry) -> tuple[float, float, float, float]:
    """The paper's input ``(h, r, theta, beta)``: bucket pin height, radius, swing angle, bucket angle.

    ``theta`` equals the swing angle because the arm plane contains the swing axis.
    """
    r_pin, h_pin, _, _, beta = planar_arm(q, geom)
    return (h_pin, r_pin, float(q[0]), beta)


def joint_angles_from_pose(h: float, r: float, theta: float, beta: float,
                           geom: ExcavatorGeometry) -> np.ndarray:
    """Inverse of :func:`end_effector_pose` (stick-below-boom branch, ``q_stick < 0``).

    Unreachable pin positions are projected onto the reachable annulus; the result is not
    clipped to the joint ranges (callers do that when they need to).
    """
    dx, dz = r - geom.boom_foot_x, h - geom.boom_foot_z
    l1, l2 = geom.boom_length, geom.stick_length
    c2 = (dx * dx + dz * dz - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q2 = -math.acos(min(1.0, max(-1.0, c2)))
    q1 = math.atan2(dz, dx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return np.array([theta, q1, q2, beta - q1 - q2])


# --------------------------------------------------------------------------- model building


def _set_xz(site, xz: tuple[float, float]) -> None:
    site.pos = [xz[0], 0.0, xz[1]]


def build_spec(params: ModelParams | None = None) -> mujoco.MjSpec:
    """A fresh :class:`mujoco.MjSpec` of ``assets/excavator/scene.xml`` set to ``params``.

    Every length, range, gain and the layout are written through the spec (no XML templating);
    the raw files hold the same numbers as the defaults (tested).
    """
    p = params if params is not None else ModelParams()
    g, hy, lay = p.geometry, p.hydraulics, p.layout
    spec = mujoco.MjSpec.from_file(str(asset_path("excavator", "scene.xml")))
    spec.option.timestep = p.timestep

    spec.body("upper").pos = [0.0, 0.0, g.turntable_height]
    spec.body("boom").pos = [g.boom_foot_x, 0.0, g.boom_foot_z - g.turntable_height]
    spec.body("stick").pos = [g.boom_length, 0.0, 0.0]
    spec.body("bucket").pos = [g.stick_length, 0.0, 0.0]
    for j, (name, rng) in enumerate(
            zip(JOINT_NAMES, (g.swing_range, g.boom_range, g.stick_range, g.bucket_range))):
        spec.joint(name).range = list(rng)
        spec.joint(name).armature = hy.armature[j]

    boom_vis = spec.geom("boom_visual")
    boom_vis.pos = [g.boom_length / 2, 0, 0]
    boom_vis.size = [g.boom_length / 2, 0.018, 0.022]
    spec.geom("boom_collision").fromto = [0, 0, 0, g.boom_length, 0, 0]
    stick_vis = spec.geom("stick_visual")
    rear = 0.045  # rear extension of the stick carrying the stick-cylinder rod
    stick_vis.pos = [(g.stick_length - rear) / 2, 0, 0]
    stick_vis.size = [(g.stick_length + rear) / 2, 0.013, 0.016]
    spec.geom("stick_collision").fromto = [0, 0, 0, g.stick_length, 0, 0]

    L, hw, d = g.bucket_length, g.bucket_width / 2, g.bucket_depth
    spec.geom("bucket_bottom").pos = [L / 2, 0, d]
    spec.geom("bucket_bottom").size = [L / 2, hw, 0.004]
    spec.geom("bucket_back").pos = [0.004, 0, d / 2]
    spec.geom("bucket_back").size = [0.004, hw, d / 2]
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        gg = spec.geom(f"bucket_side_{side}")
        gg.pos = [L / 2, sgn * (hw - 0.002), d / 2]
        gg.size = [L / 2, 0.002, d / 2]
    spec.geom("bucket_collision").pos = [L / 2, 0, d / 2]
    spec.geom("bucket_collision").size = [L / 2, hw, d / 2]
    spec.site("bucket_tip").pos = [L, 0, 0]
    spec.site("bucket_center").pos = [L / 2, 0, d / 2]

    # cylinder sites: base points relative to the pivot, expressed in the parent body frame
    foot = (g.boom_foot_x, g.boom_foot_z - g.turntable_height)
    _set_xz(spec.site("boom_cylinder_base"),
            (foot[0] + g.boom_cylinder_base[0], foot[1] + g.boom_cylinder_base[1]))
    _set_xz(spec.site("boom_cylinder_rod"), g.boom_cylinder_rod)
    _set_xz(spec.site("stick_cylinder_base"),
            (g.boom_length + g.stick_cylinder_base[0], g.stick_cylinder_base[1]))
    _set_xz(spec.site("stick_cylinder_rod"), g.stick_cylinder_rod)
    _set_xz(spec.site("bucket_cylinder_base"),
            (g.stick_length + g.bucket_cylinder_base[0], g.bucket_cylinder_base[1]))
    _set_xz(spec.site("bucket_cylinder_rod"), g.bucket_cylinder_rod)

    for j, name in enumerate(ACTUATOR_NAMES):
        act = spec.actuator(name)
        act.dynprm[0] = hy.lag
        act.gainprm[0] = hy.servo_gain[j] * hy.max_speed[j]
        act.biasprm[0:3] = [0.0, 0.0, -hy.servo_gain[j]]
        act.forcerange = [-hy.relief_torque[j], hy.relief_torque[j]]

    px, py = lay.pile_center
    pile = spec.geom("pile")
    pile.pos = [px, py, 0.0]
    pile.size = [lay.pile_radius, lay.pile_radius, lay.pile_height]
    truck = spec.body("truck")
    truck.pos = [lay.truck_pos[0], lay.truck_pos[1], 0.0]
    truck.quat = [math.cos(lay.truck_yaw / 2), 0.0, 0.0, math.sin(lay.truck_yaw / 2)]
    hl, hw, fl, top = lay.bed_half_length, lay.bed_half_width, lay.bed_floor, lay.bed_top
    wall_h, wall_z = (top - fl) / 2, (top + fl) / 2
    t = 0.01  # wall half thickness (thick enough for the soft contacts at timestep 0.02)
    spec.geom("truck_bed_floor").pos = [0, 0, fl - 0.01]
    spec.geom("truck_bed_floor").size = [hl + 2 * t, hw + 2 * t, 0.01]
    for name, y in (("truck_wall_left", hw + t), ("truck_wall_right", -hw - t)):
        spec.geom(name).pos = [0, y, wall_z]
        spec.geom(name).size = [hl + 2 * t, t, wall_h]
    for name, x in (("truck_wall_front", -hl - t), ("truck_tailgate", hl + t)):
        spec.geom(name).pos = [x, 0, wall_z]
        spec.geom(name).size = [t, hw, wall_h]
    spec.geom("truck_cab").pos = [-hl - 0.08, 0, 0.1]
    # solid from the ground to just under the bed floor, bed and cab (hidden, group 3)
    under = fl - 0.02
    spec.geom("truck_chassis_collision").pos = [-0.065, 0, under / 2]  # x: -(hl + 0.14)..hl + 0.01
    spec.geom("truck_chassis_collision").size = [hl + 0.075, hw + 2 * t, under / 2]
    spec.geom("truck_soil").pos = [0, 0, fl + 0.001]
    spec.geom("truck_soil").size = [hl, hw - 0.005, 0.001]
    spec.site("truck_bed_center").pos = [0, 0, fl]
    spec.modelname = "excavator_truck_loading"
    return spec


def build_model(params: ModelParams | None = None) -> mujoco.MjModel:
    """Compile the scene for ``params`` (pure: same parameters, same model)."""
    return build_spec(params).compile()
