"""How a simulated person turns an intended joystick command into the one they actually give.

:class:`HumanProfile` is plain, frozen data: reaction delay, white / coloured / tremor noise,
joystick deadzone and quantisation, overshoot, bursty lapses and a preferred speed.
:data:`PROFILES` holds named presets (``ideal``, ``expert``, ``novice``, ``laggy``, ``noisy``,
``tremor``, ``distracted``). :class:`HumanChannel` is the seeded, stateful filter that applies a
profile step by step to an *ideal* command; any operator (indoor or excavator) can own one.
:func:`apply_profile` runs it over a whole recorded command sequence.

Channel pipeline, one call per control step ``t`` (``dt`` seconds), ideal command ``r_t``:

1. **reaction delay** -- ``d_t = r_{t-k}`` with ``k = round(reaction_delay / dt)``; before the
   person has reacted (``t < k``) ``d_t = 0`` (stick at rest).
2. **overshoot** -- the hand follows ``d_t`` as an under-damped second-order system
   ``y'' = w^2 (d - y) - 2 zeta w y'`` with natural frequency ``w = 2 pi overshoot_frequency``
   and damping ``zeta = -ln(M) / sqrt(pi^2 + ln^2 M)`` for the peak overshoot fraction
   ``M = overshoot`` (the standard step-response relation ``M = exp(-zeta pi / sqrt(1 -
   zeta^2))``), discretised exactly (zero-order hold, matrix exponential). ``M = 0`` bypasses it.
3. **lapse** -- a two-state Markov chain (attentive / lapse): ``P(attentive -> lapse) =
   lapse_prob``, ``P(lapse -> attentive) = recover_prob`` per step; its stationary lapse
   fraction is ``lapse_prob / (lapse_prob + recover_prob)`` and a lapse lasts ``1 /
   recover_prob`` steps on average (geometric). During a lapse the hand *freezes* (holds its
   last attentive command, noise still on) or *lets go* (``lapse_mode="zero"``: the stick
   springs back to exactly zero, steps 4-6 skipped).
4. **noise** -- white Gaussian ``noise_std``; coloured Ornstein-Uhlenbeck noise, the exact
   AR(1) discretisation ``x_{t+1} = phi x_t + sqrt(1 - phi^2) ou_std e_t`` with ``phi =
   exp(-dt / ou_tau)`` (stationary std ``ou_std``, started from its stationary law); tremor
   ``tremor_amplitude * sin(2 pi tremor_frequency t dt + phase)`` with a random phase per axis
   and episode.
5. **deadzone** -- per axis, ``|u| < deadzone`` reads as 0; with ``deadzone_rescale`` the rest
   is rescaled to ``sign(u) (|u| - deadzone) / (1 - deadzone)`` like a joystick driver does.
6. **quantisation** -- ``u = round(u * L) / L`` with ``L = quantization_levels`` steps per half
   axis (``L = 127`` for an 8-bit stick; ``0`` disables it).
7. **clip** to ``[low, high]``.

``speed`` and ``turn_speed`` are not applied by the channel: they are the person's preferred
fraction of full stick, which an operator uses when it plans its ideal command.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg

FloatOrAxes = float | tuple[float, ...]

LAPSE_MODES = ("freeze", "zero")


def _per_axis_ok(v: Any) -> bool:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return math.isfinite(v) and v >= 0
    if isinstance(v, (tuple, list)) and len(v) > 0:
        return all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in v)
    return False


@dataclass(frozen=True)
class HumanProfile:
    """One simulated person's joystick habits (all effects off by default).

    Time constants are in seconds and converted with the channel's ``dt`` (0.1 s for the
    indoor robot at 10 Hz); per-step probabilities are per control step. Noise amplitudes are
    in stick units (full deflection = 1) and may be a float (every axis) or one per axis.
    """

    #: name shown in recordings and tables
    name: str = "custom"
    #: reaction delay in seconds; the channel delays by ``round(reaction_delay / dt)`` steps
    reaction_delay: float = 0.0
    #: std of white Gaussian command noise (stick units)
    noise_std: FloatOrAxes = 0.0
    #: stationary std of coloured (Ornstein-Uhlenbeck / AR(1)) command noise (stick units)
    ou_std: FloatOrAxes = 0.0
    #: correlation time of the coloured noise (s)
    ou_tau: float = 1.0
    #: amplitude of a sinusoidal tremor (stick units)
    tremor_amplitude: FloatOrAxes = 0.0
    #: tremor frequency (Hz); must be below the Nyquist frequency 1 / (2 dt)
    tremor_frequency: float = 4.0
    #: per-axis joystick deadzone in [0, 1): smaller deflections read as 0
    deadzone: float = 0.0
    #: rescale outside the deadzone so full deflection stays 1 (a driver's behaviour)
    deadzone_rescale: bool = False
    #: quantisation steps per half axis (0 = continuous; 127 = an 8-bit stick)
    quantization_levels: int = 0
    #: peak overshoot fraction M in [0, 1) of the hand's step response (0 = no hand dynamics)
    overshoot: float = 0.0
    #: natural frequency of the hand's second-order response (Hz)
    overshoot_frequency: float = 1.5
    #: per-step probability attentive -> lapse
    lapse_prob: float = 0.0
    #: per-step probability lapse -> attentive (mean lapse length 1 / recover_prob steps)
    recover_prob: float = 1.0
    #: during a lapse: ``"freeze"`` holds the last command, ``"zero"`` lets the stick go
    lapse_mode: str = "freeze"
    #: preferred translational speed, fraction of full stick in (0, 1] (used by operators)
    speed: float = 0.6
    #: preferred turning speed, fraction of full stick in (0, 1] (used by operators)
    turn_speed: float = 0.6

    def __post_init__(self) -> None:
        def bad(field_name: str, fix: str) -> None:
            raise ValueError(f"HumanProfile {field_name}={getattr(self, field_name)!r} is invalid: {fix}")

        if not isinstance(self.name, str) or not self.name:
            bad("name", "use a non-empty string")
        for f in ("reaction_delay",):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                bad(f, "use a finite number of seconds >= 0")
        for f in ("noise_std", "ou_std", "tremor_amplitude"):
            if not _per_axis_ok(getattr(self, f)):
                bad(f, "use a float >= 0 or a non-empty tuple of floats >= 0 (one per axis)")
            if isinstance(getattr(self, f), list):
                object.__setattr__(self, f, tuple(float(x) for x in getattr(self, f)))
        for f in ("ou_tau", "tremor_frequency", "overshoot_frequency"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(f, "use a positive finite number")
        if not (isinstance(self.deadzone, (int, float)) and 0.0 <= self.deadzone < 1.0):
            bad("deadzone", "use a fraction of full stick in [0, 1)")
        if not (isinstance(self.quantization_levels, (int, np.integer)) and not isinstance(self.quantization_levels, bool)
                and self.quantization_levels >= 0):
            bad("quantization_levels", "use an integer >= 0 (0 disables quantisation)")
        if not (isinstance(self.overshoot, (int, float)) and 0.0 <= self.overshoot < 1.0):
            bad("overshoot", "use a peak-overshoot fraction in [0, 1)")
        if not (isinstance(self.lapse_prob, (int, float)) and 0.0 <= self.lapse_prob <= 1.0):
            bad("lapse_prob", "use a per-step probability in [0, 1]")
        if not (isinstance(self.recover_prob, (int, float)) and 0.0 < self.recover_prob <= 1.0):
            bad("recover_prob", "use a per-step probability in (0, 1] (0 would make a lapse last forever)")
        if self.lapse_mode not in LAPSE_MODES:
            bad("lapse_mode", f"use one of {list(LAPSE_MODES)}")
        for f in ("speed", "turn_speed"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and 0.0 < v <= 1.0):
                bad(f, "use a fraction of full stick in (0, 1]")

    # --------------------------------------------------------------------------------
    def delay_steps(self, dt: float) -> int:
        """The reaction delay in control steps of ``dt`` seconds."""
        return int(round(self.reaction_delay / dt))

    @property
    def lapse_fraction(self) -> float:
        """Stationary probability of being in a lapse: ``p / (p + q)``."""
        return self.lapse_prob / (self.lapse_prob + self.recover_prob)

    @property
    def zeta(self) -> float:
        """Damping ratio of the hand dynamics for the peak overshoot ``overshoot``."""
        if self.overshoot <= 0.0:
            return 1.0
        lm = math.log(self.overshoot)
        return -lm / math.sqrt(math.pi ** 2 + lm ** 2)

    def replace(self, **changes) -> "HumanProfile":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)


#: Named presets. ``expert`` is a practised operator of a gamepad-style 8-bit stick (0.1 s
#: reaction, little noise, 0.3 m/s on the indoor robot as in Gao et al. 2016 section 4.1);
#: ``novice`` reacts late, overshoots, wobbles, drifts off-task now and then and drives slower.
PROFILES: dict[str, HumanProfile] = {
    "ideal": HumanProfile(name="ideal"),
    "expert": HumanProfile(
        name="expert", reaction_delay=0.1, noise_std=0.02, ou_std=0.03, ou_tau=1.0, deadzone=0.03,
        quantization_levels=127, overshoot=0.05, speed=0.6, turn_speed=0.6,
    ),
    "novice": HumanProfile(
        name="novice", reaction_delay=0.4, noise_std=0.05, ou_std=0.12, ou_tau=1.5, deadzone=0.08,
        quantization_levels=127, overshoot=0.3, lapse_prob=0.01, recover_prob=0.1, lapse_mode="freeze",
        speed=0.45, turn_speed=0.45,
    ),
    "laggy": HumanProfile(
        name="laggy", reaction_delay=0.5, noise_std=0.02, ou_std=0.03, ou_tau=1.0, deadzone=0.03,
        quantization_levels=127, overshoot=0.05, speed=0.6, turn_speed=0.6,
    ),
    "noisy": HumanProfile(
        name="noisy", reaction_delay=0.1, noise_std=0.1, ou_std=0.15, ou_tau=1.0, deadzone=0.03,
        quantization_levels=127, overshoot=0.05, speed=0.6, turn_speed=0.6,
    ),
    "tremor": HumanProfile(
        name="tremor", reaction_delay=0.2, noise_std=0.04, ou_std=0.03, ou_tau=1.0, tremor_amplitude=0.15,
        tremor_frequency=4.0, deadzone=0.03, quantization_levels=127, overshoot=0.05, speed=0.5, turn_speed=0.5,
    ),
    "distracted": HumanProfile(
        name="distracted", reaction_delay=0.2, noise_std=0.02, ou_std=0.03, ou_tau=1.0, deadzone=0.03,
        quantization_levels=127, overshoot=0.05, lapse_prob=0.02, recover_prob=0.08, lapse_mode="zero",
        speed=0.6, turn_speed=0.6,
    ),
}


def resolve_profile(profile: str | HumanProfile) -> HumanProfile:
    """A :class:`HumanProfile` from a preset name or a profile (returned as is)."""
    if isinstance(profile, HumanProfile):
        return profile
    if isinstance(profile, str):
        key = profile.strip().lower()
        if key in PROFILES:
            return PROFILES[key]
        raise ValueError(f"profile={profile!r} is not a preset; use one of {sorted(PROFILES)} or a HumanProfile")
    raise TypeError(f"profile={profile!r} must be a preset name ({sorted(PROFILES)}) or a HumanProfile, "
                    f"not {type(profile).__name__}")


SeedLike = int | np.random.SeedSequence | None


class HumanChannel:
    """The seeded, stateful filter from an ideal command to the person's command.

    Implements the pipeline in the module docstring. ``HumanChannel(profile, dim=3, dt=0.1,
    seed=None, low=-1, high=1)``; call :meth:`reset` at the start of every episode, then
    :meth:`step` (or call the channel) once per control step. Telemetry of the last step:
    :attr:`in_lapse`. Everything it holds pickles.
    """

    def __init__(self, profile: str | HumanProfile = "expert", dim: int = 3, dt: float = 0.1,
                 seed: SeedLike = None, low: float = -1.0, high: float = 1.0):
        self.profile = resolve_profile(profile)
        if not (isinstance(dim, (int, np.integer)) and dim >= 1):
            raise ValueError(f"dim={dim!r} must be a positive integer (the command's length)")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} must be a positive number of seconds per control step")
        if not low < high:
            raise ValueError(f"low={low!r} must be below high={high!r}")
        p = self.profile
        if _axes_max(p.tremor_amplitude) > 0 and p.tremor_frequency >= 0.5 / dt:
            raise ValueError(f"tremor_frequency={p.tremor_frequency!r} Hz is at or above the Nyquist frequency "
                             f"{0.5 / dt:g} Hz of dt={dt!r}; lower it or step the channel faster")
        self.dim, self.dt, self.low, self.high = int(dim), float(dt), float(low), float(high)
        self.delay = p.delay_steps(self.dt)
        self._noise = self._axes("noise_std")
        self._ou_std = self._axes("ou_std")
        self._tremor = self._axes("tremor_amplitude")
        self._phi = math.exp(-self.dt / p.ou_tau)
        self._hand = self._hand_matrices()
        self._seed = seed
        self.reset(seed)

    def _axes(self, name: str) -> np.ndarray:
        v = getattr(self.profile, name)
        if isinstance(v, tuple):
            if len(v) != self.dim:
                raise ValueError(f"HumanProfile {name}={v!r} has {len(v)} entries but the command has dim={self.dim}; "
                                 f"give one value per axis or a single float")
            return np.asarray(v, dtype=float)
        return np.full(self.dim, float(v))

    def _hand_matrices(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Exact ZOH discretisation of y'' = w^2 (d - y) - 2 zeta w y' (state (y, y'))."""
        p = self.profile
        if p.overshoot <= 0.0:
            return None
        w, z = 2.0 * math.pi * p.overshoot_frequency, p.zeta
        a = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
        b = np.array([[0.0], [w * w]])
        m = np.zeros((3, 3))
        m[:2, :2], m[:2, 2:] = a, b
        e = scipy.linalg.expm(m * self.dt)
        return e[:2, :2], e[:2, 2]

    # --------------------------------------------------------------------------------
    def reset(self, seed: SeedLike = None) -> None:
        """Start an episode: empty delay line, hand at rest, attentive, fresh noise streams."""
        self.rng = np.random.default_rng(seed)
        self._t = 0
        self._buffer = np.zeros((self.delay + 1, self.dim))
        self._hand_state = np.zeros((2, self.dim))
        self._held = np.zeros(self.dim)
        self._ou = self._ou_std * self.rng.standard_normal(self.dim)
        self._phase = self.rng.uniform(0.0, 2.0 * math.pi, self.dim)
        self.in_lapse = False

    def step(self, command) -> np.ndarray:
        """The person's command for this step, given the ideal ``command`` (shape (dim,))."""
        r = np.asarray(command, dtype=float)
        if r.shape != (self.dim,):
            raise ValueError(f"command shape {r.shape} does not match the channel's dim=({self.dim},); "
                             f"build the HumanChannel with dim={r.size}")
        if not np.all(np.isfinite(r)):
            raise ValueError(f"command {r.tolist()} contains NaN or inf")
        p, rng = self.profile, self.rng
        # 1. reaction delay (a ring buffer of the last delay + 1 ideal commands)
        self._buffer[self._t % (self.delay + 1)] = r
        if self._t >= self.delay:
            d = self._buffer[(self._t - self.delay) % (self.delay + 1)].copy()
        else:
            d = np.zeros(self.dim)
        # 2. hand dynamics with overshoot
        if self._hand is not None:
            ad, bd = self._hand
            self._hand_state = ad @ self._hand_state + np.outer(bd, d)
            y = self._hand_state[0].copy()
        else:
            y = d
        # 3. lapse chain (the random draw happens every step, so the streams stay aligned)
        u_lapse = rng.random()
        if self.in_lapse:
            self.in_lapse = u_lapse >= p.recover_prob
        else:
            self.in_lapse = u_lapse < p.lapse_prob
        # 4. noise streams advance every step, whatever the lapse state
        white = self._noise * rng.standard_normal(self.dim)
        self._ou = self._phi * self._ou + math.sqrt(1.0 - self._phi ** 2) * self._ou_std * rng.standard_normal(self.dim)
        tremor = self._tremor * np.sin(2.0 * math.pi * p.tremor_frequency * self._t * self.dt + self._phase)
        self._t += 1
        if self.in_lapse:
            if p.lapse_mode == "zero":
                return np.zeros(self.dim)
            y = self._held
        else:
            self._held = y.copy()
        u = y + white + self._ou + tremor
        # 5. deadzone
        if p.deadzone > 0.0:
            mag = np.abs(u)
            if p.deadzone_rescale:
                u = np.sign(u) * np.maximum(mag - p.deadzone, 0.0) / (1.0 - p.deadzone)
            else:
                u = np.where(mag < p.deadzone, 0.0, u)
        # 6. quantisation
        if p.quantization_levels > 0:
            u = np.round(u * p.quantization_levels) / p.quantization_levels
        # 7. clip
        return np.clip(u, self.low, self.high)

    __call__ = step


def _axes_max(v: FloatOrAxes) -> float:
    return max(v) if isinstance(v, tuple) else float(v)


def apply_profile(commands, profile: str | HumanProfile = "expert", *, dt: float = 0.1, seed: SeedLike = None,
                  low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """Run a :class:`HumanChannel` over a whole ideal command sequence ``(T, dim)`` -> ``(T, dim)``.

    Useful to turn a recorded ideal demonstration into a human-like one offline.
    """
    arr = np.asarray(commands, dtype=float)
    if arr.ndim != 2 or arr.shape[0] == 0:
        raise ValueError(f"commands must be a non-empty (T, dim) array, got shape {arr.shape}")
    ch = HumanChannel(profile, dim=arr.shape[1], dt=dt, seed=seed, low=low, high=high)
    return np.stack([ch.step(row) for row in arr])


__all__ = ["HumanProfile", "HumanChannel", "PROFILES", "LAPSE_MODES", "apply_profile", "resolve_profile"]
