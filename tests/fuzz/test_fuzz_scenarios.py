"""Property-based fuzzing of indoor scenario JSON documents.

Documents are the bundled scenarios with one mutation each. A mutation the oracle calls bad (a
NaN/inf/bool/string/null where a number belongs, an unknown or missing field, a wrong-length
point, an empty or duplicate id, a dangling reference, a negative size, damaged bytes) must be
refused by ``load_scenario`` with a ``ValueError``/``TypeError`` naming the field (or the file);
any other mutation may be refused the same way or accepted, and an accepted scenario holds only
finite numbers and builds an env that runs finitely or refuses clearly.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sa_gym.envs.indoor.env import IndoorTeleopEnv
from sa_gym.envs.indoor.scenario import MAX_COORDINATE, Scenario, bundled_scenarios, load_scenario
from sa_gym.paths import asset_path

DEEP = settings.get_profile("sa_gym-fuzz-deep")
BASES = {n: json.loads(asset_path("indoor", "scenarios", f"{n}.json").read_text()) for n in bundled_scenarios()}
#: fields whose value is text or a reference, not a number
TEXT_FIELDS = {"name", "description", "id", "wall", "shape", "objects"}
REQUIRED = {None: ["name", "bounds"], "walls": ["id", "start", "end"], "doorways": ["id", "wall", "offset"],
            "objects": ["id", "shape", "pos"], "docking_tables": ["id", "pos"], "gaps": ["id", "objects"]}
POSITIVE_FIELDS = {"thickness", "width", "radius", "height", "size"}
#: fields holding map coordinates (documented: within +-MAX_COORDINATE metres)
COORDINATE_FIELDS = {"bounds", "start", "end", "pos"}


def deep(test):
    return pytest.mark.slow(settings(DEEP)(test))


def numeric_paths(doc, path=()):
    """Every path to a number of the document (inside lists too), with its innermost key."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += numeric_paths(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += numeric_paths(v, (*path, i))
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        out.append(path)
    return out


def innermost_key(path) -> str:
    return next(str(p) for p in reversed(path) if isinstance(p, str))


def get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def put(doc, path, value):
    get(doc, path[:-1])[path[-1]] = value


def items(doc):
    """(kind, index) of every item of the document's lists."""
    return [(kind, i) for kind in REQUIRED if kind for i in range(len(doc.get(kind, [])))]


NOT_A_NUMBER = st.sampled_from([math.nan, math.inf, -math.inf, True, False, "1.5", "x", None, [], {}, [1.0]])
JSON_WILD = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**6, 10**6)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=2),
    max_leaves=4,
)


