"""Teleoperation channel models: command latency, jitter and packet drop; observation delay.

Seeding (one seed drives everything): each wrapper draws its random stream from
``SeedSequence([reset seed, tag])`` at every seeded ``reset`` (``tag`` distinguishes the
wrapper from the environment's own ``np_random``, which uses the bare seed), or from
``SeedSequence([seed, reset seed, tag])`` when the wrapper got its own ``seed``. An unseeded
reset continues the current stream (a fresh one on first use when no ``seed`` was given).
"""

from __future__ import annotations

import copy
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sa_gym.envs._contract import check_action

#: SeedSequence tags of the channel streams (arbitrary constants, never change them)
_LATENCY_TAG = 0x5A_C0DE_01


class CommandLatency(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Delay, jitter and drop the operator's commands on their way to the robot.

    Each command ``u_t`` the operator sends at step ``t`` is a packet that arrives at step
    ``t + delay + j_t`` (``j_t`` uniform in ``{0, ..., jitter}``) or, with probability
    ``drop_prob``, never. At every step the robot executes the newest packet (by send time)
    that has arrived; a packet older than the one executed last is discarded (sequence
    numbers), and when no newer packet arrived the previous executed command is held (zeros
    before the first arrival). Hence with ``delay=k`` and no jitter or drop the executed
    command at step ``t`` is ``u_{t-k}`` (zeros for ``t < k``).

    ``info["u_exec"]`` is what the env below reports it applied (the sa_gym envs report the
    command after their own clipping to the action space) or, when nothing below reports it,
    the command this wrapper sent down; ``info["u_human"]`` is the operator's command (cast to
    the action space's dtype) unless a wrapper below already set it (the value closest to the
    environment is kept: it knows best what was received and executed).
    ``info["command_age"]`` is the age in steps of the executed command (-1: nothing arrived
    yet) and ``info["packet_dropped"]`` whether this step's packet was lost.

    An action that is not an array of real numbers of the action space's shape (bool,
    complex, string), or that holds NaN or inf, raises ``TypeError`` / ``ValueError`` at the
    step that receives it, before anything is buffered or drawn: the channel is left as it
    was, so the next valid step continues as if the bad one had never been sent. Finite
    out-of-range values travel unchanged (the env clips them and reports what it applied).

    Args:
        env: an environment with a ``Box`` action space.
        delay: fixed delay in control steps (int >= 0).
        delay_s: the delay in seconds instead, rounded to steps of ``env.unwrapped.dt``.
        jitter: maximum extra random delay in steps (int >= 0).
        jitter_s: the jitter in seconds instead (rounded to steps).
        drop_prob: probability in ``[0, 1)`` that a packet is lost.
        seed: optional seed of the channel stream (see the module docstring).
    """

    def __init__(
        self,
        env: gym.Env,
        delay: int = 0,
        *,
        delay_s: float | None = None,
        jitter: int = 0,
        jitter_s: float | None = None,
        drop_prob: float = 0.0,
        seed: int | None = None,
    ):
        gym.utils.RecordConstructorArgs.__init__(self, delay=delay, delay_s=delay_s, jitter=jitter,
                                                 jitter_s=jitter_s, drop_prob=drop_prob, seed=seed)
        super().__init__(env)
        if not isinstance(env.action_space, spaces.Box):
            raise TypeError(f"CommandLatency needs a Box action space, got {env.action_space}")
        self.delay = _steps("delay", delay, delay_s, "delay_s", env)
        self.jitter = _steps("jitter", jitter, jitter_s, "jitter_s", env)
        if not (isinstance(drop_prob, (int, float)) and 0.0 <= drop_prob < 1.0):
            raise ValueError(f"drop_prob={drop_prob!r} must be a probability in [0, 1) "
                             "(1 would drop every command)")
        self.drop_prob = float(drop_prob)
        if seed is not None and (isinstance(seed, bool) or int(seed) != seed or seed < 0):
            raise ValueError(f"seed={seed!r} must be a non-negative int or None")
        self.seed = None if seed is None else int(seed)
        self._rng: np.random.Generator | None = None
        self._zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        self._reset_channel()

    def _reset_channel(self) -> None:
        self._t = 0
        self._pending: list[tuple[int, int, np.ndarray]] = []  # (arrival step, send step, command)
        self._held = self._zero.copy()
        self._held_sent = -1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            entropy = [int(seed), _LATENCY_TAG] if self.seed is None else [self.seed, int(seed), _LATENCY_TAG]
            self._rng = np.random.default_rng(np.random.SeedSequence(entropy))
        elif self._rng is None:
            self._rng = np.random.default_rng(
                None if self.seed is None else np.random.SeedSequence([self.seed, _LATENCY_TAG]))
        self._reset_channel()
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        if self._rng is None:
            raise RuntimeError("call reset() before step()")
        # validated before any state changes: a rejected action leaves the channel untouched
        u = check_action(action, self.action_space, "CommandLatency", dtype=self.action_space.dtype)
        t = self._t
        # draw both numbers every step: the stream does not depend on which branch is taken
        dropped = bool(self._rng.random() < self.drop_prob)
        extra = int(self._rng.integers(0, self.jitter + 1))
        if not dropped:
            self._pending.append((t + self.delay + extra, t, u))
        arrived = [p for p in self._pending if p[0] <= t]
        if arrived:
            self._pending = [p for p in self._pending if p[0] > t]
            newest = max(arrived, key=lambda p: p[1])
            if newest[1] > self._held_sent:
                self._held_sent, self._held = newest[1], newest[2]
        executed = self._held.copy()
        self._t += 1
        obs, reward, terminated, truncated, info = self.env.step(executed)
        info.setdefault("u_human", u)
        info.setdefault("u_exec", executed)
        info["command_age"] = t - self._held_sent if self._held_sent >= 0 else -1
        info["packet_dropped"] = dropped
        return obs, reward, terminated, truncated, info


class ObservationDelay(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The operator sees observations (and perception in ``info``) ``delay`` steps old.

    The observation returned at step ``t`` is the one of step ``t - delay`` (the reset
    observation until ``delay`` steps have passed). The ``info`` entries named in
    ``delayed_info_keys`` (by default the perceived components ``candidates`` and the
    ``intent`` with its robot-frame target point, so that they stay consistent with the
    observation) are delayed likewise; reward, termination and every other ``info`` entry
    are current. Place a :class:`~sa_gym.wrappers.DemonstrationRecorder` outside this
    wrapper to record what the operator saw, inside it to record the true state. With a
    ``Box`` action space, a bad action (as for :class:`CommandLatency`) raises at this
    wrapper before the env steps, and the buffer is left as it was.

    Args:
        env: any environment.
        delay: observation delay in control steps (int >= 0).
        delay_s: the delay in seconds instead (rounded to steps of ``env.unwrapped.dt``).
        delayed_info_keys: ``info`` keys delayed with the observation.
    """

    def __init__(self, env: gym.Env, delay: int = 0, *, delay_s: float | None = None,
                 delayed_info_keys: tuple[str, ...] = ("candidates", "intent")):
        gym.utils.RecordConstructorArgs.__init__(self, delay=delay, delay_s=delay_s,
                                                 delayed_info_keys=delayed_info_keys)
        super().__init__(env)
        self.delay = _steps("delay", delay, delay_s, "delay_s", env)
        if isinstance(delayed_info_keys, str) or not all(isinstance(k, str) for k in delayed_info_keys):
            raise TypeError(f"delayed_info_keys={delayed_info_keys!r} must be a tuple of info key strings")
        self.delayed_info_keys = tuple(delayed_info_keys)
        self._buffer: deque = deque(maxlen=self.delay + 1)
        self._box_actions = isinstance(env.action_space, spaces.Box)

    def _snapshot(self, obs, info) -> tuple[Any, dict]:
        # copies in and out: the caller owns what it is given (gymnasium's env checker)
        return copy.deepcopy(obs), {k: copy.deepcopy(info[k]) for k in self.delayed_info_keys if k in info}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._buffer.clear()
        snap = self._snapshot(obs, info)
        self._buffer.extend([snap] * (self.delay + 1))
        return obs, info

    def step(self, action):
        if not self._buffer:
            raise RuntimeError("call reset() before step()")
        if self._box_actions:
            check_action(action, self.action_space, "ObservationDelay")  # the action itself is passed on
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._buffer.append(self._snapshot(obs, info))
        old_obs, old_info = copy.deepcopy(self._buffer[0])
        info.update(old_info)
        return old_obs, reward, terminated, truncated, info


def _steps(name: str, steps: int, seconds: float | None, sname: str, env: gym.Env) -> int:
    if seconds is not None:
        if steps:
            raise ValueError(f"give either {name}={steps!r} (steps) or {sname}={seconds!r} (seconds), not both")
        dt = getattr(env.unwrapped, "dt", None)
        if not dt:
            raise ValueError(f"{sname}={seconds!r} needs env.unwrapped.dt (the control period); this env has "
                             f"none, so give {name} in steps instead")
        if not (isinstance(seconds, (int, float)) and np.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"{sname}={seconds!r} must be a finite number of seconds >= 0")
        return int(round(seconds / float(dt)))
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ValueError(f"{name}={steps!r} must be a non-negative integer number of control steps "
                         f"(or give {sname} in seconds)")
    return int(steps)


__all__ = ["CommandLatency", "ObservationDelay"]
