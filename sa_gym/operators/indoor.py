"""Scripted operators for the seven indoor task types (Gao et al. 2016, section 4).

The paper's demonstrator "always operated [the robot] to firstly align with the target, then
approach it". Every operator here does the same: it turns in place to face the target (or the
approach point), then translates, then performs the task's characteristic motion:

=====  ==============================================================================
task   plan (legs, in order; :attr:`IndoorOperator.phase` names the current one)
=====  ==============================================================================
DC/GC  ``align`` to the pre-crossing point (``pre_crossing_distance`` before the opening on
       its normal), ``approach`` it, ``align`` with the crossing direction, ``cross`` along
       the normal (holonomic lateral correction onto the centre line) to
       ``crossing_overshoot`` beyond it
OI     ``align`` with the nearest surface point, ``approach`` to ``inspect_distance`` from
       the surface, ``inspect``: circle the object along its iso-distance contour, strafing
       sideways while facing it, clockwise or counter-clockwise (chosen per episode)
WF     ``align`` with the wall, ``approach`` to ``wall_distance``, ``align`` with the wall
       direction, ``follow`` it facing the travel direction, the wall on the left or right
WI     ``align``, ``approach``, ``inspect``: strafe along the wall to the left or right while
       facing it
OB     ``align`` with the object, ``approach`` to ``bypass_distance``, ``align`` with the
       contour's tangent, ``bypass``: drive around it (object on the left or right) facing
       the travel direction until beyond it
RD     ``align`` with the nearer pre-docking point (``pre_dock_distance`` from the table
       centre on its long axis), ``approach`` it, ``align`` with the axis, ``dock``: drive in
       with lateral correction, slow down and stop at the centre
=====  ==============================================================================

Per-episode choices (drawn from the episode's seed, see :mod:`sa_gym.operators.base`) are in
:attr:`IndoorOperator.variant`: ``"cw"``/``"ccw"`` (OI), ``"left"``/``"right"`` (WF, WI, OB:
which side of the robot the target stays on -- for WI the direction of the sideways motion),
or ``"default"``. WF and WI pick the other direction when the map shows the chosen one has
less than ``follow_distance`` of free wall.

What an operator may use: the observation (laser, velocity, the SLAM pose), ``info["intent"]``
and ``info["candidates"]``, and static map knowledge (:class:`IndoorMapKnowledge`: component
geometry, speed limits, task thresholds) copied once from the environment's semantic map at
construction -- the paper's demonstrator had the SLAM map. Never the simulator state.

Obstacle avoidance: a laser *braking filter* (a repulsive term acting on the velocity) --
the command's component towards each close beam direction ``d_k`` is limited to
``brake_gain * (clearance_k - stop_clearance)``, so motion along walls is untouched, motion
towards obstacles slows to a stop, and below ``stop_clearance`` the robot is pushed away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Callable

import numpy as np

from sa_gym.envs.indoor.geometry import Disc2D, clearance
from sa_gym.envs.indoor.semantics import Component
from sa_gym.envs.indoor.tasks import TASK_CODES, TaskParams
from sa_gym.operators.base import ScriptedOperator
from sa_gym.operators.profile import HumanProfile

TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 1e-9 else np.zeros(2)


def _rot90(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


# ----------------------------------------------------------------------------------------
# static knowledge and gains
@dataclass(frozen=True)
class IndoorMapKnowledge:
    """What the human knows before driving: the map and the robot's limits (static data only).

    Build it with :meth:`from_env` (reads ``env.unwrapped.semantic_map`` and configuration
    once) or directly from components.
    """

    components: dict[str, Component]
    #: (owner component id, footprint) of every mapped surface (objects and walls)
    obstacles: tuple[tuple[str, Any], ...]
    beam_angles: np.ndarray
    max_linear_speed: float = 0.5
    max_angular_speed: float = 1.0
    dt: float = 0.1
    task_params: TaskParams = field(default_factory=TaskParams)

    @classmethod
    def from_env(cls, env) -> "IndoorMapKnowledge":
        u = getattr(env, "unwrapped", env)
        comps = {c.id: c for c in u.semantic_map.components}
        obstacles = tuple((c.id, c.shape) for c in u.semantic_map.components if c.shape is not None)
        return cls(components=comps, obstacles=obstacles, beam_angles=np.asarray(u.beam_angles, dtype=float).copy(),
                   max_linear_speed=float(u.max_linear_speed), max_angular_speed=float(u.max_angular_speed),
                   dt=float(u.dt), task_params=u.task_params)

    def component(self, cid: str) -> Component:
        try:
            return self.components[cid]
        except KeyError:
            raise ValueError(f"info['intent']['target']={cid!r} is not a component of the operator's map "
                             f"(known: {sorted(self.components)}); build the operator from the same scenario") from None

    def shapes_except(self, cid: str) -> list:
        return [s for owner, s in self.obstacles if owner != cid]


@dataclass(frozen=True)
class IndoorGains:
    """Controller constants of the scripted indoor operators (SI units)."""

    #: yaw-rate command per radian of heading error (1/s)
    heading_gain: float = 2.0
    #: turn in place until the heading error is below this (rad), then translate
    align_tolerance: float = 0.1
    #: while translating, stop and turn again when the heading error exceeds this (rad)
    realign_tolerance: float = 0.6
    #: speed per metre of distance to a stopping point (1/s)
    position_gain: float = 1.2
    #: a waypoint is reached within this distance (m)
    waypoint_tolerance: float = 0.05
    #: lateral correction onto a line (crossing, docking, wall runs) per metre (1/s)
    lateral_gain: float = 2.0
    #: radial correction onto a contour per metre (1/s)
    contour_gain: float = 1.5
    #: object inspection: distance from the object's surface (m; band 0.45-1.3)
    inspect_distance: float = 0.85
    #: object bypass: distance from the object's surface while going around (m)
    bypass_distance: float = 0.75
    #: wall following / inspection: distance from the wall's surface (m; band 0.35-1.1)
    wall_distance: float = 0.7
    #: wall runs plan this much more free wall than ``follow_distance`` (m)
    wall_end_margin: float = 0.15
    #: doorway / gap: the pre-crossing point's distance from the opening (m)
    pre_crossing_distance: float = 0.6
    #: doorway / gap: the goal's distance beyond the opening (m)
    crossing_overshoot: float = 0.9
    #: doorway / gap: fraction of the preferred speed while crossing
    crossing_speed: float = 0.8
    #: docking: the pre-docking point's distance from the table centre on its axis (m)
    pre_dock_distance: float = 1.0
    #: docking: stop within this distance of the centre (m)
    dock_tolerance: float = 0.03
    #: docking: fraction of the preferred speed while driving in
    dock_speed: float = 0.6
    #: laser braking filter: allowed speed towards an obstacle per metre of clearance (1/s)
    brake_gain: float = 1.2
    #: the filter considers beams with less clearance than this (m)
    brake_horizon: float = 0.45
    #: below this clearance the filter pushes away (m)
    stop_clearance: float = 0.04
    #: robot footprint radius (m), to turn laser ranges into clearances
    robot_radius: float = 0.25

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"IndoorGains {f.name}={v!r} must be a positive finite number")
        if self.realign_tolerance <= self.align_tolerance:
            raise ValueError(f"IndoorGains realign_tolerance={self.realign_tolerance!r} must exceed "
                             f"align_tolerance={self.align_tolerance!r} (hysteresis)")


@dataclass
class _Ctx:
    """One step's view: pose from the observation, intent from ``info``."""

    p: np.ndarray
    yaw: float
    laser: np.ndarray
    velocity: np.ndarray
    intent: dict


