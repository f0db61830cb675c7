"""`VectorSubgoalHint`: the flash-card hints of :class:`SubgoalHintWrapper` on a native vector env.

``VectorSubgoalHint(gym.make_vec("sa_gym/ExcavatorTruckLoading-v0", num_envs=8), structure)``
adds ``obs[hint_key]`` ``(num_envs, 9)`` and the ``hint_*`` info keys (vector form) to a vector
env with next-step autoreset. Env ``i`` gets exactly what ``SubgoalHintWrapper(gym.make(id),
structure)`` gives it: each env has its own tracker, and the tracker *is* a
:class:`SubgoalHintWrapper` -- over a slot that hands it env ``i``'s row of the batch -- so the
tracking code is the single wrapper's, not a copy of it. On the step after an episode ended
(the vector env's autoreset) the env's tracker is reset, as the single wrapper is reset.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from sa_gym.envs._vector import merge_infos, stack_infos
from sa_gym.wrappers.hint import SubgoalHintWrapper

HINT_INFO_KEYS = ("hint_cluster", "hint_step", "hint_target_pose", "hint_levers", "hint_progress")


class _Slot(gym.Env):
    """Env ``i``'s place in the batch, as the single wrapper sees it: ``reset`` / ``step``
    return what the vector env just returned for env ``i``."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space):
        self.observation_space, self.action_space = observation_space, action_space
        self.pending: tuple = ()

    def reset(self, *, seed=None, options=None):
        return self.pending

    def step(self, action):
        return self.pending


class VectorSubgoalHint(VectorWrapper):
    """:class:`~sa_gym.wrappers.hint.SubgoalHintWrapper` for every env of a vector env.

    Args:
        env: a gymnasium vector env with next-step autoreset (the native excavator env).
        structure: a fitted :class:`~sa_gym.assist.TaskStructure`.
        **kwargs: :class:`~sa_gym.wrappers.hint.SubgoalHintWrapper` arguments (``mode``,
            ``window``, ``reidentify``, ``margin``, ``hint_key``, ``track``), the same for all envs.
    """

    def __init__(self, env: VectorEnv, structure, **kwargs: Any):
        super().__init__(env)
        mode = env.metadata.get("autoreset_mode")
        if mode is not AutoresetMode.NEXT_STEP:
            raise ValueError(f"VectorSubgoalHint needs a vector env with next-step autoreset; this one has "
                             f"autoreset_mode={mode!r}")
        n = env.num_envs
        self._slots = [_Slot(env.single_observation_space, env.single_action_space) for _ in range(n)]
        self.trackers = [SubgoalHintWrapper(slot, structure, **kwargs) for slot in self._slots]
        first = self.trackers[0]
        self.hint_key = first.hint_key
        self.single_observation_space = first.observation_space
        self.observation_space = batch_space(first.observation_space, n)
        self._hints = np.zeros((n, *first.observation_space[self.hint_key].shape), np.float32)
        self._autoreset = np.zeros(n, np.bool_)

    @staticmethod
    def _rows(obs: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
        return {k: v[i] for k, v in obs.items()}

    def _with_hints(self, obs: dict, info: dict, ids, hint_infos: list[dict]) -> tuple[dict, dict]:
        out = dict(obs)
        out[self.hint_key] = self._hints.copy()
        if hint_infos:
            info = merge_infos(info, stack_infos(hint_infos, ids, self.num_envs))
        return out, info

    def reset(self, *, seed=None, options=None):
        mask = None if options is None else options.get("reset_mask")
        obs, info = self.env.reset(seed=seed, options=options)
        ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        hint_infos = []
        for i in ids:
            self._slots[i].pending = (self._rows(obs, i), {})
            o, inf = self.trackers[i].reset()
            self._hints[i] = o[self.hint_key]
            hint_infos.append({k: inf[k] for k in HINT_INFO_KEYS})
        self._autoreset[ids] = False
        return self._with_hints(obs, info, ids, hint_infos)

    def step(self, actions):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        hint_infos = []
        for i in range(self.num_envs):
            tracker, row = self.trackers[i], self._rows(obs, i)
            if self._autoreset[i]:  # the vector env reset env i in this step
                self._slots[i].pending = (row, {})
                o, inf = tracker.reset()
            else:
                self._slots[i].pending = (row, rewards[i], terminated[i], truncated[i], {})
                o, _, _, _, inf = tracker.step(actions[i])
            self._hints[i] = o[self.hint_key]
            hint_infos.append({k: inf[k] for k in HINT_INFO_KEYS})
        self._autoreset = terminated | truncated
        obs, info = self._with_hints(obs, info, list(range(self.num_envs)), hint_infos)
        return obs, rewards, terminated, truncated, info


__all__ = ["HINT_INFO_KEYS", "VectorSubgoalHint"]
