"""The operator protocol: a simulated (or learned) human at the joystick.

An operator sees what the person sees -- the observation and the ``info`` dict, where it
reads its hidden intent (``info["intent"]``) -- and returns a command. It never touches the
simulator. The loop::

    obs, info = env.reset(seed=s)
    operator.reset(seed=s)
    while True:
        obs, reward, terminated, truncated, info = env.step(operator.act(obs, info))
        if terminated or truncated:
            break

is :func:`play_episode` (after the two resets), which every episode of the package runs;
:func:`rollout` adds the resets and a summary.

:class:`ScriptedOperator` is the base of the scripted operators: an *ideal* command from
:meth:`ScriptedOperator.ideal_command`, passed through a seeded
:class:`~sa_gym.operators.profile.HumanChannel` built from the operator's
:class:`~sa_gym.operators.profile.HumanProfile`.

Seeding: ``reset(seed=s)`` makes the episode a pure function of ``s`` (the per-episode
choices of the operator and its channel's noise use two independent streams spawned from
``np.random.SeedSequence(s)``). ``reset()`` without a seed uses the constructor's ``seed`` the
first time and afterwards draws the next episode seed from a generator seeded by the last
explicit seed, so an unseeded run that started from a seed is reproducible too.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from sa_gym.operators.profile import HumanChannel, HumanProfile, resolve_profile


@runtime_checkable
class Operator(Protocol):
    """Anything with ``reset(seed=None)`` and ``act(obs, info) -> np.ndarray``."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (call after ``env.reset``)."""

    def act(self, obs: Any, info: dict) -> np.ndarray:
        """The command for this step, from the observation and ``info`` only."""


def _check_seed(seed) -> None:
    if seed is not None and not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed={seed!r} must be None or a non-negative integer")


class ScriptedOperator(abc.ABC):
    """A scripted operator: ideal command -> :class:`HumanChannel` -> command.

    Subclasses implement :meth:`ideal_command` (and :meth:`_start_episode` for per-episode
    state; ``self.rng`` is the episode's generator for their choices). After each
    :meth:`act`, :attr:`last_ideal` holds the ideal command, :attr:`in_lapse` whether the
    person was in a lapse, and :attr:`phase` a short name of what the operator is doing.
    """

    #: length of the command vector
    action_dim: int = 3

    def __init__(self, profile: str | HumanProfile = "expert", seed: int | None = None, *, dt: float = 0.1,
                 low: float = -1.0, high: float = 1.0):
        _check_seed(seed)
        self.profile = resolve_profile(profile)
        self.seed = seed
        self.dt = float(dt)
        self.channel = HumanChannel(self.profile, dim=self.action_dim, dt=self.dt, low=low, high=high)
        self._master: np.random.Generator | None = None
        self.episode_seed: int | None = None
        self.rng = np.random.default_rng(seed)
        self.last_ideal = np.zeros(self.action_dim)
        self.phase = "idle"
        self._needs_reset = True

    @property
    def in_lapse(self) -> bool:
        return bool(self.channel.in_lapse)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; see the module docstring for the seeding rules."""
        _check_seed(seed)
        if seed is None:
            if self._master is None:
                seed = self.seed if self.seed is not None else int(np.random.SeedSequence().generate_state(1)[0])
                self._master = np.random.default_rng(seed)
            else:
                seed = int(self._master.integers(2**31 - 1))
        else:
            self._master = np.random.default_rng(seed)
        self.episode_seed = int(seed)
        choice_ss, channel_ss = np.random.SeedSequence(int(seed)).spawn(2)
        self.rng = np.random.default_rng(choice_ss)
        self.channel.reset(channel_ss)
        self.last_ideal = np.zeros(self.action_dim)
        self.phase = "idle"
        self._needs_reset = False
        self._start_episode()

    def _start_episode(self) -> None:
        """Hook: forget the last episode's plan (the episode's ``self.rng`` is ready)."""

    def act(self, obs: Any, info: dict) -> np.ndarray:
        if self._needs_reset:
            self.reset()
        ideal = np.asarray(self.ideal_command(obs, info), dtype=float)
        self.last_ideal = ideal
        return self.channel.step(ideal).astype(np.float32)

    @abc.abstractmethod
    def ideal_command(self, obs: Any, info: dict) -> np.ndarray:
        """What the person means to do this step (before delay, noise, deadzone...)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(profile={self.profile.name!r}, seed={self.seed!r})"





