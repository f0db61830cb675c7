"""Analytic soil: digging, carrying, dumping and spilling (no MuJoCo, no particles).

State (:class:`SoilState`): the pile -- a half ellipsoid of fixed radius ``R`` whose height
``H`` follows its remaining volume ``V = (2/3) pi R^2 H`` --, the bucket fill (fraction of the
bucket capacity), the truck load, the spilled and returned volumes (in bucket capacities) and
the spill-event counter. :func:`soil_step` advances it by one control step, in place, and
returns the flows of that step (:class:`SoilFlows`). Deterministic, scalar ``math`` only; squares
are products (``x * x``, exact to the last bit, where ``x ** 2`` goes through the C library's
``pow``), so the batched copy of this step in the vector env gives the same bits.

Digging. The cutting edge (bucket tip) penetrates the pile by ``p = H_s(x, y) - z_tip`` where
``H_s(x, y) = H sqrt(1 - (d/R)^2)`` is the pile surface above the point at horizontal distance
``d`` from the pile centre. The cutting direction is the bucket's mouth normal
``n = rot(b, -90 deg)`` in the arm plane (``b`` = pin -> edge at bucket angle ``beta``; the edge
moves into the mouth when the bucket curls). With the edge displacement ``dp`` over the step
and the attack angle ``alpha = angle(dp, n)``, the volume cut is

    dV = fill_efficiency * bucket_width * min(p, max_cut_depth) * (dp . n)   if alpha <= max_attack_angle

and zero otherwise (edge not in the soil, moving backwards or sideways, or bucket full); it is
taken from the pile and limited by the free bucket volume and the pile volume.

Retention and pouring. The soil the bucket holds depends on the tilt ``t = acos(n_z)`` of its
mouth from vertical-up: everything up to ``hold_tilt``, nothing beyond ``empty_tilt``, linear
between. While the edge is out of the soil an excess fill pours out at ``pour_rate`` (bucket
capacities per second). It lands in the truck when the bucket centre is above the bed's inner
footprint, back on the pile when above the pile footprint (not a spill: the pile grows), and on
the ground otherwise: a *spill*. A spill event is a contiguous run of spilling steps whose
volume exceeds ``spill_event_volume``; it is counted once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from sa_gym.envs._params import real, set_fields


@dataclass(frozen=True)
class SoilParams:
    """Soil-model constants (SI; volumes of flows in bucket capacities)."""

    bucket_capacity: float = 8.4e-4  #: m^3 (2.3 m^3 / 14^3)
    bucket_width: float = 0.11  #: m, width of the cutting edge
    max_cut_depth: float = 0.05  #: m, deeper cuts count as this deep
    max_attack_angle: float = math.radians(60.0)  #: widest angle between edge motion and mouth
    fill_efficiency: float = 1.0  #: fraction of the swept volume that enters the bucket
    hold_tilt: float = math.radians(35.0)  #: mouth tilt up to which a full bucket holds
    empty_tilt: float = math.radians(95.0)  #: mouth tilt at which the bucket holds nothing
    pour_rate: float = 2.5  #: bucket capacities per second
    spill_event_volume: float = 0.02  #: bucket capacities; smaller dribbles are not events

    def __post_init__(self) -> None:
        checked = {name: real(f"SoilParams.{name}", getattr(self, name), low=0.0, low_open=True)
                   for name in ("bucket_capacity", "bucket_width", "max_cut_depth", "fill_efficiency",
                                "pour_rate", "spill_event_volume")}
        checked.update({name: real(f"SoilParams.{name}", getattr(self, name), fix="radians")
                        for name in ("max_attack_angle", "hold_tilt", "empty_tilt")})
        set_fields(self, **checked)
        if not (0 < self.max_attack_angle < math.pi / 2):
            raise ValueError(
                f"SoilParams.max_attack_angle={self.max_attack_angle!r} must be in (0, pi/2) rad"
            )
        if not (0 <= self.hold_tilt < self.empty_tilt <= math.pi):
            raise ValueError(
                f"SoilParams: need 0 <= hold_tilt ({self.hold_tilt}) < empty_tilt "
                f"({self.empty_tilt}) <= pi"
            )


@dataclass(frozen=True)
class BedRegion:
    """The truck bed's inner box: centre, yaw (length axis), half sizes, floor and wall top."""

    x: float
    y: float
    yaw: float
    half_length: float
    half_width: float
    floor: float
    top: float

    def contains_xy(self, x: float, y: float) -> bool:
        """Is the horizontal point inside the bed's inner footprint?"""
        dx, dy = x - self.x, y - self.y
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return abs(c * dx + s * dy) < self.half_length and abs(-s * dx + c * dy) < self.half_width