class _Drive:
    """Limits shared by the legs: preferred speeds (m/s, rad/s) and the gains."""

    def __init__(self, gains: IndoorGains, speed: float, turn: float):
        self.g, self.speed, self.turn = gains, speed, turn

    def omega(self, err: float) -> float:
        return float(np.clip(self.g.heading_gain * err, -self.turn, self.turn))


# ----------------------------------------------------------------------------------------
# legs: command(ctx) -> (velocity in the map frame (m/s), yaw rate (rad/s)); done(ctx)
HeadingFn = Callable[[_Ctx], float]


class _FacePoint:
    """Heading towards a fixed map point."""

    def __init__(self, q):
        self.q = np.asarray(q, dtype=float)

    def __call__(self, c: _Ctx) -> float:
        return math.atan2(self.q[1] - c.p[1], self.q[0] - c.p[0])


class _Const:
    """A fixed heading."""

    def __init__(self, h: float):
        self.h = float(h)

    def __call__(self, c: _Ctx) -> float:
        return self.h


class _FaceNearest:
    """Heading towards the nearest surface point of a component."""

    def __init__(self, comp: Component):
        self.shape = comp.shape

    def __call__(self, c: _Ctx) -> float:
        _, qx, qy = self.shape.query(float(c.p[0]), float(c.p[1]))
        return math.atan2(qy - c.p[1], qx - c.p[0])


