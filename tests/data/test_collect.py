"""collect_demonstrations / collect_paper_dataset (with a tiny scripted operator)."""

import numpy as np
import pytest

from sa_gym.data import DemoDataset, collect_demonstrations, collect_paper_dataset, format_summary
from sa_gym.data.collect import PAPER_COLLECTION, episode_seeds
from sa_gym.wrappers import CommandLatency


class _Toward:
    """Heads for the ground-truth target point with seeded noise."""

    def __init__(self, env, profile, seed):
        self.profile, self.rng = profile, None

    def reset(self, seed):
        self.rng = np.random.default_rng(seed)

    def act(self, obs, info):
        p = np.asarray(info["intent"]["target_point"])
        d = p / max(np.linalg.norm(p), 1e-9)
        return np.clip(np.array([d[0], d[1], 0.0]) + self.rng.normal(0, 0.1, 3), -1, 1)


def _factory(env, profile="expert", seed=None):
    return _Toward(env, profile, seed)


def _collect(**kw):
    args = dict(tasks=("DC", "OB"), episodes_per_task=2, profile="expert", seed=0, progress=False,
                operator_factory=_factory, max_episode_steps=25)
    args.update(kw)
    return collect_demonstrations(args.pop("env", "office"), **args)


def test_collects_the_requested_episodes_with_provenance():
    ds = _collect()
    assert isinstance(ds, DemoDataset) and len(ds) == 4
    assert [ep.task for ep in ds] == ["DC", "DC", "OB", "OB"]
    assert all(ep.scenario == "office" and ep.operator_profile == "expert" for ep in ds)
    assert all(ep.env_id == "sa_gym/IndoorTeleop-v0" for ep in ds)
    assert [ep.seed for ep in ds] == [episode_seeds(0, t, k)[0] for t in ("DC", "OB") for k in range(2)]
    assert [ep.metadata["operator_seed"] for ep in ds] == [episode_seeds(0, t, k)[1]
                                                          for t in ("DC", "OB") for k in range(2)]
    assert len({ep.seed for ep in ds}) == 4
    assert ds.metadata["collection"]["tasks"] == ["DC", "OB"]
    rows = ds.summary()
    assert [(r["task"], r["episodes"]) for r in rows] == [("DC", 2), ("OB", 2)]
    assert sum(r["way_points"] for r in rows) == ds.total_steps
    assert sum(r["successes"] for r in rows) == sum(ep.success for ep in ds)
    assert "DC" in format_summary(rows)


def test_same_seed_same_file_bytes(tmp_path):
    a = _collect(seed=5).save(tmp_path / "a.npz").read_bytes()
    b = _collect(seed=5).save(tmp_path / "b.npz").read_bytes()
    c = _collect(seed=6).save(tmp_path / "c.npz").read_bytes()
    assert a == b
    assert a != c


def test_an_episode_does_not_depend_on_the_other_tasks():
    both = _collect(tasks=("DC", "OB"))
    only = _collect(tasks=("OB",))
    assert list(only) == list(both)[2:]
    assert episode_seeds(0, "DC", 0) != episode_seeds(0, "OB", 0) != episode_seeds(1, "DC", 0)


def test_wrappers_and_registered_env_ids():
    ds = _collect(env="sa_gym/ObjectBypass-v0", tasks=None, episodes_per_task=1,
                  wrappers=[lambda e: CommandLatency(e, delay=2)])
    (ep,) = ds
    assert ep.env_id == "sa_gym/ObjectBypass-v0" and ep.task == "OB"
    np.testing.assert_array_equal(ep.executed[2:], ep.actions[:-2].astype(np.float32))


def test_paper_collection_layout():
    ds = collect_paper_dataset(seed=0, episodes_per_task=1, progress=False, operator_factory=_factory,
                               max_episode_steps=10)
    assert [(ep.scenario, ep.task) for ep in ds] == [(s, t) for s, ts in PAPER_COLLECTION.items() for t in ts]
    assert PAPER_COLLECTION == {"office": ("DC", "OI", "WF", "OB"), "cluttered": ("WI", "RD", "GC")}
    office = collect_demonstrations("office", ("DC", "OI", "WF", "OB"), 1, "expert", 0, False, _factory,
                                    max_episode_steps=10)
    assert list(ds.split_by_scenario()["office"]) == list(office)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"episodes_per_task": 0}, "episodes_per_task=0 must be a positive integer"),
        ({"seed": -1}, "seed=-1 must be a non-negative integer"),
        ({"tasks": ("RD",)}, r"tasks \['RD'\] are not available in scenario 'office'"),
        ({"tasks": ()}, r"tasks=\(\) is empty"),
        ({"env": "sa_gym/Nope-v0"}, "env id 'sa_gym/Nope-v0' is not registered"),
        ({"max_episode_steps": 0}, "max_episode_steps=0 must be a positive integer"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        _collect(**kwargs)


@pytest.mark.slow
def test_collect_with_the_default_expert_operators():
    pytest.importorskip("sa_gym.operators")
    from sa_gym import operators

    if not hasattr(operators, "make_operator"):
        pytest.skip("sa_gym.operators.make_operator is not available yet")
    ds = collect_paper_dataset(seed=0, episodes_per_task=2, progress=False)
    rows = ds.summary()
    print("\n" + format_summary(rows))
    assert len(ds) == 14 and all(r["episodes"] == 2 for r in rows)