@dataclass
class SoilState:
    """Mutable soil state (see the module docstring); volumes of flows in bucket capacities."""

    pile_x: float
    pile_y: float
    pile_radius: float
    pile_height: float
    fill: float = 0.0
    truck_load: float = 0.0
    spilled: float = 0.0
    returned: float = 0.0
    spill_events: int = 0
    spill_run: float = 0.0
    spill_counted: bool = False

    @property
    def pile_volume(self) -> float:
        """Remaining pile volume (m^3)."""
        return (2.0 / 3.0) * math.pi * self.pile_radius * self.pile_radius * self.pile_height

    def set_pile_volume(self, volume: float) -> None:
        self.pile_height = max(volume, 0.0) / ((2.0 / 3.0) * math.pi * self.pile_radius * self.pile_radius)


class SoilFlows(NamedTuple):
    """What happened in one step (volumes in bucket capacities)."""

    dug: float
    to_truck: float
    spilled: float
    returned: float
    spill_event: bool
    in_soil: bool
    penetration: float


def pile_surface(state: SoilState, x: float, y: float) -> float:
    """Height of the pile surface above ``(x, y)`` (0 outside the pile)."""
    dx, dy = x - state.pile_x, y - state.pile_y
    rho2 = (dx * dx + dy * dy) / (state.pile_radius * state.pile_radius)
    return state.pile_height * math.sqrt(1.0 - rho2) if rho2 < 1.0 else 0.0


def mouth_normal(beta: float, theta: float) -> tuple[float, float, float]:
    """World-frame unit normal of the bucket mouth: ``rot(b, -90 deg)`` in the arm plane."""
    s = math.sin(beta)
    return (s * math.cos(theta), s * math.sin(theta), -math.cos(beta))


def holding_capacity(n_z: float, params: SoilParams) -> float:
    """Fill fraction the bucket can hold with its mouth normal's vertical component ``n_z``."""
    tilt = math.acos(min(1.0, max(-1.0, n_z)))
    if tilt <= params.hold_tilt:
        return 1.0
    if tilt >= params.empty_tilt:
        return 0.0
    return (params.empty_tilt - tilt) / (params.empty_tilt - params.hold_tilt)


def soil_step(
    state: SoilState,
    params: SoilParams,
    bed: BedRegion,
    tip: tuple[float, float, float],
    tip_prev: tuple[float, float, float],
    center: tuple[float, float, float],
    beta: float,
    theta: float,
    dt: float,
) -> SoilFlows:
    """Advance ``state`` in place by one control step of ``dt`` seconds; return the flows.

    ``tip``/``tip_prev``: cutting-edge position now and one step ago; ``center``: bucket centre;
    ``beta``: bucket angle; ``theta``: swing angle (all in the base frame).
    """
    cap = params.bucket_capacity
    pen = pile_surface(state, tip[0], tip[1]) - tip[2]
    in_soil = pen > 0.0
    n = mouth_normal(beta, theta)
    dug = to_truck = spilled = returned = 0.0
    spill_event = False

    if in_soil:
        if state.fill < 1.0:
            dx, dy, dz = tip[0] - tip_prev[0], tip[1] - tip_prev[1], tip[2] - tip_prev[2]
            adv = dx * n[0] + dy * n[1] + dz * n[2]
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            if adv > 0.0 and adv >= dist * math.cos(params.max_attack_angle):
                vol = params.fill_efficiency * params.bucket_width * min(pen, params.max_cut_depth) * adv
                vol = min(vol, (1.0 - state.fill) * cap, state.pile_volume)
                if vol > 0.0:
                    state.set_pile_volume(state.pile_volume - vol)
                    dug = vol / cap
                    state.fill = min(1.0, state.fill + dug)
    elif state.fill > 0.0:
        excess = state.fill - holding_capacity(n[2], params)
        if excess > 0.0:
            out = min(excess, params.pour_rate * dt)
            state.fill = max(0.0, state.fill - out)
            if bed.contains_xy(center[0], center[1]) and center[2] > bed.floor:
                to_truck = out
                state.truck_load += out
            elif ((center[0] - state.pile_x) * (center[0] - state.pile_x)
                  + (center[1] - state.pile_y) * (center[1] - state.pile_y)
                  < state.pile_radius * state.pile_radius):
                returned = out
                state.returned += out
                state.set_pile_volume(state.pile_volume + out * cap)
            else:
                spilled = out
                state.spilled += out
    if spilled > 0.0:
        state.spill_run += spilled
        if not state.spill_counted and state.spill_run > params.spill_event_volume:
            state.spill_counted = True
            state.spill_events += 1
            spill_event = True
    else:
        state.spill_run = 0.0
        state.spill_counted = False
    return SoilFlows(dug, to_truck, spilled, returned, spill_event, in_soil, pen)
