"""Human-performance counters of the paper's Fig. 8: completion time, actions, erroneous actions.

Pure Python, no MuJoCo; updated once per control step by the environment.

**Action** (lever activation onset). Each lever ``j`` has a direction state ``s_j`` in
{-1, 0, +1}: it becomes ``sign(u_j)`` when ``|u_j| >= on_threshold``, returns to 0 when
``|u_j| < off_threshold`` (hysteresis, ``off_threshold <= on_threshold``) and keeps its value in
between. An onset is a change of ``s_j`` to a non-zero value (0 -> +-1, or a reversal +1 <-> -1
without passing through the dead band). Defaults: on 0.2, off 0.1 of full lever.

**Erroneous action**, one of:

- a *wrong-direction onset*: an onset on lever ``j`` in direction ``s`` that is needed neither
  for the current target key pose ``q*`` (the key pose the ground-truth phase heads for) nor for
  the following one ``q**`` (anticipating the next pose, as skilled operators overlap motions,
  is not an error). It is *needed* for a target ``q_t`` when ``s * (q_t[j] - q[j]) >
  joint_tolerance[j]``. So moving a joint away from both targets, or moving a joint that is
  already within tolerance of both, is an error (default tolerances 0.02 rad, bucket 0.03 rad);
- a *collision onset*: the arm starts touching the truck or the ground (one per contact kind
  and start of contact);
- a *spill event* (see :mod:`sa_gym.envs.excavator.soil`).

**Completion time**: the time at which the task succeeded, ``None`` before (not ``nan``, so
that two identical runs compare equal).
**Cycle**: from the end of the previous cycle (or the reset) to the moment the bucket is empty
after a dump. Per-cycle lists hold the completed cycles; the running cycle's figures are the
``current_*`` entries.
"""

from __future__ import annotations

from dataclasses import dataclass

from sa_gym.envs._params import real, reals, set_fields


@dataclass(frozen=True)
class CounterConfig:
    on_threshold: float = 0.2
    off_threshold: float = 0.1
    joint_tolerance: tuple[float, float, float, float] = (0.02, 0.02, 0.02, 0.03)

    def __post_init__(self) -> None:
        set_fields(self, on_threshold=real("CounterConfig.on_threshold", self.on_threshold),
                   off_threshold=real("CounterConfig.off_threshold", self.off_threshold),
                   joint_tolerance=reals("CounterConfig.joint_tolerance", self.joint_tolerance, 4, low=0.0,
                                         fix="radians"))
        if not (0.0 <= self.off_threshold <= self.on_threshold <= 1.0):
            raise ValueError(
                f"CounterConfig: need 0 <= off_threshold ({self.off_threshold}) <= on_threshold "
                f"({self.on_threshold}) <= 1"
            )
        if len(self.joint_tolerance) != 4 or not all(t >= 0 for t in self.joint_tolerance):
            raise ValueError(
                f"CounterConfig.joint_tolerance={self.joint_tolerance!r} must be 4 non-negative angles"
            )


def lever_onsets(levers, state: list[int], config: CounterConfig) -> list[int]:
    """Update the lever direction ``state`` in place; return the onset direction per lever (0 = none)."""
    on, off = config.on_threshold, config.off_threshold
    out = [0, 0, 0, 0]
    for j in range(4):
        u = levers[j]
        a = abs(u)
        if a >= on:
            s = 1 if u > 0 else -1
            if s != state[j]:
                out[j] = s
            state[j] = s
        elif a < off:
            state[j] = 0
    return out


def onset_is_erroneous(j: int, direction: int, q, target, next_target, config: CounterConfig) -> bool:
    """Is an onset on lever ``j`` in ``direction`` needed for neither target (see module doc)?"""
    tol = config.joint_tolerance[j]
    return not (direction * (target[j] - q[j]) > tol or direction * (next_target[j] - q[j]) > tol)


class PerformanceCounters:
    """Episode and per-cycle counters; :meth:`update` once per control step."""

    def __init__(self, config: CounterConfig | None = None) -> None:
        self.config = config if config is not None else CounterConfig()
        self.reset()

    def reset(self) -> None:
        self.time = 0.0
        self.actions = 0
        self.wrong_direction = 0
        self.collisions = 0
        self.spills = 0
        self.completion_time: float | None = None
        self.cycle_times: list[float] = []
        self.cycle_actions: list[int] = []
        self.cycle_erroneous: list[int] = []
        self._lever_state = [0, 0, 0, 0]
        self._cycle_start = 0.0
        self._cycle_actions0 = 0
        self._cycle_err0 = 0

    @property
    def erroneous_actions(self) -> int:
        return self.wrong_direction + self.collisions + self.spills

    def update(self, levers, q, target, next_target, new_collisions: int, new_spills: int,
               cycle_completed: bool, success: bool, dt: float) -> int:
        """Count one step; return the number of erroneous actions in it.

        ``q``/``target``/``next_target``: joint angles before the step's motion and the two
        targets the ground-truth phase gave at that moment.
        """
        self.time += dt
        errors = 0
        onsets = lever_onsets(levers, self._lever_state, self.config)
        for j in range(4):
            if onsets[j]:
                self.actions += 1
                if onset_is_erroneous(j, onsets[j], q, target, next_target, self.config):
                    self.wrong_direction += 1
                    errors += 1
        self.collisions += new_collisions
        self.spills += new_spills
        errors += new_collisions + new_spills
        if cycle_completed:
            self.cycle_times.append(self.time - self._cycle_start)
            self.cycle_actions.append(self.actions - self._cycle_actions0)
            self.cycle_erroneous.append(self.erroneous_actions - self._cycle_err0)
            self._cycle_start = self.time
            self._cycle_actions0 = self.actions
            self._cycle_err0 = self.erroneous_actions
        if success and self.completion_time is None:
            self.completion_time = self.time
        return errors

    def as_dict(self) -> dict:
        """A fresh ``info["counters"]`` dict (lists copied to tuples)."""
        err = self.erroneous_actions
        return {
            "time": self.time,
            "completion_time": self.completion_time,
            "actions": self.actions,
            "erroneous_actions": err,
            "wrong_direction": self.wrong_direction,
            "collisions": self.collisions,
            "spills": self.spills,
            "cycle_times": tuple(self.cycle_times),
            "cycle_actions": tuple(self.cycle_actions),
            "cycle_erroneous": tuple(self.cycle_erroneous),
            "current_cycle_time": self.time - self._cycle_start,
            "current_cycle_actions": self.actions - self._cycle_actions0,
            "current_cycle_erroneous": err - self._cycle_err0,
        }
