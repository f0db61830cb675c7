"""`VectorSubgoalHint` on the native excavator vector env: env ``i`` gets exactly the hints,
observations and infos of ``SubgoalHintWrapper(gym.make(id))`` seeded the same way, through
autoresets, for both trackers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import sa_gym  # noqa: F401
from sa_gym.training.envs import default_task_structure
from sa_gym.wrappers.hint import SubgoalHintWrapper
from sa_gym.wrappers.vector_hint import HINT_INFO_KEYS, VectorSubgoalHint

ID = "sa_gym/ExcavatorTruckLoading-v0"


def _same(a, b, path):
    if isinstance(b, dict):
        assert a.keys() == b.keys(), f"{path}: {sorted(a)} != {sorted(b)}"
        for k in b:
            _same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(b, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{path}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        ok = all(x == y for x, y in zip(a.tolist(), b.tolist())) if b.dtype == object else np.array_equal(a, b)
        assert ok, f"{path}: {a} != {b}"
    else:
        assert type(a) is type(b) and a == b, f"{path}: {a!r} != {b!r}"


@pytest.mark.parametrize("kwargs", [{}, {"track": "cluster", "window": 5}])
def test_every_env_gets_the_single_wrappers_hints(kwargs):
    structure = default_task_structure()
    native = VectorSubgoalHint(gym.make_vec(ID, 3, max_episode_steps=40, num_threads=2), structure, **kwargs)
    ref = SyncVectorEnv([lambda: SubgoalHintWrapper(gym.make(ID, max_episode_steps=40), structure, **kwargs)
                         for _ in range(3)], autoreset_mode=AutoresetMode.NEXT_STEP)
    for x, y, name in zip(native.reset(seed=2), ref.reset(seed=2), ("obs", "info")):
        _same(x, y, f"reset {name}")
    assert native.observation_space == ref.observation_space
    rng = np.random.default_rng(2)
    for t in range(130):
        a = rng.uniform(-1.0, 1.0, (3, 4))
        for x, y, name in zip(native.step(a), ref.step(a), ("obs", "reward", "terminated", "truncated", "info")):
            _same(x, y, f"step {t} {name}")
    assert all(f"_{k}" in native.step(a)[4] for k in HINT_INFO_KEYS)
    native.close()
    ref.close()


def test_masked_reset_resets_only_the_chosen_trackers():
    native = VectorSubgoalHint(gym.make_vec(ID, 2, num_threads=1), default_task_structure(), track="cluster")
    native.reset(seed=0)
    for _ in range(20):
        native.step(np.full((2, 4), 0.5))
    before = [t._cluster for t in native.trackers]
    _, info = native.reset(options={"reset_mask": np.array([True, False])})
    assert info["_hint_cluster"].tolist() == [True, False]
    assert native.trackers[1]._cluster == before[1]
    native.close()


def test_needs_next_step_autoreset():
    same_step = gym.make_vec(ID, 2, vectorization_mode="sync",
                             vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    with pytest.raises(ValueError, match="next-step autoreset"):
        VectorSubgoalHint(same_step, default_task_structure())
    same_step.close()