@st.composite
def mutated_documents(draw):
    """(document or raw bytes, verdict, names an error must mention)."""
    base_name = draw(st.sampled_from(sorted(BASES)))
    doc = copy.deepcopy(BASES[base_name])
    kind = draw(st.sampled_from(
        ["unchanged", "not_a_number", "not_a_number", "unknown_field", "missing", "container",
         "length", "id", "reference", "negative", "far", "perturb", "wild", "wild", "bytes", "top"]))
    if kind == "unchanged":
        return doc, "accept", ()
    if kind == "not_a_number":
        path = draw(st.sampled_from(numeric_paths(doc)))
        put(doc, path, draw(NOT_A_NUMBER))
        return doc, "bad", (innermost_key(path),)
    if kind == "unknown_field":
        key = draw(st.sampled_from(["colour", "Walls", "pose", "x"]))
        where = draw(st.sampled_from([None, *items(doc)]))
        (doc if where is None else doc[where[0]][where[1]])[key] = 1.0
        return doc, "bad", (key,)
    if kind == "missing":
        where = draw(st.sampled_from([None, *items(doc)]))
        key = draw(st.sampled_from(REQUIRED[where[0] if where else None]))
        del (doc if where is None else doc[where[0]][where[1]])[key]
        return doc, "bad", (key,)
    if kind == "container":
        key = draw(st.sampled_from([k for k in doc if k in REQUIRED or k == "bounds"]))
        if key in REQUIRED and doc[key] and draw(st.booleans()):
            doc[key][0] = draw(st.sampled_from([1.0, "wall", None, [1.0, 2.0]]))
        else:
            doc[key] = draw(st.sampled_from([1.0, "x", {"a": 1}, None]))
        return doc, "bad", (key,)
    if kind == "length":
        paths = [p[:-1] for p in numeric_paths(doc) if isinstance(p[-1], int)]
        path = draw(st.sampled_from(sorted(set(paths), key=str)))
        value = get(doc, path)
        put(doc, path, value[:-1] if draw(st.booleans()) else [*value, value[-1]])
        return doc, "bad", (innermost_key(path),)
    if kind == "id":
        kind_, i = draw(st.sampled_from(items(doc)))
        others = [it["id"] for k, j in items(doc) for it in [doc[k][j]] if (k, j) != (kind_, i)]
        doc[kind_][i]["id"] = draw(st.sampled_from(["", "a/b", 5, None, True, *others[:3]]))
        return doc, "bad", ("id",)
    if kind == "reference":
        refs = [(k, i) for k, i in items(doc) if k in ("doorways", "gaps")]
        if not refs:
            return doc, "accept", ()
        k, i = draw(st.sampled_from(refs))
        if k == "doorways":
            doc[k][i]["wall"] = draw(st.sampled_from(["nowhere", "", 3]))
            return doc, "bad", ("wall",)
        doc[k][i]["objects"] = draw(st.sampled_from([["nowhere", doc[k][i]["objects"][1]], ["x"], "ab", 5]))
        return doc, "bad", ("objects",)
    if kind == "negative":
        paths = [p for p in numeric_paths(doc) if innermost_key(p) in POSITIVE_FIELDS]
        if not paths:
            return doc, "accept", ()
        path = draw(st.sampled_from(paths))
        put(doc, path, draw(st.sampled_from([0.0, -0.5, -1e300, 0])))
        return doc, "bad", (innermost_key(path),)
    if kind == "far":
        path = draw(st.sampled_from([p for p in numeric_paths(doc) if innermost_key(p) in COORDINATE_FIELDS]))
        put(doc, path, draw(st.sampled_from([1.5, 1e3, 1e17])) * MAX_COORDINATE * draw(st.sampled_from([1, -1])))
        return doc, "bad", (innermost_key(path),)
    if kind == "perturb":
        path = draw(st.sampled_from(numeric_paths(doc)))
        put(doc, path, draw(st.floats(-20.0, 20.0)))
        return doc, "other", (innermost_key(path),)
    if kind == "wild":
        path = draw(st.sampled_from(numeric_paths(doc) + [("name",), ("description",)]))
        put(doc, path, draw(JSON_WILD))
        return doc, "other", (innermost_key(path),)
    if kind == "bytes":
        text = json.dumps(doc).encode()
        cut = draw(st.sampled_from(["truncate", "latin1", "garbage", "empty"]))
        if cut == "truncate":
            return text[: draw(st.integers(0, len(text) - 1))], "bad", ("json", "scenario")
        if cut == "latin1":
            return text.replace(b'"office"', b'"offi\xe7e"').replace(b'"cluttered"', b'"clutt\xe9red"'), "bad", (
                "utf", "scenario")
        if cut == "garbage":
            return b"\x00\xff" + text, "bad", ("json", "utf", "scenario")
        return b"", "bad", ("json", "scenario")
    return draw(st.sampled_from([[], "office", 5, None, [doc]])), "bad", ("object", "scenario")


