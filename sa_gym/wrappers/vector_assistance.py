"""`VectorAssistance`: :class:`AssistanceWrapper` on a native vector env, with the recognition
of all envs in one call.

``VectorAssistance(gym.make_vec("sa_gym/IndoorTeleop-v0", num_envs=16), recognizer)`` blends
every env's command as ``AssistanceWrapper(gym.make(id), recognizer)`` does, and adds
``obs[obs_key]`` ``(num_envs, K + 7)`` and the wrapper's info keys (vector form). Each env keeps
its own :class:`AssistanceWrapper` as its tracker (over a slot that hands it its row of the
batch), so held recognitions, uncertainty streaks, blending and safety are the single
wrapper's code; what is batched is the recognition and the autonomous command: the
candidates of every env that recognises this step are stacked and classified by one
:meth:`~sa_gym.assist.TaskRecognizer.recognize_batch` call (one ``predict_proba`` over all
envs' candidates, and one ``novelty_scores`` call), and every env's ``u_auto`` comes from one
GMR call (:meth:`~sa_gym.assist.autonomy.ClusterCommandModel.predict` on the stacked target
points and probabilities).

Results: the same as the single wrapper's up to the last bits of the recognition. The
classifier's matrix products depend on the number of rows, so the probabilities of a batched
call differ from a single env's call by ~1e-13 (measured on the SOGP classifier); the choices
(component, cluster) were the same in every case measured, and the test compares with a
tolerance for the floats and exactly for the choices.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from sa_gym.envs._contract import check_action
from sa_gym.envs._vector import merge_infos, stack_infos
from sa_gym.wrappers.assistance import AssistanceWrapper


class _Slot(gym.Env):
    """Env ``i``'s place in the batch, as the single wrapper sees it: ``reset`` / ``step`` give
    what the vector env returned for env ``i``; other attributes (``beam_angles``,
    ``max_linear_speed``, ...) are the first env's."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, base: Any):
        self.observation_space, self.action_space = observation_space, action_space
        self._base = base
        self.pending: tuple = ()

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in ("_base", "pending"):
            raise AttributeError(name)
        return getattr(self._base, name)

    def reset(self, *, seed=None, options=None):
        return self.pending

    def step(self, action):
        return self.pending


def recognize_many(trackers: list[AssistanceWrapper], commands: np.ndarray) -> list[tuple]:
    """What each tracker's ``_recognize(commands[j])`` gives, from one batched recognition
    (the trackers share the recogniser and the settings; their candidate counts must agree)."""
    first = trackers[0]
    rec_model = first.recognizer
    points, subsets = [], []
    for tr in trackers:
        pts, idx = tr._points, None
        if tr.max_candidates is not None and pts.shape[0] > tr.max_candidates:
            idx = np.argsort(tr._distances, kind="stable")[: tr.max_candidates]
            pts = pts[idx]
        points.append(pts)
        subsets.append(idx)
    rec = rec_model.recognize_batch(np.stack(points), np.asarray(commands, dtype=np.float64))
    nov = rec_model.novelty_scores(rec.chosen_features) if first.novelty else None
    out = []
    for j, idx in enumerate(subsets):
        c = int(rec.component_index[j])
        proba = np.asarray(rec.probabilities[j, c], dtype=np.float64)
        out.append((c if idx is None else int(idx[c]), rec.cluster[j], proba, float(proba.max()),
                    float(rec.normalized_entropy[j]), None if nov is None else float(nov[j])))
    return out


