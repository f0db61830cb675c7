"""Property-based fuzzing of demonstration files: a real dataset is saved, its bytes damaged
(bit flips, truncation, overwritten / inserted / deleted spans, zip flags and sizes) or its zip
members edited (removed, replaced by garbage or by a valid ``.npy`` of the wrong shape / dtype,
a pickled object array, header JSON edits), then loaded.

Property: ``DemoDataset.load`` raises a ``ValueError`` naming the file, or returns a dataset
equal to the one saved (damage the format cannot see, e.g. a flipped timestamp bit) — never
another exception, never a silently different dataset, never an unpickled object.
"""

from __future__ import annotations

import dataclasses
import io
import json
import struct
import sys
import tempfile
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sa_gym  # noqa: F401
from sa_gym.data import DemoDataset
from sa_gym.data.dataset import HEADER_MEMBER
from sa_gym.wrappers import DemonstrationRecorder

DEEP = settings.get_profile("sa_gym-fuzz-deep")


def deep(test):
    return pytest.mark.slow(settings(DEEP)(test))


def _recorded() -> tuple[DemoDataset, bytes]:
    """Two short recorded indoor episodes (one interrupted) and one excavator episode."""
    episodes = []
    for env_id, steps in (("sa_gym/DoorwayCrossing-v0", (3, 2)), ("sa_gym/ExcavatorTruckLoading-v0", (2,))):
        kwargs = {"laser_beams": 8} if "Doorway" in env_id else {}
        rec = DemonstrationRecorder(gym.make(env_id, **kwargs))
        rng = np.random.default_rng(0)
        for k, n in enumerate(steps):
            rec.reset(seed=k)
            for _ in range(n):
                rec.step(rng.uniform(-1.5, 1.5, rec.action_space.shape))
        rec.close()
        episodes += list(rec.episodes)
    dataset = DemoDataset(episodes, metadata={"purpose": "fuzz", "n": 3})
    with tempfile.TemporaryDirectory() as tmp:
        data = dataset.save(Path(tmp) / "demos.npz").read_bytes()
    return dataset, data


DATASET, BYTES = _recorded()
with zipfile.ZipFile(io.BytesIO(BYTES)) as _zf:
    MEMBERS = [(i.filename, _zf.read(i.filename)) for i in _zf.infolist()]
HEADER = json.loads(np.lib.format.read_array(io.BytesIO(dict(MEMBERS)[HEADER_MEMBER])).tobytes())
ARRAY_MEMBERS = [n for n, _ in MEMBERS if n != HEADER_MEMBER]
#: members whose content is numbers (or flags) by the format's definition (observations may
#: be text: a ``Text`` observation space records strings)
NUMERIC_FIELDS = {"actions", "executed", "rewards", "terminations", "truncations", "candidates"}


def rezip(members) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members:
            zf.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data,
                        compress_type=zipfile.ZIP_DEFLATED)
    return buf.getvalue()


def npy(arr, allow_pickle=False) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


class _Unpickled:
    """Unpickling this runs code: a loader that unpickles is caught by the flag it sets."""

    def __reduce__(self):
        return (exec, ("import sys; sys._sa_gym_fuzz_unpickled = True",))


def header_bytes(header) -> bytes:
    return npy(np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))


def member_array(name) -> np.ndarray:
    return np.lib.format.read_array(io.BytesIO(dict(MEMBERS)[name]))


class Case:
    """Damaged bytes with a short description (hypothesis prints the description, not the
    file)."""

    def __init__(self, data: bytes, what: str):
        self.data, self.what = data, what

    def __repr__(self) -> str:
        return f"Case({self.what})"


# ---------------------------------------------------------------------------------------
# damage
@st.composite
def byte_damage(draw):
    """Raw byte damage: (bytes, what)."""
    data = bytearray(BYTES)
    kind = draw(st.sampled_from(["flip", "flip", "truncate", "overwrite", "insert", "delete", "zipfield"]))
    n = len(data)
    if kind == "flip":
        flips = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 7)), min_size=1, max_size=8))
        for pos, bit in flips:
            data[pos] ^= 1 << bit
        kind = f"flip (byte, bit) {flips}"
    elif kind == "truncate":
        data = data[: draw(st.integers(0, n - 1))]
        kind = f"truncate to {len(data)} of {n} bytes"
    elif kind == "overwrite":
        pos = draw(st.integers(0, n - 1))
        chunk = draw(st.binary(min_size=1, max_size=64))
        data[pos:pos + len(chunk)] = chunk
        kind = f"overwrite {len(chunk)} bytes at {pos}"
    elif kind == "insert":
        pos = draw(st.integers(0, n))
        chunk = draw(st.binary(min_size=1, max_size=64))
        data[pos:pos] = chunk
        kind = f"insert {len(chunk)} bytes at {pos}"
    elif kind == "delete":
        pos = draw(st.integers(0, n - 1))
        k = draw(st.integers(1, 64))
        del data[pos:pos + k]
        kind = f"delete {k} bytes at {pos}"
    else:
        # a field of a zip header: flags (encrypted bit), compression method, sizes, name length
        sig = draw(st.sampled_from([b"PK\x03\x04", b"PK\x01\x02"]))
        starts = [i for i in range(n - 4) if data[i:i + 4] == sig]
        start = draw(st.sampled_from(starts))
        field = draw(st.sampled_from(["flags", "method", "csize", "usize", "namelen"]))
        off = {b"PK\x03\x04": {"flags": 6, "method": 8, "csize": 18, "usize": 22, "namelen": 26},
               b"PK\x01\x02": {"flags": 8, "method": 10, "csize": 20, "usize": 24, "namelen": 28}}[sig][field]
        if field in ("flags", "method", "namelen"):
            value = draw(st.sampled_from([1, 99, 12, 14, 0xFFFF, 0]))
            data[start + off:start + off + 2] = struct.pack("<H", value)
            kind = f"zip {field}={value} in the header at {start}"
        else:
            value = draw(st.sampled_from([0, 1, 0xFFFFFFFF, 0x7FFFFFFF, 10**6]))
            data[start + off:start + off + 4] = struct.pack("<I", value)
            kind = f"zip {field}={value} in the header at {start}"
    return Case(bytes(data), kind)


