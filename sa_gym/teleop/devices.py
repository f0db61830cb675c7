"""Input devices: a person's keyboard, gamepad or a scripted CSV file -> a command vector.

Every device has ``reset()`` (a new episode) and ``command(t, events=None) -> np.ndarray``:
the command at ``t`` seconds from the episode start, in the env's action space (float32,
finite, clipped to ``[-1, 1]``), from the window's input ``events`` of this frame (pygame
events; only the keyboard reads them). ``describe()`` gives the JSON facts the recorder
stores (device kind, layout, key map). Devices know nothing of the env: the mapping from
device state to an action is a separate pure function (:func:`sticks_to_levers`,
:func:`sticks_to_indoor`), as robosuite's devices are.

pygame is imported lazily, only when a keyboard event is translated or a real joystick is
opened, so importing :mod:`sa_gym` never needs it (``pip install "sa_gym[teleop]"``).

Stick conventions: a stick is ``(x, y)`` with ``x`` positive to the right and ``y`` positive
pushed forward (away from the person), each in ``[-1, 1]``.

Excavator control patterns (:data:`LAYOUTS`; the env's levers are swing (+ left), boom
(+ up), stick (+ out), bucket (+ open / dump)):

=========  ===========================  ===========================
pattern    left stick                   right stick
=========  ===========================  ===========================
``iso``    x: swing (left = swing        x: bucket (left = curl,
           left), y: stick (forward =    right = dump), y: boom
           stick out)                    (forward = boom down)
``sae``    x: swing, y: boom (forward    x: bucket, y: stick (forward
           = boom down)                  = stick out)
=========  ===========================  ===========================

Keyboard: the left hand's ``w a s d`` is the left stick, the right hand's ``i j k l`` (or the
arrow keys) the right stick; on the indoor robot ``w``/``s`` drive forward / back, ``a``/``d``
strafe left / right, ``q``/``e`` (or ``left``/``right``) turn left / right.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "DEVICE_CHOICES",
    "EXCAVATOR_KEYS",
    "INDOOR_KEYS",
    "LAYOUTS",
    "Calibration",
    "Device",
    "GamepadDevice",
    "KeyboardDevice",
    "ScriptDevice",
    "apply_deadzone",
    "make_device",
    "save_script",
    "sticks_to_indoor",
    "sticks_to_levers",
]

#: excavator control patterns (see the module docstring)
LAYOUTS = ("iso", "sae")


@runtime_checkable
class Device(Protocol):
    """Anything with ``action_dim``, ``reset()``, ``command(t, events=None)`` and ``describe()``."""

    action_dim: int

    def reset(self) -> None:
        """Start a new episode (centre the sticks, rewind the script)."""

    def command(self, t: float, events: Sequence[Any] | None = None) -> np.ndarray:
        """The ``(action_dim,)`` float32 command at ``t`` s from the episode start."""

    def describe(self) -> dict:
        """JSON facts about the device (kind, layout, mapping) for the recording."""


def _finite_clip(u) -> np.ndarray:
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    u = np.where(np.isfinite(u), u, 0.0)
    return np.clip(u, -1.0, 1.0).astype(np.float32)


def _check_layout(layout) -> str:
    if layout not in LAYOUTS:
        raise ValueError(f"layout={layout!r} is not an excavator control pattern; use one of {LAYOUTS}")
    return layout


def sticks_to_levers(left, right, layout: str = "iso") -> np.ndarray:
    """The four excavator levers (swing, boom, stick, bucket) from two sticks ``(x, y)``
    under the control pattern ``layout`` (``"iso"`` or ``"sae"``; module docstring)."""
    _check_layout(layout)
    lx, ly = (float(v) for v in np.asarray(left, dtype=float).reshape(2))
    rx, ry = (float(v) for v in np.asarray(right, dtype=float).reshape(2))
    if layout == "iso":
        levers = (-lx, -ry, ly, rx)
    else:  # sae
        levers = (-lx, -ly, ry, rx)
    return _finite_clip(levers)


def sticks_to_indoor(left, right) -> np.ndarray:
    """The indoor joystick ``(v_x, v_y, omega)`` (robot frame) from two sticks: left stick
    forward drives forward, left stick right strafes right (``-v_y``), right stick right
    turns right (``-omega``)."""
    lx, ly = (float(v) for v in np.asarray(left, dtype=float).reshape(2))
    rx, _ = (float(v) for v in np.asarray(right, dtype=float).reshape(2))
    return _finite_clip((ly, -lx, -rx))


# ----------------------------------------------------------------------------------------
# keyboard
#: indoor key map: key name -> (action index, sign)
INDOOR_KEYS: dict[str, tuple[int, float]] = {
    "w": (0, 1.0), "s": (0, -1.0), "up": (0, 1.0), "down": (0, -1.0),
    "a": (1, 1.0), "d": (1, -1.0),
    "q": (2, 1.0), "e": (2, -1.0), "left": (2, 1.0), "right": (2, -1.0),
}
#: excavator key map: key name -> (stick axis, sign); axes 0..3 = left x, left y, right x,
#: right y, mapped to the levers by the layout (:func:`sticks_to_levers`)
EXCAVATOR_KEYS: dict[str, tuple[int, float]] = {
    "a": (0, -1.0), "d": (0, 1.0), "w": (1, 1.0), "s": (1, -1.0),
    "j": (2, -1.0), "l": (2, 1.0), "i": (3, 1.0), "k": (3, -1.0),
    "left": (2, -1.0), "right": (2, 1.0), "up": (3, 1.0), "down": (3, -1.0),
}


def _pygame_event_types():
    import pygame

    return pygame.KEYDOWN, pygame.KEYUP, pygame.WINDOWFOCUSLOST, pygame.key.name


class KeyboardDevice:
    """Held keys -> a stick vector that ramps like a pushed stick.

    Each held key pushes its axis towards ``sign`` (opposite keys cancel); an axis moves
    towards its target at ``1 / ramp_time`` per second (full deflection after holding a key
    for ``ramp_time`` s) and returns to centre at ``1 / return_time`` per second once released.

    Args:
        key_map: key name (pygame's ``pygame.key.name``: ``"w"``, ``"up"``, ...) -> ``(axis,
            sign)``; default :data:`INDOOR_KEYS` (indoor) or :data:`EXCAVATOR_KEYS` (with a
            ``layout``).
        layout: None (the axes are the action) or ``"iso"`` / ``"sae"``: the four axes are
            two sticks mapped to the excavator levers by :func:`sticks_to_levers`.
        ramp_time, return_time: seconds from centre to full deflection and back (> 0).
        action_dim: the action length (default 3, or 4 with a layout).

    ``command(t, events)`` reads ``KEYDOWN`` / ``KEYUP`` events (and lets go of every key when
    the window loses the focus, whose key-up events it would never see); :meth:`press` /
    :meth:`release` do the same by key name (scripts and tests). The window keeps ``p``,
    ``r``, ``c`` and ``Esc`` for itself (pause, reset, camera, quit): do not map them.
    """

    def __init__(self, key_map: Mapping[str, tuple[int, float]] | None = None, *, layout: str | None = None,
                 ramp_time: float = 0.3, return_time: float = 0.15, action_dim: int | None = None):
        if layout is not None:
            _check_layout(layout)
        self.layout = layout
        self.action_dim = int(action_dim if action_dim is not None else (4 if layout else 3))
        self.n_axes = 4 if layout else self.action_dim
        for name, value in (("ramp_time", ramp_time), ("return_time", return_time)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value!r} must be a positive number of seconds")
        self.ramp_time, self.return_time = float(ramp_time), float(return_time)
        key_map = dict(key_map if key_map is not None else (EXCAVATOR_KEYS if layout else INDOOR_KEYS))
        for key, entry in key_map.items():
            ok = (isinstance(entry, (tuple, list)) and len(entry) == 2 and isinstance(entry[0], (int, np.integer))
                  and 0 <= entry[0] < self.n_axes and entry[1] in (-1, 1))
            if not isinstance(key, str) or not ok:
                raise ValueError(f"key_map entry {key!r}: {entry!r} must map a key name to (axis, sign) with "
                                 f"axis in 0..{self.n_axes - 1} and sign +1 or -1")
        self.key_map = {k.lower(): (int(a), float(s)) for k, (a, s) in key_map.items()}
        self.held: set[str] = set()
        self.axes = np.zeros(self.n_axes)
        self._t: float | None = None

    def reset(self) -> None:
        self.held.clear()
        self.axes[:] = 0.0
        self._t = None

    def press(self, key: str) -> None:
        """Hold ``key`` (a pygame key name) down."""
        self.held.add(str(key).lower())

    def release(self, key: str) -> None:
        self.held.discard(str(key).lower())

    def handle(self, events: Iterable[Any]) -> None:
        """Update the held keys from pygame ``KEYDOWN`` / ``KEYUP`` events."""
        events = list(events or ())
        if not events:
            return
        keydown, keyup, focus_lost, name = _pygame_event_types()
        for ev in events:
            if ev.type == keydown:
                self.press(name(ev.key))
            elif ev.type == keyup:
                self.release(name(ev.key))
            elif ev.type == focus_lost:  # its key-up events go elsewhere: let go of every key
                self.held.clear()

    def targets(self) -> np.ndarray:
        """Where the held keys push each axis (sum of their signs, clipped)."""
        out = np.zeros(self.n_axes)
        for key in self.held:
            if key in self.key_map:
                axis, sign = self.key_map[key]
                out[axis] += sign
        return np.clip(out, -1.0, 1.0)

    def command(self, t: float, events: Sequence[Any] | None = None) -> np.ndarray:
        self.handle(events)
        dt = 0.0 if self._t is None else max(0.0, float(t) - self._t)
        self._t = float(t)
        target = self.targets()
        rate = np.where(target == 0.0, 1.0 / self.return_time, 1.0 / self.ramp_time)
        step = np.clip(target - self.axes, -rate * dt, rate * dt)
        self.axes = np.clip(self.axes + step, -1.0, 1.0)
        if self.layout:
            return sticks_to_levers(self.axes[0:2], self.axes[2:4], self.layout)
        return _finite_clip(self.axes[: self.action_dim])

    def describe(self) -> dict:
        return {"device": "keyboard", "layout": self.layout, "ramp_time": self.ramp_time,
                "return_time": self.return_time, "key_map": {k: list(v) for k, v in sorted(self.key_map.items())}}

    def __repr__(self) -> str:
        return f"KeyboardDevice(layout={self.layout!r}, ramp_time={self.ramp_time})"


# ----------------------------------------------------------------------------------------
# gamepad
def apply_deadzone(v, deadzone: float) -> np.ndarray:
    """Per-axis deadzone with rescaling: ``|v| <= deadzone`` -> 0, else
    ``sign(v) (|v| - deadzone) / (1 - deadzone)`` (continuous, full deflection stays 1)."""
    v = np.asarray(v, dtype=np.float64)
    mag = np.abs(v)
    return np.where(mag <= deadzone, 0.0, np.sign(v) * (mag - deadzone) / (1.0 - deadzone))


@dataclass(frozen=True)
class Calibration:
    """Per-axis raw ``centre`` and the raw ``low`` / ``high`` extremes of a stick's travel:
    ``raw`` maps to ``(raw - centre) / (high - centre)`` above the centre and
    ``(raw - centre) / (centre - low)`` below, so both half ranges reach +-1."""

    centre: tuple[float, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self):
        n = len(self.centre)
        if len(self.low) != n or len(self.high) != n:
            raise ValueError(f"Calibration: centre, low and high need one value per axis; got lengths "
                             f"{n}, {len(self.low)}, {len(self.high)}")
        for i, (c, lo, hi) in enumerate(zip(self.centre, self.low, self.high)):
            if not all(math.isfinite(float(x)) for x in (c, lo, hi)) or not (lo < c < hi):
                raise ValueError(f"Calibration axis {i}: need low < centre < high, got low={lo!r}, centre={c!r}, "
                                 f"high={hi!r}; sweep the stick to both ends when calibrating")

    @classmethod
    def identity(cls, n: int) -> Calibration:
        return cls((0.0,) * n, (-1.0,) * n, (1.0,) * n)

    @classmethod
    def from_samples(cls, rest, sweep) -> Calibration:
        """From raw samples with the sticks at rest (``(n, axes)``: their mean is the centre)
        and while sweeping them to every end (``(m, axes)``: their min and max)."""
        rest = np.atleast_2d(np.asarray(rest, dtype=float))
        sweep = np.atleast_2d(np.asarray(sweep, dtype=float))
        return cls(tuple(rest.mean(axis=0)), tuple(sweep.min(axis=0)), tuple(sweep.max(axis=0)))

    def apply(self, raw) -> np.ndarray:
        raw = np.asarray(raw, dtype=np.float64)
        c, lo, hi = (np.asarray(x, dtype=np.float64) for x in (self.centre, self.low, self.high))
        d = raw - c
        return np.clip(np.where(d >= 0, d / (hi - c), d / (c - lo)), -1.0, 1.0)


class GamepadDevice:
    """A gamepad / joystick through pygame's joystick API: two analog sticks -> the command.

    Raw axes ``axes`` (left x, left y, right x, right y; default ``(0, 1, 3, 4)``, an SDL2
    Xbox-style pad) -> :class:`Calibration` (centre and range) -> per-axis ``deadzone`` ->
    inversion (``invert``: per stick axis; default the two y axes, since pygame reports a stick
    pushed forward as negative) -> two sticks -> :func:`sticks_to_levers` with ``layout``
    (excavator) or :func:`sticks_to_indoor` (``layout=None``).

    Args:
        joystick: anything with ``get_axis(i)`` (a ``pygame.joystick.Joystick``, or a fake in
            tests); None opens pygame joystick ``index``.
        layout: ``"iso"`` / ``"sae"`` (four excavator levers) or None (indoor, 3 commands).
        deadzone: in ``[0, 1)``, applied after calibration.
        invert: four bools, one per stick axis (left x, left y, right x, right y).
        calibration: a :class:`Calibration` of the four raw axes (default identity).
    """

    def __init__(self, joystick: Any = None, *, layout: str | None = None, axes: Sequence[int] = (0, 1, 3, 4),
                 deadzone: float = 0.1, invert: Sequence[bool] = (False, True, False, True),
                 calibration: Calibration | None = None, index: int = 0):
        if layout is not None:
            _check_layout(layout)
        if isinstance(deadzone, bool) or not isinstance(deadzone, (int, float)) or not 0.0 <= deadzone < 1.0:
            raise ValueError(f"deadzone={deadzone!r} must be a number in [0, 1)")
        axes = tuple(axes)
        if len(axes) != 4 or not all(isinstance(a, (int, np.integer)) and a >= 0 for a in axes):
            raise ValueError(f"axes={axes!r} must be four joystick axis indices (left x, left y, right x, right y)")
        invert = tuple(bool(b) for b in invert)
        if len(invert) != 4:
            raise ValueError(f"invert={invert!r} must be four bools (left x, left y, right x, right y)")
        calibration = calibration if calibration is not None else Calibration.identity(4)
        if not isinstance(calibration, Calibration) or len(calibration.centre) != 4:
            raise TypeError(f"calibration={calibration!r} must be a Calibration of the 4 stick axes")
        self.layout = layout
        self.action_dim = 4 if layout else 3
        self.axes, self.deadzone, self.invert, self.calibration = axes, float(deadzone), invert, calibration
        self.index = int(index)
        self._joystick = joystick

    @property
    def joystick(self):
        if self._joystick is None:
            self._joystick = _open_joystick(self.index)
        return self._joystick

    def reset(self) -> None:
        pass

    def raw(self) -> np.ndarray:
        """The four raw axis readings."""
        js = self.joystick
        return np.array([float(js.get_axis(a)) for a in self.axes])

    def sticks(self) -> np.ndarray:
        """``(lx, ly, rx, ry)`` after calibration, deadzone and inversion."""
        v = apply_deadzone(self.calibration.apply(self.raw()), self.deadzone)
        v = np.where(np.isfinite(v), v, 0.0)
        return np.where(self.invert, -v, v)

    def calibrate(self, rest, sweep) -> Calibration:
        """Set (and return) the calibration from raw samples (:meth:`Calibration.from_samples`)."""
        self.calibration = Calibration.from_samples(rest, sweep)
        return self.calibration

    def command(self, t: float, events: Sequence[Any] | None = None) -> np.ndarray:
        s = self.sticks()
        if self.layout:
            return sticks_to_levers(s[0:2], s[2:4], self.layout)
        return sticks_to_indoor(s[0:2], s[2:4])

    def describe(self) -> dict:
        c = self.calibration
        return {"device": "gamepad", "layout": self.layout, "axes": list(self.axes), "deadzone": self.deadzone,
                "invert": list(self.invert),
                "calibration": {"centre": list(c.centre), "low": list(c.low), "high": list(c.high)}}

    def __repr__(self) -> str:
        return f"GamepadDevice(layout={self.layout!r}, deadzone={self.deadzone})"


def _open_joystick(index: int):
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError('the gamepad needs pygame: pip install "sa_gym[teleop]"') from exc
    pygame.joystick.init()
    n = pygame.joystick.get_count()
    if index >= n:
        raise ValueError(f"gamepad index={index} but pygame sees {n} joystick(s); plug one in or use "
                         "--device keyboard")
    js = pygame.joystick.Joystick(index)
    js.init()
    return js


# ----------------------------------------------------------------------------------------
# script
class ScriptDevice:
    """Commands from a CSV file with the header ``t,u0,u1,...``: ``t`` in seconds from the
    episode start (strictly increasing, >= 0), each row's command held until the next row's
    ``t`` (zero before the first row, the last row held to the end). Values are clipped to
    ``[-1, 1]``; they must be finite.

    ``rows`` may be given instead of a ``path``: an ``(n, 1 + action_dim)`` array. A time is
    looked up with a tolerance of 1e-9 s (``k * dt`` of the env clock rounds either way).
    """

    def __init__(self, path: str | os.PathLike | None = None, *, rows=None, action_dim: int | None = None):
        if (path is None) == (rows is None):
            raise ValueError("ScriptDevice needs exactly one of path= (a CSV file) or rows= (an array)")
        self.path = None if path is None else os.fspath(path)
        table = self._read(self.path) if rows is None else np.asarray(rows, dtype=np.float64)
        where = self.path or "rows"
        if table.ndim != 2 or table.shape[0] < 1 or table.shape[1] < 2:
            raise ValueError(f"{where}: need at least one row of t and one command column, got shape {table.shape}")
        if action_dim is not None and table.shape[1] - 1 != int(action_dim):
            raise ValueError(f"{where}: the script has {table.shape[1] - 1} command columns but the env's action "
                             f"space has {int(action_dim)}; write t,u0..u{int(action_dim) - 1}")
        if not np.all(np.isfinite(table)):
            r = int(np.argwhere(~np.isfinite(table))[0, 0])
            raise ValueError(f"{where}: row {r + 1} holds NaN or inf; every value must be finite")
        t = table[:, 0]
        if t[0] < 0:
            raise ValueError(f"{where}: t={float(t[0])!r} of the first row is negative; t counts seconds from the episode "
                             "start")
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            r = int(bad[0]) + 1
            raise ValueError(f"{where}: t must increase strictly, but row {r + 1} has t={float(t[r])!r} after t={float(t[r - 1])!r}")
        self.times = t
        self.commands = np.clip(table[:, 1:], -1.0, 1.0).astype(np.float32)
        self.action_dim = self.commands.shape[1]

    @staticmethod
    def _read(path: str) -> np.ndarray:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise ValueError(f"{path}: the script is empty; it needs a header t,u0,u1,...") from None
            want = ["t", *(f"u{i}" for i in range(len(header) - 1))]
            if len(header) < 2 or header != want:
                raise ValueError(f"{path}: header {','.join(header)!r} must be t,u0,u1,... (here "
                                 f"{','.join(want) if len(header) >= 2 else 't,u0'})")
            rows = []
            for n, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) != len(header):
                    raise ValueError(f"{path}: line {n} has {len(row)} values, the header {len(header)}")
                try:
                    rows.append([float(c) for c in row])
                except ValueError:
                    raise ValueError(f"{path}: line {n} holds a value that is not a number: {row!r}") from None
        if not rows:
            raise ValueError(f"{path}: the script has a header but no rows")
        return np.asarray(rows, dtype=np.float64)

    @property
    def duration(self) -> float:
        """``t`` of the last row (s)."""
        return float(self.times[-1])

    def reset(self) -> None:
        pass

    def command(self, t: float, events: Sequence[Any] | None = None) -> np.ndarray:
        k = int(np.searchsorted(self.times, float(t) + 1e-9, side="right")) - 1
        if k < 0:
            return np.zeros(self.action_dim, np.float32)
        return self.commands[k].copy()

    def describe(self) -> dict:
        return {"device": "script", "layout": None, "path": self.path, "rows": int(self.times.size)}

    def __repr__(self) -> str:
        return f"ScriptDevice({self.path or f'<{self.times.size} rows>'!r})"


def save_script(path: str | os.PathLike, times, commands) -> None:
    """Write a script CSV (``t,u0,...``) atomically."""
    from sa_gym._io import atomic_write

    times = np.asarray(times, dtype=float).reshape(-1)
    commands = np.asarray(commands, dtype=float).reshape(times.size, -1)
    lines = ["t," + ",".join(f"u{i}" for i in range(commands.shape[1]))]
    lines += [",".join(repr(float(x)) for x in (t, *u)) for t, u in zip(times, commands)]
    atomic_write(path, ("\n".join(lines) + "\n").encode())


#: ``--device`` forms
DEVICE_CHOICES = ("keyboard", "gamepad", "script:FILE")


def make_device(spec: str, *, action_dim: int, layout: str | None = None) -> Device:
    """A device from its command-line form: ``"keyboard"``, ``"gamepad"`` or
    ``"script:FILE"`` (a CSV ``t,u0,...``). ``layout`` (``"iso"`` / ``"sae"``) applies to the
    excavator's four levers (``action_dim == 4``) and is ignored for a script."""
    spec = str(spec)
    lever_layout = layout if action_dim == 4 else None
    if action_dim == 4 and lever_layout is None:
        lever_layout = "iso"
    if spec == "keyboard":
        return KeyboardDevice(layout=lever_layout)
    if spec == "gamepad":
        return GamepadDevice(layout=lever_layout)
    if spec.startswith("script:") and len(spec) > len("script:"):
        return ScriptDevice(spec[len("script:"):], action_dim=action_dim)
    raise ValueError(f"--device {spec!r} is not a device; use one of {', '.join(DEVICE_CHOICES)}")
