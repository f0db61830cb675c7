"""LazyDict: computed on first use, and a plain dict to everything that uses it."""

from __future__ import annotations

import copy
import json
import pickle
import threading
import time

import gymnasium as gym
import numpy as np
import pytest

from sa_gym.envs._lazy import LazyDict

PLAIN = {"ids": ("a", "b"), "points": [1.0, 2.0], "n": 2}


class Counted:
    def __init__(self, fail_first: bool = False):
        self.calls, self.fail_first = 0, fail_first

    def __call__(self):
        self.calls += 1
        if self.fail_first and self.calls == 1:
            raise RuntimeError("not yet")
        return {"points": [1.0, 2.0], "n": 2}


def _lazy(fill=None):
    return LazyDict({"ids": ("a", "b")}, fill or Counted())


ACCESSES = {
    "getitem": lambda d: d["points"],
    "get": lambda d: d.get("n"),
    "contains": lambda d: "n" in d,
    "len": len,
    "iter": list,
    "reversed": lambda d: list(reversed(d)),
    "keys": lambda d: list(d.keys()),
    "values": lambda d: list(d.values()),
    "items": lambda d: list(d.items()),
    "repr": repr,
    "str": str,
    "dict": dict,
    "unpack": lambda d: {**d},
    "kwargs": lambda d: (lambda **kw: kw)(**d),
    "or": lambda d: d | {},
    "ror": lambda d: {} | d,
    "eq": lambda d: d == PLAIN,
    "eq_reflected": lambda d: PLAIN == d,
    "ne": lambda d: d != PLAIN,
    "copy": lambda d: d.copy(),
    "copy.copy": copy.copy,
    "deepcopy": copy.deepcopy,
    "pickle": lambda d: pickle.loads(pickle.dumps(d)),
    "json": lambda d: json.loads(json.dumps(d)),
    "json_indent": lambda d: json.loads(json.dumps(d, indent=2)),
    "nested_json": lambda d: json.loads(json.dumps({"c": d}))["c"],
}


@pytest.mark.parametrize("name", ACCESSES)
def test_every_access_sees_every_item_and_computes_them_once(name):
    fill = Counted()
    d = _lazy(fill)
    assert fill.calls == 0 and not d.resolved
    out = ACCESSES[name](d)
    assert fill.calls == 1 and d.resolved
    expected = {
        "getitem": [1.0, 2.0], "get": 2, "contains": True, "len": 3, "iter": ["ids", "points", "n"],
        "reversed": ["n", "points", "ids"], "keys": ["ids", "points", "n"],
        "values": [("a", "b"), [1.0, 2.0], 2], "items": list(PLAIN.items()), "repr": repr(PLAIN),
        "str": str(PLAIN), "eq": True, "eq_reflected": True, "ne": False,
    }
    if name in ("json", "json_indent", "nested_json"):
        assert out == {"ids": ["a", "b"], "points": [1.0, 2.0], "n": 2}
    elif name in expected:
        assert out == expected[name]
    else:  # a dict of its own: plain, equal, in the same key order
        assert type(out) is dict and out == PLAIN and list(out) == list(PLAIN)
    ACCESSES[name](d)
    assert fill.calls == 1


@pytest.mark.parametrize("change", [
    lambda d: d.__setitem__("x", 0), lambda d: d.update(x=0), lambda d: d.setdefault("x", 0),
    lambda d: d.__ior__({"x": 0}),
])
def test_changes_come_after_the_computed_items(change):
    d = _lazy()
    change(d)
    assert list(d.items()) == [*PLAIN.items(), ("x", 0)]


def test_removals_act_on_the_whole_dict():
    d = _lazy()
    assert d.pop("n") == 2 and list(d) == ["ids", "points"]
    del d["points"]
    assert d.popitem() == ("ids", ("a", "b")) and d == {}
    d = _lazy()
    d.clear()
    assert len(d) == 0 and d == {}


def test_two_lazy_dicts_compare_by_their_items():
    assert _lazy() == _lazy()
    other = LazyDict({"ids": ("a", "b")}, lambda: {"points": [1.0, 2.5], "n": 2})
    assert _lazy() != other and not (_lazy() == other)
    assert _lazy() == LazyDict(PLAIN)  # no fill: already resolved


def test_a_failing_fill_changes_nothing_and_is_tried_again():
    fill = Counted(fail_first=True)
    d = _lazy(fill)
    with pytest.raises(RuntimeError, match="not yet"):
        d["points"]
    assert not d.resolved and dict.__len__(d) == 1
    assert d["points"] == [1.0, 2.0] and fill.calls == 2 and d == PLAIN


def test_empty_items_with_a_fill_are_refused():
    with pytest.raises(ValueError, match="items is empty"):
        LazyDict({}, lambda: {"a": 1})
    assert LazyDict() == {}


def test_it_is_a_dict_and_unhashable():
    d = _lazy()
    assert isinstance(d, dict)
    with pytest.raises(TypeError):
        hash(d)


def test_gymnasium_merges_it_as_the_plain_dict():
    """SyncVectorEnv's info merge recurses into dicts: a lazy one gives the plain one's arrays."""
    from gymnasium.vector import SyncVectorEnv

    class Env(gym.Env):
        observation_space = action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

        def __init__(self, lazy):
            self.lazy = lazy

        def reset(self, *, seed=None, options=None):
            cand = LazyDict({"n": 1}, lambda: {"points": np.ones(2)}) if self.lazy else {"n": 1, "points": np.ones(2)}
            return np.zeros(1, np.float32), {"cand": cand}

        def step(self, action):
            return np.zeros(1, np.float32), 0.0, False, False, {}

    infos = [SyncVectorEnv([lambda lazy=lazy: Env(lazy)] * 2).reset(seed=0)[1] for lazy in (True, False)]
    assert infos[0].keys() == infos[1].keys() and infos[0]["cand"].keys() == infos[1]["cand"].keys()
    for key in ("n", "_n", "points", "_points"):
        np.testing.assert_array_equal(infos[0]["cand"][key], infos[1]["cand"][key])


def test_threads_reading_at_once_compute_it_once_and_see_every_item():
    calls = []

    def fill():
        calls.append(1)
        time.sleep(0.01)  # long enough for the other threads to arrive while it runs
        return {"points": [1.0, 2.0], "n": 2}

    for _ in range(5):
        d, seen = LazyDict({"ids": ("a", "b")}, fill), []
        start = threading.Barrier(4)

        def read(d=d, seen=seen, start=start):
            start.wait()
            seen.append((d["points"], len(d)))

        threads = [threading.Thread(target=read) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert seen == [([1.0, 2.0], 3)] * 4 and all(x[0] is seen[0][0] for x in seen)
    assert len(calls) == 5