class HumanizedOperator:
    """Any operator's commands passed through a :class:`HumanChannel` of ``profile``.

    Turns an ideal controller (e.g. :class:`~sa_gym.operators.excavator.ExcavatorExpert` or a
    :class:`~sa_gym.operators.learned.PolicyOperator`) into a delayed, noisy, lapsing person.
    ``reset(seed)`` resets the inner operator with ``seed`` and the channel with a stream
    spawned from it (independent of the inner operator's).
    """

    def __init__(self, operator: Operator, profile: str | HumanProfile = "expert", dim: int | None = None,
                 dt: float = 0.1, seed: int | None = None, low: float = -1.0, high: float = 1.0):
        if not (hasattr(operator, "reset") and hasattr(operator, "act")):
            raise TypeError(f"operator={operator!r} must have reset(seed) and act(obs, info)")
        _check_seed(seed)
        self.operator = operator
        self.profile = resolve_profile(profile)
        self.seed = seed
        self._dt, self._low, self._high = float(dt), float(low), float(high)
        self.channel = HumanChannel(self.profile, dim=dim, dt=dt, low=low, high=high) if dim else None
        self._channel_seed = None

    def reset(self, seed: int | None = None) -> None:
        _check_seed(seed)
        seed = self.seed if seed is None else seed
        self.operator.reset(seed=seed)
        self._channel_seed = np.random.SeedSequence(seed).spawn(1)[0] if seed is not None else None
        if self.channel is not None:
            self.channel.reset(self._channel_seed)

    def act(self, obs: Any, info: dict) -> np.ndarray:
        u = np.asarray(self.operator.act(obs, info), dtype=float).reshape(-1)
        if self.channel is None:  # dimension known only now
            self.channel = HumanChannel(self.profile, dim=u.size, dt=self._dt, low=self._low, high=self._high)
            self.channel.reset(self._channel_seed)
        return self.channel.step(u).astype(np.float32)

    @property
    def in_lapse(self) -> bool:
        return bool(self.channel is not None and self.channel.in_lapse)

    def __repr__(self) -> str:
        return f"HumanizedOperator({self.operator!r}, profile={self.profile.name!r})"


class EpisodeEnd(NamedTuple):
    """How :func:`play_episode` ended: the last step's ``obs`` and ``info``, the number of
    steps, and whether the episode ``terminated`` or was ``truncated``."""

    obs: Any
    info: dict
    steps: int
    terminated: bool
    truncated: bool


def play_episode(env, operator, obs, info, on_step: Callable[..., None] | None = None,
                 max_steps: int | None = None) -> EpisodeEnd:
    """The episode loop: step ``env`` with ``operator.act(obs, info)`` until it terminates or
    is truncated (or, with ``max_steps``, after that many steps: then neither flag is set).

    ``env`` and ``operator`` must already be reset (``obs, info`` are what ``env.reset``
    returned), so a caller chooses its own env and operator seeds. ``on_step(action, obs,
    reward, terminated, truncated, info)``, if given, is called after every step with the
    command sent and what the step returned (per-step measures, diagnostics); it must not
    modify ``action``. The one loop of the package: :func:`rollout`, the data collection and
    the studies call it.
    """
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))
                                  or max_steps < 1):
        raise ValueError(f"max_steps={max_steps!r} must be None or a positive integer")
    steps = 0
    while True:
        action = operator.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        if on_step is not None:
            on_step(action, obs, reward, terminated, truncated, info)
        if terminated or truncated or steps == max_steps:
            return EpisodeEnd(obs, info, steps, bool(terminated), bool(truncated))


def rollout(env, operator, seed: int | None = None, options: dict | None = None,
            record_commands: bool = False) -> dict[str, Any]:
    """Run one episode of ``operator`` on ``env`` (``env.reset(seed)``, ``operator.reset(seed)``).

    Returns ``success`` (``info["success"]`` at the end), ``steps``, ``collisions`` (steps
    with ``info["collision"]``), ``return`` (sum of rewards), ``truncated`` and, with
    ``record_commands``, ``commands`` ``(steps, dim)``.
    """
    obs, info = env.reset(seed=seed, options=options)
    operator.reset(seed=seed)
    total = 0.0
    collisions = 0
    commands = []

    def count(u, obs, reward, terminated, truncated, info):
        nonlocal total, collisions
        if record_commands:
            commands.append(np.array(u, dtype=float))
        total += float(reward)
        collisions += int(bool(info.get("collision", False)))

    end = play_episode(env, operator, obs, info, on_step=count)
    steps, info = end.steps, end.info
    out = {"success": bool(info.get("success", end.terminated)), "steps": steps, "collisions": collisions,
           "return": total, "truncated": end.truncated}
    if record_commands:
        out["commands"] = np.asarray(commands).reshape(steps, -1)
    return out


__all__ = ["EpisodeEnd", "HumanizedOperator", "Operator", "ScriptedOperator", "play_episode", "rollout"]
