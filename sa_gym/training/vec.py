"""A Stable-Baselines3 ``VecEnv`` over a native gymnasium vector env.

``NativeVecEnv(gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point"))``
trains with ``PPO("MultiInputPolicy", venv)`` like a ``DummyVecEnv`` of ``n`` ``gym.make``
envs, and gives the same observations, rewards, dones, ``terminal_observation`` and
``TimeLimit.truncated`` with the same seeds (env ``i`` seeded ``seed + i`` by ``seed()``, later
resets continuing its stream).

SB3 resets a finished env in the same step (the returned observation is the next episode's
first, the last one is ``infos[i]["terminal_observation"]``); the native env resets on the
next step. The adapter bridges the two with one masked reset of the finished envs
(``reset(options={"reset_mask": done})``), so the native env never autoresets on its own.

Per-env info dicts are what SB3 reads: ``TimeLimit.truncated``, ``terminal_observation`` and
the keys of ``info_keys`` (default ``("success",)``, what ``VecMonitor(info_keywords=...)``
copies into the episode records). The whole vector-form info of the last step stays in
:attr:`NativeVecEnv.vector_info` (and of the last resets in :attr:`NativeVecEnv.reset_vector_info`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices


def _row(value: np.ndarray, i: int) -> Any:
    """Env ``i``'s value: the object itself, a Python scalar, or a copy of its array row."""
    if value.dtype == object:
        return value[i]
    if value.ndim == 1:
        return value[i].item()
    return value[i].copy()


def _env_info(info: dict[str, Any], i: int, keys: Iterable[str] | None) -> dict[str, Any]:
    """Env ``i``'s entries of a vector-form info (``keys``: those only; ``None``: all, nested)."""
    out = {}
    for key in (info if keys is None else keys):
        if key.startswith("_") or key not in info or not info[f"_{key}"][i]:
            continue
        value = info[key]
        out[key] = _env_info(value, i, None) if isinstance(value, dict) else _row(value, i)
    return out


class NativeVecEnv(VecEnv):
    """SB3's ``VecEnv`` interface over a native (``vector_entry_point``) gymnasium vector env.

    Args:
        venv: the vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)
            with next-step autoreset and ``options["reset_mask"]`` support.
        info_keys: the vector info keys copied into each env's info dict (``None``: all of
            them, as ``DummyVecEnv`` gives; slower).
    """

    def __init__(self, venv: gym.vector.VectorEnv, info_keys: Sequence[str] | None = ("success",)):
        if not isinstance(venv, gym.vector.VectorEnv):
            raise TypeError(f"venv={venv!r} must be a gymnasium.vector.VectorEnv (gym.make_vec(..., "
                            "vectorization_mode='vector_entry_point'))")
        if info_keys is not None and (isinstance(info_keys, str) or not all(isinstance(k, str) for k in info_keys)):
            raise TypeError(f"info_keys={info_keys!r} must be a sequence of info key strings or None")
        self.venv = venv
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self.render_mode = venv.render_mode
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self.vector_info: dict[str, Any] = {}
        self.reset_vector_info: dict[str, Any] = {}

    # ------------------------------------------------------------------------------------
    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and all(o == self._options[0] for o in self._options) else None
        if any(self._options) and options is None:
            raise ValueError(f"NativeVecEnv.reset: per-env reset options {self._options} differ; the native env "
                             "takes one options dict for all envs")
        obs, info = self.venv.reset(seed=seeds, options=options or None)
        self.reset_vector_info = info
        self.reset_infos = [_env_info(info, i, self.info_keys) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self.vector_info = info
        dones = terminated | truncated
        infos = [_env_info(info, i, self.info_keys) for i in range(self.num_envs)]
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        if dones.any():
            done_ids = np.flatnonzero(dones)
            for i in done_ids:
                infos[i]["terminal_observation"] = {k: v[i].copy() for k, v in obs.items()}
            new, reset_info = self.venv.reset(options={"reset_mask": dones})
            self.reset_vector_info = reset_info
            for k in obs:
                obs[k][done_ids] = new[k][done_ids]
            for i in done_ids:
                self.reset_infos[i] = _env_info(reset_info, i, self.info_keys)
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ------------------------------------------------------------------------------------
    def _targets(self, indices: VecEnvIndices) -> list:
        envs = self.venv.unwrapped.envs
        return [envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._targets(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)


__all__ = ["NativeVecEnv"]
