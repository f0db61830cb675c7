"""Arbitration: how much of the autonomous command reaches the robot, and a laser safety layer.

Linear blending (Dragan & Srinivasa 2013's arbitration; Gao et al. 2014/2016 fuse "based on
the probability/confidence of the task recognition"):

    u_exec = (1 - alpha) u_human + alpha u_auto,        alpha in [0, 1]

A policy is a small frozen dataclass, called as ``policy(confidence, entropy) -> alpha`` with
the recognition's confidence (the recogniser's score: the largest cluster probability of the
chosen component, in [0, 1]) and normalised entropy (``H(p)/log K`` in [0, 1]):

=====================  ==================================================================
policy                 alpha
=====================  ==================================================================
:class:`NoAssistance`  0
:class:`FixedAlpha`    ``alpha`` (constant)
:class:`ConfidenceAlpha`  ``alpha_max * clip((c - low) / (high - low), 0, 1)``: a linear ramp
                       of the recognition confidence ``c`` (``measure="probability"``: the
                       largest cluster probability; ``"entropy"``: ``1 - H``). Below ``low``
                       the robot does not help, above ``high`` it helps with ``alpha_max``
                       (the paper's direction: alpha grows with the recognition
                       confidence; ``alpha_max < 1`` leaves the operator in charge).
:class:`EntropyGated`  ``base(c, H)`` while ``H <= threshold``, else 0: no assistance for an
                       unknown motion pattern (the SOGP's introspection, Table 3).
=====================  ==================================================================

:class:`LaserSafety` is applied after the blend (any policy, also none): the *braking
filter* of the scripted operators (:mod:`sa_gym.operators.indoor`) on the robot's own, fresh
laser scan -- for every beam ``k`` whose clearance ``r_k - robot_radius`` is below
``horizon`` the velocity component towards the beam direction ``d_k`` is limited to
``brake_gain * (clearance_k - stop_clearance)`` (m/s), nearest beam first, so motion along a
wall is untouched, motion towards an obstacle slows to a stop and below ``stop_clearance``
the robot is pushed away. Optionally (``slow_clearance``) the whole translation is slowed
near any obstacle: ``scale = clip(min_clearance / slow_clearance, min_speed_scale, 1)``.
Rotation is never limited (the robot's footprint is a disc).

Everything here is pure (no state), small and picklable.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from sa_gym.operators.indoor import brake_velocity

__all__ = [
    "ARBITRATION_POLICIES",
    "ConfidenceAlpha",
    "EntropyGated",
    "FixedAlpha",
    "LaserSafety",
    "NoAssistance",
    "blend",
    "make_policy",
]


def _check_unit(name: str, value, *, open_low: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name}={value!r} must be a finite number in [0, 1].")
    if not (0.0 < value <= 1.0 if open_low else 0.0 <= value <= 1.0):
        raise ValueError(f"{name}={value!r} must be in {'(0, 1]' if open_low else '[0, 1]'}.")
    return float(value)


def _check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r} must be a positive finite number.")
    return float(value)


@dataclass(frozen=True)
class NoAssistance:
    """alpha = 0: the operator's command goes through unchanged (the baseline)."""

    name: str = field(default="none", init=False)

    def __call__(self, confidence: float, entropy: float) -> float:
        return 0.0


@dataclass(frozen=True)
class FixedAlpha:
    """A constant alpha, whatever the recognition says."""

    alpha: float = 0.5
    name: str = field(default="fixed", init=False)

    def __post_init__(self):
        _check_unit("alpha", self.alpha)

    def __call__(self, confidence: float, entropy: float) -> float:
        return float(self.alpha)


@dataclass(frozen=True)
class ConfidenceAlpha:
    """alpha grows linearly with the recognition confidence (module docstring).

    Args:
        alpha_max: alpha at full confidence (in [0, 1]).
        low: confidence below which alpha = 0.
        high: confidence from which alpha = alpha_max (> low).
        measure: ``"probability"`` -- the confidence given (the largest cluster probability
            of the chosen component); ``"entropy"`` -- ``1 - normalised entropy``.

    The defaults (``"entropy"``, 0.2, 0.5) were chosen by ``scripts/tune_confidence.py``
    (:func:`sa_gym.evaluation.assistance.tune_confidence`) among 16 ramps, on tuning seeds kept
    apart from the evaluation's: novice and laggy operators at 0.3 s latency succeeded in
    90.5% of the tuning episodes (no assistance 83.3%; the former default ``"probability"``,
    0.5, 0.95: 83.3%) with 0.79 collisions per episode (no assistance 1.12), at +0.44 s for the
    expert. With 20-40 motion clusters the largest cluster probability seldom exceeds 0.5, so
    the former ramp hardly ever assisted.
    """

    alpha_max: float = 0.6
    low: float = 0.2
    high: float = 0.5
    measure: str = "entropy"
    name: str = field(default="confidence", init=False)

    def __post_init__(self):
        _check_unit("alpha_max", self.alpha_max)
        _check_unit("low", self.low)
        _check_unit("high", self.high)
        if not self.high > self.low:
            raise ValueError(f"high={self.high!r} must exceed low={self.low!r} (the ramp of the confidence).")
        if self.measure not in ("probability", "entropy"):
            raise ValueError(f"measure={self.measure!r} must be 'probability' or 'entropy'.")

    def __call__(self, confidence: float, entropy: float) -> float:
        c = float(confidence) if self.measure == "probability" else 1.0 - float(entropy)
        ramp = (c - self.low) / (self.high - self.low)
        return float(self.alpha_max * min(max(ramp, 0.0), 1.0))