def _finite_numbers(value, path="scenario"):
    """Non-finite numbers and bools standing for numbers in an accepted scenario's dict."""
    bad = []
    if isinstance(value, dict):
        for k, v in value.items():
            if k not in TEXT_FIELDS:
                bad += _finite_numbers(v, f"{path}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            bad += _finite_numbers(v, f"{path}[{i}]")
    elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        bad.append(f"{path}={value!r}")
    return bad


def load_document(doc) -> tuple[Path, Scenario | BaseException]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzzed.json"
        path.write_bytes(doc if isinstance(doc, bytes) else json.dumps(doc).encode())
        try:
            return path, load_scenario(path)
        except Exception as exc:  # noqa: BLE001 - the property is about which exception
            return path, exc


def _load_property(case, helpers):
    doc, verdict, names = case
    with helpers.memory_cap():
        path, result = load_document(doc)
    if isinstance(result, BaseException):
        assert verdict != "accept", f"a valid document raised {type(result).__name__}: {result}"
        # a bad mutation must be named; for the others any clear scenario error will do
        helpers.assert_clear_error(result, *names, str(path), *(() if verdict == "bad" else ("scenario",)))
        return None
    assert verdict != "bad", f"a bad document (must mention {names}) was accepted silently"
    bad = _finite_numbers(result.to_dict())
    assert not bad, f"accepted scenario holds non-numbers or non-finite numbers: {bad}"
    return result


@given(case=mutated_documents())
@settings(max_examples=60)
def test_scenario_documents(case, fuzz_helpers):
    _load_property(case, fuzz_helpers)


@deep
@given(case=mutated_documents())
def test_scenario_documents_deep(case, fuzz_helpers):
    _load_property(case, fuzz_helpers)


@st.composite
def runnable_documents(draw):
    """Documents a careless edit could produce and the loader may accept."""
    doc, verdict, names = draw(mutated_documents().filter(lambda c: c[1] != "bad"))
    return doc, verdict, names, draw(st.integers(0, 2**16))


def _env_property(case, helpers):
    doc, verdict, names, seed = case
    sc = _load_property((doc, verdict, names), helpers)
    if sc is None:
        return
    try:
        with helpers.memory_cap():  # a huge map must not allocate without bound
            env = IndoorTeleopEnv(scenario=sc)
            obs, info = env.reset(seed=seed)
    except Exception as exc:  # noqa: BLE001
        assert verdict != "accept", f"a bundled scenario raised {type(exc).__name__}: {exc}"
        helpers.assert_clear_error(exc, "scenario", *names)
        return
    bad = helpers.nonfinite_paths({"obs": obs, "info": info})
    assert not bad and env.observation_space.contains(obs), f"reset gave non-finite/out-of-space values {bad}"
    rng = np.random.default_rng(seed)
    for _ in range(3):
        with helpers.memory_cap():
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
        bad = helpers.nonfinite_paths({"obs": obs, "reward": reward, "info": info})
        assert not bad and env.observation_space.contains(obs), f"step gave non-finite/out-of-space values {bad}"
        if terminated or truncated:
            break
    env.close()


@given(case=runnable_documents())
@settings(max_examples=10)
def test_scenario_envs(case, fuzz_helpers):
    _env_property(case, fuzz_helpers)


@deep
@given(case=runnable_documents())
def test_scenario_envs_deep(case, fuzz_helpers):
    _env_property(case, fuzz_helpers)


# ---------------------------------------------------------------------------------------
# random_scenario arguments
def _whole(v, low: int) -> bool:
    """The integer rule of ``sa_gym.envs._params.integer``: ints and integral floats (``2.0``)."""
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, np.integer)):
        return v >= low
    return isinstance(v, float) and math.isfinite(v) and v.is_integer() and v >= low


BAD_COMMON = st.sampled_from([math.nan, math.inf, -math.inf, "3", None, True, False, 1 + 0j, [1.0]])


