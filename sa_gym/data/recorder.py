"""`DemonstrationRecorder`: record demonstrations without touching them (after Minari's
``DataCollector``). Its overhead is measured by :func:`sa_gym.bench.bench_recording`."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sa_gym.data.dataset import DemoDataset, Episode

#: assistance / channel telemetry recorded per step whenever a wrapper puts it in ``info``
TELEMETRY_KEYS: tuple[str, ...] = ("u_human", "u_auto", "u_exec", "alpha", "cluster", "component", "entropy")
#: further ``info`` entries recorded by default (indoor env outcome signals)
DEFAULT_EXTRA_INFO_KEYS: tuple[str, ...] = ("success", "collision", "task_progress")

StepCallback = Callable[..., Mapping[str, Any] | None]


class DemonstrationRecorder(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Record every episode as a frozen :class:`~sa_gym.data.Episode`; observe, never modify.

    ``reset`` and ``step`` return exactly what the wrapped env returned (the same objects):
    the recorder only reads and copies. Per step it records:

    * ``Episode.actions``: the operator's command, i.e. the action the recorder received,
      copied *before* it is passed down (nothing below can alter the record), as given:
      unclipped, undelayed, its own dtype;
    * ``Episode.executed``: what the environment applied, ``info["u_exec"]`` as reported
      below: the sa_gym envs report the command they applied after clipping it to their
      action space, and :class:`~sa_gym.wrappers.CommandLatency` /
      :class:`~sa_gym.wrappers.AssistanceWrapper` keep that value (they report what they
      sent down only when the env reports nothing); without any report, the action;
    * reward, terminated / truncated, the observation;
    * the candidate components (``info[candidates_key]``: points and distances per
      observation, ids and types once per episode);
    * ``Episode.infos``: the telemetry present in ``info`` (:data:`TELEMETRY_KEYS`: e.g.
      ``u_human``, the command the lowest wrapper reporting it received -- with an
      ``AssistanceWrapper`` under a ``CommandLatency`` that is the delayed command that
      reached the robot, not the operator's, which is ``Episode.actions``; ``u_exec`` again),
      the ``extra_info_keys`` and whatever ``step_callback`` returns.

    Per episode: the reset seed and options, scenario, env id, operator profile, ``dt``, and
    the ground-truth intent per observation (``info[k]`` for ``k`` in ``ground_truth_keys``)
    in the separate ``Episode.ground_truth`` field that learning code must not read. A step
    whose action is refused below (``TypeError`` / ``ValueError``) records nothing.

    An episode is closed when it terminates or truncates; a ``reset`` (or ``close``) during
    an episode closes it with ``metadata["interrupted"] = True`` (its flags are kept as the
    env reported them). Episodes without a step are dropped.

    Place the recorder OUTSIDE the channel / assistance wrappers (``Recorder(Assist(
    CommandLatency(env)))``): its action is then the operator's command, and ``u_exec`` comes
    from below.

    Args:
        env: the environment (Box or (nested) Dict observations).
        operator_profile: name of the operator profile, stored per episode (may be changed
            later through the attribute of the same name).
        extra_info_keys: further ``info`` keys to record per step when present.
        step_callback: ``f(env, obs, info, action, reward, terminated, truncated) -> dict``
            of extra per-step fields (names must not clash with recorded info keys).
        candidates_key: the ``info`` key of the candidate components (``None``: skip).
        ground_truth_keys: ``info`` keys holding hidden ground truth; a dict value
            contributes its entries (nested keys joined with ``/``).
        scenario: scenario name (default: ``env.unwrapped.scenario.name`` if it exists).
    """

    def __init__(
        self,
        env: gym.Env,
        operator_profile: str | None = None,
        extra_info_keys: tuple[str, ...] = DEFAULT_EXTRA_INFO_KEYS,
        *,
        step_callback: StepCallback | None = None,
        candidates_key: str | None = "candidates",
        ground_truth_keys: tuple[str, ...] = ("intent",),
        scenario: str | None = None,
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self, operator_profile=operator_profile, extra_info_keys=extra_info_keys, step_callback=step_callback,
            candidates_key=candidates_key, ground_truth_keys=ground_truth_keys, scenario=scenario)
        super().__init__(env)
        _check_space(env.observation_space, "observation_space")
        for name, keys in (("extra_info_keys", extra_info_keys), ("ground_truth_keys", ground_truth_keys)):
            if isinstance(keys, str) or not all(isinstance(k, str) for k in keys):
                raise TypeError(f"{name}={keys!r} must be a tuple of info key strings")
        if step_callback is not None and not callable(step_callback):
            raise TypeError(f"step_callback={step_callback!r} must be callable or None")
        self.operator_profile = operator_profile
        self.info_keys = tuple(dict.fromkeys((*TELEMETRY_KEYS, *extra_info_keys)))
        self.step_callback = step_callback
        self.candidates_key = candidates_key
        self.ground_truth_keys = tuple(ground_truth_keys)
        if scenario is None:
            sc = getattr(env.unwrapped, "scenario", None)
            scenario = getattr(sc, "name", None) if sc is not None else None
            scenario = scenario if isinstance(scenario, str) else None
        self.scenario = scenario
        self._episodes: list[Episode] = []
        self._cur: _EpisodeBuffer | None = None

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._close_episode(interrupted=True)
        obs, info = self.env.reset(seed=seed, options=options)
        spec = self.env.spec
        meta: dict[str, Any] = {}
        dt = getattr(self.env.unwrapped, "dt", None)
        if isinstance(dt, (int, float)):
            meta["dt"] = float(dt)
        buf = _EpisodeBuffer(seed=seed, options=dict(options or {}), metadata=meta,
                             env_id=None if spec is None else spec.id)
        buf.observations.append(_flatten_obs(obs))
        cand = info.get(self.candidates_key) if self.candidates_key else None
        if isinstance(cand, Mapping):
            buf.candidate_ids = tuple(str(c) for c in cand.get("ids", ()))
            buf.candidate_types = tuple(str(c) for c in cand.get("types", ()))
        self._record_perception(buf, info)
        self._cur = buf
        return obs, info

    def step(self, action):
        try:  # the operator's command as sent, before anything below can touch it
            sent = np.array(action, copy=True)
        except (TypeError, ValueError):  # not array-like: the env below gives the clear error
            sent = None
        obs, reward, terminated, truncated, info = self.env.step(action)
        buf = self._cur
        if buf is None:  # the env accepted a step without reset: nothing to attach it to
            return obs, reward, terminated, truncated, info
        a = np.array(action, copy=True) if sent is None else sent
        buf.actions.append(a)
        ex = info.get("u_exec")
        buf.executed.append(a if ex is None else np.array(ex, copy=True))
        buf.rewards.append(float(reward))
        buf.terminations.append(bool(terminated))
        buf.truncations.append(bool(truncated))
        buf.observations.append(_flatten_obs(obs))
        row: dict[str, Any] = {}
        for key in self.info_keys:
            if key in info and info[key] is not None:
                _flatten_into(row, key, info[key])
        if self.step_callback is not None:
            extra = self.step_callback(self.env, obs, info, action, reward, terminated, truncated)
            for key, value in dict(extra or {}).items():
                flat: dict[str, Any] = {}
                _flatten_into(flat, str(key), value)
                clash = set(flat) & set(row)
                if clash:
                    raise ValueError(f"step_callback field(s) {sorted(clash)} clash with recorded info keys; "
                                     "rename them")
                row.update(flat)
        buf.info_rows.append(row)
        self._record_perception(buf, info)
        if terminated or truncated:
            self._close_episode(interrupted=False)
        return obs, reward, terminated, truncated, info

    def close(self):
        self._close_episode(interrupted=True)
        super().close()

    # -- records ---------------------------------------------------------------------------
    @property
    def episodes(self) -> tuple[Episode, ...]:
        """The finished episodes so far (the one in progress is not included)."""
        return tuple(self._episodes)

    def dataset(self, metadata: Mapping[str, Any] | None = None) -> DemoDataset:
        """The finished episodes as a :class:`~sa_gym.data.DemoDataset`."""
        return DemoDataset(self._episodes, metadata)

    def clear(self) -> None:
        """Forget the finished episodes (the one in progress continues)."""
        self._episodes.clear()

    def annotate(self, **metadata: Any) -> None:
        """Add JSON-serialisable facts to the current episode's ``metadata`` (after ``reset``)."""
        if self._cur is None:
            raise RuntimeError("annotate() needs an episode in progress; call reset() first")
        self._cur.metadata.update(metadata)

    # -- internals -------------------------------------------------------------------------
    def _record_perception(self, buf: _EpisodeBuffer, info: Mapping[str, Any]) -> None:
        cand = info.get(self.candidates_key) if self.candidates_key else None
        row: dict[str, Any] = {}
        if cand is not None:
            for key in ("points", "distances"):
                if key in cand:
                    row[key] = np.array(cand[key], dtype=np.float64, copy=True)
        buf.candidate_rows.append(row)
        gt: dict[str, Any] = {}
        for key in self.ground_truth_keys:
            value = info.get(key)
            if value is None:
                continue
            if isinstance(value, Mapping):
                for sub, v in value.items():
                    _flatten_into(gt, str(sub), v)
            else:
                _flatten_into(gt, key, value)
        buf.gt_rows.append(gt)

    def _close_episode(self, *, interrupted: bool) -> None:
        buf, self._cur = self._cur, None
        if buf is None or not buf.actions:
            return
        if interrupted:
            buf.metadata["interrupted"] = True
        n = len(buf.actions)
        obs0 = buf.observations[0]
        if isinstance(obs0, dict):
            observations: Any = {k: _stack([o[k] for o in buf.observations], f"observation {k!r}")
                                 for k in obs0}
        else:
            observations = _stack(buf.observations, "observation")
        self._episodes.append(Episode(
            observations=observations,
            actions=_stack(buf.actions, "action"),
            executed=_stack(buf.executed, "executed command"),
            rewards=np.asarray(buf.rewards, dtype=np.float64),
            terminations=np.asarray(buf.terminations, dtype=bool),
            truncations=np.asarray(buf.truncations, dtype=bool),
            infos=_columns(buf.info_rows, n, "info"),
            candidates=_columns(buf.candidate_rows, n + 1, "candidates"),
            candidate_ids=buf.candidate_ids if buf.candidate_rows and buf.candidate_rows[0] else (),
            candidate_types=buf.candidate_types if buf.candidate_rows and buf.candidate_rows[0] else (),
            ground_truth=_columns(buf.gt_rows, n + 1, "ground truth"),
            seed=buf.seed,
            scenario=self.scenario,
            env_id=buf.env_id,
            operator_profile=self.operator_profile,
            options=buf.options,
            metadata=buf.metadata,
        ))