class _Tangent:
    """Heading along the iso-distance contour of a shape (``direction`` +1 = counter-clockwise)."""

    def __init__(self, shape, direction: int):
        self.shape, self.dir = shape, direction

    def __call__(self, c: _Ctx) -> float:
        _, qx, qy = self.shape.query(float(c.p[0]), float(c.p[1]))
        t = self.dir * _rot90(_unit(c.p - np.array([qx, qy])))
        return math.atan2(t[1], t[0])


class _Leg:
    name = "leg"

    def command(self, c: _Ctx) -> tuple[np.ndarray, float]:
        raise NotImplementedError

    def done(self, c: _Ctx) -> bool:
        return False


class _Turn(_Leg):
    """Turn in place until the heading is within ``align_tolerance`` of ``heading(ctx)``."""

    name = "align"

    def __init__(self, drive: _Drive, heading: HeadingFn, skip_within: np.ndarray | None = None):
        self.d, self.heading, self.skip_point = drive, heading, skip_within

    def command(self, c):
        return np.zeros(2), self.d.omega(_wrap(self.heading(c) - c.yaw))

    def done(self, c):
        if self.skip_point is not None and np.hypot(*(self.skip_point - c.p)) < 0.3:
            return True  # the point to face is too close to define a direction
        return abs(_wrap(self.heading(c) - c.yaw)) < self.d.g.align_tolerance


class _GoTo(_Leg):
    """Translate to ``point`` facing the travel direction; turn again if far off."""

    name = "approach"

    def __init__(self, drive: _Drive, point, tolerance: float | None = None):
        self.d, self.point = drive, np.asarray(point, dtype=float)
        self.tol = drive.g.waypoint_tolerance if tolerance is None else tolerance
        self.turning = False
        self.hold: float | None = None

    def command(self, c):
        g = self.d.g
        e = self.point - c.p
        dist = float(np.hypot(e[0], e[1]))
        if dist > 0.25:
            h = math.atan2(e[1], e[0])
        else:  # close: keep the heading, finish holonomically
            self.hold = c.yaw if self.hold is None else self.hold
            h = self.hold
        err = _wrap(h - c.yaw)
        self.turning = abs(err) > (g.align_tolerance if self.turning else g.realign_tolerance)
        if self.turning:
            return np.zeros(2), self.d.omega(err)
        v = min(self.d.speed, g.position_gain * dist)
        return v * _unit(e), self.d.omega(err)

    def done(self, c):
        return float(np.hypot(*(self.point - c.p))) < self.tol


class _Approach(_Leg):
    """Drive towards the nearest surface point of ``shape`` facing it, to ``distance``."""

    name = "approach"

    def __init__(self, drive: _Drive, shape, distance: float):
        self.d, self.shape, self.dist = drive, shape, distance
        self.turning = False

    def command(self, c):
        g = self.d.g
        sd, qx, qy = self.shape.query(float(c.p[0]), float(c.p[1]))
        e = np.array([qx, qy]) - c.p
        err = _wrap(math.atan2(e[1], e[0]) - c.yaw)
        self.turning = abs(err) > (g.align_tolerance if self.turning else g.realign_tolerance)
        if self.turning:
            return np.zeros(2), self.d.omega(err)
        v = float(np.clip(g.position_gain * (sd - self.dist), -self.d.speed, self.d.speed))
        return v * _unit(e), self.d.omega(err)

    def done(self, c):
        sd, _, _ = self.shape.query(float(c.p[0]), float(c.p[1]))
        return sd <= self.dist + 0.05