def _edited_header(draw):
    h = json.loads(json.dumps(HEADER))
    ep = draw(st.integers(0, len(h["episodes"]) - 1))
    kind = draw(st.sampled_from(["schema", "format", "episodes", "n_steps", "arrays", "missing_member",
                                 "seed", "drop_key", "meta_type"]))
    if kind == "schema":
        h["schema_version"] = draw(st.sampled_from([0, 2, -1, "1", 1.0, True, None, [1]]))
        kind = f"schema_version={h['schema_version']!r}"
    elif kind == "format":
        h["format"] = draw(st.sampled_from(["other", "", None, 1]))
    elif kind == "episodes":
        h["episodes"] = draw(st.sampled_from([None, 1, "x", {"a": 1}, [1], [None]]))
    elif kind == "n_steps":
        h["episodes"][ep]["n_steps"] += draw(st.sampled_from([-1, 1, 10**9]))
    elif kind == "arrays":
        h["episodes"][ep]["arrays"] = draw(st.sampled_from([None, 1, "x", [], {"observations": 3}]))
    elif kind == "missing_member":
        group = draw(st.sampled_from(["infos", "candidates", "ground_truth"]))
        h["episodes"][ep]["arrays"][group] = [*h["episodes"][ep]["arrays"][group], "ghost"]
    elif kind == "seed":
        h["episodes"][ep]["seed"] = draw(st.sampled_from(["x", 1.5, [1], True]))
        kind = f"seed={h['episodes'][ep]['seed']!r}"
    elif kind == "drop_key":
        key = draw(st.sampled_from(sorted(h["episodes"][ep])))
        del h["episodes"][ep][key]
        kind = f"episode {ep} without {key!r}"
    else:
        h["episodes"][ep] = draw(st.sampled_from([None, 1, "x", []]))
    return h, kind


@st.composite
def member_edits(draw):
    """Zip member edits that make the file wrong: (bytes, what)."""
    members = list(MEMBERS)
    kind = draw(st.sampled_from(["remove", "garbage", "shape", "dtype", "pickle", "header", "header_bytes"]))
    names = [n for n, _ in members]
    if kind == "remove":
        i = draw(st.integers(0, len(members) - 1))
        kind = f"remove {members[i][0]}"
        del members[i]
    elif kind == "garbage":
        i = draw(st.integers(0, len(members) - 1))
        members[i] = (members[i][0], draw(st.binary(max_size=200)))
    elif kind in ("shape", "dtype", "pickle"):
        name = draw(st.sampled_from(ARRAY_MEMBERS))
        arr = member_array(name)
        if kind == "shape":
            n = len(arr) if arr.ndim else 1
            new = draw(st.sampled_from(["rows-1", "rows+1", "scalar", "ndim+1"]))
            if new == "rows-1":
                arr = arr[:-1]
            elif new == "rows+1":
                arr = np.concatenate([arr, arr[-1:]]) if arr.ndim else np.stack([arr, arr])
            elif new == "scalar":
                arr = np.array(arr.ravel()[0] if arr.size else 0)
            else:
                arr = arr[None] if n != 1 else np.stack([arr, arr])
            data = npy(np.ascontiguousarray(arr))
            kind = f"{name} {new}"
        elif kind == "dtype":
            # no member may hold records or raw bytes; the fixed numeric fields no strings
            fixed = name.split("/")[1].split(".")[0] in NUMERIC_FIELDS and arr.dtype.kind in "biuf"
            dt = draw(st.sampled_from([np.dtype("U3")] * fixed + [np.dtype([("a", "f8")]), np.dtype("V8")]))
            data = npy(np.zeros(arr.shape, dtype=dt))
            kind = f"{name} as dtype {dt}"
        else:
            data = npy(np.array([_Unpickled()] * max(1, len(arr) if arr.ndim else 1), dtype=object),
                       allow_pickle=True)
            kind = f"{name} pickled"
        members[names.index(name)] = (name, data)
    elif kind == "header":
        header, what = _edited_header(draw)
        members[names.index(HEADER_MEMBER)] = (HEADER_MEMBER, header_bytes(header))
        kind = f"header:{what}"
    else:
        raw = draw(st.sampled_from([b"\xff\xfe not utf-8", b"{not json", b"[]", b"null", b"\"text\""]))
        members[names.index(HEADER_MEMBER)] = (HEADER_MEMBER, npy(np.frombuffer(raw, dtype=np.uint8)))
        kind = f"header {raw!r}"
    return Case(rezip(members), kind)