@dataclass(frozen=True)
class EntropyGated:
    """``base``'s alpha while the normalised entropy is at most ``threshold``, else 0 (an
    unknown motion pattern gets no assistance)."""

    base: object = field(default_factory=lambda: FixedAlpha(0.5))
    threshold: float = 0.5
    name: str = field(default="entropy_gated", init=False)

    def __post_init__(self):
        _check_unit("threshold", self.threshold)
        if not callable(self.base):
            raise TypeError(f"base={self.base!r} must be an arbitration policy (callable(confidence, entropy)).")

    def __call__(self, confidence: float, entropy: float) -> float:
        if float(entropy) > self.threshold:
            return 0.0
        return float(self.base(confidence, entropy))


#: policy name -> class (for :func:`make_policy`, the wrapper's ``arbitration=`` and the CLI)
ARBITRATION_POLICIES = {
    "none": NoAssistance,
    "fixed": FixedAlpha,
    "confidence": ConfidenceAlpha,
    "entropy_gated": EntropyGated,
}


def make_policy(policy="confidence", **kwargs):
    """A policy by name (:data:`ARBITRATION_POLICIES`, keyword arguments to its class), or a
    given policy object (returned as is; it must be callable)."""
    if isinstance(policy, str):
        cls = ARBITRATION_POLICIES.get(policy)
        if cls is None:
            raise ValueError(f"arbitration={policy!r} is not a policy; use one of {sorted(ARBITRATION_POLICIES)} "
                             "or a callable(confidence, entropy) -> alpha.")
        return cls(**kwargs)
    if kwargs:
        raise TypeError(f"keyword arguments {sorted(kwargs)} only apply to a policy given by name.")
    if not callable(policy):
        raise TypeError(f"arbitration={policy!r} must be a policy name or a callable(confidence, entropy) -> alpha.")
    return policy


def blend(u_human, u_auto, alpha: float) -> np.ndarray:
    """``(1 - alpha) u_human + alpha u_auto``; ``alpha = 0`` returns ``u_human`` itself (a
    float64 copy), bit for bit."""
    a = float(alpha)
    if not 0.0 <= a <= 1.0:
        raise ValueError(f"alpha={alpha!r} must be in [0, 1].")
    uh = np.array(u_human, dtype=np.float64)
    if a == 0.0:
        return uh
    return (1.0 - a) * uh + a * np.asarray(u_auto, dtype=np.float64)


@dataclass(frozen=True)
class LaserSafety:
    """Obstacle-aware safety layer on the laser scan (module docstring), in joystick units.

    Args:
        robot_radius: footprint radius (m) subtracted from the ranges.
        horizon: beams with less clearance than this (m) limit the motion towards them.
        brake_gain: allowed approach speed per metre of clearance (1/s).
        stop_clearance: clearance (m) at which the approach speed is 0 (pushed away below).
        slow_clearance: if set, also scale the whole translation by
            ``clip(min clearance / slow_clearance, min_speed_scale, 1)``; None: off.
        min_speed_scale: floor of that scale (in (0, 1]).
        max_linear_speed: m/s per unit of stick (the env's ``max_linear_speed``).
    """

    robot_radius: float = 0.25
    horizon: float = 0.45
    brake_gain: float = 1.2
    stop_clearance: float = 0.04
    slow_clearance: float | None = None
    min_speed_scale: float = 0.3
    max_linear_speed: float = 0.5

    def __post_init__(self):
        for name in ("robot_radius", "horizon", "brake_gain", "stop_clearance", "max_linear_speed"):
            _check_positive(name, getattr(self, name))
        if self.slow_clearance is not None:
            _check_positive("slow_clearance", self.slow_clearance)
        _check_unit("min_speed_scale", self.min_speed_scale, open_low=True)

    def __call__(self, u, laser, beam_angles) -> np.ndarray:
        """The safe command for joystick ``u`` ``(3,)``, laser ranges ``(B,)`` (m) and beam
        angles ``(B,)`` (rad, robot frame)."""
        u = np.array(u, dtype=np.float64)
        laser = np.asarray(laser, dtype=np.float64)
        angles = np.asarray(beam_angles, dtype=np.float64)
        if u.shape != (3,):
            raise ValueError(f"u must be a (3,) joystick command, got shape {u.shape}.")
        if laser.shape != angles.shape or laser.ndim != 1:
            raise ValueError(f"laser {laser.shape} and beam_angles {angles.shape} must be matching 1-D arrays.")
        clear = laser - self.robot_radius
        v = u[:2] * self.max_linear_speed
        if self.slow_clearance is not None:
            scale = min(max(float(clear.min()) / self.slow_clearance, self.min_speed_scale), 1.0)
            v = v * scale
        v = brake_velocity(v, clear, angles, horizon=self.horizon, brake_gain=self.brake_gain,
                           stop_clearance=self.stop_clearance)
        out = u.copy()
        out[:2] = v / self.max_linear_speed
        lin = float(np.hypot(out[0], out[1]))
        if lin > 1.0:
            out[:2] /= lin
        return np.clip(out, -1.0, 1.0)