class _Contour(_Leg):
    """Follow the iso-distance contour of ``shape`` at ``distance`` (``direction`` +1 = CCW).

    ``face="object"`` strafes sideways facing the nearest surface point (inspection);
    ``face="travel"`` drives forward (bypass). Never done: the episode ends on success.
    """

    def __init__(self, drive: _Drive, shape, distance: float, direction: int, face: str, name: str):
        self.d, self.shape, self.dist, self.dir, self.face, self.name = drive, shape, distance, direction, face, name
        # curvature radius of the contour for the yaw-rate feed-forward
        r_in = shape.r if isinstance(shape, Disc2D) else min(shape.half)
        self.ff = direction * drive.speed / (distance + r_in)

    def command(self, c):
        g = self.d.g
        sd, qx, qy = self.shape.query(float(c.p[0]), float(c.p[1]))
        n = _unit(c.p - np.array([qx, qy]))  # outward normal at the robot
        t = self.dir * _rot90(n)
        v = self.d.speed * t + g.contour_gain * (self.dist - sd) * n
        nv = float(np.hypot(v[0], v[1]))
        if nv > self.d.speed:
            v *= self.d.speed / nv
        if self.face == "object":
            h = math.atan2(-n[1], -n[0])
        else:
            h = math.atan2(t[1], t[0])
        err = _wrap(h - c.yaw)
        if abs(err) > self.d.g.realign_tolerance:  # far off: turn first
            return np.zeros(2), self.d.omega(err)
        return v, float(np.clip(self.ff + g.heading_gain * err, -self.d.turn, self.d.turn))


class _Line(_Leg):
    """Drive along ``u`` on the line through ``origin`` (lateral correction), facing ``heading``,
    to the point ``goal``; ``stop=True`` slows down there and holds still (docking)."""

    def __init__(self, drive: _Drive, origin, u, goal, heading: float, speed: float, stop: bool, name: str,
                 tolerance: float = 0.03):
        self.d = drive
        self.o, self.u = np.asarray(origin, dtype=float), _unit(np.asarray(u, dtype=float))
        self.goal, self.h, self.v, self.stop, self.name, self.tol = np.asarray(goal, float), heading, speed, stop, name, tolerance
        self.lat = _rot90(self.u)
        self.holding = False

    def command(self, c):
        g = self.d.g
        rel = c.p - self.o
        lateral = float(self.lat @ rel)
        remaining = float(self.u @ (self.goal - c.p))
        err = _wrap(self.h - c.yaw)
        w = self.d.omega(err)
        if self.stop:
            dist = float(np.hypot(*(self.goal - c.p)))
            if self.holding and dist < 2.0 * self.tol or dist < self.tol:
                self.holding = True
                return np.zeros(2), w
            self.holding = False
            along = float(np.clip(g.position_gain * remaining, -self.v, self.v))
        else:
            along = self.v
        v = along * self.u - g.lateral_gain * lateral * self.lat
        return v, w