class _EpisodeBuffer:
    """Per-step lists of one episode in progress."""

    def __init__(self, *, seed, options, metadata, env_id):
        self.seed = seed
        self.options = options
        self.metadata = metadata
        self.env_id = env_id
        self.observations: list = []
        self.actions: list = []
        self.executed: list = []
        self.rewards: list = []
        self.terminations: list = []
        self.truncations: list = []
        self.info_rows: list[dict] = []
        self.candidate_rows: list[dict] = []
        self.gt_rows: list[dict] = []
        self.candidate_ids: tuple[str, ...] = ()
        self.candidate_types: tuple[str, ...] = ()


# ----------------------------------------------------------------------------------------
# helpers
def _check_space(space: spaces.Space, name: str) -> None:
    if isinstance(space, spaces.Dict):
        for sub in space.spaces.values():
            _check_space(sub, name)
    elif not isinstance(space, (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)):
        raise TypeError(f"DemonstrationRecorder records Box, Discrete, MultiDiscrete, MultiBinary or (nested) "
                        f"Dict {name}s; got {space}")


def _flatten_obs(obs: Any) -> Any:
    if isinstance(obs, Mapping):
        out: dict[str, Any] = {}
        for k, v in obs.items():
            _flatten_into(out, str(k), v)
        return out
    return np.array(obs, copy=True)


