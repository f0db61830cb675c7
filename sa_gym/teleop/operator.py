"""`HumanOperator`: a person at a device, behind the same Operator protocol as the simulated ones.

``HumanOperator(device)`` has ``reset(seed=None)`` and ``act(obs, info)``
(:class:`sa_gym.operators.base.Operator`), so a person's commands run through the same loop
(:func:`sa_gym.operators.base.play_episode`) and wrappers (``CommandLatency``,
``AssistanceWrapper``, ``SubgoalHintWrapper``, ``DemonstrationRecorder``) into the same
:class:`~sa_gym.data.DemoDataset` as a scripted operator's. The operator keeps the episode
clock (``t = steps * dt``, the env's control period) and hands the device the window's input
events of the frame (:meth:`HumanOperator.feed`).

Provenance: :meth:`HumanOperator.metadata` (``operator="human"``, ``participant``, ``device``,
``layout``) is what :func:`record_metadata` writes into the recorder's episodes
(``Episode.metadata``) and the dataset's ``metadata``; ``operator_profile`` of the recorded
episodes is ``"human"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sa_gym.teleop.devices import Device

__all__ = ["HumanOperator", "record_metadata"]


class HumanOperator:
    """A person's commands from ``device`` (:class:`~sa_gym.teleop.devices.Device`).

    Args:
        device: a keyboard, gamepad or script device (anything with ``action_dim``,
            ``reset()``, ``command(t, events)`` and ``describe()``).
        participant: the participant id stored with the recording (str or None).
        dt: the env's control period in seconds (``env.unwrapped.dt`` / ``control_dt``).

    ``act`` returns the device's command at ``t = steps * dt`` of the episode (float32 of
    ``device.action_dim``, finite and clipped). ``seed`` is accepted and stored (a person
    draws no random numbers; it only documents the episode).
    """

    profile_name = "human"

    def __init__(self, device: Device, participant: str | None = None, *, dt: float = 0.1):
        if not all(hasattr(device, a) for a in ("reset", "command", "action_dim")):
            raise TypeError(f"device={device!r} must be a Device (reset(), command(t, events), action_dim); "
                            "see sa_gym.teleop.devices")
        if participant is not None and not isinstance(participant, str):
            raise TypeError(f"participant={participant!r} must be a string id or None")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} must be the env's positive control period in seconds")
        self.device = device
        self.participant = participant
        self.dt = float(dt)
        self.steps = 0
        self.episode_seed: int | None = None
        self.last_command = np.zeros(int(device.action_dim), np.float32)
        self._events: list[Any] = []

    @property
    def t(self) -> float:
        """Seconds since the episode start (the time of the next command)."""
        return self.steps * self.dt

    def reset(self, seed: int | None = None) -> None:
        self.episode_seed = None if seed is None else int(seed)
        self.steps = 0
        self._events.clear()
        self.device.reset()
        self.last_command = np.zeros(int(self.device.action_dim), np.float32)

    def feed(self, events) -> None:
        """Input events of this frame (pygame events), read by the device at the next ``act``."""
        self._events.extend(events)

    def act(self, obs: Any, info: dict) -> np.ndarray:
        events, self._events = self._events, []
        u = np.asarray(self.device.command(self.t, events), dtype=np.float64).reshape(-1)
        if u.size != int(self.device.action_dim):
            raise ValueError(f"{self.device!r} returned {u.size} values, expected action_dim="
                             f"{self.device.action_dim}")
        u = np.clip(np.where(np.isfinite(u), u, 0.0), -1.0, 1.0).astype(np.float32)
        self.steps += 1
        self.last_command = u
        return u

    def metadata(self) -> dict:
        """JSON provenance of the operator: ``operator``, ``participant``, ``device``, ``layout``
        and the device's settings (``device_settings``)."""
        desc = dict(self.device.describe()) if hasattr(self.device, "describe") else {"device": type(self.device).__name__}
        return {"operator": "human", "participant": self.participant, "device": desc.pop("device", None),
                "layout": desc.pop("layout", None), "device_settings": desc}

    def __repr__(self) -> str:
        return f"HumanOperator({self.device!r}, participant={self.participant!r})"


def record_metadata(recorder, operator: HumanOperator) -> None:
    """Mark the recorder's current episode as the ``operator``'s (call after ``reset``):
    ``operator_profile="human"`` and :meth:`HumanOperator.metadata` in ``Episode.metadata``."""
    recorder.operator_profile = HumanOperator.profile_name
    meta = operator.metadata()
    recorder.annotate(**{k: v for k, v in meta.items() if k != "device_settings"},
                      device_settings=meta["device_settings"])