class _WallRun(_Leg):
    """Move along a wall at ``distance`` from its surface, facing the travel direction (WF) or
    the wall (WI); at the end of the free stretch ``interval`` (positions along the axis), turn
    back."""

    def __init__(self, drive: _Drive, comp: Component, side: float, direction: int, distance: float,
                 interval: tuple[float, float], face_wall: bool, name: str):
        self.d, self.comp, self.side, self.dir, self.face_wall, self.name = drive, comp, side, direction, face_wall, name
        self.center = np.asarray(comp.shape.center, dtype=float)
        self.a, self.n = np.asarray(comp.axis, dtype=float), np.asarray(comp.normal, dtype=float)
        self.offset = comp.shape.half[1] + distance
        self.lo, self.hi = interval

    def command(self, c):
        g = self.d.g
        rel = c.p - self.center
        s = float(self.a @ rel)
        if (self.dir > 0 and s >= self.hi) or (self.dir < 0 and s <= self.lo):
            self.dir = -self.dir  # end of the free stretch: come back
        off = float(self.n @ rel) * self.side
        travel = self.dir * self.a
        v = self.d.speed * travel + g.lateral_gain * (self.offset - off) * self.side * self.n
        if self.face_wall:
            h = math.atan2(-self.side * self.n[1], -self.side * self.n[0])
        else:
            h = math.atan2(travel[1], travel[0])
        err = _wrap(h - c.yaw)
        if abs(err) > g.realign_tolerance:
            return np.zeros(2), self.d.omega(err)
        return v, self.d.omega(err)


# ----------------------------------------------------------------------------------------
# plans
def _plan_crossing(op: "IndoorOperator", comp: Component, c: _Ctx) -> tuple[list[_Leg], str]:
    g, d = op.gains, op._drive
    ctr, n = np.asarray(comp.point, dtype=float), np.asarray(comp.normal, dtype=float)
    side = 1.0 if float(n @ (c.p - ctr)) >= 0.0 else -1.0
    pre = ctr + side * g.pre_crossing_distance * n
    goal = ctr - side * g.crossing_overshoot * n
    h = math.atan2(-side * n[1], -side * n[0])
    legs = [
        _Turn(d, _FacePoint(pre), skip_within=pre),
        _GoTo(d, pre),
        _Turn(d, _Const(h)),
        _Line(d, ctr, -side * n, goal, h, d.speed * g.crossing_speed, stop=False, name="cross"),
    ]
    return legs, "default"


def _plan_inspection(op: "IndoorOperator", comp: Component, c: _Ctx) -> tuple[list[_Leg], str]:
    g, d = op.gains, op._drive
    direction = 1 if op.rng.random() < 0.5 else -1
    legs = [
        _Turn(d, _FaceNearest(comp)),
        _Approach(d, comp.shape, g.inspect_distance),
        _Contour(d, comp.shape, g.inspect_distance, direction, face="object", name="inspect"),
    ]
    return legs, "ccw" if direction > 0 else "cw"


def _plan_bypass(op: "IndoorOperator", comp: Component, c: _Ctx) -> tuple[list[_Leg], str]:
    g, d = op.gains, op._drive
    direction = 1 if op.rng.random() < 0.5 else -1  # +1: counter-clockwise, the object on the left

    legs = [
        _Turn(d, _FaceNearest(comp)),
        _Approach(d, comp.shape, g.bypass_distance),
        _Turn(d, _Tangent(comp.shape, direction)),
        _Contour(d, comp.shape, g.bypass_distance, direction, face="travel", name="bypass"),
    ]
    return legs, "left" if direction > 0 else "right"


def _wall_free_interval(op: "IndoorOperator", comp: Component, side: float, s0: float,
                        offset: float) -> tuple[float, float]:
    """The free stretch ``[lo, hi]`` (positions along the wall axis) of the strip at ``offset``
    from the wall's centre line on ``side``, around ``s0``: within the wall's extent and at
    least ``robot_radius + 0.1`` from every other mapped surface."""
    center, a, n = np.asarray(comp.shape.center), np.asarray(comp.axis), np.asarray(comp.normal)
    half = comp.length / 2.0 - 0.02
    s = np.linspace(-half, half, max(2, int(math.ceil(2 * half / 0.05)) + 1))
    pts = center + s[:, None] * a + side * offset * n
    ok = clearance(op.knowledge.shapes_except(comp.id), pts) >= op.gains.robot_radius + 0.1
    if not ok.any():
        return s0, s0
    k = int(np.argmin(np.where(ok, np.abs(s - s0), np.inf)))  # nearest free sample to s0
    lo = hi = k
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(s) - 1 and ok[hi + 1]:
        hi += 1
    return float(s[lo]), float(s[hi])


