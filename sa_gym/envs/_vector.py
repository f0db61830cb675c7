"""What the native vector envs share: ``num_envs`` copies of one env class stepped as one batch.

:class:`BatchedVectorEnv` is a :class:`gymnasium.vector.VectorEnv` with gymnasium's next-step
autoreset (``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP``): the step after env ``i``
terminated or truncated resets it (its action is ignored; reward 0, both flags false, the
reset's info). ``max_episode_steps`` truncates as :class:`gymnasium.wrappers.TimeLimit` does
after ``gym.make``, so env ``i`` of a vector env seeded ``seed`` gives exactly what
``gym.make(id)`` reset with ``seed + i`` gives (``reset(seed=[...])`` takes one seed per env).

Each copy keeps its own MuJoCo model, data and random generator; a subclass steps them through
:meth:`BatchedVectorEnv._step_envs`. The physics of all envs runs in one MuJoCo
:class:`mujoco.batch.Batch` (:meth:`BatchedVectorEnv._make_batch`): one ``mjData`` per env, each
env on its own model, stepped on ``num_threads`` threads of MuJoCo's own, in C, bit-identical to
``mj_step`` on the env's data. Between steps the batch holds the physics state; reading
:attr:`BatchedVectorEnv.envs` writes it back into the envs' ``data`` (derived fields included), and
the next step reads it from them again, so what one finds in (or changes on) ``envs[i]`` is
always env ``i``'s current state. The indoor laser is cast by a second batch on the same models,
on the same threads. No result depends on the thread count. Infos come in gymnasium's vector
form: every key an array over the envs with a boolean ``_key`` mask, nested dicts
likewise, values typed as :meth:`gymnasium.vector.VectorEnv._add_info` types them
(:func:`stack_infos`, :func:`merge_infos`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import mujoco
import mujoco.batch
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from sa_gym.envs._contract import check_action
from sa_gym.envs._params import integer

MAX_ENVS = 100_000
_SEQUENTIAL_SUM = sys.version_info < (3, 12)  #: sum() of floats adds left to right
MAX_THREADS = 256
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  #: everything a MuJoCo step continues from


def _available_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# ------------------------------------------------------------------------------------ infos
def _is_scalar(value: Any) -> bool:
    return type(value) in (int, float, bool) or issubclass(type(value), np.number)


def stack_infos(infos: Sequence[dict[str, Any]], ids: Sequence[int], num_envs: int) -> dict[str, Any]:
    """The vector form of the single-env ``infos`` of envs ``ids`` (ascending), in one pass.

    Gives what :meth:`gymnasium.vector.VectorEnv._add_info` gives when called for each env in
    turn: numbers in arrays of the first value's type (``int``, ``float``, ``bool`` and NumPy
    numbers), arrays stacked along a new env axis, anything else in an object array, nested
    dicts recursively, and for every key a mask ``_key`` of the envs that have it.
    """
    first = infos[0]
    if all(info.keys() == first.keys() for info in infos):
        return _stack_alike(infos, list(ids), num_envs)
    out: dict[str, Any] = {}
    keys: dict[str, None] = {}
    for info in infos:
        keys.update(dict.fromkeys(info))
    for key in keys:
        rows = [(i, info[key]) for i, info in zip(ids, infos) if key in info]
        first = rows[0][1]
        if isinstance(first, dict):
            array = stack_infos([v for _, v in rows], [i for i, _ in rows], num_envs)
        elif _is_scalar(first):
            array = np.zeros(num_envs, dtype=type(first))
            array[[i for i, _ in rows]] = [v for _, v in rows]
        elif isinstance(first, np.ndarray):
            array = np.zeros((num_envs, *first.shape), dtype=first.dtype)
            for i, v in rows:
                array[i] = v
        else:
            array = np.full(num_envs, fill_value=None, dtype=object)
            for i, v in rows:
                array[i] = v
        mask = np.zeros(num_envs, dtype=np.bool_)
        mask[[i for i, _ in rows]] = True
        out[key], out[f"_{key}"] = array, mask
    return out


def stack_column(values: Sequence[Any], ids: Sequence[int], num_envs: int) -> np.ndarray:
    """The vector-form array of one info key that every env ``ids`` (ascending) has, typed by
    the first value as :func:`stack_infos` types it (nested dicts excluded)."""
    first = values[0]
    if _is_scalar(first):
        array = np.zeros(num_envs, dtype=type(first))
        array[ids] = values
    elif isinstance(first, np.ndarray):
        array = np.zeros((num_envs, *first.shape), dtype=first.dtype)
        for i, v in zip(ids, values):
            array[i] = v
    else:
        array = np.full(num_envs, fill_value=None, dtype=object)
        for i, v in zip(ids, values):
            array[i] = v
    return array


def _stack_alike(infos: Sequence[dict[str, Any]], ids: list[int], num_envs: int) -> dict[str, Any]:
    """:func:`stack_infos` when every info has the same keys (every step but rare ones)."""
    mask = np.zeros(num_envs, dtype=np.bool_)
    mask[ids] = True
    out: dict[str, Any] = {}
    for key, first in infos[0].items():
        values = [info[key] for info in infos]
        if isinstance(first, dict):
            out[key] = stack_infos(values, ids, num_envs)
        else:
            out[key] = stack_column(values, ids, num_envs)
        out[f"_{key}"] = mask.copy()
    return out


def sum_terms(terms: Iterable[np.ndarray]) -> np.ndarray | list[float]:
    """Each env's ``sum()`` of its reward terms (arrays over the envs, in the single env's
    order), bit for bit the single env's ``sum(terms.values())``: before Python 3.12 that is
    the terms added left to right, done here on whole arrays; from 3.12 on ``sum`` adds floats
    with compensation, so it is called per env."""
    if _SEQUENTIAL_SUM:
        total = np.zeros(0)
        for k, t in enumerate(terms):
            total = 0.0 + t if k == 0 else total + t  # sum() starts from 0
        return total
    return list(map(sum, zip(*(t.tolist() for t in terms))))


def merge_infos(dst: dict[str, Any], src: dict[str, Any]) -> dict[str, Any]:
    """Add the envs of the vector info ``src`` to the vector info ``dst`` (disjoint envs) and
    return ``dst``; a key only ``src`` has is taken over as it is."""
    for key, value in src.items():
        if key.startswith("_") and key[1:] in src:
            continue
        mask = src[f"_{key}"]
        if key not in dst:
            dst[key], dst[f"_{key}"] = value, mask
        elif isinstance(value, dict):
            merge_infos(dst[key], value)
            dst[f"_{key}"] = dst[f"_{key}"] | mask
        else:
            dst[key][mask] = value[mask]
            dst[f"_{key}"] = dst[f"_{key}"] | mask
    return dst


def _row(value: np.ndarray, i: int) -> Any:
    """Env ``i``'s value: the object itself, a Python scalar, or a copy of its array row."""
    if value.dtype == object:
        return value[i]
    if value.ndim == 1:
        return value[i].item()
    return value[i].copy()


