"""Simulated excavator operators: a scripted expert, novices, and a guided novice.

All follow the project's operator protocol: ``reset(seed=None)`` and ``act(obs, info) ->
np.ndarray`` (the four levers, float32, in [-1, 1]). They read only the observation and the
``info`` of :class:`~sa_gym.envs.excavator.env.ExcavatorTruckLoadingEnv` -- ``obs["joint_pos"]``,
``obs["joint_vel"]``, ``info["phase_index"]``, ``info["cycle"]``, ``info["key_poses"]`` (the six
key poses of the cycle, which a trained operator knows from the task description) and, for the
guided novice, a hint -- and never touch the simulator. Randomness comes from each operator's
own generator, seeded by ``seed`` at construction or ``reset(seed=...)``.

- :class:`ExcavatorExpert` passes through the six key poses with minimum-jerk joint motions
  whose durations share out ``cycle_time`` in proportion to the travel time each segment needs
  at full lever; ``cycle_time`` is its speed parameter. :data:`FIG7_VARIANTS` holds the
  settings of the paper's Fig. 7 data sets.
- :class:`ExcavatorNovice` moves one lever at a time (``max_levers``) at a fixed lever
  magnitude, hesitates, grabs the wrong lever, releases late (overshoot) and corrects each
  overshoot more carefully, does not know the pose
  sequence and searches for it, and improves after every completed cycle; the traits are an
  :class:`ExcavatorNoviceProfile` (presets in :data:`NOVICE_PROFILES`).
- :class:`GuidedExcavatorNovice` is a novice that takes its target pose from a hint (the
  paper's flash cards, its Sec. 4.2) instead of searching; see its docstring for where the hint
  is read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from sa_gym.envs.excavator.model import ExcavatorGeometry, HydraulicsParams, joint_angles_from_pose
from sa_gym.envs.excavator.phases import LOWER as _LOWER

_NJ = 4
#: smallest lever a novice uses (above the 0.2 action-onset threshold)
_MIN_LEVER = 0.3


def _min_jerk(tau: float) -> tuple[float, float]:
    """Minimum-jerk profile ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` and ``ds/dtau``."""
    if tau <= 0.0:
        return 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - 2.0 * tau + t2)


def _check_key(info: dict, key: str):
    try:
        return info[key]
    except (KeyError, TypeError) as exc:
        raise ValueError(
            f"info has no {key!r}: excavator operators need the info dict of "
            "ExcavatorTruckLoadingEnv (pass the info returned by reset/step)"
        ) from exc


class ExcavatorExpert:
    """Scripted skilled operator: six key poses per cycle, smooth, at a chosen pace.

    Per phase (from ``info["phase_index"]``) it plans a minimum-jerk joint trajectory from the
    current joint angles to the phase's key pose over ``T_k = cycle_time * n_k / sum(n)``, with
    ``n_k = max_j |dq_kj| / max_speed_j`` the full-lever travel time of segment ``k`` of the
    cycle; the levers are the feed-forward velocity (evaluated ``lag`` ahead, to cancel the
    hydraulic lag) plus a proportional correction ``feedback_gain * (q_des - q)``, over
    ``max_speed``. The first cycle starts above the pile (no swing back), so it is about a
    quarter shorter than ``cycle_time``.

    Parameters
    ----------
    cycle_time : float
        Seconds per full loading cycle (the speed parameter). The levers saturate below about
        ``1.9 * sum(n)`` (~13 s with the default model); shorter values are still accepted and
        then run at full lever.
    control_dt : float
        Seconds per ``act`` call (the env's ``control_dt``).
    max_speed, lag : the env's hydraulics (``HydraulicsParams`` defaults).
    feedback_gain : float
        1/s, proportional correction of the tracking error.
    lever_noise : float
        Standard deviation of Gaussian noise added to each lever (0 = none).
    min_segment : float
        Shortest segment duration (s).
    approach_time : float
        Shortest duration (s) of the ``lower`` segment, the approach of the edge to the pile:
        skilled operators slow down before the bucket touches the soil instead of driving the
        last, short stretch at the pace of the long swings (0 = no special approach; the
        ``lower`` phase ends at soil contact, a little before its key pose).
    seed : int or None
        Seed of the noise generator (``reset(seed)`` re-seeds).
    """

    def __init__(self, cycle_time: float = 15.0, control_dt: float = 0.1,
                 max_speed: tuple[float, ...] = HydraulicsParams().max_speed,
                 lag: float = HydraulicsParams().lag, feedback_gain: float = 2.0,
                 lever_noise: float = 0.0, min_segment: float = 0.5,
                 approach_time: float = 4.0, seed: int | None = None) -> None:
        for name, v in (("cycle_time", cycle_time), ("control_dt", control_dt),
                        ("min_segment", min_segment)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} must be a positive number of seconds")
        if not (math.isfinite(approach_time) and approach_time >= 0):
            raise ValueError(f"approach_time={approach_time!r} must be >= 0 seconds")
        if not (math.isfinite(lever_noise) and lever_noise >= 0):
            raise ValueError(f"lever_noise={lever_noise!r} must be >= 0")
        if len(max_speed) != _NJ or not all(v > 0 for v in max_speed):
            raise ValueError(f"max_speed={max_speed!r} must be 4 positive joint speeds (rad/s)")
        self.cycle_time = float(cycle_time)
        self.control_dt = float(control_dt)
        self.max_speed = tuple(float(v) for v in max_speed)
        self.lag = float(lag)
        self.feedback_gain = float(feedback_gain)
        self.lever_noise = float(lever_noise)
        self.min_segment = float(min_segment)
        self.approach_time = float(approach_time)
        self.seed = seed
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(self.seed if seed is None else seed)
        self._segment_key = None
        self._t = 0.0

    def segment_durations(self, key_poses: np.ndarray) -> np.ndarray:
        """Duration of each phase's segment (key pose ``k-1`` -> ``k``) for this ``cycle_time``."""
        kp = np.asarray(key_poses, dtype=float)
        n = np.abs(kp - np.roll(kp, 1, axis=0)) / np.asarray(self.max_speed)
        n = n.max(axis=1)
        T = np.maximum(self.cycle_time * n / n.sum(), self.min_segment)
        T[_LOWER] = max(T[_LOWER], self.approach_time)
        return T

    def act(self, obs, info) -> np.ndarray:
        q = np.asarray(obs["joint_pos"], dtype=float)
        phase = int(_check_key(info, "phase_index"))
        key = (phase, int(_check_key(info, "cycle")))
        if key != self._segment_key:
            kp = np.asarray(_check_key(info, "key_poses"), dtype=float)
            self._segment_key = key
            self._q0 = q.copy()
            self._q1 = kp[phase].copy()
            self._T = float(self.segment_durations(kp)[phase])
            self._t = 0.0
        self._t += self.control_dt
        s, _ = _min_jerk(self._t / self._T)
        _, ds_ahead = _min_jerk((self._t + self.lag) / self._T)
        dq = self._q1 - self._q0
        q_des = self._q0 + dq * s
        v = dq * (ds_ahead / self._T) + self.feedback_gain * (q_des - q)
        u = v / np.asarray(self.max_speed)
        if self.lever_noise > 0:
            u = u + self._rng.normal(0.0, self.lever_noise, size=_NJ)
        return np.clip(u, -1.0, 1.0).astype(np.float32)


#: The paper's Fig. 7 data sets: expert ``cycle_time``, env keyword arguments and the intended
#: total duration. Phases end as soon as their key pose is within tolerance and the first
#: cycle has no swing back, so a cycle takes less than ``cycle_time``: the values were
#: calibrated on the default model with the default ``approach_time`` (two cycles take
#: ~1.35-1.43 ``cycle_time``, one ~0.57) and a test checks the durations.
FIG7_VARIANTS: dict[str, dict] = {
    "two_cycles_50s": {"cycle_time": 37.0, "env_kwargs": {"n_cycles": 2}, "total_time": 50.0},
    "two_cycles_30s": {"cycle_time": 21.0, "env_kwargs": {"n_cycles": 2}, "total_time": 30.0},
    "one_cycle_30s": {"cycle_time": 53.0, "env_kwargs": {"n_cycles": 1}, "total_time": 30.0},
}


@dataclass(frozen=True)
class ExcavatorNoviceProfile:
    """Traits of a simulated novice (probabilities per event, times in seconds).

    After each completed cycle every error probability and delay is multiplied by
    ``(1 - learning_rate)`` and the unknown part of ``sequence_knowledge`` shrinks by the same
    factor: the novice improves over cycles.
    """

    hesitation_prob: float = 0.6  #: chance of pausing before working toward a new target
    hesitation_time: float = 1.5  #: mean pause (exponential)
    wrong_lever_prob: float = 0.15  #: chance that a lever onset grabs a wrong lever
    wrong_lever_time: float = 0.5  #: time until the wrong lever is noticed and released
    reaction_delay: float = 0.3  #: a lever is released this late after its joint reached the target
    lever_magnitude: float = 0.8  #: bang-bang lever amplitude
    max_levers: int = 1  #: levers moved at the same time
    precision: float = 0.08  #: rad; a joint within this of its target counts as there
    sequence_knowledge: float = 0.5  #: chance of choosing the right next key pose
    patience: float = 1.5  #: time at a target without progress before trying another
    switch_pause: float = 0.3  #: pause between one lever and the next
    lever_noise: float = 0.05  #: std of Gaussian noise on an active lever
    learning_rate: float = 0.3  #: improvement per completed cycle

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "max_levers":
                if not (isinstance(v, int) and 1 <= v <= 4):
                    raise ValueError(f"ExcavatorNoviceProfile.max_levers={v!r} must be 1..4")
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"ExcavatorNoviceProfile.{f.name}={v!r} must be finite and >= 0")
            if f.name.endswith("_prob") or f.name in ("sequence_knowledge", "learning_rate",
                                                       "lever_magnitude"):
                if v > 1:
                    raise ValueError(f"ExcavatorNoviceProfile.{f.name}={v!r} must be in [0, 1]")
        if self.lever_magnitude < 0.25:
            raise ValueError(
                f"ExcavatorNoviceProfile.lever_magnitude={self.lever_magnitude} must be >= 0.25 "
                "(the action-onset threshold is 0.2)"
            )
        if self.precision <= 0:
            raise ValueError("ExcavatorNoviceProfile.precision must be > 0 rad")

    def after_cycles(self, n: int) -> ExcavatorNoviceProfile:
        """The profile after ``n`` completed cycles of practice."""
        k = (1.0 - self.learning_rate) ** n
        return ExcavatorNoviceProfile(
            hesitation_prob=self.hesitation_prob * k,
            hesitation_time=self.hesitation_time * k,
            wrong_lever_prob=self.wrong_lever_prob * k,
            wrong_lever_time=self.wrong_lever_time,
            reaction_delay=self.reaction_delay * k,
            lever_magnitude=self.lever_magnitude,
            max_levers=self.max_levers,
            precision=self.precision,
            sequence_knowledge=1.0 - (1.0 - self.sequence_knowledge) * k,
            patience=self.patience,
            switch_pause=self.switch_pause * k,
            lever_noise=self.lever_noise,
            learning_rate=self.learning_rate,
        )


#: Named novice profiles, from the paper's "novice" (learned the levers, told the task) to
#: a "trained" operator who still works one lever at a time.
NOVICE_PROFILES: dict[str, ExcavatorNoviceProfile] = {
    "novice": ExcavatorNoviceProfile(),
    "beginner": ExcavatorNoviceProfile(
        hesitation_prob=0.8, hesitation_time=2.5, wrong_lever_prob=0.25, reaction_delay=0.5,
        lever_magnitude=1.0, precision=0.1, sequence_knowledge=0.3, learning_rate=0.2,
    ),
    "trained": ExcavatorNoviceProfile(
        hesitation_prob=0.2, hesitation_time=0.8, wrong_lever_prob=0.05, reaction_delay=0.15,
        lever_magnitude=0.7, max_levers=2, precision=0.06, sequence_knowledge=0.9,
        switch_pause=0.15,
        learning_rate=0.3,
    ),
}


def novice_profile(name: str) -> ExcavatorNoviceProfile:
    """A preset from :data:`NOVICE_PROFILES` by name."""
    try:
        return NOVICE_PROFILES[name]
    except KeyError:
        raise ValueError(
            f"unknown novice profile {name!r}; choose one of {sorted(NOVICE_PROFILES)}"
        ) from None


class ExcavatorNovice:
    """Unguided novice: knows the six key poses but not their order (see the profile).

    At every new phase (``info["phase_index"]``) the novice picks a target key pose -- the right
    one with probability ``sequence_knowledge``, otherwise a wrong one it has not tried yet --,
    maybe hesitates, then drives the joint with the longest full-lever travel time (up to
    ``max_levers`` joints) with a bang-bang lever until it is within ``precision``, releasing it
    ``reaction_delay`` late; reversing a joint to correct an overshoot halves that joint's lever
    (not below 0.3) and its release delay until the next target. A lever onset grabs a wrong
    lever with ``wrong_lever_prob``. If the
    target is reached and the phase does not change within ``patience``, the novice searches:
    it tries another key pose (or, at the right one, fine-adjusts with half the tolerance).
    A joint that does not move although its lever is held (blocked by the truck or the ground)
    is left alone for a while.
    """

    def __init__(self, profile: ExcavatorNoviceProfile | str = "novice", control_dt: float = 0.1,
                 max_speed: tuple[float, ...] = HydraulicsParams().max_speed,
                 seed: int | None = None) -> None:
        self.profile = novice_profile(profile) if isinstance(profile, str) else profile
        if not isinstance(self.profile, ExcavatorNoviceProfile):
            raise TypeError(
                f"profile must be an ExcavatorNoviceProfile or a preset name, got {profile!r}"
            )
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise ValueError(f"control_dt={control_dt!r} must be a positive number of seconds")
        self.control_dt = float(control_dt)
        self.max_speed = np.asarray(max_speed, dtype=float)
        self.seed = seed
        self.reset(seed)

    # -- protocol

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(self.seed if seed is None else seed)
        self._phase_key = None
        self._cycle = 0
        self._p = self.profile
        self._target = None
        self._pause = 0.0
        self._wrong = None  # (joint, direction, time left)
        self._active: list[int] = []
        self._dir = np.zeros(_NJ)
        self._release = np.full(_NJ, -1.0)  # countdown after the joint passed its target
        self._blocked = np.zeros(_NJ)
        self._still = np.zeros(_NJ)
        self._wait = 0.0
        self._tol = self._p.precision
        self._tried: set[int] = set()
        self._correct = False
        self._care = np.ones(_NJ)
        self._last_dir = np.zeros(_NJ)

    def act(self, obs, info) -> np.ndarray:
        dt = self.control_dt
        q = np.asarray(obs["joint_pos"], dtype=float)
        qd = np.asarray(obs["joint_vel"], dtype=float)
        phase = int(_check_key(info, "phase_index"))
        cycle = int(_check_key(info, "cycle"))
        if cycle != self._cycle:
            self._cycle = cycle
            self._p = self.profile.after_cycles(cycle)
        hint = self._hint_target(obs, info)
        if (phase, cycle) != self._phase_key or (hint is not None and self._target is not None
                                                 and np.abs(hint - self._target).max() > 1e-6):
            self._phase_key = (phase, cycle)
            self._new_target(phase, info, hint)
        u = np.zeros(_NJ)
        if self._pause > 0:
            self._pause -= dt
            self._dir[:] = 0
            return u.astype(np.float32)
        if self._wrong is not None:
            j, s, left = self._wrong
            u[j] = s * self._p.lever_magnitude
            self._wrong = (j, s, left - dt) if left - dt > 0 else None
            if self._wrong is None:
                self._pause = self._p.switch_pause
            return np.clip(u, -1, 1).astype(np.float32)

        e = self._target - q
        self._blocked = np.maximum(self._blocked - dt, 0.0)
        # keep driving active joints until they pass the target, then release late (overshoot)
        still_active = []
        for j in self._active:
            if self._release[j] >= 0:
                self._release[j] -= dt
                if self._release[j] < 0:
                    self._dir[j] = 0
                    continue
            elif self._dir[j] * e[j] <= self._tol:
                # a careful (slowed-down) lever is released more promptly
                self._release[j] = self._p.reaction_delay * self._care[j]
            # a held lever that does not move its joint: blocked
            self._still[j] = self._still[j] + dt if abs(qd[j]) < 0.05 else 0.0
            if self._still[j] > 1.0 and self._release[j] < 0:
                self._blocked[j] = 3.0
                self._dir[j] = 0
                self._still[j] = 0.0
                continue
            still_active.append(j)
        if len(still_active) < len(self._active):
            self._pause = max(self._pause, self._p.switch_pause)
        self._active = still_active
        if self._pause > 0:
            return self._levers(u)

        todo = [j for j in range(_NJ) if abs(e[j]) > self._tol and self._blocked[j] <= 0
                and j not in self._active]
        if not self._active and not todo:
            self._at_target(phase, info)
            return u.astype(np.float32)
        self._wait = 0.0
        while todo and len(self._active) < self._p.max_levers:
            j = max(todo, key=lambda k: abs(e[k]) / self.max_speed[k])
            todo.remove(j)
            if self._rng.random() < self._p.wrong_lever_prob:
                wrong = [k for k in range(_NJ) if k != j]
                jw = int(self._rng.choice(wrong))
                self._wrong = (jw, float(self._rng.choice([-1.0, 1.0])), self._p.wrong_lever_time)
                self._dir[:] = 0
                self._active = []
                return self.act_wrong(u)
            self._active.append(j)
            d = 1.0 if e[j] > 0 else -1.0
            if self._last_dir[j] == -d:  # correcting an overshoot: more carefully this time
                self._care[j] = max(self._care[j] * 0.5, 0.0)
            self._last_dir[j] = d
            self._dir[j] = d
            self._release[j] = -1.0
            self._still[j] = 0.0
        return self._levers(u)

    # -- helpers

    def act_wrong(self, u: np.ndarray) -> np.ndarray:
        j, s, _ = self._wrong
        u[j] = s * self._p.lever_magnitude
        return np.clip(u, -1, 1).astype(np.float32)

    def _levers(self, u: np.ndarray) -> np.ndarray:
        for j in self._active:
            u[j] = self._dir[j] * max(self._p.lever_magnitude * self._care[j], _MIN_LEVER)
            if self._p.lever_noise > 0:
                u[j] += self._rng.normal(0.0, self._p.lever_noise)
        return np.clip(u, -1, 1).astype(np.float32)

    def _hint_target(self, obs, info) -> np.ndarray | None:
        return None

    def _new_target(self, phase: int, info: dict, hint: np.ndarray | None) -> None:
        kp = np.asarray(_check_key(info, "key_poses"), dtype=float)
        self._tol = self._p.precision
        self._wait = 0.0
        self._active = []
        self._dir[:] = 0
        self._care = np.ones(_NJ)
        self._last_dir = np.zeros(_NJ)
        if hint is not None:
            self._target, self._correct = hint, True
        else:
            self._tried = set()
            self._choose(phase, kp)
        if self._rng.random() < self._p.hesitation_prob:
            self._pause = float(self._rng.exponential(self._p.hesitation_time))

    def _choose(self, phase: int, kp: np.ndarray) -> None:
        others = [k for k in range(len(kp)) if k != phase and k not in self._tried]
        if not others or self._rng.random() < self._p.sequence_knowledge:
            k = phase
        else:
            k = int(self._rng.choice(others))
        self._tried.add(k)
        self._target, self._correct = kp[k].copy(), k == phase

    def _at_target(self, phase: int, info: dict) -> None:
        self._wait += self.control_dt
        if self._wait < self._p.patience:
            return
        self._wait = 0.0
        if self._correct:
            self._tol = max(self._tol * 0.5, 0.01)  # fine adjustment, carefully
            self._care = np.minimum(self._care, 0.5)
        else:
            self._choose(phase, np.asarray(info["key_poses"], dtype=float))
            if self._rng.random() < self._p.hesitation_prob:
                self._pause = float(self._rng.exponential(self._p.hesitation_time))


class GuidedExcavatorNovice(ExcavatorNovice):
    """A novice that follows the target pose of a hint (flash card) when there is one.

    The target pose is read, in this order, from

    1. ``obs[hint_key]`` (default ``"hint"``), when the observation has that key: the slice
       ``hint_slice`` (default the first four entries) is the target pose, task-space
       ``(h, r, theta, beta)`` if ``hint_space="task"`` (converted with the closed-form IK of
       ``geometry``) or joint angles if ``hint_space="joint"``;
    2. ``info["hint_target_pose"]``, a task-space pose, when present;
    3. ``info["target_pose"]`` -- the environment's ground-truth target of the current phase,
       i.e. a perfect flash card -- when ``oracle_hint=True`` (default).

    Without any of these it behaves like :class:`ExcavatorNovice`. A hint that changes while the
    phase does not (a recogniser updating its card) also makes the novice retarget. An
    all-zero hint (``SubgoalHintWrapper`` mode ``"none"``) is no hint.
    """

    def __init__(self, profile: ExcavatorNoviceProfile | str = "novice", control_dt: float = 0.1,
                 max_speed: tuple[float, ...] = HydraulicsParams().max_speed,
                 seed: int | None = None, hint_key: str = "hint",
                 hint_slice: tuple[int, int] = (0, 4), hint_space: str = "task",
                 oracle_hint: bool = True, geometry: ExcavatorGeometry | None = None) -> None:
        if hint_space not in ("task", "joint"):
            raise ValueError(f"hint_space={hint_space!r} must be 'task' or 'joint'")
        if len(hint_slice) != 2 or hint_slice[1] - hint_slice[0] != 4:
            raise ValueError(f"hint_slice={hint_slice!r} must select 4 entries, e.g. (0, 4)")
        self.hint_key = hint_key
        self.hint_slice = tuple(int(i) for i in hint_slice)
        self.hint_space = hint_space
        self.oracle_hint = bool(oracle_hint)
        self.geometry = geometry if geometry is not None else ExcavatorGeometry()
        super().__init__(profile, control_dt, max_speed, seed)

    def _hint_target(self, obs, info) -> np.ndarray | None:
        pose, space = None, "task"
        if isinstance(obs, dict) and self.hint_key in obs:
            a, b = self.hint_slice
            pose, space = np.asarray(obs[self.hint_key], dtype=float).reshape(-1)[a:b], self.hint_space
        elif "hint_target_pose" in info:
            pose = np.asarray(info["hint_target_pose"], dtype=float)
        elif self.oracle_hint and "target_pose" in info:
            pose = np.asarray(info["target_pose"], dtype=float)
        if pose is None:
            return None
        if pose.shape != (4,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"hint target pose must be 4 finite numbers, got {pose!r}")
        if not np.any(pose):  # mode "none": the card is blank
            return None
        if space == "joint":
            return pose.copy()
        return joint_angles_from_pose(*pose, self.geometry)
