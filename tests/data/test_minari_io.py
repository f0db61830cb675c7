"""Minari export -> minari.load_dataset -> iterate_episodes -> from_minari gives the data back.

Runs only when the ``minari`` extra is installed (``pip install -e ".[minari]"``, which brings
``minari[hdf5]``); skipped otherwise. Datasets are written under a temporary
``MINARI_DATASETS_PATH``, never into ``~/.minari``.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sa_gym  # noqa: F401
from sa_gym.data import DemoDataset, Episode, from_minari, to_minari
from sa_gym.wrappers import CommandLatency, DemonstrationRecorder

_MISSING = ""
try:
    import minari
    import h5py  # noqa: F401  (minari's HDF5 storage, which to_minari writes)
except ModuleNotFoundError as exc:
    minari = None
    _MISSING = f"{exc.name} is not installed: pip install -e \".[minari]\""

# Minari's advice to set author / eval_env / env_spec is not what these tests check.
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning:minari")
needs_minari = pytest.mark.skipif(minari is None, reason=_MISSING)
PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"


def test_minari_extra_brings_the_hdf5_storage():
    """`pip install ".[minari]"` must install what to_minari writes with (h5py)."""
    extras = tomllib.loads(PYPROJECT.read_text())["project"]["optional-dependencies"]
    assert any(re.fullmatch(r"minari\[[^]]*\bhdf5\b[^]]*\]\s*>=\s*0\.5.*", req) for req in extras["minari"]), extras


@pytest.fixture(autouse=True)
def _minari_root(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))


def _recorded(env_id, steps, seed=0, episodes=2):
    rec = DemonstrationRecorder(CommandLatency(gym.make(env_id, max_episode_steps=steps), delay=1),
                                operator_profile="random")
    rng = np.random.default_rng(seed)
    for k in range(episodes):
        rec.reset(seed=seed + k)
        while True:
            *_, te, tr, _ = rec.step(rng.uniform(-1, 1, rec.action_space.shape))
            if te or tr:
                break
    return rec.dataset({"collection": {"seed": seed, "env_id": env_id}})


def _synthetic():
    """Box observations, NaN rewards, strings, masks, ints, no env id (spaces inferred)."""
    n = 4
    return Episode(
        observations=np.arange((n + 1) * 2, dtype=np.float32).reshape(n + 1, 2),
        actions=np.ones((n, 2)), executed=np.zeros((n, 2), np.float32),
        rewards=np.array([0.0, np.nan, 1.0, -2.0]),
        terminations=[0, 0, 0, 1], truncations=[0, 0, 0, 0],
        infos={"component": np.array(["a", "bb", "", "a"]), "entropy": np.array([0.1, np.nan, 0.3, 0.2]),
               "entropy#present": np.array([1, 0, 1, 1], bool), "cluster": np.arange(n)},
        seed=None, scenario=None, env_id=None, operator_profile="novice",
        options={"start_pose": [1, 2, 3.5]}, metadata={"k": [1, 2]},
    )


def _assert_minari_view_matches(dataset_id, ds):
    """What Minari itself reads back: one episode per recorded episode, same arrays."""
    loaded = minari.load_dataset(dataset_id)
    assert loaded.total_episodes == len(ds) and loaded.total_steps == ds.total_steps
    for e in sorted(loaded.iterate_episodes(), key=lambda e: int(e.id)):
        ep = ds[int(e.id)]
        np.testing.assert_array_equal(e.actions, ep.actions)
        np.testing.assert_array_equal(e.rewards, ep.rewards)
        np.testing.assert_array_equal(e.terminations, ep.terminations)
        np.testing.assert_array_equal(e.truncations, ep.truncations)
        if isinstance(ep.observations, dict):
            assert set(e.observations) == set(ep.observations)
            for k, v in ep.observations.items():
                np.testing.assert_array_equal(e.observations[k], v)
        else:
            np.testing.assert_array_equal(e.observations, ep.observations)
    return loaded


@needs_minari
@pytest.mark.parametrize(("env_id", "steps"), [("sa_gym/WallFollowing-v0", 12),
                                               ("sa_gym/ExcavatorTruckLoading-v0", 8)])
def test_recorded_dataset_round_trips_through_minari(env_id, steps):
    ds = _recorded(env_id, steps)
    dataset_id = "sa_gym/roundtrip-test-v0"
    to_minari(ds, dataset_id, author="sa_gym tests")
    loaded = _assert_minari_view_matches(dataset_id, ds)
    assert loaded.spec.env_spec is not None and loaded.spec.env_spec.id == env_id
    back = from_minari(dataset_id)
    assert back == ds, [ep.differences(o) for ep, o in zip(back, ds)]
    assert from_minari(loaded) == ds  # a MinariDataset works as well as its id


@needs_minari
def test_synthetic_dataset_without_env_round_trips_through_minari():
    ds = DemoDataset([_synthetic(), _synthetic()], {"note": "synthetic"})
    to_minari(ds, "sa_gym/synthetic-test-v0")
    _assert_minari_view_matches("sa_gym/synthetic-test-v0", ds)
    back = from_minari("sa_gym/synthetic-test-v0")
    assert back == ds
    assert back[0].infos["component"].tolist() == ["a", "bb", "", "a"] and np.isnan(back[0].rewards[1])


@needs_minari
def test_foreign_minari_dataset_imports_the_basic_fields():
    """A Minari dataset not written by to_minari: observations, actions, rewards and flags."""
    from minari.data_collector import EpisodeBuffer

    n = 3
    buf = EpisodeBuffer(id=0, seed=5, observations=np.arange(n + 1, dtype=np.float64).reshape(-1, 1),
                        actions=np.ones((n, 1)), rewards=np.array([1.0, 2.0, 3.0]),
                        terminations=np.array([False, False, True]), truncations=np.zeros(n, bool), infos={})
    box = gym.spaces.Box(-np.inf, np.inf, (1,), np.float64)
    minari.create_dataset_from_buffers("sa_gym/foreign-test-v0", [buf], observation_space=box, action_space=box)
    back = from_minari("sa_gym/foreign-test-v0")
    assert len(back) == 1 and back[0].n_steps == n
    np.testing.assert_array_equal(back[0].rewards, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(back[0].executed, back[0].actions)
    assert back[0].terminations.tolist() == [False, False, True]


@needs_minari
def test_existing_dataset_id_is_refused_and_left_intact():
    ds = DemoDataset([_synthetic()])
    to_minari(ds, "sa_gym/twice-test-v0")
    with pytest.raises(ValueError, match="already exists"):
        to_minari(DemoDataset([_synthetic(), _synthetic()]), "sa_gym/twice-test-v0")
    assert from_minari("sa_gym/twice-test-v0") == ds
