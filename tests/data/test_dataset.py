"""DemoDataset files: round trip, determinism, atomic writes, clear errors; Minari I/O."""

import os
import subprocess
import sys
import textwrap
import time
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