def _plan_wall(op: "IndoorOperator", comp: Component, c: _Ctx, inspect: bool) -> tuple[list[_Leg], str]:
    g, d = op.gains, op._drive
    center, a, n = np.asarray(comp.shape.center), np.asarray(comp.axis), np.asarray(comp.normal)
    rel = c.p - center
    side = 1.0 if float(n @ rel) >= 0.0 else -1.0
    offset = comp.shape.half[1] + g.wall_distance
    lo, hi = _wall_free_interval(op, comp, side, float(a @ rel), offset)
    s0 = float(np.clip(a @ rel, lo, hi))
    want_left = op.rng.random() < 0.5
    # travel direction along +axis (+1) or -axis (-1) that keeps the wall on that side
    if inspect:  # facing the wall, the robot's left is +side * axis
        direction = int(side) if want_left else -int(side)
    else:  # driving along the wall, it is on the left when travelling along -side * axis
        direction = -int(side) if want_left else int(side)

    def room(dr: int) -> float:
        return hi - s0 if dr > 0 else s0 - lo

    need = op.knowledge.task_params.follow_distance + g.wall_end_margin
    if room(direction) < need and room(-direction) >= need:
        direction, want_left = -direction, not want_left
    if room(direction) < need:  # start further back so the run fits (a short wall)
        s0 = max(lo, hi - need) if direction > 0 else min(hi, lo + need)
    strip = center + s0 * a + side * offset * n
    name = "inspect" if inspect else "follow"
    legs: list[_Leg] = [_Turn(d, _FaceNearest(comp)), _GoTo(d, strip, tolerance=0.1)]
    if inspect:
        h = math.atan2(-side * n[1], -side * n[0])
    else:
        h = math.atan2(direction * a[1], direction * a[0])
    legs.append(_Turn(d, _Const(h)))
    legs.append(_WallRun(d, comp, side, direction, g.wall_distance, (lo, hi), face_wall=inspect, name=name))
    return legs, "left" if want_left else "right"


def _plan_docking(op: "IndoorOperator", comp: Component, c: _Ctx) -> tuple[list[_Leg], str]:
    g, d = op.gains, op._drive
    ctr, a = np.asarray(comp.point, dtype=float), np.asarray(comp.axis, dtype=float)
    pre = min((ctr + g.pre_dock_distance * a, ctr - g.pre_dock_distance * a),
              key=lambda q: float(np.hypot(*(q - c.p))))
    u = _unit(ctr - pre)
    h = math.atan2(u[1], u[0])
    legs = [
        _Turn(d, _FacePoint(pre), skip_within=pre),
        _GoTo(d, pre, tolerance=0.03),
        _Turn(d, _Const(h)),
        _Line(d, ctr, u, ctr, h, d.speed * g.dock_speed, stop=True, name="dock", tolerance=g.dock_tolerance),
    ]
    return legs, "default"


PLANNERS: dict[str, Callable[..., tuple[list[_Leg], str]]] = {
    "DC": _plan_crossing,
    "GC": _plan_crossing,
    "OI": _plan_inspection,
    "OB": _plan_bypass,
    "WF": lambda op, comp, c: _plan_wall(op, comp, c, inspect=False),
    "WI": lambda op, comp, c: _plan_wall(op, comp, c, inspect=True),
    "RD": _plan_docking,
}


