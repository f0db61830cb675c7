"""DemoDataset files: round trip, determinism, atomic writes, clear errors; Minari I/O."""

import io
import json
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
import warnings
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import sa_gym  # noqa: F401
import sa_gym.data.dataset as dataset_mod
from sa_gym.data import DemoDataset, Episode, format_summary, load_dataset
from sa_gym.data.minari_io import _Vocabulary, episode_from_minari_data, episode_to_minari_buffer
from sa_gym.wrappers import CommandLatency, DemonstrationRecorder


def _recorded(seed=0, steps=25, env_id="sa_gym/WallFollowing-v0"):
    rec = DemonstrationRecorder(CommandLatency(gym.make(env_id, max_episode_steps=steps), delay=1),
                                operator_profile="random")
    rng = np.random.default_rng(seed)
    for k in range(2):
        rec.reset(seed=seed + k)
        rec.annotate(operator_seed=k)
        while True:
            *_, te, tr, _ = rec.step(rng.uniform(-1, 1, 3))
            if te or tr:
                break
    return rec.dataset({"collection": {"seed": seed}})


def _synthetic():
    """An episode exercising Box observations, NaN, strings, masks and ints."""
    n = 4
    return Episode(
        observations=np.arange((n + 1) * 2, dtype=np.float32).reshape(n + 1, 2),
        actions=np.ones((n, 2)), executed=np.zeros((n, 2), np.float32),
        rewards=np.array([0.0, np.nan, 1.0, -2.0]),
        terminations=[0, 0, 0, 1], truncations=[0, 0, 0, 0],
        infos={"component": np.array(["a", "bb", "", "a"]), "entropy": np.array([0.1, np.nan, 0.3, 0.2]),
               "entropy#present": np.array([1, 0, 1, 1], bool), "cluster": np.arange(n)},
        seed=None, scenario=None, env_id=None, operator_profile="novice",
        options={"start_pose": (1, 2, np.float64(3.5))}, metadata={"k": [1, 2]},
    )


def test_round_trip_equality(tmp_path):
    ds = _recorded() + DemoDataset([_synthetic()])
    path = ds.save(tmp_path / "demos.npz")
    back = DemoDataset.load(path)
    assert back == ds
    assert len(back) == 3 and back.total_steps == ds.total_steps
    ep, syn = back[0], back[2]
    assert ep.differences(ds[0]) == []
    assert syn.options == {"start_pose": [1, 2, 3.5]}
    assert syn.infos["component"].tolist() == ["a", "bb", "", "a"]
    assert np.isnan(syn.rewards[1]) and syn.observations.dtype == np.float32
    assert syn.terminations.dtype == bool and not syn.terminations.flags.writeable
    # a different dataset is not equal
    assert DemoDataset.load(path)[1:] != ds
    assert load_dataset(path) == ds


def test_file_is_a_plain_npz(tmp_path):
    ds = _recorded(steps=5)
    path = ds.save(tmp_path / "demos.npz")
    with np.load(path, allow_pickle=False) as f:
        assert "__sa_gym__" in f.files
        np.testing.assert_array_equal(f["ep00000/actions"], ds[0].actions)
    with zipfile.ZipFile(path) as zf:
        assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in zf.infolist())