def _load(data: bytes, helpers):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "damaged.npz"
        path.write_bytes(data)
        try:
            with helpers.memory_cap():  # a huge declared size must not be allocated
                return path, DemoDataset.load(path)
        except Exception as exc:  # noqa: BLE001 - the property is about which exception
            return path, exc


def _property(case, must_fail: bool, helpers):
    data, kind = case.data, case.what
    sys.__dict__.pop("_sa_gym_fuzz_unpickled", None)
    path, result = _load(data, helpers)
    assert not getattr(sys, "_sa_gym_fuzz_unpickled", False), f"{kind}: loading unpickled an object"
    if isinstance(result, BaseException):
        assert isinstance(result, ValueError), f"{kind}: {type(result).__name__}: {result}"
        assert str(path) in str(result), f"{kind}: the error does not name the file: {result}"
        return
    assert not must_fail, f"{kind}: the damaged file loaded without an error"
    assert result == DATASET, f"{kind}: the damaged file loaded as a different dataset ({result.__repr__()})"


def test_recorded_dataset_round_trips(fuzz_helpers):
    """The undamaged file loads back equal (the reference of the properties below)."""
    path, result = _load(BYTES, fuzz_helpers)
    assert result == DATASET and len(DATASET) == 3


@given(case=byte_damage())
@settings(max_examples=60)
def test_damaged_bytes(case, fuzz_helpers):
    _property(case, must_fail=False, helpers=fuzz_helpers)


@deep
@given(case=byte_damage())
def test_damaged_bytes_deep(case, fuzz_helpers):
    _property(case, must_fail=False, helpers=fuzz_helpers)


@given(case=member_edits())
@settings(max_examples=60)
def test_edited_members(case, fuzz_helpers):
    _property(case, must_fail=True, helpers=fuzz_helpers)


@deep
@given(case=member_edits())
def test_edited_members_deep(case, fuzz_helpers):
    _property(case, must_fail=True, helpers=fuzz_helpers)


# ---------------------------------------------------------------------------------------
# saving: bad metadata or settings are refused by name and leave an existing file intact
JSON_UNSAFE = st.one_of(
    st.sampled_from([float("nan"), float("inf"), -float("inf"), object(), {1, 2}, b"bytes", 1 + 2j,
                     np.zeros(2, dtype=object), Path("/x"), np.float32("nan"), {"k": float("nan")}]),
    st.floats(allow_nan=True), st.integers(), st.text(max_size=4), st.none(), st.booleans(),
)


@st.composite
def save_inputs(draw):
    kind = draw(st.sampled_from(["metadata", "episode_metadata", "compresslevel"]))
    if kind == "compresslevel":
        return kind, draw(st.one_of(st.integers(-3, 12), st.sampled_from([1.5, "6", None, True, float("nan")])))
    return kind, {draw(st.text(min_size=1, max_size=4)): draw(JSON_UNSAFE)}


def _jsonable(value) -> bool:
    """The documented rule: JSON after NumPy scalars/arrays become numbers/lists and paths
    strings; no NaN or inf."""
    def default(o):
        if isinstance(o, (np.generic, np.ndarray)):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(type(o).__name__)
    try:
        json.dumps(value, default=default, allow_nan=False)
        return True
    except (TypeError, ValueError):
        return False


def _save_property(case, helpers):
    kind, value = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "demos.npz"
        path.write_bytes(BYTES)
        try:
            if kind == "compresslevel":
                DATASET.save(path, compresslevel=value)
            elif kind == "metadata":
                DemoDataset(DATASET.episodes, metadata=value).save(path)
            else:
                ep = DATASET[0]
                DemoDataset([dataclasses.replace(ep, metadata=value)]).save(path)
        except Exception as exc:  # noqa: BLE001
            helpers.assert_clear_error(exc, kind.split("_")[-1])
            assert path.read_bytes() == BYTES, "a refused save changed the existing file"
            assert sorted(p.name for p in Path(tmp).iterdir()) == ["demos.npz"], "a refused save left files"
            return
        good = (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 9
                if kind == "compresslevel" else _jsonable(value))
        assert good, f"{kind}={value!r} accepted silently"
        loaded = DemoDataset.load(path)
        assert len(loaded) == (1 if kind == "episode_metadata" else len(DATASET))


@given(case=save_inputs())
@settings(max_examples=25)
def test_save_inputs(case, fuzz_helpers):
    _save_property(case, fuzz_helpers)


@deep
@given(case=save_inputs())
def test_save_inputs_deep(case, fuzz_helpers):
    _save_property(case, fuzz_helpers)