@st.composite
def random_scenario_args(draw):
    """One argument of ``random_scenario`` set to a drawn value, with the oracle's verdict."""
    name = draw(st.sampled_from(["seed", "size", "n_objects", "docking_table", "gap", "max_tries"]))
    if name == "seed":
        v = draw(st.one_of(st.none(), st.integers(0, 2**32), st.integers(0, 99).map(np.int64),
                           st.integers(-5, -1), st.floats(0.5, 9.5), BAD_COMMON))
        good = v is None or _whole(v, 0)
        return {name: v}, "accept" if good else "bad"
    if name == "size":
        v = draw(st.one_of(st.tuples(st.floats(6.0, 30.0), st.floats(5.0, 30.0)),
                           st.tuples(st.floats(-10, 5.9), st.floats(-10, 4.9)),
                           st.tuples(BAD_COMMON, st.just(8.0)), st.tuples(st.just(10.0), BAD_COMMON),
                           st.sampled_from([(10.0,), (10.0, 8.0, 1.0), 10.0, "10x8"])))
        good = (isinstance(v, tuple) and len(v) == 2 and all(isinstance(x, float) and math.isfinite(x) for x in v)
                and v[0] >= 6.0 and v[1] >= 5.0)
        return {name: v}, "accept" if good else "bad"
    if name == "n_objects":
        v = draw(st.one_of(st.integers(0, 5), st.integers(-5, -1), st.floats(0.5, 4.5), BAD_COMMON))
        good = _whole(v, 0)
        return {name: v}, "accept" if good else "bad"
    if name in ("docking_table", "gap"):
        v = draw(st.one_of(st.booleans(), st.sampled_from([np.True_, "no", "False", 2, None, 1.0])))
        return {name: v}, "accept" if isinstance(v, (bool, np.bool_)) else "bad"
    v = draw(st.one_of(st.integers(1, 100), st.integers(-5, 0), st.floats(0.5, 9.5), BAD_COMMON))
    good = _whole(v, 1)
    return {name: v}, "accept" if good else "bad"


def _random_scenario_property(case, seed, helpers):
    from sa_gym.envs.indoor.scenario import random_scenario

    kwargs, verdict = case
    kwargs = {"seed": seed, **kwargs}
    try:
        with helpers.memory_cap():
            sc = random_scenario(**kwargs)
    except Exception as exc:  # noqa: BLE001
        assert verdict != "accept", f"random_scenario({kwargs}) raised {type(exc).__name__}: {exc}"
        helpers.assert_clear_error(exc, *[k for k in kwargs if k != "seed" or "seed" in case[0]])
        return
    assert verdict != "bad", f"random_scenario({kwargs}) accepted a bad argument silently"
    assert not _finite_numbers(sc.to_dict())
    if "seed" in case[0] and kwargs["seed"] is not None:  # one seed, one scenario
        assert random_scenario(**kwargs) == sc


@given(case=random_scenario_args(), seed=st.integers(0, 2**16))
@settings(max_examples=15)
def test_random_scenario_arguments(case, seed, fuzz_helpers):
    _random_scenario_property(case, seed, fuzz_helpers)


@deep
@given(case=random_scenario_args(), seed=st.integers(0, 2**16))
def test_random_scenario_arguments_deep(case, seed, fuzz_helpers):
    _random_scenario_property(case, seed, fuzz_helpers)


def _random_env_property(seed, task_seed, helpers):
    from sa_gym.envs.indoor.scenario import random_scenario

    sc = random_scenario(seed=seed)
    try:
        with helpers.memory_cap():
            env = IndoorTeleopEnv(scenario=sc)
    except Exception as exc:  # noqa: BLE001
        helpers.assert_clear_error(exc, "scenario", "task")
        return
    rng = np.random.default_rng(task_seed)
    for task in env.available_tasks:  # every task the env offers must start and run
        obs, info = env.reset(seed=task_seed, options={"task": task})
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
            bad = helpers.nonfinite_paths({"obs": obs, "reward": reward, "info": info})
            assert not bad and env.observation_space.contains(obs), f"{task}: non-finite/out-of-space {bad}"
            if terminated or truncated:
                break
    env.close()


@given(seed=st.integers(0, 2**32 - 1), task_seed=st.integers(0, 2**16))
@settings(max_examples=4)
def test_random_scenario_envs(seed, task_seed, fuzz_helpers):
    """Any seeded random scenario gives an env whose every available task resets and steps."""
    _random_env_property(seed, task_seed, fuzz_helpers)


@deep
@given(seed=st.integers(0, 2**32 - 1), task_seed=st.integers(0, 2**16))
def test_random_scenario_envs_deep(seed, task_seed, fuzz_helpers):
    _random_env_property(seed, task_seed, fuzz_helpers)