def test_same_data_same_bytes_regardless_of_clock(tmp_path, monkeypatch):
    a = _recorded(seed=3).save(tmp_path / "a.npz")
    # zip members normally carry the wall-clock time: move the clock and record again
    future = time.time() + 400 * 24 * 3600
    monkeypatch.setattr(time, "time", lambda: future)
    monkeypatch.setattr(time, "localtime", lambda *a: time.gmtime(future))
    b = _recorded(seed=3).save(tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    c = _recorded(seed=4).save(tmp_path / "c.npz")
    assert c.read_bytes() != a.read_bytes()


def _failing_writer(monkeypatch, after):
    real = dataset_mod._write_member
    calls = {"n": 0}

    def writer(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > after:
            raise OSError("disk full (simulated)")
        return real(*args, **kwargs)

    monkeypatch.setattr(dataset_mod, "_write_member", writer)


def test_failed_save_leaves_existing_file_intact_and_no_temp_files(tmp_path, monkeypatch):
    old = _recorded(seed=1, steps=5)
    path = old.save(tmp_path / "demos.npz")
    before = path.read_bytes()
    _failing_writer(monkeypatch, after=5)
    with pytest.raises(OSError, match="disk full"):
        _recorded(seed=2, steps=5).save(path)
    assert path.read_bytes() == before
    assert DemoDataset.load(path) == old
    with pytest.raises(OSError, match="disk full"):
        _recorded(seed=2, steps=5).save(tmp_path / "new.npz")
    assert sorted(os.listdir(tmp_path)) == ["demos.npz"]  # no half-written file, no temp file


def test_crash_mid_write_leaves_no_file(tmp_path):
    """A process killed while writing (os._exit: no cleanup at all) leaves no `out.npz`."""
    script = textwrap.dedent(f"""
        import os, numpy as np
        import sa_gym.data.dataset as d
        real, n = d._write_member, [0]
        def w(*a, **k):
            n[0] += 1
            if n[0] == 4:
                os._exit(3)
            return real(*a, **k)
        d._write_member = w
        ep = d.Episode(observations=np.zeros((3, 2)), actions=np.zeros((2, 1)), executed=np.zeros((2, 1)),
                       rewards=np.zeros(2), terminations=np.zeros(2), truncations=np.zeros(2))
        d.DemoDataset([ep]).save({str(tmp_path / "out.npz")!r})
    """)
    proc = subprocess.run([sys.executable, "-c", script])
    assert proc.returncode == 3
    assert not (tmp_path / "out.npz").exists()
    leftovers = os.listdir(tmp_path)
    assert all(name.startswith(".out.npz.") and name.endswith(".tmp") for name in leftovers)


def test_truncated_file_raises_a_clear_error(tmp_path):
    path = _recorded(steps=10).save(tmp_path / "demos.npz")
    data = path.read_bytes()
    for size in (len(data) // 2, len(data) - 10, 30):
        cut = tmp_path / f"cut{size}.npz"
        cut.write_bytes(data[:size])
        with pytest.raises(ValueError, match="is not an sa_gym demonstration file: the archive is truncated"):
            DemoDataset.load(cut)


def test_corrupt_file_raises_a_clear_error(tmp_path):
    path = _recorded(steps=10).save(tmp_path / "demos.npz")
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("ep00000/observations/001.npy")
        start = info.header_offset + 30 + len(info.filename)
    for k in range(start + 5, start + 25):
        data[k] ^= 0xFF
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="truncated or corrupt"):
        DemoDataset.load(bad)


def test_foreign_files_raise_a_clear_error(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    with pytest.raises(ValueError, match="is not an sa_gym demonstration file"):
        DemoDataset.load(text)
    plain = tmp_path / "plain.npz"
    np.savez_compressed(plain, x=np.arange(3))
    with pytest.raises(ValueError, match="is not an sa_gym demonstration file.*header member"):
        DemoDataset.load(plain)
    other = tmp_path / "other.npz"
    np.savez(other, __sa_gym__=np.frombuffer(b'{"format": "something.else"}', np.uint8))
    with pytest.raises(ValueError, match="header format 'something.else'"):
        DemoDataset.load(other)
    with pytest.raises(FileNotFoundError):
        DemoDataset.load(tmp_path / "missing.npz")


def test_future_schema_version_is_refused(tmp_path, monkeypatch):
    ds = DemoDataset([_synthetic()])
    monkeypatch.setattr(dataset_mod, "SCHEMA_VERSION", dataset_mod.SCHEMA_VERSION + 1)
    path = ds.save(tmp_path / "future.npz")
    monkeypatch.undo()
    with pytest.raises(ValueError, match=r"schema version 2, newer than this sa_gym reads \(1\); upgrade"):
        DemoDataset.load(path)


# ----------------------------------------------------------------------------------------
# damaged files: every one is a ValueError naming the path, nothing is ever unpickled
def _saved(tmp_path):
    return DemoDataset([_synthetic()], {"source": "test"}).save(tmp_path / "demos.npz")


def _rebuild(src, dst, replace=None, drop=()):
    """Re-zip ``src`` member by member (same order, same compression) into ``dst``, with
    some members' bytes replaced and some dropped: a damaged member in a valid archive."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename not in drop:
                zout.writestr(info, replace.get(info.filename, zin.read(info)))
    return dst


def _npy(arr, **kwargs):
    buf = io.BytesIO()
    np.save(buf, arr, **kwargs)
    return buf.getvalue()


def _header(path):
    with zipfile.ZipFile(path) as zf:
        return json.loads(np.load(io.BytesIO(zf.read(dataset_mod.HEADER_MEMBER))).tobytes())


def _with_header(src, dst, header_bytes):
    return _rebuild(src, dst, {dataset_mod.HEADER_MEMBER: _npy(np.frombuffer(header_bytes, np.uint8))})


def _patch_entry(src, dst, member, local_offset, central_offset, fmt, value):
    """Overwrite one field of ``member``'s local header and central-directory entry."""
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as zf:
        info = zf.getinfo(member)
    struct.pack_into(fmt, data, info.header_offset + local_offset, value)
    name = member.encode()
    k = data.find(b"PK\x01\x02")
    while data[k + 46:k + 46 + len(name)] != name:
        k = data.find(b"PK\x01\x02", k + 4)
    struct.pack_into(fmt, data, k + central_offset, value)
    dst.write_bytes(bytes(data))
    return dst


class _Trap:
    """Unpickling this creates ``marker``: proves whether a loader unpickled."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _damages(tmp_path):
    src = _saved(tmp_path)
    out = tmp_path / "bad.npz"
    header = _header(src)

    def header_with(**changes):
        return _with_header(src, out, json.dumps({**header, **changes}).encode())

    def episode_with(**changes):
        return header_with(episodes=[{**header["episodes"][0], **changes}])

    return src, out, {
        # zip-level damage (patched bytes of the real file)
        "encrypted flag": (lambda: _patch_entry(src, out, "ep00000/actions.npy", 6, 8, "<H", 0x1),
                           "is marked encrypted"),
        "unknown compression method": (lambda: _patch_entry(src, out, "ep00000/actions.npy", 8, 10, "<H", 97),
                                       "uses compression method 97"),
        "huge declared size": (lambda: _patch_entry(src, out, "ep00000/actions.npy", 22, 24, "<I", 2**32 - 1),
                               "declares 4294967295 bytes"),
        "huge declared compressed size": (
            lambda: _patch_entry(src, out, "ep00000/actions.npy", 18, 20, "<I", src.stat().st_size),
            "declared compressed sizes add up to more than the file's"),
        "two members of one name": (lambda: _duplicate_member(src, out, "ep00000/actions.npy"),
                                    "two members of the same name"),
        "wrong magic": (lambda: out.write_bytes(b"PK\x05\x06" + src.read_bytes()[4:]), "not an .npz/zip archive"),
        "truncated": (lambda: out.write_bytes(src.read_bytes()[:-100]), "truncated or corrupt"),
        # member-level damage (a valid archive with a bad member)
        "member not .npy": (lambda: _rebuild(src, out, {"ep00000/actions.npy": b"not an npy file"}),
                            r"member 'ep00000/actions.npy' is not a valid \.npy array"),
        "npy header declares a huge shape": (lambda: _rebuild(src, out, {"ep00000/rewards.npy": _huge_npy()}),
                                             r"declares shape \(1000000000000,\)"),
        "npy data shorter than its shape": (
            lambda: _rebuild(src, out, {"ep00000/rewards.npy": _npy(np.zeros(4))[:-8]}), "holds 24 bytes of data"),
        "pickled object array": (
            lambda: _rebuild(src, out, {"ep00000/rewards.npy": _npy(
                np.array([_Trap(str(tmp_path / "unpickled")), 1, 2, 3], dtype=object), allow_pickle=True)}),
            "holds Python objects .* never unpickles"),
        "wrong dtype (flags as floats)": (
            lambda: _rebuild(src, out, {"ep00000/terminations.npy": _npy(np.zeros(4))}),
            "terminations member .* has dtype float64; expected bool"),
        "wrong dtype (actions as strings)": (
            lambda: _rebuild(src, out, {"ep00000/actions.npy": _npy(np.array([["a", "b"]] * 4))}),
            "actions member .* expected a numeric dtype"),
        "wrong dtype (observations as a record)": (
            lambda: _rebuild(src, out, {"ep00000/observations.npy": _npy(np.zeros((5, 3), [("a", "f8")]))}),
            r"observations member .* expected numbers, booleans or strings"),
        "wrong dtype (an info as raw bytes)": (
            lambda: _rebuild(src, out, {"ep00000/infos/000.npy": _npy(np.zeros(4, "V8"))}),
            r"infos\[.*\] member .* expected numbers, booleans or strings"),
        "wrong shape": (lambda: _rebuild(src, out, {"ep00000/actions.npy": _npy(np.ones((3, 2)))}),
                        "episode 0 is inconsistent"),
        "missing member": (lambda: _rebuild(src, out, drop={"ep00000/rewards.npy"}),
                           "member 'ep00000/rewards.npy' is missing"),
        "header is not bytes": (lambda: _rebuild(src, out, {dataset_mod.HEADER_MEMBER: _npy(np.zeros(3))}),
                                "header member .* is a float64 array"),
        # header damage
        "non-UTF-8 metadata": (lambda: _with_header(src, out, json.dumps(header).encode().replace(
            b'"test"', b'"t\xffst"')), "header is not valid UTF-8 JSON"),
        "deeply nested header": (lambda: _with_header(src, out, b"[" * 200_000 + b"]" * 200_000),
                                 "header is not valid UTF-8 JSON"),
        "newer schema version": (lambda: header_with(schema_version=2), "schema version 2, newer"),
        "schema version 0": (lambda: header_with(schema_version=0), "invalid schema_version=0"),
        "schema version as text": (lambda: header_with(schema_version="1"), "invalid schema_version='1'"),
        "schema version as bool": (lambda: header_with(schema_version=True), "invalid schema_version=True"),
        "episodes not a list": (lambda: header_with(episodes={"0": 1}), "episodes is dict, not a list"),
        "metadata not an object": (lambda: header_with(metadata=[1]), "metadata is a list, not an object"),
        "metadata with NaN": (lambda: header_with(metadata={"x": float("nan")}), "dataset metadata is invalid"),
        "episode entry missing keys": (lambda: header_with(episodes=[{"n_steps": 4}]), "episode 0 lacks"),
        "negative n_steps": (lambda: episode_with(n_steps=-1), "n_steps=-1, not a count"),
        "n_steps mismatch": (lambda: episode_with(n_steps=5), "episode 0 has 4 steps, header says 5"),
        "fewer array names than members": (
            lambda: episode_with(arrays={**header["episodes"][0]["arrays"], "infos": ["component"]}),
            r"holds 3 member\(s\) its header does not list \(ep00000/infos/001.npy, "),
        "array names not a list": (lambda: episode_with(arrays={**header["episodes"][0]["arrays"], "infos": "ab"}),
                                   "lists infos as ab, not a list of names"),
        "seed not an int": (lambda: episode_with(seed="x"), "episode 0 is inconsistent"),
    }


def _duplicate_member(src, dst, member):
    _rebuild(src, dst)
    with warnings.catch_warnings(), zipfile.ZipFile(dst, "a") as zf:
        warnings.simplefilter("ignore")  # zipfile warns about the duplicate name
        zf.writestr(member, _npy(np.zeros((4, 2))))
    return dst


def _huge_npy():
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
    return buf.getvalue() + bytes(32)


def test_every_damage_is_a_value_error_naming_the_path(tmp_path):
    src, out, damages = _damages(tmp_path)
    assert DemoDataset.load(src)[0] == _synthetic()
    for what, (damage, match) in damages.items():
        damage()
        with pytest.raises(ValueError, match=match) as err:
            DemoDataset.load(out)
        assert str(out) in str(err.value), what
    assert not (tmp_path / "unpickled").exists()  # loading never unpickled the trap ...
    damages["pickled object array"][0]()
    with zipfile.ZipFile(out) as zf:
        np.load(io.BytesIO(zf.read("ep00000/rewards.npy")), allow_pickle=True)
    assert (tmp_path / "unpickled").exists()  # ... which np.load(allow_pickle=True) would have


def _assert_loads_or_value_error(path):
    try:
        DemoDataset.load(path)
    except ValueError as exc:
        assert str(path) in str(exc)


def test_flipped_bytes_and_truncations_give_only_value_errors(tmp_path):
    data = _saved(tmp_path).read_bytes()
    bad = tmp_path / "bad.npz"
    rng = np.random.default_rng(0)
    for k in rng.choice(len(data), size=200, replace=False):
        flipped = bytearray(data)
        flipped[k] ^= 0xFF
        bad.write_bytes(bytes(flipped))
        _assert_loads_or_value_error(bad)
    for size in rng.choice(len(data), size=60, replace=False):
        bad.write_bytes(data[:size])
        with pytest.raises(ValueError, match="bad.npz"):
            DemoDataset.load(bad)


@pytest.mark.slow
def test_every_flipped_byte_and_every_truncation_gives_only_value_errors(tmp_path):
    data = _saved(tmp_path).read_bytes()
    bad = tmp_path / "bad.npz"
    for k in range(len(data)):
        for mask in (0x01, 0xFF):
            flipped = bytearray(data)
            flipped[k] ^= mask
            bad.write_bytes(bytes(flipped))
            _assert_loads_or_value_error(bad)
    for size in range(len(data)):
        bad.write_bytes(data[:size])
        with pytest.raises(ValueError, match="bad.npz"):
            DemoDataset.load(bad)


def test_saved_file_mode_follows_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        path = _saved(tmp_path)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640


def test_killed_saves_leave_no_temp_files_behind(tmp_path):
    """A save SIGKILLed mid-write leaves its temp file; the next save (killed or not) removes it."""
    path = _saved(tmp_path)
    before = path.read_bytes()
    script = textwrap.dedent(f"""
        import os, signal
        import sa_gym.data.dataset as d
        real = d._write_archive
        def write(fh, *a):
            real(fh, *a)
            fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        d._write_archive = write
        ep = d.Episode(observations=[[0.0], [1.0]], actions=[[0.0]], executed=[[0.0]], rewards=[0.0],
                       terminations=[0], truncations=[0])
        d.DemoDataset([ep]).save({str(path)!r})
    """)
    for _ in range(3):
        proc = subprocess.Popen([sys.executable, "-c", script])
        assert proc.wait() == -signal.SIGKILL
        leftovers = [n for n in os.listdir(tmp_path) if n != "demos.npz"]
        assert len(leftovers) == 1 and leftovers[0] == f".demos.npz.{proc.pid}.tmp"
        assert path.read_bytes() == before
    DemoDataset([_synthetic()]).save(path)
    assert os.listdir(tmp_path) == ["demos.npz"]
    assert DemoDataset.load(path)[0] == _synthetic()


def test_summary_counts_and_table():
    ds = _recorded(steps=12)
    rows = ds.summary()
    assert rows == [{"scenario": "office", "task": "WF", "episodes": 2, "successes": 0, "success_rate": 0.0,
                     "way_points": 24, "mean_duration_s": pytest.approx(1.2)}]
    table = format_summary(rows)
    assert "way points" in table and "office" in table and "total" in table
    assert len(ds.filter(task="WF")) == 2 and len(ds.filter(task="OI")) == 0
    assert list(ds.split_by_scenario()) == ["office"]


@pytest.mark.parametrize(
    "change, match",
    [
        ({"observations": np.zeros((4, 2))}, r"needs 5 observations \(N\+1\)"),
        ({"rewards": np.zeros(3)}, "rewards has 3 rows; expected one per action"),
        ({"infos": {"alpha": np.zeros(5)}}, r"infos\['alpha'\] has 5 rows"),
        ({"ground_truth": {"task": np.array(["OI"] * 4)}}, r"ground_truth\['task'\] has shape \(4,\)"),
        ({"metadata": {"x": object()}}, "Episode.metadata holds"),
        ({"infos": {"x": np.array([None] * 4)}}, "cannot store an array of Python objects"),
    ],
)
def test_episode_validation(change, match):
    kwargs = dict(observations=np.zeros((5, 2)), actions=np.zeros((4, 1)), executed=np.zeros((4, 1)),
                  rewards=np.zeros(4), terminations=np.zeros(4), truncations=np.zeros(4))
    kwargs.update(change)
    with pytest.raises((ValueError, TypeError), match=match):
        Episode(**kwargs)


def test_dataset_validation(tmp_path):
    with pytest.raises(TypeError, match="DemoDataset holds Episode records"):
        DemoDataset([1])
    with pytest.raises(IsADirectoryError, match="is a directory"):
        DemoDataset().save(tmp_path)


# ----------------------------------------------------------------------------------------
# Minari (optional extra, not installed here)
def test_minari_missing_gives_install_hint(monkeypatch):
    from sa_gym.data import from_minari, to_minari

    monkeypatch.setitem(sys.modules, "minari", None)  # makes `import minari` fail
    ds = DemoDataset([_synthetic()])
    with pytest.raises(ImportError, match=r'pip install "sa_gym\[minari\]"'):
        to_minari(ds, "sa_gym/test-v0")
    with pytest.raises(ImportError, match=r'pip install "sa_gym\[minari\]"'):
        from_minari("sa_gym/test-v0")
    with pytest.raises(ValueError, match="is not a Minari dataset id"):
        to_minari(ds, "no version")


def test_minari_conversion_round_trip_without_minari():
    """The pure conversion to Minari buffers and back (what to_minari / from_minari wrap)."""
    eps = list(_recorded(steps=6)) + [_synthetic()]
    vocab = _Vocabulary()
    converted = [episode_to_minari_buffer(ep, i, vocab) for i, ep in enumerate(eps)]
    for ep, (data, meta) in zip(eps, converted):
        n = ep.n_steps
        assert data["actions"].shape[0] == n and all(
            np.shape(v)[0] == n + 1 for v in (data["observations"].values() if isinstance(
                data["observations"], dict) else [data["observations"]]))
        for v in data["infos"]["sa_gym_step"].values():  # Minari: infos have N+1 rows
            assert len(v) == n + 1 and v.dtype.kind not in "US"
        back = episode_from_minari_data(data, meta, vocab.words)
        assert back == ep, back.differences(ep)


def _fake_minari_dataset(ds):
    """A stand-in for a MinariDataset holding what to_minari would store (minari is optional)."""
    from types import SimpleNamespace

    from sa_gym.data.minari_io import MINARI_METADATA_KEY

    vocab = _Vocabulary()
    converted = [episode_to_minari_buffer(ep, i, vocab) for i, ep in enumerate(ds)]
    header = {"schema_version": dataset_mod.SCHEMA_VERSION, "metadata": ds.metadata, "vocabulary": vocab.words,
              "episodes": [meta for _, meta in converted]}
    episodes = [SimpleNamespace(**data) for data, _ in converted]
    fake = SimpleNamespace(storage=SimpleNamespace(metadata={MINARI_METADATA_KEY: json.dumps(header)}),
                           iterate_episodes=lambda: iter(episodes), spec=SimpleNamespace(dataset_id="sa_gym/t-v0"))
    return fake, header


def test_damaged_minari_metadata_is_a_value_error_naming_the_dataset(monkeypatch):
    from sa_gym.data import from_minari
    from sa_gym.data.minari_io import MINARI_METADATA_KEY

    monkeypatch.setitem(sys.modules, "minari", object())  # from_minari only needs `import minari` to work
    ds = DemoDataset([_synthetic()], {"source": "test"})
    fake, header = _fake_minari_dataset(ds)
    assert from_minari(fake) == ds
    ep = header["episodes"][0]
    for what, entry, match in [
        ("not JSON", "{", "JSONDecodeError"),
        ("not an object", "[1]", "a JSON list, not an object"),
        ("schema version as text", {**header, "schema_version": "1"}, "schema_version='1' is not an integer"),
        ("no episodes", {k: v for k, v in header.items() if k != "episodes"}, "KeyError: 'episodes'"),
        ("too few episode entries", {**header, "episodes": []}, "episode id 0 has no entry"),
        ("vocabulary not a list", {**header, "vocabulary": 3}, "must be lists"),
        ("episode entry missing keys", {**header, "episodes": [{"seed": 1}]}, "KeyError"),
        ("object dtype", {**header, "episodes": [{**ep, "dtypes": {**ep["dtypes"], "infos": ["|O"] * 4}}]},
         "cannot store an array of Python objects"),
    ]:
        fake.storage.metadata[MINARI_METADATA_KEY] = entry if isinstance(entry, str) else json.dumps(entry)
        with pytest.raises(ValueError, match=f"Minari dataset 'sa_gym/t-v0' has a damaged sa_gym metadata .*{match}"):
            from_minari(fake)
    fake.storage.metadata[MINARI_METADATA_KEY] = json.dumps({**header, "schema_version": 99})
    with pytest.raises(ValueError, match="exported with sa_gym schema version 99 > 1; upgrade sa_gym"):
        from_minari(fake)


def test_from_minari_refuses_what_is_neither_an_id_nor_a_dataset(monkeypatch):
    from sa_gym.data import from_minari

    monkeypatch.setitem(sys.modules, "minari", object())
    with pytest.raises(TypeError, match=r"from_minari\(dataset_id=5\) takes a Minari dataset id"):
        from_minari(5)