# ----------------------------------------------------------------------------------------
class IndoorOperator(ScriptedOperator):
    """A scripted human for :class:`~sa_gym.envs.indoor.env.IndoorTeleopEnv` (every task).

    ``IndoorOperator(knowledge, profile="expert", seed=None, gains=None)``; build it with
    :meth:`from_env` or :func:`sa_gym.operators.make_operator`. It plans when the intent
    (task, target) first appears in an episode and follows the plan; ``tasks`` restricts
    which task codes it accepts (the single-task subclasses set it).
    """

    #: task codes this operator drives (``None``: all)
    tasks: tuple[str, ...] | None = None

    def __init__(self, knowledge: IndoorMapKnowledge, profile: str | HumanProfile = "expert",
                 seed: int | None = None, gains: IndoorGains | None = None):
        if not isinstance(knowledge, IndoorMapKnowledge):
            raise TypeError(f"knowledge={type(knowledge).__name__} must be an IndoorMapKnowledge; "
                            f"use {type(self).__name__}.from_env(env) to build one from an environment")
        if gains is not None and not isinstance(gains, IndoorGains):
            raise TypeError(f"gains={gains!r} must be an IndoorGains or None")
        self.knowledge = knowledge
        self.gains = gains or IndoorGains()
        super().__init__(profile, seed, dt=knowledge.dt)
        self._drive = _Drive(self.gains, self.profile.speed * knowledge.max_linear_speed,
                             self.profile.turn_speed * knowledge.max_angular_speed)
        self._start_episode()

    @classmethod
    def from_env(cls, env, profile: str | HumanProfile = "expert", seed: int | None = None,
                 gains: IndoorGains | None = None) -> "IndoorOperator":
        """An operator with the map knowledge of ``env`` (read once, static data only)."""
        return cls(IndoorMapKnowledge.from_env(env), profile=profile, seed=seed, gains=gains)

    def _start_episode(self) -> None:
        self._key: tuple[str, str] | None = None
        self._legs: list[_Leg] = []
        self._k = 0
        self.variant = "default"
        self.task: str | None = None

    # --------------------------------------------------------------------------------
    def ideal_command(self, obs: Any, info: dict) -> np.ndarray:
        c = self._context(obs, info)
        key = (str(c.intent["task"]), str(c.intent["target"]))
        if key != self._key:
            self._plan(key, c)
        while self._k < len(self._legs) - 1 and self._legs[self._k].done(c):
            self._k += 1
        leg = self._legs[self._k]
        self.phase = leg.name
        v_map, w = leg.command(c)
        return self._to_stick(v_map, w, c)

    def _plan(self, key: tuple[str, str], c: _Ctx) -> None:
        task, target = key
        if task not in PLANNERS:
            raise ValueError(f"info['intent']['task']={task!r} is not an indoor task; use one of {list(TASK_CODES)}")
        if self.tasks is not None and task not in self.tasks:
            raise ValueError(f"{type(self).__name__} drives tasks {list(self.tasks)}, but the intent's task is "
                             f"{task!r}; use IndoorOperator (every task) or make_operator(env)")
        comp = self.knowledge.component(target)
        self._legs, self.variant = PLANNERS[task](self, comp, c)
        self._k = 0
        self._key = key
        self.task = task

    def _context(self, obs: Any, info: dict) -> _Ctx:
        try:
            intent = info["intent"]
            pose = np.asarray(obs["pose"], dtype=float)
            laser = np.asarray(obs["laser"], dtype=float)
        except (KeyError, TypeError, IndexError) as exc:
            raise ValueError(f"{type(self).__name__} needs obs['pose'], obs['laser'] and info['intent'] from "
                             f"IndoorTeleopEnv (missing {exc}); pass the env's own obs and info") from None
        vel = np.asarray(obs.get("velocity", np.zeros(3)), dtype=float) if isinstance(obs, dict) else np.zeros(3)
        return _Ctx(p=pose[:2].copy(), yaw=float(pose[2]), laser=laser, velocity=vel, intent=intent)

    def _to_stick(self, v_map: np.ndarray, w: float, c: _Ctx) -> np.ndarray:
        cy, sy = math.cos(c.yaw), math.sin(c.yaw)
        v = np.array([cy * v_map[0] + sy * v_map[1], -sy * v_map[0] + cy * v_map[1]])
        v = self.brake(v, c.laser)
        k = self.knowledge
        stick = np.array([v[0] / k.max_linear_speed, v[1] / k.max_linear_speed, w / k.max_angular_speed])
        lin = float(np.hypot(stick[0], stick[1]))
        if lin > 1.0:
            stick[:2] /= lin
        return np.clip(stick, -1.0, 1.0)

    def brake(self, v: np.ndarray, laser: np.ndarray) -> np.ndarray:
        """The laser braking filter of the module docstring (robot frame, m/s)."""
        g = self.gains
        angles = self.knowledge.beam_angles
        if laser.shape != angles.shape:
            raise ValueError(f"obs['laser'] has {laser.shape[0]} beams but the operator's map knowledge has "
                             f"{angles.shape[0]}; build the operator from the same environment")
        return brake_velocity(v, laser - g.robot_radius, angles, horizon=g.brake_horizon,
                              brake_gain=g.brake_gain, stop_clearance=g.stop_clearance)