def info_row(info: dict[str, Any], i: int, keys: Iterable[str] | None = None) -> dict[str, Any]:
    """Env ``i``'s single-env info from a vector-form ``info`` (the inverse of
    :func:`stack_infos` for one env): the entries its masks give env ``i``, nested dicts
    recursively, numbers as Python scalars; ``keys``: those top-level keys only."""
    out = {}
    for key in (info if keys is None else keys):
        if key.startswith("_") or key not in info or not info[f"_{key}"][i]:
            continue
        value = info[key]
        out[key] = info_row(value, i) if isinstance(value, dict) else _row(value, i)
    return out


# ------------------------------------------------------------------------------------ the base
class BatchedVectorEnv(VectorEnv):
    """``num_envs`` copies of :attr:`env_class` built with the same ``env_kwargs``.

    Args:
        num_envs: the number of envs (1..100000).
        max_episode_steps: truncate an episode after this many steps, as ``TimeLimit`` (``None``
            or ``-1``: never; ``gym.make_vec`` passes the registration's).
        num_threads: threads stepping the envs' physics (1..256; ``None``: one per available
            core, at most ``num_envs``); results do not depend on it.
        **env_kwargs: the single env's constructor arguments.
    """

    #: the single env class, set by each subclass
    env_class: type[gym.Env]

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 num_threads: int | None = None, **env_kwargs: Any):
        name = type(self).__name__
        self.num_envs = integer("num_envs", num_envs, low=1, high=MAX_ENVS, fix=f"the number of envs of {name}")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, (int, np.integer))
                                                  and not isinstance(max_episode_steps, bool)
                                                  and int(max_episode_steps) == -1):
            max_episode_steps = integer("max_episode_steps", max_episode_steps, low=1,
                                        fix="steps per episode (None or -1: no limit)")
        self.max_episode_steps = None if max_episode_steps in (None, -1) else int(max_episode_steps)
        if num_threads is None:
            num_threads = min(_available_cores(), self.num_envs)
        self.num_threads = min(integer("num_threads", num_threads, low=1, high=MAX_THREADS,
                                       fix="threads stepping the physics (None: one per core)"), self.num_envs)
        self.env_kwargs = dict(env_kwargs)
        self._env_list: list[gym.Env] = [self.env_class(**env_kwargs) for _ in range(self.num_envs)]
        first = self._env_list[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        self.render_mode = first.render_mode
        self.metadata = {**first.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self._obs = {k: np.zeros((self.num_envs, *s.shape), s.dtype)
                     for k, s in first.observation_space.spaces.items()}
        self._rewards = np.zeros(self.num_envs, np.float64)
        self._terminations = np.zeros(self.num_envs, np.bool_)
        self._truncations = np.zeros(self.num_envs, np.bool_)
        self._autoreset = np.zeros(self.num_envs, np.bool_)
        self._elapsed = np.zeros(self.num_envs, np.int64)
        self._was_reset = np.zeros(self.num_envs, np.bool_)

    #: the batch's state is newer than the single envs' (a step since the last write-back)
    _dirty = False
    #: the single envs may hold state the batch has not read (they were handed out)
    _stale = True

    @property
    def envs(self) -> list[gym.Env]:
        """The single envs, holding their current state (written back from the batch)."""
        if self._dirty:
            for i in range(self.num_envs):
                self._write_back(i)
            self._dirty = False
        self._stale = True
        return self._env_list

    def _write_back(self, i: int) -> None:
        """Hook: the batch's state of env ``i`` into the env (see :attr:`envs`)."""

    def _read(self, i: int, reset: bool = False) -> None:
        """Hook: env ``i``'s state into the batch (``reset``: the env was just reset)."""

    def _take_back(self) -> None:
        """At the first step after the envs were handed out (:attr:`envs`): their settings,
        models and state, which may have been changed through them."""
        if self._stale:
            self._check_settings()
            self._refresh_models()
            for i in range(self.num_envs):
                self._read(i)
            self._stale = False

    # -------------------------------------------------------------------------- settings
    @staticmethod
    def _settings(env: gym.Env) -> tuple[tuple[str, Any], ...]:
        """Hook: the ``(name, value)`` settings of ``env`` the batch reads once for all envs."""
        return ()

    def _configure(self, first: gym.Env) -> None:
        """Hook: the batch's constants from the settings of ``first`` (the same in every env);
        it keeps ``_settings(first)`` in ``_settings_key``."""
        self._settings_key = self._settings(first)

    def _check_settings(self) -> None:
        """After the envs were handed out: take over settings changed on all of them alike;
        refuse settings that differ between envs."""
        keys = [self._settings(env) for env in self._env_list]
        for i, key in enumerate(keys[1:], start=1):
            if key != keys[0]:
                name = next(na for (na, a), (_, b) in zip(keys[0], key) if a != b)
                raise ValueError(f"envs[0] and envs[{i}] differ in {name}: {type(self).__name__} steps all its "
                                 "envs with one setting; give every env the same value (set_attr with one value) "
                                 "or build the vector env with it")
        if keys[0] != self._settings_key:
            self._configure(self._env_list[0])

    # -------------------------------------------------------------------------- physics
    def _make_batch(self) -> None:
        """The MuJoCo ``Batch`` of every env's physics (one ``mjData`` each, each on its env's
        model) and live views of its ``qpos``, ``qvel``, ``ctrl``, ``time``, ``ncon`` and warning
        counts, ``(num_envs, ...)``."""
        n, envs = self.num_envs, self._env_list
        self._batch = b = mujoco.batch.Batch(envs[0].model, n, nthread=self.num_threads, persistent=True)
        b.set_models([env.model for env in envs])
        self._b_qpos, self._b_qvel, self._b_ctrl, self._b_time = (b.bind(f) for f in ("qpos", "qvel", "ctrl", "time"))
        self._b_ncon = b.bind("ncon").reshape(n)
        self._b_warnings = b.warning[:, :, 1]  # the count of each MuJoCo warning
        self._b_newer = np.zeros(n, np.bool_)  # env i stepped in the batch since its data was synced

    def _refresh_models(self) -> None:
        """After the envs were handed out: their models may have been edited or replaced."""
        try:
            self._batch.set_models([env.model for env in self._env_list])
        except mujoco.FatalError as exc:
            raise ValueError(f"{exc}: an env's model was replaced by one of another layout (other bodies, joints "
                             f"or geoms than envs[0].model); {type(self).__name__} steps models of one layout, so "
                             "edit the models' parameters in place or build a vector env per layout") from None

    def _load_physics(self, i: int, reset: bool = False) -> None:
        """Env ``i``'s physics state (and warning counts) into the batch; after a ``reset`` of
        the env, the batch's ``mjData`` of it reset first (as the env's own was)."""
        env, b = self._env_list[i], self._batch
        if reset:
            b.reset([i], stage=mujoco.mjtStage.mjSTAGE_NONE)
        mujoco.mj_getState(env.model, env.data, b.state[i], _STATE)
        for k, w in enumerate(env.data.warning):
            b.warning[i, k] = (w.lastinfo, w.number)
        self._b_newer[i] = False

    def _store_physics(self, i: int) -> None:
        """The batch's ``mjData`` of env ``i``, whole, into the env's ``data`` (where it was
        stepped since they were synced: after a reset the env's data is the newer, derived
        fields included)."""
        if self._b_newer[i]:
            self._batch.get_data(i, self._env_list[i].data)
            self._b_newer[i] = False

    # -------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every env (or those of ``options["reset_mask"]``).

        Args:
            seed: ``None`` (fresh entropy), an int (env ``i`` gets ``seed + i``) or one seed per env.
            options: the single env's reset options, given to every env, plus an optional
                ``reset_mask`` (bool array of shape ``(num_envs,)``) choosing the envs to reset.
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        elif isinstance(seed, Sequence) and not isinstance(seed, str):
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed={seed!r} has {len(seeds)} seeds but num_envs={n}; pass one per env, "
                                 "an int (env i gets seed + i) or None")
        else:
            raise TypeError(f"seed={seed!r} must be None, an int or a list of {n} seeds")
        options = dict(options) if options is not None else None
        mask = np.ones(n, np.bool_)
        if options is not None and "reset_mask" in options:
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(f"options['reset_mask']={mask!r} must be a bool array of shape ({n},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] selects no env; set at least one True")
        ids = np.flatnonzero(mask)
        infos = self._reset_envs(ids, [seeds[i] for i in ids], options)
        return self._obs_copy(), infos

    def step(self, actions):
        """One step of every env, with next-step autoreset (see the module docstring)."""
        reset_ids = np.flatnonzero(self._autoreset)
        step_ids = np.flatnonzero(~self._autoreset)
        infos: dict[str, Any] = {}
        if len(step_ids):
            u = check_action(actions, self.action_space, type(self).__name__)
            infos = self._step_envs(step_ids, u)
            self._elapsed[step_ids] += 1
            if self.max_episode_steps is not None:
                self._truncations[step_ids] |= self._elapsed[step_ids] >= self.max_episode_steps
        if len(reset_ids):
            merge_infos(infos, self._reset_envs(reset_ids, [None] * len(reset_ids), None))
            self._retype_merged(infos)
            self._rewards[reset_ids] = 0.0
        self._autoreset = self._terminations | self._truncations
        return self._obs_copy(), self._rewards.copy(), self._terminations.copy(), self._truncations.copy(), infos

    def _reset_envs(self, ids: np.ndarray, seeds: list, options: dict | None) -> dict[str, Any]:
        infos = []
        for i, s in zip(ids, seeds):
            obs, info = self._env_list[i].reset(seed=s, options=options)
            for k, v in obs.items():
                self._obs[k][i] = v
            self._after_reset(int(i))
            infos.append(info)
        self._terminations[ids] = False
        self._truncations[ids] = False
        self._autoreset[ids] = False
        self._elapsed[ids] = 0
        return stack_infos(infos, ids, self.num_envs)

    def _reports(self, ids: Sequence[int], report) -> dict[str, Any]:
        """Envs ``ids`` stepped by the single env's own code: ``report(i)`` gives env ``i``'s
        ``(obs, reward, terminated, truncated, info)``; its rows are written, its info stacked."""
        infos = []
        for i in ids:
            obs, reward, terminated, truncated, info = report(i)
            for k, v in obs.items():
                self._obs[k][i] = v
            self._rewards[i], self._terminations[i], self._truncations[i] = reward, terminated, truncated
            infos.append(info)
        return stack_infos(infos, ids, self.num_envs)

    def _retype_merged(self, infos: dict[str, Any]) -> None:
        """Hook, after the infos of two groups of envs were merged: retype the keys whose values
        change type between envs. Gymnasium types a key by the lowest env that has it, the merge
        by the group it came from first; only a subclass knows its envs' raw values."""

    def _after_reset(self, i: int) -> None:
        """Hook: copy what the batch keeps of env ``i`` after its reset."""

    def _step_envs(self, ids: np.ndarray, actions: np.ndarray) -> dict[str, Any]:
        """Step envs ``ids`` with ``actions`` (the whole checked batch, float64): write their rows
        of ``_obs``, ``_rewards``, ``_terminations``, ``_truncations``; return their vector info."""
        raise NotImplementedError

    def _obs_copy(self) -> dict[str, np.ndarray]:
        return {k: v.copy() for k, v in self._obs.items()}

    # -------------------------------------------------------------------------- the rest
    def render(self) -> tuple | None:
        """Every env's frame (``render_mode="rgb_array"``), or ``None``."""
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call method (or read attribute) ``name`` of every env."""
        out = []
        for env in self.envs:
            attr = getattr(env, name)
            out.append(attr(*args, **kwargs) if callable(attr) else attr)
        return tuple(out)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Attribute ``name`` of every env."""
        return tuple(getattr(env, name) for env in self.envs)

    def set_attr(self, name: str, values: Any) -> None:
        """Set attribute ``name`` of every env (one value for all, or a list of ``num_envs``)."""
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"values has {len(values)} entries; set_attr({name!r}) needs {self.num_envs}")
        for env, v in zip(self.envs, values):
            setattr(env, name, v)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self._env_list:
            env.close()


__all__ = ["BatchedVectorEnv", "merge_infos", "stack_column", "stack_infos", "sum_terms"]
