"""`VectorAssistance` on the native indoor vector env: env ``i`` is blended, observed and
reported as ``AssistanceWrapper(gym.make(id))`` seeded the same way, through autoresets.

The recognition of all envs is one ``predict_proba`` call over the stacked candidates, whose
matrix products depend on the number of rows: its probabilities differ from a single env's
call by ~1e-13. So choices (component, cluster, flags, counters) are compared exactly and
floats with a tolerance far above that (1e-9; float32 observations 1e-6) and far below any
meaningful change.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import sa_gym  # noqa: F401
from sa_gym.assist import TaskRecognizer
from sa_gym.wrappers.assistance import AssistanceWrapper
from sa_gym.wrappers.vector_assistance import VectorAssistance

ID = "sa_gym/IndoorTeleop-v0"


@pytest.fixture(scope="module")
def recognizer():
    """Three well separated clusters of task features (fitted in about a second), with a
    novelty alarm (entropy score) chosen on held-out features."""
    rng = np.random.default_rng(0)
    labels = np.repeat([0, 1, 2], 100)
    X = rng.normal(size=(300, 6)) + 1.5 * labels[:, None]
    rec = TaskRecognizer(random_state=0).fit(X, cluster_labels=labels)
    return rec.fit_novelty(rng.normal(size=(100, 6)) + 1.5 * rng.integers(0, 3, 100)[:, None], score="entropy")


def _close(a, b, path):
    if isinstance(b, dict):
        assert a.keys() == b.keys(), f"{path}: {sorted(a)} != {sorted(b)}"
        for k in b:
            _close(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(b, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{path}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        if b.dtype.kind == "f":
            atol = 1e-6 if b.dtype == np.float32 else 1e-9
            assert np.allclose(a, b, rtol=0.0, atol=atol), f"{path}: max diff {np.abs(a - b).max()}"
        elif b.dtype == object:
            assert all(x == y for x, y in zip(a.tolist(), b.tolist())), f"{path}: {a} != {b}"
        else:
            assert np.array_equal(a, b), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.mark.parametrize("kwargs", [{}, {"recognize_every": 3, "max_candidates": 8, "safety": True},
                                    {"novelty": True, "novelty_obs": True}])
def test_every_env_is_assisted_as_by_the_single_wrapper(recognizer, kwargs):
    n = 3
    native = VectorAssistance(gym.make_vec(ID, n, max_episode_steps=35, num_threads=2), recognizer, **kwargs)
    ref = SyncVectorEnv([lambda: AssistanceWrapper(gym.make(ID, max_episode_steps=35), recognizer, **kwargs)
                         for _ in range(n)], autoreset_mode=AutoresetMode.NEXT_STEP)
    for x, y, name in zip(native.reset(seed=1), ref.reset(seed=1), ("obs", "info")):
        _close(x, y, f"reset {name}")
    assert native.observation_space == ref.observation_space
    rng = np.random.default_rng(1)
    stepped = 0
    for t in range(100):
        a = rng.uniform(-1.0, 1.0, (n, 3))
        out, rout = native.step(a), ref.step(a)
        for x, y, name in zip(out, rout, ("obs", "reward", "terminated", "truncated", "info")):
            _close(x, y, f"step {t} {name}")
        stepped += int("component_index" in out[4])
    assert stepped >= 90
    native.close()
    ref.close()


def test_one_recognition_call_for_all_envs(recognizer, monkeypatch):
    native = VectorAssistance(gym.make_vec(ID, 4, num_threads=1), recognizer)
    native.reset(seed=0)
    calls = []
    original = type(recognizer).recognize_batch
    monkeypatch.setattr(type(recognizer), "recognize_batch",
                        lambda self, p, u: calls.append(np.shape(p)) or original(self, p, u))
    native.step(np.zeros((4, 3)))
    assert calls == [(4, len(native.trackers[0]._points), 2)]
    native.close()


def test_needs_next_step_autoreset(recognizer):
    same_step = gym.make_vec(ID, 2, vectorization_mode="sync",
                             vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    with pytest.raises(ValueError, match="next-step autoreset"):
        VectorAssistance(same_step, recognizer)
    same_step.close()


@pytest.mark.parametrize("every,max_candidates", [(1, None), (3, 4)])
def test_recognition_floor_makes_the_wrappers_recognition_calls(recognizer, monkeypatch, every, max_candidates):
    """The benchmark's ceiling for the batched assistance (sa_gym.bench.vector) recognises what
    the wrapper does: all envs' candidates in one call (all in their order, or the nearest
    ``max_candidates``, nearest first), every ``every`` steps."""
    from sa_gym.bench.vector import _RecognitionFloor

    calls = []
    original = type(recognizer).recognize_batch

    def spy(self, points, u):
        calls.append((np.array(points), floor._info))
        return original(self, points, u)

    floor = _RecognitionFloor(gym.make_vec(ID, 4, num_threads=1), recognizer, every, max_candidates)
    monkeypatch.setattr(type(recognizer), "recognize_batch", spy)
    start = floor.k
    steps, _ = floor.run(0.0)  # one chunk of 5 steps
    assert steps == 4 * 5 and floor.k == start + 5
    assert len(calls) == sum(1 for k in range(start, floor.k) if k % every == 0) >= 1
    for points, info in calls:
        cand = info["candidates"]
        for j in range(4):  # the wrapper's choice (AssistanceWrapper / recognize_many), env by env
            order = sorted(range(len(cand["distances"][j])), key=lambda m: cand["distances"][j][m])
            keep = list(range(len(order))) if max_candidates is None else order[:max_candidates]
            assert np.array_equal(points[j], cand["points"][j][keep])
    floor.close()