def brake_velocity(v: np.ndarray, clear: np.ndarray, angles: np.ndarray, *, horizon: float,
                   brake_gain: float, stop_clearance: float) -> np.ndarray:
    """The laser braking filter (module docstring): planar velocity ``v`` ``(2,)`` (m/s, robot
    frame), beam clearances ``clear`` ``(B,)`` (range minus robot radius, m) and beam
    ``angles`` ``(B,)`` (rad).

    Every beam with ``clear < horizon``, nearest first, limits the component of ``v`` along its
    direction to ``brake_gain * (clear - stop_clearance)``. Beams of equal clearance are taken
    in beam order (a stable sort), so the result does not depend on the CPU's sort. The one
    implementation, used by :meth:`IndoorOperator.brake` and
    :class:`~sa_gym.assist.arbitration.LaserSafety`.
    """
    close = np.flatnonzero(clear < horizon)
    if close.size == 0:
        return v
    for k in close[np.argsort(clear[close], kind="stable")]:
        dk = np.array([math.cos(angles[k]), math.sin(angles[k])])
        allowed = brake_gain * (clear[k] - stop_clearance)
        comp = float(v @ dk)
        if comp > allowed:
            v = v - (comp - allowed) * dk
    return v


class _SingleTask(IndoorOperator):
    def __init__(self, knowledge: IndoorMapKnowledge, profile: str | HumanProfile = "expert",
                 seed: int | None = None, gains: IndoorGains | None = None):
        super().__init__(knowledge, profile=profile, seed=seed, gains=gains)


class DoorwayCrossingOperator(_SingleTask):
    """Doorway crossing (DC): align, reach the pre-crossing point, align, cross."""

    tasks = ("DC",)


class GapCrossingOperator(_SingleTask):
    """Gap crossing (GC): as doorway crossing, through the gap between two objects."""

    tasks = ("GC",)


class ObjectInspectionOperator(_SingleTask):
    """Object inspection (OI): align, approach, circle the object facing it (cw or ccw)."""

    tasks = ("OI",)


class ObjectBypassOperator(_SingleTask):
    """Object bypass (OB): align, approach, go around it (object left or right) to beyond it."""

    tasks = ("OB",)


class WallFollowingOperator(_SingleTask):
    """Wall following (WF): align, approach, drive along the wall (on the left or right)."""

    tasks = ("WF",)


class WallInspectionOperator(_SingleTask):
    """Wall inspection (WI): align, approach, strafe along the wall facing it (left or right)."""

    tasks = ("WI",)


class DockingOperator(_SingleTask):
    """Robot docking (RD): align, reach the pre-docking point, align with the axis, drive in, stop."""

    tasks = ("RD",)


#: task code -> its single-task operator class
TASK_OPERATORS: dict[str, type[IndoorOperator]] = {
    "DC": DoorwayCrossingOperator,
    "OI": ObjectInspectionOperator,
    "WF": WallFollowingOperator,
    "OB": ObjectBypassOperator,
    "WI": WallInspectionOperator,
    "RD": DockingOperator,
    "GC": GapCrossingOperator,
}

__all__ = [
    "DockingOperator",
    "DoorwayCrossingOperator",
    "GapCrossingOperator",
    "IndoorGains",
    "IndoorMapKnowledge",
    "IndoorOperator",
    "ObjectBypassOperator",
    "ObjectInspectionOperator",
    "TASK_OPERATORS",
    "WallFollowingOperator",
    "WallInspectionOperator",
    "brake_velocity",
]
