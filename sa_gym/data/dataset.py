"""Recorded demonstrations: frozen :class:`Episode` records and the :class:`DemoDataset` file.

An :class:`Episode` follows Minari's ``EpisodeData`` layout (N+1 observations for N actions,
the reset seed kept per episode) and adds what shared-autonomy research needs: the executed
command beside the operator's, per-step assistance telemetry, the candidate semantic
components, and the hidden ground-truth intent in a field of its own (``ground_truth``) that
learning code must not read (evaluation and summaries may).

File format (``DemoDataset.save``): ONE zip archive with deflate-compressed ``.npy`` members,
readable by ``np.load`` (it is an ``.npz``), written atomically (temporary file in the same
directory, ``fsync``, ``os.replace``), byte-for-byte deterministic (members in a fixed order,
fixed zip timestamps and attributes, sorted JSON). The member ``__sa_gym__.npy`` holds the
UTF-8 JSON header: ``format``, ``schema_version``, the dataset ``metadata`` and, per episode,
its scalar metadata and the names of its arrays; every array lives in ``ep{i:05d}/...``.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zipfile
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sa_gym._io import atomic_write_stream

FORMAT_NAME = "sa_gym.demonstrations"
#: bump when the layout changes incompatibly; older readers refuse newer files
SCHEMA_VERSION = 1
HEADER_MEMBER = "__sa_gym__.npy"
#: a fixed timestamp for every zip member (the zip epoch): identical data -> identical bytes
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_ZIP_MAGIC = b"PK\x03\x04"

Arrays = dict[str, np.ndarray]


# ----------------------------------------------------------------------------------------
# Episode
@dataclass(frozen=True, eq=False)
class Episode:
    """One recorded episode of N steps (frozen; its arrays are read-only copies).

    Attributes:
        observations: ``{key: (N+1, ...)}`` for a ``Dict`` observation space (nested keys
            joined with ``/``), or one ``(N+1, ...)`` array for a ``Box``; the reset
            observation first, the final observation last.
        actions: ``(N, A)`` the operator's command (the action the recorder received).
        executed: ``(N, A)`` the command the environment applied (``info["u_exec"]``: the
            sa_gym envs report it after clipping, the channel and assistance wrappers keep
            it; the action when nothing below the recorder reports one).
        rewards: ``(N,)``; ``terminations``, ``truncations``: ``(N,)`` bool.
        infos: ``{key: (N, ...)}`` per-step telemetry read from ``info`` (``u_human``,
            ``u_auto``, ``u_exec``, ``alpha``, ``cluster``, ``component``, ``entropy``, ...,
            plus step-callback fields). A key missing on some steps is filled (NaN, 0,
            False or "") and comes with a boolean ``"<key>#present"`` mask.
        candidates: ``{"points": (N+1, M, 2), "distances": (N+1, M)}`` of every candidate
            semantic component (robot frame), aligned with ``observations``; empty if the
            env gives none.
        candidate_ids, candidate_types: the M component ids / types (fixed per episode).
        ground_truth: hidden intent per observation, ``{key: (N+1, ...)}`` (indoor:
            ``task``, ``target``, ``target_type``, ``target_point``, ``target_point_map``).
            For evaluation only: learning code must not read it.
        seed: the reset seed (``None`` if the reset was unseeded).
        scenario, env_id, operator_profile: provenance (``None`` when unknown).
        options: the reset options (JSON-normalised: tuples become lists).
        metadata: any further JSON-serialisable per-episode facts (e.g. ``dt``,
            ``operator_seed``, ``interrupted``).
    """

    observations: Arrays | np.ndarray
    actions: np.ndarray
    executed: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: Arrays = field(default_factory=dict)
    candidates: Arrays = field(default_factory=dict)
    candidate_ids: tuple[str, ...] = ()
    candidate_types: tuple[str, ...] = ()
    ground_truth: Arrays = field(default_factory=dict)
    seed: int | None = None
    scenario: str | None = None
    env_id: str | None = None
    operator_profile: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        setf = object.__setattr__
        if isinstance(self.observations, Mapping):
            obs = {str(k): _frozen(v) for k, v in self.observations.items()}
            if not obs:
                raise ValueError("observations is an empty mapping; an episode needs its reset observation")
            lengths = {k: len(v) for k, v in obs.items()}
        else:
            obs = _frozen(self.observations)
            lengths = {"observations": len(obs) if obs.ndim else 0}
        setf(self, "observations", obs)
        for name in ("actions", "executed", "rewards"):
            setf(self, name, _frozen(getattr(self, name)))
        for name in ("terminations", "truncations"):
            setf(self, name, _frozen(np.asarray(getattr(self, name)).astype(bool)))
        for name in ("infos", "candidates", "ground_truth"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise TypeError(f"Episode.{name} must be a mapping of arrays, got {type(value).__name__}")
            setf(self, name, {str(k): _frozen(v) for k, v in value.items()})
        setf(self, "candidate_ids", tuple(str(c) for c in self.candidate_ids))
        setf(self, "candidate_types", tuple(str(c) for c in self.candidate_types))
        if self.seed is not None:
            if isinstance(self.seed, (bool, np.bool_)) or int(self.seed) != self.seed:
                raise TypeError(f"Episode.seed={self.seed!r} must be an int or None")
            setf(self, "seed", int(self.seed))
        setf(self, "options", _jsonable(dict(self.options), "Episode.options"))
        setf(self, "metadata", _jsonable(dict(self.metadata), "Episode.metadata"))

        n = len(self.actions) if self.actions.ndim else -1
        if n < 0:
            raise ValueError(f"actions must be an (N, action_dim) array, got shape {self.actions.shape}")
        bad = {k: v for k, v in lengths.items() if v != n + 1}
        if bad:
            raise ValueError(f"an episode of {n} actions needs {n + 1} observations (N+1); got lengths {bad}")
        for name in ("executed", "rewards", "terminations", "truncations"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} rows; expected one per action ({n})")
        for name, arr in self.infos.items():
            if len(arr) != n:
                raise ValueError(f"infos[{name!r}] has {len(arr)} rows; expected one per step ({n})")
        for group in ("candidates", "ground_truth"):
            for name, arr in getattr(self, group).items():
                if arr.ndim == 0 or len(arr) != n + 1:
                    raise ValueError(f"{group}[{name!r}] has shape {arr.shape}; expected {n + 1} rows "
                                     "(one per observation)")
        if "points" in self.candidates:
            m = self.candidates["points"].shape[1] if self.candidates["points"].ndim == 3 else -1
            if m != len(self.candidate_ids) or len(self.candidate_types) != len(self.candidate_ids):
                raise ValueError(f"candidates['points'] has shape {self.candidates['points'].shape} but there "
                                 f"are {len(self.candidate_ids)} candidate ids and "
                                 f"{len(self.candidate_types)} types; expected (N+1, M, 2) with M ids and types")

    # -- derived facts ---------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        """N, the number of actions (way points) of the episode."""
        return int(len(self.actions))

    def __len__(self) -> int:
        return self.n_steps

    @property
    def success(self) -> bool:
        """Whether the task succeeded: ``info["success"]`` on any step if it was recorded,
        else whether the episode terminated."""
        if "success" in self.infos:
            return bool(np.any(self.infos["success"]))
        return bool(self.n_steps and self.terminations[-1])

    @property
    def task(self) -> str | None:
        """The ground-truth task code of the episode (its first step): for evaluation only."""
        t = self.ground_truth.get("task")
        return None if t is None or not len(t) else str(t[0])

    @property
    def duration(self) -> float | None:
        """Episode duration in seconds (``n_steps * metadata["dt"]``), ``None`` without ``dt``."""
        dt = self.metadata.get("dt")
        return None if dt is None else self.n_steps * float(dt)

    # -- comparison ------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Episode):
            return NotImplemented
        return not self.differences(other)

    __hash__ = None  # type: ignore[assignment]

    def differences(self, other: Episode) -> list[str]:
        """The names of the fields in which two episodes differ (NaN equals NaN)."""
        out = []
        if isinstance(self.observations, dict) != isinstance(other.observations, dict):
            out.append("observations")
        elif isinstance(self.observations, dict):
            if not _arrays_equal(self.observations, other.observations):
                out.append("observations")
        elif not _array_equal(self.observations, other.observations):
            out.append("observations")
        for name in ("actions", "executed", "rewards", "terminations", "truncations"):
            if not _array_equal(getattr(self, name), getattr(other, name)):
                out.append(name)
        for name in ("infos", "candidates", "ground_truth"):
            if not _arrays_equal(getattr(self, name), getattr(other, name)):
                out.append(name)
        for name in _SCALAR_FIELDS:
            if getattr(self, name) != getattr(other, name):
                out.append(name)
        return out

    def __repr__(self) -> str:
        return (f"Episode(n_steps={self.n_steps}, seed={self.seed}, scenario={self.scenario!r}, "
                f"env_id={self.env_id!r}, operator_profile={self.operator_profile!r}, "
                f"success={self.success})")


_SCALAR_FIELDS = ("candidate_ids", "candidate_types", "seed", "scenario", "env_id",
                  "operator_profile", "options", "metadata")
_ARRAY_FIELDS = ("actions", "executed", "rewards", "terminations", "truncations")
_GROUP_FIELDS = ("infos", "candidates", "ground_truth")


# ----------------------------------------------------------------------------------------
# Dataset
class DemoDataset(Sequence):
    """An ordered list of :class:`Episode` records with dataset-level ``metadata``.

    ``save(path)`` writes one compressed ``.npz`` (see the module docstring);
    ``DemoDataset.load(path)`` reads it back, equal to the original (``==``).
    """

    def __init__(self, episodes: Iterable[Episode] = (), metadata: Mapping[str, Any] | None = None):
        self._episodes: list[Episode] = []
        self.metadata: dict[str, Any] = _jsonable(dict(metadata or {}), "DemoDataset.metadata")
        self.extend(episodes)

    # -- list behaviour --------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._episodes)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return DemoDataset(self._episodes[index], self.metadata)
        return self._episodes[index]

    def __iter__(self) -> Iterator[Episode]:
        return iter(self._episodes)

    def append(self, episode: Episode) -> None:
        if not isinstance(episode, Episode):
            raise TypeError(f"DemoDataset holds Episode records, got {type(episode).__name__}")
        self._episodes.append(episode)

    def extend(self, episodes: Iterable[Episode]) -> None:
        for ep in episodes:
            self.append(ep)

    def __add__(self, other: DemoDataset) -> DemoDataset:
        if not isinstance(other, DemoDataset):
            return NotImplemented
        return DemoDataset([*self._episodes, *other._episodes], {**self.metadata, **other.metadata})

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DemoDataset):
            return NotImplemented
        return self.metadata == other.metadata and self._episodes == other._episodes

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"DemoDataset({len(self)} episodes, {self.total_steps} steps)"

    @property
    def episodes(self) -> list[Episode]:
        """A copy of the list of episodes."""
        return list(self._episodes)

    @property
    def total_steps(self) -> int:
        """Total number of steps (way points) over all episodes."""
        return sum(ep.n_steps for ep in self._episodes)

    def filter(self, predicate=None, *, scenario: str | None = None, task: str | None = None,
               env_id: str | None = None) -> DemoDataset:
        """The episodes matching every given criterion (``task`` reads the ground truth: use it
        for evaluation splits, not inside learning code)."""
        def keep(ep: Episode) -> bool:
            return ((scenario is None or ep.scenario == scenario)
                    and (task is None or ep.task == task)
                    and (env_id is None or ep.env_id == env_id)
                    and (predicate is None or bool(predicate(ep))))
        return DemoDataset([ep for ep in self._episodes if keep(ep)], self.metadata)

    def split_by_scenario(self) -> dict[str, DemoDataset]:
        """``{scenario: DemoDataset}`` in order of first appearance."""
        out: dict[str, DemoDataset] = {}
        for ep in self._episodes:
            out.setdefault(str(ep.scenario), DemoDataset(metadata=self.metadata)).append(ep)
        return out

    def summary(self) -> list[dict[str, Any]]:
        """Per (scenario, task): episodes, successes, success rate, way points (steps) and mean
        duration in seconds (``None`` without ``dt``). Reads the ground-truth task."""
        groups: dict[tuple, list[Episode]] = {}
        for ep in self._episodes:
            groups.setdefault((ep.scenario, ep.task), []).append(ep)
        rows = []
        for (scenario, task), eps in groups.items():
            durations = [ep.duration for ep in eps]
            rows.append({
                "scenario": scenario,
                "task": task,
                "episodes": len(eps),
                "successes": sum(ep.success for ep in eps),
                "success_rate": sum(ep.success for ep in eps) / len(eps),
                "way_points": sum(ep.n_steps for ep in eps),
                "mean_duration_s": (None if any(d is None for d in durations)
                                    else float(np.mean(durations))),
            })
        return rows

    # -- files -----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike, *, compresslevel: int = 6) -> Path:
        """Write the dataset to ``path`` (one compressed ``.npz``) atomically and
        deterministically; parent directories are created. Returns the path.

        The archive is first written to a temporary file in the same directory, flushed and
        ``fsync``-ed, then moved over ``path`` with ``os.replace``
        (:func:`sa_gym._io.atomic_write_stream`): a crash or an exception never leaves a
        half-written ``path`` and leaves an existing file intact; the file's mode follows the
        umask; temporary files of killed earlier saves are removed.
        """
        path = Path(path)
        if path.is_dir():
            raise IsADirectoryError(f"path={str(path)!r} is a directory; pass a file name such as demos.npz")
        if (isinstance(compresslevel, (bool, np.bool_)) or not isinstance(compresslevel, (int, np.integer))
                or not 0 <= compresslevel <= 9):
            raise ValueError(f"compresslevel={compresslevel!r} must be an integer in [0, 9]")
        level = int(compresslevel)
        return atomic_write_stream(path, lambda fh: _write_archive(fh, self, level))

    @classmethod
    def load(cls, path: str | os.PathLike) -> DemoDataset:
        """Read a file written by :meth:`save`.

        Nothing in the file is trusted: no member is ever unpickled, and every declared size
        (zip entry, ``.npy`` shape) is checked against the bytes really there before anything
        is allocated or decompressed.

        Raises:
            FileNotFoundError: no such file.
            ValueError: naming the path, for any damaged file: not an sa_gym demonstration
                file (foreign, corrupt or truncated, encrypted or foreign-compressed members,
                invalid or object ``.npy`` members, wrong dtypes or shapes, missing or unlisted
                members, a malformed or non-UTF-8 header), or its schema version is newer
                than this sa_gym reads.
        """
        path = Path(path)
        with open(path, "rb") as fh:
            magic = fh.read(4)
        if magic != _ZIP_MAGIC:
            raise ValueError(f"{str(path)!r} is not an sa_gym demonstration file (not an .npz/zip "
                             "archive); save datasets with DemoDataset.save")
        try:
            with zipfile.ZipFile(path, "r") as zf:
                return _read_archive(zf, path)
        except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
            raise ValueError(f"{str(path)!r} is not an sa_gym demonstration file: the archive is truncated "
                             f"or corrupt ({type(exc).__name__}: {exc}); re-create it with DemoDataset.save"
                             ) from exc
        except ValueError as exc:
            if str(path) in str(exc):
                raise
            raise _corrupt(path, str(exc)) from exc
        except FileNotFoundError:
            raise
        # the zip module's own refusals (RuntimeError: encrypted; NotImplementedError: compression
        # method) and anything a damaged archive or header can provoke
        except (OSError, RuntimeError, NotImplementedError, KeyError, TypeError, IndexError,
                AttributeError, OverflowError, RecursionError, struct.error) as exc:
            raise ValueError(f"{str(path)!r} is not a readable sa_gym demonstration file: the archive is "
                             f"truncated or corrupt ({type(exc).__name__}: {exc})") from exc


def load_dataset(path: str | os.PathLike) -> DemoDataset:
    """Shorthand for :meth:`DemoDataset.load`."""
    return DemoDataset.load(path)


def format_summary(rows: Sequence[Mapping[str, Any]]) -> str:
    """Render :meth:`DemoDataset.summary` rows as a plain-text table (with a total row)."""
    header = ("scenario", "task", "episodes", "successes", "success", "way points", "mean duration (s)")
    body = []
    for r in rows:
        dur = r["mean_duration_s"]
        body.append((str(r["scenario"]), str(r["task"]), str(r["episodes"]), str(r["successes"]),
                     f"{100.0 * r['success_rate']:.0f}%", str(r["way_points"]),
                     "-" if dur is None else f"{dur:.1f}"))
    if rows:
        n = sum(r["episodes"] for r in rows)
        s = sum(r["successes"] for r in rows)
        body.append(("total", "", str(n), str(s), f"{100.0 * s / n:.0f}%",
                     str(sum(r["way_points"] for r in rows)), ""))
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(b, widths)) for b in body]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------
# archive writing / reading
def _write_archive(fh, dataset: DemoDataset, compresslevel: int) -> None:
    from sa_gym import __version__

    episodes_meta = []
    members: list[tuple[str, np.ndarray]] = []
    for i, ep in enumerate(dataset):
        prefix = f"ep{i:05d}"
        arrays: dict[str, Any] = {}
        if isinstance(ep.observations, dict):
            keys = list(ep.observations)
            arrays["observations"] = keys
            members += [(f"{prefix}/observations/{j:03d}.npy", ep.observations[k]) for j, k in enumerate(keys)]
        else:
            arrays["observations"] = None
            members.append((f"{prefix}/observations.npy", ep.observations))
        for name in _ARRAY_FIELDS:
            members.append((f"{prefix}/{name}.npy", getattr(ep, name)))
        for group in _GROUP_FIELDS:
            keys = list(getattr(ep, group))
            arrays[group] = keys
            members += [(f"{prefix}/{group}/{j:03d}.npy", getattr(ep, group)[k]) for j, k in enumerate(keys)]
        meta = {name: getattr(ep, name) for name in _SCALAR_FIELDS}
        meta["candidate_ids"] = list(ep.candidate_ids)
        meta["candidate_types"] = list(ep.candidate_types)
        meta["n_steps"] = ep.n_steps
        meta["arrays"] = arrays
        episodes_meta.append(meta)
    header = {
        "format": FORMAT_NAME,
        "schema_version": SCHEMA_VERSION,
        "sa_gym_version": __version__,
        "metadata": dataset.metadata,
        "episodes": episodes_meta,
    }
    text = json.dumps(header, sort_keys=True, separators=(",", ":"), allow_nan=False)
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as zf:
        _write_member(zf, HEADER_MEMBER, np.frombuffer(text.encode("utf-8"), dtype=np.uint8), compresslevel)
        for name, arr in members:
            _write_member(zf, name, arr, compresslevel)


def _write_member(zf: zipfile.ZipFile, name: str, arr: np.ndarray, compresslevel: int) -> None:
    if arr.dtype.hasobject:
        raise TypeError(f"array {name!r} has dtype object; store numbers, booleans or strings only")
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.create_system = 3
    info.external_attr = 0o644 << 16
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
    zf.writestr(info, buf.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=compresslevel)


def _read_archive(zf: zipfile.ZipFile, path: Path) -> DemoDataset:
    infos = zf.infolist()
    names = {info.filename for info in infos}
    if len(names) != len(infos):
        raise _corrupt(path, "the archive holds two members of the same name")
    size = path.stat().st_size
    if sum(info.compress_size for info in infos) > size:
        raise _corrupt(path, f"its members' declared compressed sizes add up to more than the file's {size} "
                       "bytes (overlapping or oversized members)")
    if HEADER_MEMBER not in names:
        raise ValueError(f"{str(path)!r} is not an sa_gym demonstration file (an .npz without the "
                         f"{HEADER_MEMBER!r} header member); save datasets with DemoDataset.save")
    raw = _read_member(zf, HEADER_MEMBER, path)
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise _corrupt(path, f"its header member {HEADER_MEMBER!r} is a {raw.dtype} array of shape "
                       f"{raw.shape}, not UTF-8 bytes")
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise ValueError(f"{str(path)!r} is not an sa_gym demonstration file: its header is not valid "
                         f"UTF-8 JSON ({type(exc).__name__}: {exc})") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise ValueError(f"{str(path)!r} is not an sa_gym demonstration file (header format "
                         f"{header.get('format') if isinstance(header, dict) else None!r}, expected "
                         f"{FORMAT_NAME!r})")
    version = header.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ValueError(f"{str(path)!r} has an invalid schema_version={version!r} (expected an integer "
                         f">= 1); re-create it with DemoDataset.save")
    if version > SCHEMA_VERSION:
        raise ValueError(f"{str(path)!r} was written with schema version {version}, newer than this sa_gym "
                         f"reads ({SCHEMA_VERSION}); upgrade sa_gym (pip install -U sa_gym) to load it")
    metadata = header.get("metadata")
    if metadata is not None and not isinstance(metadata, dict):
        raise _corrupt(path, f"the header's metadata is a {type(metadata).__name__}, not an object")
    episodes_meta = header.get("episodes")
    if not isinstance(episodes_meta, list):
        raise _corrupt(path, f"the header's episodes is {type(episodes_meta).__name__}, not a list")
    episodes = []
    listed = {HEADER_MEMBER}
    for i, meta in enumerate(episodes_meta):
        _check_episode_meta(meta, i, path)
        prefix = f"ep{i:05d}"
        arrays = meta["arrays"]

        def read(name: str, kinds: str | None = None, field: str = "") -> np.ndarray:
            listed.add(name)
            arr = _read_member(zf, name, path)
            if kinds is not None and arr.dtype.kind not in kinds:
                raise _corrupt(path, f"episode {i}'s {field} member {name!r} has dtype {arr.dtype}; "
                               f"expected {_KIND_NAMES[kinds]}")
            return arr

        if arrays["observations"] is None:
            obs: Any = read(f"{prefix}/observations.npy", _ANY_KINDS, "observations")
        else:
            obs = {k: read(f"{prefix}/observations/{j:03d}.npy", _ANY_KINDS, f"observations[{k!r}]")
                   for j, k in enumerate(arrays["observations"])}
        kwargs: dict[str, Any] = {name: read(f"{prefix}/{name}.npy", _FIELD_KINDS[name], name)
                                  for name in _ARRAY_FIELDS}
        for group in _GROUP_FIELDS:
            kinds = _GROUP_KINDS.get(group, _ANY_KINDS)
            kwargs[group] = {k: read(f"{prefix}/{group}/{j:03d}.npy", kinds, f"{group}[{k!r}]")
                             for j, k in enumerate(arrays[group])}
        for name in _SCALAR_FIELDS:
            kwargs[name] = meta[name]
        try:
            ep = Episode(observations=obs, **kwargs)
        except (ValueError, TypeError) as exc:
            raise _corrupt(path, f"episode {i} is inconsistent ({exc})") from exc
        if ep.n_steps != meta["n_steps"]:
            raise ValueError(f"{str(path)!r} is corrupt: episode {i} has {ep.n_steps} steps, header says "
                             f"{meta['n_steps']}")
        episodes.append(ep)
    unlisted = sorted(names - listed)
    if unlisted:
        raise _corrupt(path, f"the archive holds {len(unlisted)} member(s) its header does not list "
                       f"({', '.join(unlisted[:3])}{', ...' if len(unlisted) > 3 else ''})")
    try:
        return DemoDataset(episodes, metadata or {})
    except (ValueError, TypeError) as exc:
        raise _corrupt(path, f"its dataset metadata is invalid ({exc})") from exc


#: dtype kinds a loaded member of each fixed array field may have (as Episode stores them)
_FIELD_KINDS = {"actions": "biufc", "executed": "biufc", "rewards": "biuf", "terminations": "b",
                "truncations": "b"}
#: observations, infos and ground truth: numbers, booleans or strings (what save accepts);
#: candidates (points, distances, presence masks) are numbers or booleans
_ANY_KINDS = "biufcUS"
_GROUP_KINDS = {"candidates": "biuf"}
_KIND_NAMES = {"biufc": "a numeric dtype", "biuf": "a real numeric or boolean dtype", "b": "bool",
               _ANY_KINDS: "numbers, booleans or strings"}
#: deflate expands at most 1032:1 (RFC 1951: 258 bytes per 2-bit code at best); a member
#: declaring more than this is damaged (or a decompression bomb) and is not read
_MAX_DEFLATE_RATIO = 1032


def _check_episode_meta(meta: Any, i: int, path: Path) -> None:
    if not isinstance(meta, dict):
        raise _corrupt(path, f"the header's episode {i} is a {type(meta).__name__}, not an object")
    missing = [k for k in (*_SCALAR_FIELDS, "n_steps", "arrays") if k not in meta]
    if missing:
        raise _corrupt(path, f"the header's episode {i} lacks {missing}")
    n = meta["n_steps"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise _corrupt(path, f"the header's episode {i} has n_steps={n!r}, not a count")
    arrays = meta["arrays"]
    if not isinstance(arrays, dict) or any(k not in arrays for k in ("observations", *_GROUP_FIELDS)):
        raise _corrupt(path, f"the header's episode {i} has no valid array list ({str(arrays):.80})")
    for key in ("observations", *_GROUP_FIELDS):
        names = arrays[key]
        if key == "observations" and names is None:
            continue
        if not isinstance(names, list) or not all(isinstance(k, str) for k in names):
            raise _corrupt(path, f"the header's episode {i} lists {key} as {str(names):.80}, not a list of names")


def _corrupt(path: Path, what: str) -> ValueError:
    return ValueError(f"{str(path)!r} is not a valid sa_gym demonstration file: {what}; re-create it with "
                      "DemoDataset.save")


def _read_member(zf: zipfile.ZipFile, name: str, path: Path) -> np.ndarray:
    """One ``.npy`` member, checked before anything is allocated or decoded: present, neither
    encrypted nor in a foreign compression, a plausible declared size, a valid ``.npy``
    header whose shape matches the data, no Python objects (nothing is ever unpickled)."""
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise _corrupt(path, f"the archive member {name!r} is missing") from None
    if info.flag_bits & 0x1:
        raise _corrupt(path, f"the archive member {name!r} is marked encrypted")
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise _corrupt(path, f"the archive member {name!r} uses compression method {info.compress_type} "
                       "(sa_gym writes deflate, numpy stored or deflate)")
    limit = (info.compress_size if info.compress_type == zipfile.ZIP_STORED
             else _MAX_DEFLATE_RATIO * info.compress_size + 1024)
    if info.file_size > limit:
        raise _corrupt(path, f"the archive member {name!r} declares {info.file_size} bytes from "
                       f"{info.compress_size} compressed bytes, which no valid archive can hold")
    with zf.open(info) as f:
        data = f.read()  # reads to the end: the CRC check runs here
    if len(data) != info.file_size:
        raise _corrupt(path, f"the archive member {name!r} holds {len(data)} bytes, its entry says "
                       f"{info.file_size}")
    return _parse_npy(data, name, path)


def _parse_npy(data: bytes, name: str, path: Path) -> np.ndarray:
    fp = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fp)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fp)
        else:
            raise ValueError(f"unsupported .npy format version {version}")
    except (ValueError, TypeError, SyntaxError, OverflowError, RecursionError) as exc:
        raise _corrupt(path, f"the archive member {name!r} is not a valid .npy array ({exc})") from exc
    if dtype.hasobject:
        raise _corrupt(path, f"the archive member {name!r} holds Python objects (dtype {dtype}), which "
                       "sa_gym never writes and never unpickles")
    count = 1
    for dim in shape:
        count *= int(dim)
    offset = fp.tell()
    if count * dtype.itemsize != len(data) - offset or (count and not dtype.itemsize):
        raise _corrupt(path, f"the archive member {name!r} declares shape {shape} of {dtype} "
                       f"({count * dtype.itemsize} bytes) but holds {len(data) - offset} bytes of data")
    flat = np.frombuffer(data, dtype=dtype, count=count, offset=offset) if count else np.empty(0, dtype)
    return flat.reshape(shape, order="F" if fortran else "C")


# ----------------------------------------------------------------------------------------
# helpers
def _frozen(value: Any) -> np.ndarray:
    arr = np.array(value, copy=True)
    if arr.dtype.hasobject:
        raise TypeError(f"cannot store an array of Python objects (value {value!r:.80}); record numbers, "
                        "booleans or strings")
    arr.flags.writeable = False
    return arr


def _array_equal(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def _arrays_equal(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray]) -> bool:
    return list(a) == list(b) and all(_array_equal(a[k], b[k]) for k in a)


def _jsonable(value: Any, name: str) -> Any:
    """A JSON round trip (tuples -> lists, numpy scalars -> Python numbers), so the in-memory
    record equals the loaded one."""
    def default(o):
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"{name} holds {o!r} of type {type(o).__name__}, which is not JSON-serialisable; "
                        "store numbers, strings, lists or dicts")
    try:
        text = json.dumps(value, default=default, sort_keys=True, allow_nan=False)
    except ValueError as exc:
        raise ValueError(f"{name} holds a NaN or infinite number, which JSON cannot store: {exc}") from exc
    return json.loads(text)


__all__ = ["DemoDataset", "Episode", "FORMAT_NAME", "SCHEMA_VERSION", "format_summary", "load_dataset"]