_SCALARS = (bool, int, float, str, np.generic)


def _flatten_into(out: dict[str, Any], key: str, value: Any) -> None:
    """Copy ``value`` into ``out[key]`` (nested mappings -> ``key/sub`` entries). Fast paths
    first: this runs for every recorded entry of every step."""
    if isinstance(value, np.ndarray):
        out[key] = value.copy()
    elif isinstance(value, _SCALARS):
        out[key] = value  # immutable
    elif isinstance(value, Mapping):
        for k, v in value.items():
            _flatten_into(out, f"{key}/{k}", v)
    elif value is not None:
        out[key] = np.array(value, copy=True)


def _stack(values: list, what: str) -> np.ndarray:
    try:
        return np.stack([np.asarray(v) for v in values])
    except ValueError as exc:
        shapes = sorted({np.shape(v) for v in values})
        raise ValueError(f"cannot stack the recorded {what}s: their shapes vary within the episode "
                         f"({shapes}); a producer must keep a fixed shape") from exc


def _fill_value(template: np.ndarray) -> np.ndarray:
    kind = template.dtype.kind
    if kind in "fc":
        return np.full(template.shape, np.nan, template.dtype)
    if kind in "US":
        return np.zeros(template.shape, template.dtype)  # empty strings
    return np.zeros(template.shape, template.dtype)  # 0 / False


def _columns(rows: list[dict], n: int, what: str) -> dict[str, np.ndarray]:
    """Stack per-row dicts into ``{key: (n, ...)}``; a key missing on some rows is filled
    and gets a ``"<key>#present"`` mask."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    out: dict[str, np.ndarray] = {}
    for key in keys:
        present = [key in r for r in rows]
        template = np.asarray(next(r[key] for r in rows if key in r))
        values = [r[key] if key in r else _fill_value(template) for r in rows]
        out[key] = _stack(values, f"{what} {key!r}")
        if not all(present):
            out[f"{key}#present"] = np.asarray(present, dtype=bool)
    if len(rows) != n:  # defensive: the recorder appends one row per observation / step
        raise RuntimeError(f"internal error: {len(rows)} {what} rows for {n} expected")
    return out


__all__ = ["DEFAULT_EXTRA_INFO_KEYS", "DemonstrationRecorder", "TELEMETRY_KEYS"]
