"""Minari export / import (optional extra: ``pip install "sa_gym[minari]"``).

Written against Minari's documented API (>= 0.5): ``minari.create_dataset_from_buffers(
dataset_id, buffer, env=..., observation_space=..., action_space=..., ...)`` with
``minari.data_collector.EpisodeBuffer`` records, ``minari.load_dataset(dataset_id)``,
``MinariDataset.iterate_episodes()`` yielding ``EpisodeData(id, observations, actions,
rewards, terminations, truncations, infos)``, and ``MinariDataset.storage.metadata`` /
``storage.update_metadata``.

Mapping (Minari's ``infos`` convention: N+1 entries, entry 0 from ``reset``, entry t+1
from step t):

* observations, actions, rewards, terminations, truncations: as they are;
* ``infos["sa_gym_executed"]``, ``infos["sa_gym_step"][k]`` (per-step telemetry): a fill
  row at index 0, step t at index t+1; ``infos["sa_gym_step_valid"]`` marks the real rows;
* ``infos["sa_gym_candidates"]``, ``infos["sa_gym_ground_truth"]``: per observation;
* strings (task codes, component ids) become ``int64`` codes into one vocabulary;
* array keys are stored as ``k000, k001, ...`` (Minari's storages nest on ``/``); their
  names, the vocabulary and every per-episode fact (seed, scenario, env id, operator
  profile, options, metadata, candidate ids and types) go into the dataset metadata entry
  ``"sa_gym"`` as JSON.

The hidden ground truth travels in ``infos["sa_gym_ground_truth"]``: learning code must not
read it there either.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from sa_gym.data.dataset import SCHEMA_VERSION, DemoDataset, Episode

MINARI_METADATA_KEY = "sa_gym"
_INSTALL_HINT = 'pip install "sa_gym[minari]"'
_ID_RE = re.compile(r"^(?:[\w.-]+/){0,2}[\w.-]+-v\d+$")


def _require_minari():
    try:
        import minari
    except ImportError as exc:
        raise ImportError(f"Minari export/import needs the optional dependency minari: {_INSTALL_HINT}") from exc
    return minari


def to_minari(
    dataset: DemoDataset,
    dataset_id: str,
    *,
    env: Any = None,
    algorithm_name: str | None = None,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    description: str | None = None,
    data_format: str | None = None,
):
    """Export ``dataset`` as a local Minari dataset ``dataset_id`` (``"[namespace/]name-vN"``).

    Args:
        env: env id / env / ``EnvSpec`` recorded by Minari (so ``recover_environment``
            works). Default: the episodes' common ``env_id`` when they share one; else
            the spaces are inferred from the data (unbounded ``Box``/``Dict``).
        algorithm_name, author, author_email, code_permalink, description, data_format:
            passed to ``minari.create_dataset_from_buffers``.

    Returns:
        The created ``minari.MinariDataset``.
    """
    if not isinstance(dataset, DemoDataset):
        raise TypeError(f"dataset must be a DemoDataset, got {type(dataset).__name__}")
    if not isinstance(dataset_id, str) or not _ID_RE.match(dataset_id):
        raise ValueError(f"dataset_id={dataset_id!r} is not a Minari dataset id; use '[namespace/]name-v0', "
                         "e.g. 'sa_gym/office-expert-v0'")
    if not len(dataset):
        raise ValueError("dataset is empty; Minari datasets need at least one episode")
    minari = _require_minari()
    from minari.data_collector import EpisodeBuffer

    vocab = _Vocabulary()
    buffers, metas = [], []
    for i, ep in enumerate(dataset):
        data, meta = episode_to_minari_buffer(ep, i, vocab)
        buffers.append(EpisodeBuffer(**data))
        metas.append(meta)
    header = {"schema_version": SCHEMA_VERSION, "metadata": dataset.metadata, "vocabulary": vocab.words,
              "episodes": metas}
    kwargs: dict[str, Any] = {}
    if env is None:
        ids = {ep.env_id for ep in dataset}
        if len(ids) == 1 and None not in ids:
            env = ids.pop()
    if env is None:
        obs_space, act_space = _infer_spaces(dataset[0])
        kwargs.update(observation_space=obs_space, action_space=act_space)
    else:
        kwargs["env"] = env
    for name, value in (("algorithm_name", algorithm_name), ("author", author), ("author_email", author_email),
                        ("code_permalink", code_permalink), ("description", description),
                        ("data_format", data_format)):
        if value is not None:
            kwargs[name] = value
    out = minari.create_dataset_from_buffers(dataset_id, buffers, **kwargs)
    out.storage.update_metadata({MINARI_METADATA_KEY: json.dumps(header, sort_keys=True)})
    return out


def from_minari(dataset_id: Any) -> DemoDataset:
    """Import a local Minari dataset (an id for ``minari.load_dataset`` or a
    ``MinariDataset``). Datasets written by :func:`to_minari` come back equal to the
    original; foreign Minari datasets import with observations, actions, rewards and flags
    only (``executed`` = ``actions``)."""
    minari = _require_minari()
    if isinstance(dataset_id, str):
        ds = minari.load_dataset(dataset_id)
    elif hasattr(dataset_id, "storage") and callable(getattr(dataset_id, "iterate_episodes", None)):
        ds = dataset_id  # a MinariDataset
    else:
        raise TypeError(f"from_minari(dataset_id={dataset_id!r}) takes a Minari dataset id (str) or a "
                        f"MinariDataset, not {type(dataset_id).__name__}")
    raw = ds.storage.metadata.get(MINARI_METADATA_KEY)
    if raw is None:
        return DemoDataset([_foreign_episode(e) for e in ds.iterate_episodes()],
                           {"minari_dataset_id": getattr(getattr(ds, "spec", None), "dataset_id", None)})
    name = dataset_id if isinstance(dataset_id, str) else getattr(getattr(ds, "spec", None), "dataset_id", ds)
    try:
        header = json.loads(raw)
        if not isinstance(header, dict):
            raise TypeError(f"the entry is a JSON {type(header).__name__}, not an object")
        version = header.get("schema_version", 0)
        if isinstance(version, bool) or not isinstance(version, int):
            raise TypeError(f"schema_version={version!r} is not an integer")
    except (ValueError, TypeError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise _damaged(name, exc) from exc
    if version > SCHEMA_VERSION:
        raise ValueError(f"Minari dataset {name!r} was exported with sa_gym schema version "
                         f"{version} > {SCHEMA_VERSION}; upgrade sa_gym to import it")
    try:
        metas = header["episodes"]
        words = header["vocabulary"]
        if not isinstance(metas, list) or not isinstance(words, list):
            raise TypeError("'episodes' and 'vocabulary' must be lists")
        episodes = []
        for e in sorted(ds.iterate_episodes(), key=lambda e: int(e.id)):
            data = {"observations": e.observations, "actions": e.actions, "rewards": e.rewards,
                    "terminations": e.terminations, "truncations": e.truncations, "infos": e.infos}
            if not 0 <= int(e.id) < len(metas):
                raise IndexError(f"episode id {int(e.id)} has no entry among {len(metas)} episode entries")
            episodes.append(episode_from_minari_data(data, metas[int(e.id)], words))
        return DemoDataset(episodes, header.get("metadata") or {})
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError) as exc:
        raise _damaged(name, exc) from exc


def _damaged(name: Any, exc: BaseException) -> ValueError:
    return ValueError(f"Minari dataset {name!r} has a damaged sa_gym metadata entry {MINARI_METADATA_KEY!r} "
                      f"({type(exc).__name__}: {exc}); re-export it with sa_gym.data.to_minari")


# ----------------------------------------------------------------------------------------
# pure conversion (tested without minari)
class _Vocabulary:
    def __init__(self):
        self.words: list[str] = []
        self._index: dict[str, int] = {}

    def encode(self, arr: np.ndarray) -> np.ndarray:
        out = np.empty(arr.shape, dtype=np.int64)
        for idx, w in np.ndenumerate(arr):
            w = str(w)
            if w not in self._index:
                self._index[w] = len(self.words)
                self.words.append(w)
            out[idx] = self._index[w]
        return out


def episode_to_minari_buffer(ep: Episode, index: int, vocab: _Vocabulary) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(EpisodeBuffer keyword arguments, JSON metadata)`` of one episode."""
    n = ep.n_steps

    def keyed(arrays: dict[str, np.ndarray], *, pad: bool) -> tuple[dict[str, np.ndarray], list[str], list[str]]:
        out, names, strings = {}, [], []
        for j, (name, arr) in enumerate(arrays.items()):
            if arr.dtype.kind in "US":
                arr = vocab.encode(arr)
                strings.append(name)
            if pad:
                arr = np.concatenate([_fill_like(arr[:1]), arr], axis=0)
            out[f"k{j:03d}"] = np.asarray(arr)
            names.append(name)
        return out, names, strings

    step, step_names, step_strings = keyed(ep.infos, pad=True)
    cand, cand_names, _ = keyed(ep.candidates, pad=False)
    gt, gt_names, gt_strings = keyed(ep.ground_truth, pad=False)
    infos = {
        "sa_gym_executed": np.concatenate([_fill_like(ep.executed[:1]), ep.executed], axis=0),
        "sa_gym_step_valid": np.concatenate([[False], np.ones(n, bool)]),
        "sa_gym_step": step,
        "sa_gym_candidates": cand,
        "sa_gym_ground_truth": gt,
    }
    obs = dict(ep.observations) if isinstance(ep.observations, dict) else ep.observations
    data = {
        "id": int(index),
        "seed": ep.seed,
        "observations": obs,
        "actions": ep.actions,
        "rewards": ep.rewards,
        "terminations": ep.terminations,
        "truncations": ep.truncations,
        "infos": infos,
    }
    meta = {
        "seed": ep.seed, "scenario": ep.scenario, "env_id": ep.env_id, "operator_profile": ep.operator_profile,
        "options": ep.options, "metadata": ep.metadata,
        "candidate_ids": list(ep.candidate_ids), "candidate_types": list(ep.candidate_types),
        "observation_keys": list(obs) if isinstance(obs, dict) else None,
        "executed_dtype": ep.executed.dtype.str,
        "keys": {"infos": step_names, "candidates": cand_names, "ground_truth": gt_names},
        "string_keys": {"infos": step_strings, "ground_truth": gt_strings},
        "dtypes": {"infos": [ep.infos[k].dtype.str for k in step_names],
                   "candidates": [ep.candidates[k].dtype.str for k in cand_names],
                   "ground_truth": [ep.ground_truth[k].dtype.str for k in gt_names]},
    }
    return data, meta