class VectorAssistance(VectorWrapper):
    """:class:`~sa_gym.wrappers.assistance.AssistanceWrapper` for every env of a vector env.

    Args:
        env: a native indoor vector env (next-step autoreset, ``info["candidates"]``).
        recognizer: a fitted :class:`~sa_gym.assist.TaskRecognizer`, shared by all envs.
        **kwargs: :class:`~sa_gym.wrappers.assistance.AssistanceWrapper` arguments
            (``arbitration``, ``safety``, ``recognize_every``, ``max_candidates``, ...), the
            same for all envs.
    """

    def __init__(self, env: VectorEnv, recognizer, **kwargs: Any):
        super().__init__(env)
        mode = env.metadata.get("autoreset_mode")
        if mode is not AutoresetMode.NEXT_STEP:
            raise ValueError(f"VectorAssistance needs a vector env with next-step autoreset; this one has "
                             f"autoreset_mode={mode!r}")
        n = env.num_envs
        base = env.unwrapped.envs[0] if hasattr(env.unwrapped, "envs") else None
        self._slots = [_Slot(env.single_observation_space, env.single_action_space, base) for _ in range(n)]
        self.trackers = [AssistanceWrapper(slot, recognizer, **kwargs) for slot in self._slots]
        first = self.trackers[0]
        self.obs_key = first.obs_key
        self.candidates_key = first.candidates_key
        self.single_observation_space = first.observation_space
        self.observation_space = batch_space(first.observation_space, n)
        self._assist = np.zeros((n, *first.observation_space[self.obs_key].shape), np.float32)
        self._autoreset = np.zeros(n, np.bool_)

    def _env_view(self, obs: dict, info: dict, i: int) -> tuple[dict, dict]:
        """Env ``i``'s observation row and the info entries the single wrapper reads."""
        row = {k: v[i] for k, v in obs.items()}
        cand = info[self.candidates_key]
        view = {self.candidates_key: {k: cand[k][i] for k in ("points", "ids", "distances") if k in cand}}
        if "u_exec" in info and info["_u_exec"][i]:
            view["u_exec"] = info["u_exec"][i]
        return row, view

    def _emit(self, obs: dict, info: dict, ids: list[int], added: list[dict]) -> tuple[dict, dict]:
        out = dict(obs)
        out[self.obs_key] = self._assist.copy()
        if added and added[0]:
            info = merge_infos(info, stack_infos(added, ids, self.num_envs))
        return out, info

    def reset(self, *, seed=None, options=None):
        mask = None if options is None else options.get("reset_mask")
        obs, info = self.env.reset(seed=seed, options=options)
        ids = list(range(self.num_envs)) if mask is None else np.flatnonzero(mask).tolist()
        for i in ids:
            self._slots[i].pending = self._env_view(obs, info, i)
            o, _ = self.trackers[i].reset()
            self._assist[i] = o[self.obs_key]
        self._autoreset[ids] = False
        return self._emit(obs, info, ids, [])

    def step(self, actions):
        n, trackers = self.num_envs, self.trackers
        live = [i for i in range(n) if not self._autoreset[i]]
        for i in live:
            trackers[i]._sync_recognizer()
        need = [i for i in live if trackers[i]._needs_recognition()]
        held: dict[int, tuple] = {}
        if need:
            space = trackers[0].action_space
            u_c = np.minimum(np.maximum(np.stack([check_action(actions[i], space, "VectorAssistance") for i in need]),
                                         -1.0), 1.0)
            held = dict(zip(need, recognize_many([trackers[i] for i in need], u_c)))
        plans = {}
        if live:  # every live env's autonomous command in one GMR call
            chosen = [held[i] if i in held else trackers[i]._held for i in live]
            targets = np.stack([trackers[i]._points[h[0]] for i, h in zip(live, chosen)])
            u_auto = trackers[0].autonomy.predict(targets, cluster_proba=np.stack([h[2] for h in chosen]))
            plans = {i: trackers[i]._plan(actions[i], held=h, u_auto=u_auto[j])
                     for j, (i, h) in enumerate(zip(live, chosen))}
        sent = np.array(actions, dtype=np.float64)
        for i, plan in plans.items():
            sent[i] = plan[-2]
        obs, rewards, terminated, truncated, info = self.env.step(sent)
        added = []
        for i in range(n):
            row, view = self._env_view(obs, info, i)
            if i in plans:
                o, _, _, _, inf = trackers[i]._after(plans[i], row, rewards[i], terminated[i], truncated[i], view)
                added.append({k: v for k, v in inf.items() if k not in (self.candidates_key, "u_exec")})
            else:  # the vector env reset env i in this step
                self._slots[i].pending = (row, view)
                o, _ = trackers[i].reset()
            self._assist[i] = o[self.obs_key]
        self._autoreset = terminated | truncated
        obs, info = self._emit(obs, info, live, added)
        return obs, rewards, terminated, truncated, info


__all__ = ["VectorAssistance", "recognize_many"]
