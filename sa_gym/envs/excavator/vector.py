"""`ExcavatorTruckLoadingVectorEnv`: ``num_envs`` excavators as one native gymnasium vector env.

``gym.make_vec("sa_gym/ExcavatorTruckLoading-v0", num_envs=16,
vectorization_mode="vector_entry_point")``. Env ``i`` gives exactly what
:class:`ExcavatorTruckLoadingEnv` gives with the same seed (``reset(seed=s)`` seeds env ``i``
with ``s + i``): each env runs its own step after the checks (the levers of the whole batch are
checked and clipped at once) on one of ``num_threads`` threads -- ``mj_step`` releases the GIL,
the soil, phase and counter updates are the env's own scalar code -- and the infos are stacked
into gymnasium's vector form in one pass over their keys (:func:`~sa_gym.envs._vector.stack_infos`)
instead of one ``_add_info`` merge per env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sa_gym.envs._vector import BatchedVectorEnv, stack_infos
from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv


class ExcavatorTruckLoadingVectorEnv(BatchedVectorEnv):
    """``num_envs`` :class:`~sa_gym.envs.excavator.env.ExcavatorTruckLoadingEnv` in one batch.

    Observations are the single env's ``Dict`` with a leading env axis; actions ``(num_envs, 4)``
    in ``[-1, 1]``; gymnasium's next-step autoreset; ``info`` in the vector form.

    Args:
        num_envs: the number of excavators.
        max_episode_steps: the ``TimeLimit`` (``gym.make_vec`` passes the registration's 3000).
        num_threads: threads stepping the envs (``None``: one per core).
        **env_kwargs: :class:`~sa_gym.envs.excavator.env.ExcavatorTruckLoadingEnv` arguments,
            the same for every env.
    """

    env_class = ExcavatorTruckLoadingEnv

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 num_threads: int | None = None, **env_kwargs: Any):
        super().__init__(num_envs, max_episode_steps=max_episode_steps, num_threads=num_threads, **env_kwargs)
        self._results: list[Any] = [None] * self.num_envs

    def _work(self, ids: np.ndarray, levers: list[list[float]]) -> None:
        envs, results = self.envs, self._results
        for i in ids:
            results[i] = envs[i]._step_clipped(levers[i])

    def _step_envs(self, ids: np.ndarray, actions: np.ndarray) -> dict[str, Any]:
        for i in ids:
            env = self.envs[i]
            if env._physics_error is not None:
                raise RuntimeError(f"env {i}: step() after a physics error ({env._physics_error}); "
                                   "call reset() first")
        # the single env's clipping, on the same Python floats
        levers = [[1.0 if x > 1.0 else (-1.0 if x < -1.0 else x) for x in row] for row in actions.tolist()]
        self._parallel(lambda chunk: self._work(chunk, levers), ids)
        obs, infos = self._obs, []
        for i in ids:
            o, reward, terminated, truncated, info = self._results[i]
            self._results[i] = None
            for key, value in o.items():
                obs[key][i] = value
            self._rewards[i], self._terminations[i], self._truncations[i] = reward, terminated, truncated
            infos.append(info)
        return stack_infos(infos, ids, self.num_envs)


__all__ = ["ExcavatorTruckLoadingVectorEnv"]