def episode_from_minari_data(data: dict[str, Any], meta: dict[str, Any], words: list[str]) -> Episode:
    """Rebuild an :class:`Episode` from Minari episode data and its :func:`to_minari` metadata."""
    infos = data["infos"]
    lookup = np.asarray(words, dtype=str) if words else np.zeros(0, dtype="<U1")

    def unkeyed(group: str, stored: dict, *, pad: bool) -> dict[str, np.ndarray]:
        out = {}
        strings = set(meta["string_keys"].get(group, ()))
        for j, (name, dtype) in enumerate(zip(meta["keys"][group], meta["dtypes"][group])):
            arr = np.asarray(stored[f"k{j:03d}"])
            if pad:
                arr = arr[1:]
            arr = lookup[arr].astype(dtype) if name in strings else arr.astype(dtype, copy=False)
            out[name] = arr
        return out

    obs = data["observations"]
    if meta.get("observation_keys") is not None:
        obs = {k: np.asarray(obs[k]) for k in meta["observation_keys"]}
    return Episode(
        observations=obs,
        actions=np.asarray(data["actions"]),
        executed=np.asarray(infos["sa_gym_executed"])[1:].astype(meta["executed_dtype"], copy=False),
        rewards=np.asarray(data["rewards"], dtype=np.float64).reshape(-1),
        terminations=np.asarray(data["terminations"], dtype=bool).reshape(-1),
        truncations=np.asarray(data["truncations"], dtype=bool).reshape(-1),
        infos=unkeyed("infos", infos.get("sa_gym_step", {}), pad=True),
        candidates=unkeyed("candidates", infos.get("sa_gym_candidates", {}), pad=False),
        candidate_ids=tuple(meta["candidate_ids"]),
        candidate_types=tuple(meta["candidate_types"]),
        ground_truth=unkeyed("ground_truth", infos.get("sa_gym_ground_truth", {}), pad=False),
        seed=meta["seed"],
        scenario=meta["scenario"],
        env_id=meta["env_id"],
        operator_profile=meta["operator_profile"],
        options=meta["options"],
        metadata=meta["metadata"],
    )


def _foreign_episode(e) -> Episode:
    obs = e.observations
    obs = {str(k): np.asarray(v) for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)
    actions = np.asarray(e.actions)
    return Episode(observations=obs, actions=actions, executed=actions,
                   rewards=np.asarray(e.rewards, dtype=np.float64).reshape(-1),
                   terminations=np.asarray(e.terminations, dtype=bool).reshape(-1),
                   truncations=np.asarray(e.truncations, dtype=bool).reshape(-1),
                   metadata={"minari_episode_id": int(e.id)})


def _fill_like(rows: np.ndarray) -> np.ndarray:
    if rows.dtype.kind in "fc":
        return np.full(rows.shape, np.nan, rows.dtype)
    return np.zeros(rows.shape, rows.dtype)


def _infer_spaces(ep: Episode):
    from gymnasium import spaces

    def box(arr: np.ndarray):
        return spaces.Box(-np.inf, np.inf, arr.shape[1:], arr.dtype if arr.dtype.kind == "f" else np.float64)

    obs = ep.observations
    obs_space = spaces.Dict({k: box(v) for k, v in obs.items()}) if isinstance(obs, dict) else box(obs)
    return obs_space, box(ep.actions)


__all__ = ["MINARI_METADATA_KEY", "episode_from_minari_data", "episode_to_minari_buffer", "from_minari",
           "to_minari"]
