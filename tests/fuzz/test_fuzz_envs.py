"""Property-based fuzzing of every registered env: actions, reset options, constructor kwargs
and the parameter dataclasses.

The property, for every input: a clear ``ValueError``/``TypeError`` that names what was wrong,
or a documented clip — never another exception, never a NaN/inf in an observation, reward or
info, never a silent accept (a bad value taken without error and without a documented clip).
Each input is classified by an oracle written here, independently of the env's own checks:
``bad`` inputs must be refused, ``nominal`` ones must be accepted, the rest may go either way
but, when accepted, must give finite observations inside the observation space.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import sa_gym  # noqa: F401
from sa_gym.envs.indoor.geometry import clearance
from sa_gym.envs.indoor.scenario import ROBOT_RADIUS, bundled_scenarios
from sa_gym.envs.indoor.tasks import TASK_NAMES

ENV_IDS = tuple(i for i in gym.registry if i.startswith("sa_gym/"))
INDOOR_IDS = tuple(i for i in ENV_IDS if "Excavator" not in i)
DEEP = settings.get_profile("sa_gym-fuzz-deep")
NAN, INF = math.nan, math.inf

_ENVS: dict[str, gym.Env] = {}


def make_env(env_id: str) -> gym.Env:
    """One env per id for the whole session (construction is the costly part)."""
    if env_id not in _ENVS:
        _ENVS[env_id] = gym.make(env_id)
    return _ENVS[env_id]


def deep(test):
    """The ``@pytest.mark.slow`` variant of a property: the deep profile's many examples."""
    return pytest.mark.slow(settings(DEEP)(test))


# ---------------------------------------------------------------------------------------
# value strategies
EDGE_FLOATS = st.sampled_from([NAN, INF, -INF, 0.0, -0.0, -1.0, 1e300, -1e300, 5e-324, 3.4e38 * 10])
ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True), EDGE_FLOATS)


def _np32(x: float):
    with np.errstate(over="ignore"):
        return np.float32(x)


#: every kind of value a caller can pass by mistake
WILD = st.one_of(
    ANY_FLOAT,
    ANY_FLOAT.map(np.float64),
    ANY_FLOAT.map(_np32),
    st.integers(-10_000, 10_000),
    st.integers(-100, 100).map(np.int64),
    st.booleans(),
    st.sampled_from([np.True_, np.False_]),
    st.text(max_size=6),
    st.sampled_from(["0.5", "1", "nan", "", "True", "False"]),
    st.none(),
    st.lists(ANY_FLOAT, max_size=3),
    st.tuples(ANY_FLOAT, ANY_FLOAT),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
    st.sampled_from([1 + 1j, np.complex128(0.5 + 0j), b"abc", object()]),
)


# ---------------------------------------------------------------------------------------
# checks of an accepted result
def check_result(env, obs, reward=0.0, info=None, helpers=None) -> None:
    bad = helpers.nonfinite_paths({"obs": obs, "reward": reward, "info": info or {}})
    assert not bad, f"non-finite values at {bad}"
    assert env.observation_space.contains(obs), (
        f"observation outside the observation space: "
        f"{ {k: v for k, v in obs.items() if not env.observation_space[k].contains(v)} }")


# ---------------------------------------------------------------------------------------
# actions
ACTION_FLOATS = st.one_of(st.floats(-3.0, 3.0), ANY_FLOAT, st.floats(-1.0, 1.0))


@st.composite
def action_inputs(draw, shape):
    """An action as a caller might pass it: right or wrong shape, dtype, type, finiteness."""
    kind = draw(st.sampled_from(
        ["float64", "float64", "float64", "float32", "list", "int", "bool", "complex",
         "shape", "scalar", "text", "none", "object", "nested"]))
    if kind in ("float64", "float32"):
        a = draw(hnp.arrays(np.float64, shape, elements=ACTION_FLOATS))
        if kind == "float32":
            with np.errstate(over="ignore"):
                a = a.astype(np.float32)
        return a
    if kind == "list":
        return draw(st.lists(ACTION_FLOATS, min_size=shape[0], max_size=shape[0]))
    if kind == "int":
        return draw(hnp.arrays(np.int64, shape, elements=st.integers(-5, 5)))
    if kind == "bool":
        return draw(hnp.arrays(np.bool_, shape))
    if kind == "complex":
        return draw(hnp.arrays(np.complex128, shape, elements=st.complex_numbers(max_magnitude=2)))
    if kind == "shape":
        s = draw(hnp.array_shapes(min_dims=0, max_dims=3, max_side=5).filter(lambda s: s != shape))
        return draw(hnp.arrays(np.float64, s, elements=st.floats(-1, 1)))
    if kind == "scalar":
        return draw(st.floats(-1, 1))
    if kind == "text":
        return draw(st.sampled_from(["0.5", "a" * shape[0], ""]) | st.lists(
            st.sampled_from(["0.5", "1"]), min_size=shape[0], max_size=shape[0]))
    if kind == "none":
        return None
    if kind == "object":
        return np.array([object()] * shape[0], dtype=object)
    return [draw(st.lists(st.floats(-1, 1), min_size=shape[0], max_size=shape[0]))]  # (1, n)


def action_is_valid(a, shape) -> bool:
    """Oracle: a real (int/float, not bool/complex/str/object) array of the action shape with
    finite values. Finite values outside [-1, 1] are valid: the envs document the clip."""
    if a is None or isinstance(a, (str, bytes, dict)):
        return False
    try:
        arr = np.asarray(a)
    except ValueError:
        return False
    return arr.dtype.kind in "iuf" and arr.shape == shape and bool(np.all(np.isfinite(arr)))


def check_documented_clip(env, action, obs, info) -> None:
    """The applied command is the action clipped to [-1, 1] (documented: ``info["u_exec"]``;
    indoor also ``obs["last_command"]``)."""
    clipped = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    np.testing.assert_array_equal(info["u_exec"], clipped)
    if "last_command" in obs:
        np.testing.assert_array_equal(obs["last_command"], clipped.astype(np.float32))


def _run_actions(env, seed, actions, shape, helpers):
    """Reset with ``seed`` and apply ``actions``; return the observations of the accepted
    steps. Bad actions must be refused with a clear error; good ones give finite results."""
    env.reset(seed=seed)
    out = []
    for a in actions:
        valid = action_is_valid(a, shape)
        try:
            obs, reward, terminated, truncated, info = env.step(a)
        except Exception as exc:  # noqa: BLE001 - the property is about which exception
            assert not valid, f"a valid action {a!r} raised {type(exc).__name__}: {exc}"
            helpers.assert_clear_error(exc, "action")
            continue
        assert valid, f"the bad action {a!r} was accepted silently"
        check_result(env, obs, reward, info, helpers)
        check_documented_clip(env, a, obs, info)
        out.append(obs)
        if terminated or truncated:
            break
    return out


@st.composite
def action_sequences(draw, shape):
    return draw(st.integers(0, 2**16)), draw(st.lists(action_inputs(shape), min_size=1, max_size=4))


def _action_property(env_id, data, fuzz_helpers):
    env = make_env(env_id)
    shape = env.action_space.shape
    seed, actions = data.draw(action_sequences(shape))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # e.g. numpy's ComplexWarning
        got = _run_actions(env, seed, actions, shape, fuzz_helpers)
        # a refused action leaves no trace: the same seed without the bad actions gives the
        # same observations (same code path and inputs, so exact equality)
        good = [a for a in actions if action_is_valid(a, shape)]
        again = _run_actions(env, seed, good, shape, fuzz_helpers)
    assert len(got) == len(again)
    for o1, o2 in zip(got, again):
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k], err_msg=f"obs[{k!r}] differs after a refused action")


@pytest.mark.parametrize("env_id", ENV_IDS)
@given(data=st.data())
def test_actions(env_id, data, fuzz_helpers):
    _action_property(env_id, data, fuzz_helpers)


@pytest.mark.parametrize("env_id", ENV_IDS)
@deep
@given(data=st.data())
def test_actions_deep(env_id, data, fuzz_helpers):
    _action_property(env_id, data, fuzz_helpers)


# ---------------------------------------------------------------------------------------
# reset options
def task_forms(code: str) -> list[str]:
    """The spellings ``task_code`` documents: code, lower case, name, spaced, unspaced."""
    name = TASK_NAMES[code]
    return [code, code.lower(), name, name.replace("_", " "), name.replace("_", "")]


VALID_TASK_FORMS = {f: c for c in TASK_NAMES for f in task_forms(c)}


def task_of(value):
    """Oracle: the task code a value names, or None if it names none."""
    if isinstance(value, str) and value in VALID_TASK_FORMS:
        return VALID_TASK_FORMS[value]
    return None


@st.composite
def start_poses(draw, env):
    """A start pose and its class: ``free`` (must be accepted), ``bad`` (must be refused) or
    ``edge`` (near an obstacle or the border: either)."""
    sc = env.unwrapped.scenario
    xmin, ymin, xmax, ymax = sc.bounds
    kind = draw(st.sampled_from(["map", "map", "map", "outside", "wild", "list", "shape", "text", "bool"]))
    yaw = draw(st.floats(-math.pi, math.pi))
    if kind == "map":
        x, y = draw(st.floats(xmin, xmax)), draw(st.floats(ymin, ymax))
        c = float(clearance(sc.obstacles(), np.array([x, y])))
        inner = xmin + 0.5 <= x <= xmax - 0.5 and ymin + 0.5 <= y <= ymax - 0.5
        # documented: the hull (radius ROBOT_RADIUS) must be clear of every obstacle
        label = "free" if c > ROBOT_RADIUS + 0.2 and inner else ("bad" if c < ROBOT_RADIUS - 0.01 else "edge")
        return draw(st.sampled_from([(x, y, yaw), [x, y, yaw], np.array([x, y, yaw])])), label
    if kind == "outside":
        x = draw(st.sampled_from([xmin - 1.0, xmax + 1.0, xmin - 1e6, xmax + 1e300]))
        return (x, (ymin + ymax) / 2, yaw), "bad"
    if kind == "wild":
        return tuple(draw(st.lists(ANY_FLOAT, min_size=3, max_size=3))), "wild"
    if kind == "list":
        return draw(st.lists(st.floats(0, 1), max_size=5).filter(lambda v: len(v) != 3)), "bad"
    if kind == "shape":
        return np.zeros((3, 1)) + 1.0, "bad"
    if kind == "text":
        return draw(st.sampled_from(["1, 2, 0", ("1", "2", "0"), None, {"x": 1}])), "bad"
    return (True, True, False), "bad"


def pose_class(pose, label, env):
    """For a ``wild`` pose: ``bad`` if not three finite numbers or outside the map."""
    if label != "wild":
        return label
    if not all(math.isfinite(v) for v in pose):
        return "bad"
    xmin, ymin, xmax, ymax = env.unwrapped.scenario.bounds
    if not (xmin <= pose[0] <= xmax and ymin <= pose[1] <= ymax):
        return "bad"
    return "edge"


OPTION_KEYS = ("task", "target", "start_pose")


@st.composite
def indoor_options(draw, env):
    """Reset options of the indoor env with the oracle's verdict (``must``: None, "accept" or
    "refuse") and what an accepted reset must show."""
    u = env.unwrapped
    ids = list(u.semantic_map.ids)
    opts: dict = {}
    refuse, expect = [], {}
    if draw(st.booleans()):
        t = draw(st.sampled_from(sorted(VALID_TASK_FORMS)) | WILD | st.text(max_size=8))
        opts["task"] = t
        code = task_of(t) if t is not None else None
        if t is not None and code is None:
            refuse.append("task")
        elif code is not None and code not in u.available_tasks:
            refuse.append("task")
        elif code is not None:
            expect["task"] = code
    if draw(st.booleans()):
        t = draw(st.sampled_from(ids) | WILD | st.text(max_size=8))
        opts["target"] = t
        if t is not None:
            suitable = {c for lst in u.suitable_targets.values() for c in lst}
            if not (isinstance(t, str) and t in suitable):
                refuse.append("target")
            elif "task" in expect and t not in u.suitable_targets[expect["task"]]:
                refuse.append("target")
            elif "task" in expect:
                expect["target"] = t
            else:
                expect["target?"] = t  # suitable for some task: fine if the drawn task fits
    if draw(st.booleans()):
        pose, label = draw(start_poses(env))
        opts["start_pose"] = pose
        label = pose_class(pose, label, env) if label == "wild" else label
        if label == "bad":
            refuse.append("start_pose")
        elif label == "free":
            expect["start_pose"] = tuple(float(v) for v in np.asarray(pose, dtype=float))
        else:
            expect["start_pose?"] = True
    if draw(st.integers(0, 3)) == 0:
        key = draw(st.text(min_size=1, max_size=8).filter(lambda k: k not in OPTION_KEYS)
                   | st.sampled_from(["seed", "Task", "start", "pose"]))
        opts[key] = draw(WILD)
        refuse.append(key)
    if "target?" in expect and "task" not in opts:
        must = None  # the random task may or may not fit the target
    else:
        must = "refuse" if refuse else ("accept" if not any(k.endswith("?") for k in expect) else None)
    return opts, must, refuse, expect


def _check_indoor_reset(env, seed, opts, must, refuse, expect, helpers):
    try:
        obs, info = env.reset(seed=seed, options=opts)
    except Exception as exc:  # noqa: BLE001
        assert must != "accept", f"valid options {opts!r} raised {type(exc).__name__}: {exc}"
        helpers.assert_clear_error(exc, *(refuse or OPTION_KEYS), "option")
        return
    assert must != "refuse", f"bad options {opts!r} accepted silently (bad: {refuse})"
    check_result(env, obs, 0.0, info, helpers)
    if "task" in expect:
        assert info["intent"]["task"] == expect["task"]
    if "target" in expect or "target?" in expect:
        assert info["intent"]["target"] == expect.get("target", expect.get("target?"))
        assert info["intent"]["target"] in env.unwrapped.suitable_targets[info["intent"]["task"]]
    if "start_pose" in expect:
        x, y, yaw = expect["start_pose"]
        np.testing.assert_allclose(obs["pose"][:2], [x, y], atol=1e-4)
        dyaw = (float(obs["pose"][2]) - yaw + math.pi) % (2 * math.pi) - math.pi
        assert abs(dyaw) < 1e-4, f"start yaw {yaw} became {obs['pose'][2]}"


@st.composite
def excavator_options(draw):
    """The excavator documents no reset option: any key is unknown."""
    opts = draw(st.dictionaries(st.text(min_size=1, max_size=8) | st.sampled_from(
        ["task", "start_pose", "seed", "layout", "n_cycles"]), WILD, max_size=3))
    return opts, ("refuse" if opts else "accept"), sorted(opts), {}


NON_DICT_OPTIONS = st.sampled_from([[("task", "DC")], "task", 3, ("a", "b"), [1, 2], np.zeros(2), 1.5])


def _options_property(env_id, data, helpers):
    env = make_env(env_id)
    seed = data.draw(st.integers(0, 2**16))
    if data.draw(st.integers(0, 5)) == 0:
        opts = data.draw(NON_DICT_OPTIONS)
        try:
            env.reset(seed=seed, options=opts)
        except Exception as exc:  # noqa: BLE001
            helpers.assert_clear_error(exc, "option")
            return
        pytest.fail(f"options={opts!r} (not a dict) accepted silently")
    if env_id in INDOOR_IDS:
        opts, must, refuse, expect = data.draw(indoor_options(env))
        _check_indoor_reset(env, seed, opts, must, refuse, expect, helpers)
        return
    opts, must, refuse, _ = data.draw(excavator_options())
    try:
        obs, info = env.reset(seed=seed, options=opts)
    except Exception as exc:  # noqa: BLE001
        assert must != "accept", f"options {opts!r} raised {type(exc).__name__}: {exc}"
        helpers.assert_clear_error(exc, *refuse, "option")
        return
    assert must != "refuse", f"unknown reset options {opts!r} accepted silently"
    check_result(env, obs, 0.0, info, helpers)


@pytest.mark.parametrize("env_id", ENV_IDS)
@given(data=st.data())
def test_reset_options(env_id, data, fuzz_helpers):
    _options_property(env_id, data, fuzz_helpers)


@pytest.mark.parametrize("env_id", ENV_IDS)
@deep
@given(data=st.data())
def test_reset_options_deep(env_id, data, fuzz_helpers):
    _options_property(env_id, data, fuzz_helpers)


# ---------------------------------------------------------------------------------------
# constructor kwargs
POSITIVE, NONNEG, FINITE, POS_INT, BOOL = "positive", "nonneg", "finite", "pos_int", "bool"


def _nominal_floats(*values):
    """Each value as a Python float and as NumPy float64 / float32 scalars."""
    return [t(v) for v in values for t in (float, np.float64, np.float32)]


#: per parameter: (kind, extra check of a number or None, nominal values that must be accepted)
INDOOR_PARAMS = {
    "scenario": ("scenario", None, None),
    "task": ("task", None, None),
    "max_linear_speed": (POSITIVE, None, _nominal_floats(0.5, 0.25, 1.0)),
    "max_angular_speed": (POSITIVE, None, _nominal_floats(1.0, 0.5, 2.0)),
    "control_hz": (POSITIVE, None, [10.0, 10, 5.0, 25, np.float64(10.0)]),
    "laser_beams": (POS_INT, None, [1, 36, 180, np.int64(90)]),
    "laser_fov": (POSITIVE, lambda v: v <= 2 * math.pi, _nominal_floats(math.pi, 1.0) + [2 * math.pi]),
    "laser_range": (POSITIVE, None, _nominal_floats(10.0, 5.0, 20.0)),
    "laser_noise_std": (NONNEG, None, _nominal_floats(0.0, 0.01, 0.05)),
    "spawn_distance": ("spawn", None, [(1.2, 4.0), (0.5, 6.0)]),
    "task_params": ("dataclass", None, None),
    "progress_scale": (FINITE, None, _nominal_floats(10.0, 1.0)),
    "collision_penalty": (FINITE, None, _nominal_floats(0.5, 0.0)),
    "time_penalty": (FINITE, None, _nominal_floats(0.01, 0.0)),
    "success_bonus": (FINITE, None, _nominal_floats(10.0, 0.0)),
    "render_mode": ("choice", (None, "rgb_array"), [None, "rgb_array"]),
    "width": (POS_INT, None, [64, 480, np.int64(100)]),
    "height": (POS_INT, None, [64, 480, np.int64(100)]),
    "camera": ("choice", ("overview", "chase"), ["overview", "chase"]),
}
EXCAVATOR_PARAMS = {
    "n_cycles": (POS_INT, None, [1, 2, 3, np.int64(2)]),
    "load_per_cycle": (POSITIVE, lambda v: v <= 1.0, _nominal_floats(0.6, 1.0, 0.25)),
    "control_dt": (POSITIVE, None, [0.1, 0.2, 0.04, np.float64(0.1)]),
    "timestep": (POSITIVE, None, [0.02, 0.01, 0.05, np.float64(0.02)]),
    "randomize_scene": (BOOL, None, [True, False, np.True_]),
    "start_noise": (NONNEG, None, _nominal_floats(0.05, 0.0, 0.1)),
    "terminate_on_success": (BOOL, None, [True, False, np.False_]),
    "w_dig": (FINITE, None, _nominal_floats(1.0, 0.0)),
    "w_load": (FINITE, None, _nominal_floats(10.0, 0.0)),
    "w_spill": (FINITE, None, _nominal_floats(5.0, 0.0)),
    "w_collision": (FINITE, None, _nominal_floats(0.1, 0.0)),
    "w_control": (FINITE, None, _nominal_floats(0.001, 0.0)),
    "success_bonus": (FINITE, None, _nominal_floats(10.0, 0.0)),
    "geometry": ("dataclass", None, None),
    "hydraulics": ("dataclass", None, None),
    "layout": ("dataclass", None, None),
    "soil": ("dataclass", None, None),
    "phase_params": ("dataclass", None, None),
    "counter_config": ("dataclass", None, None),
    "render_mode": ("choice", (None, "rgb_array"), [None, "rgb_array"]),
    "width": (POS_INT, None, [64, 480, np.int64(100)]),
    "height": (POS_INT, None, [64, 480, np.int64(100)]),
    "camera": ("choice", ("overview", "operator"), ["overview", "operator"]),
}


def env_class(env_id):
    return gym.envs.registration.load_env_creator(gym.registry[env_id].entry_point)


def param_table(env_id):
    return EXCAVATOR_PARAMS if "Excavator" in env_id else INDOOR_PARAMS


def dataclass_type(cls, name):
    """The dataclass a ``*_params``/``geometry``-style argument takes (from its annotation)."""
    hint = inspect.signature(cls.__init__).parameters[name].annotation
    module = inspect.getmodule(cls)
    for cand in vars(module).values():
        if dataclasses.is_dataclass(cand) and isinstance(cand, type) and cand.__name__ in str(hint):
            return cand
    raise AssertionError(f"no dataclass found for {cls.__name__}({name}: {hint})")


def classify(env_id, name, value):
    """Oracle for one keyword argument: "bad" (must be refused), "nominal" (must be accepted)
    or "other" (either; when accepted, the env must still run finitely)."""
    kind, extra, nominal = param_table(env_id)[name]
    if nominal is not None and any(value is n or (type(value) is type(n) and _same(value, n)) for n in nominal):
        return "nominal"
    if kind in (POSITIVE, NONNEG, FINITE):
        if not is_finite(value):
            return "bad"
        v = float(value)
        if (kind == POSITIVE and v <= 0) or (kind == NONNEG and v < 0) or (extra and not extra(v)):
            return "bad"
        return "other"
    if kind == POS_INT:
        if not is_finite(value) or float(value) != int(value) or value < 1:
            return "bad"
        return "other"
    if kind == BOOL:
        if isinstance(value, (bool, np.bool_)):
            return "nominal"
        return "other" if is_finite(value) and value in (0, 1) else "bad"
    if kind == "choice":
        ok = value is None or isinstance(value, str)
        return "nominal" if ok and value in extra else "bad"
    if kind == "spawn":
        try:
            lo, hi = value
        except (TypeError, ValueError):
            return "bad"
        if isinstance(value, (str, dict)) or not (is_finite(lo) and is_real(hi)):
            return "bad"
        if math.isnan(float(hi)) or not 0.0 <= float(lo) < float(hi):
            return "bad"
        return "other"
    if kind == "dataclass":
        cls = dataclass_type(env_class(env_id), name)
        if value is None or isinstance(value, cls):
            return "nominal"
        if isinstance(value, dict):
            return "other"  # converted or refused; an accepted unknown key is checked below
        return "bad"
    if kind == "scenario":
        if isinstance(value, str) and value in bundled_scenarios():
            return "other"  # a task of the id may not exist in another scenario
        return "other" if isinstance(value, dict) else "bad"  # a dict may be a scenario document
    if kind == "task":
        if value is None:
            return "other"
        code = task_of(value)
        return "other" if code is not None else "bad"
    raise AssertionError(f"no fuzz spec for {name!r}")


def is_real(v) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, (bool, np.bool_)))


def is_finite(v) -> bool:
    return is_real(v) and math.isfinite(float(v))


def _same(a, b) -> bool:
    try:
        return bool(np.all(a == b))
    except Exception:  # noqa: BLE001
        return False


@st.composite
def kwarg_values(draw, env_id, name):
    kind, extra, nominal = param_table(env_id)[name]
    options = [WILD]
    if nominal:
        options.append(st.sampled_from(nominal))
    if kind in (POSITIVE, NONNEG, FINITE, POS_INT):
        options.append(st.sampled_from([0, 0.0, -1.0, -1, -0.0, 1e-300, 2.5, 1e30]))
    if kind == "spawn":
        options.append(st.tuples(ANY_FLOAT, ANY_FLOAT))
        options.append(st.tuples(st.floats(0, 3), st.floats(0, 8)))
    if kind == "dataclass":
        cls = dataclass_type(env_class(env_id), name)
        fields = [f.name for f in dataclasses.fields(cls)]
        options.append(st.builds(cls))
        options.append(st.dictionaries(st.sampled_from(fields) | st.sampled_from(["bogus", "speed"]),
                                       st.just(None), max_size=2).map(
            lambda d: {k: getattr(cls(), k) if k in fields else 1.0 for k in d}))
    if kind == "scenario":
        options.append(st.sampled_from([*bundled_scenarios(), "OFFICE", "nowhere.json", "office.json"]))
    if kind == "task":
        options.append(st.sampled_from(sorted(VALID_TASK_FORMS)))
    if kind == "choice":
        options.append(st.sampled_from([*extra, "human", "rgb", "Overview"]))
    return draw(st.one_of(*options))


#: physics substeps per control step beyond which a step would practically never return:
#: accepting such a setting is a silent accept
MAX_PLAUSIBLE_SUBSTEPS = 100_000


def _substeps_ok(env) -> bool:
    """Whether stepping is cheap enough to try here (a small timestep is a valid but slow
    configuration, not a bug); a setting whose step would never return is a failure."""
    u = env.unwrapped
    n = getattr(u, "n_substeps", None) or getattr(u, "_n_sub", 1)
    assert n <= MAX_PLAUSIBLE_SUBSTEPS, f"accepted a setting with {n:g} physics substeps per step"
    beams = getattr(u, "_ray_dist", np.zeros(1)).size
    return n <= 500 and beams <= 20_000


#: parameters whose valid values depend on each other: two nominal values may not fit together
JOINT = ({"control_dt", "timestep"},)


def _kwargs_property(env_id, data, helpers, n_params=1, render=False):
    cls = env_class(env_id)
    names = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    assert set(names) == set(param_table(env_id)), "the fuzz spec table must list every parameter"
    chosen = data.draw(st.lists(st.sampled_from(names), min_size=n_params, max_size=n_params, unique=True))
    _check_kwargs(env_id, {name: data.draw(kwarg_values(env_id, name)) for name in chosen}, helpers, render)


def _check_kwargs(env_id, kwargs, helpers, render=False):
    cls = env_class(env_id)
    chosen = list(kwargs)
    verdicts = {name: classify(env_id, name, v) for name, v in kwargs.items()}
    bad = [n for n, v in verdicts.items() if v == "bad"]
    nominal = all(v == "nominal" for v in verdicts.values()) and not any(j <= set(chosen) for j in JOINT)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # gymnasium's checker warnings are not the subject
            # the class itself, with the id's registered kwargs: gym.make handles a
            # ``render_mode`` itself before the env sees it (gymnasium's own checks)
            with helpers.memory_cap():
                env = cls(**{**gym.registry[env_id].kwargs, **kwargs})
    except FileNotFoundError as exc:
        assert "scenario" in kwargs and str(kwargs["scenario"]) in str(exc), f"{kwargs!r}: {exc}"
        return
    except Exception as exc:  # noqa: BLE001
        assert not nominal, f"{kwargs!r} (valid) raised {type(exc).__name__}: {exc}"
        # the error names one of the arguments that may be wrong (a bad one, or one the
        # oracle leaves open, e.g. above a documented upper limit)
        helpers.assert_clear_error(exc, *([n for n in chosen if verdicts[n] != "nominal"] or chosen))
        return
    try:
        assert not bad, f"{ {n: kwargs[n] for n in bad} !r} accepted silently"
        for name, value in kwargs.items():
            if isinstance(value, dict):
                cls_ = dataclass_type(cls, name)
                unknown = set(value) - {f.name for f in dataclasses.fields(cls_)}
                assert not unknown, f"{name}={value!r}: unknown key(s) {sorted(unknown)} accepted silently"
        if _substeps_ok(env):
            with helpers.memory_cap():
                obs, info = env.reset(seed=0)
            check_result(env, obs, 0.0, info, helpers)
            env.action_space.seed(0)
            for _ in range(2):
                obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
                check_result(env, obs, reward, info, helpers)
                if terminated or truncated:  # e.g. a physics error: the episode is over
                    break
            if render and env.render_mode == "rgb_array" and env.unwrapped.width * env.unwrapped.height <= 256 * 256:
                frame = env.render()  # an offscreen renderer costs ~1 s: deep profile only
                assert frame.shape == (env.unwrapped.height, env.unwrapped.width, 3) and frame.dtype == np.uint8
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@given(data=st.data())
def test_constructor_kwargs(env_id, data, fuzz_helpers):
    _kwargs_property(env_id, data, fuzz_helpers)


@pytest.mark.parametrize("env_id", ENV_IDS)
@deep
@given(data=st.data())
def test_constructor_kwargs_deep(env_id, data, fuzz_helpers):
    _kwargs_property(env_id, data, fuzz_helpers, render=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
@given(data=st.data())
@settings(max_examples=6)
def test_constructor_kwargs_combined(env_id, data, fuzz_helpers):
    """Two or three arguments at once (checks that depend on each other, defaults assumed)."""
    _kwargs_property(env_id, data, fuzz_helpers, n_params=data.draw(st.integers(2, 3)))


@pytest.mark.parametrize("env_id", ENV_IDS)
@deep
@given(data=st.data())
def test_constructor_kwargs_combined_deep(env_id, data, fuzz_helpers):
    _kwargs_property(env_id, data, fuzz_helpers, n_params=data.draw(st.integers(2, 3)), render=True)


EDGE_VALUES = (NAN, INF, -INF, 0.0, -1.0, 5e-324, 2.2e-309, 1e-300, 1e300, True, "1", None)
EDGE_CASES = [(env_id, name) for env_id in (INDOOR_IDS[1], ENV_IDS[-1]) for name, (kind, _, _) in
              param_table(env_id).items() if kind in (POSITIVE, NONNEG, FINITE, POS_INT)]


@pytest.mark.parametrize(("env_id", "name"), EDGE_CASES)
def test_constructor_edge_values(env_id, name, fuzz_helpers):
    """Every numeric argument at the edges of the float range, the same in every run."""
    for value in EDGE_VALUES:
        _check_kwargs(env_id, {name: value}, fuzz_helpers)


@pytest.mark.parametrize("env_id", ENV_IDS)
@given(name=st.from_regex(r"[a-z_][a-z0-9_]{0,12}", fullmatch=True))
def test_unknown_kwarg_refused(env_id, name):
    cls = env_class(env_id)
    if name in inspect.signature(cls.__init__).parameters:
        return
    with pytest.raises(TypeError, match=name):
        gym.make(env_id, **{name: 1.0})


# ---------------------------------------------------------------------------------------
# parameter dataclasses: a bad field is refused at construction or by the env
def _param_dataclasses():
    from sa_gym.envs.excavator.counters import CounterConfig
    from sa_gym.envs.excavator.model import ExcavatorGeometry, HydraulicsParams, SceneLayout
    from sa_gym.envs.excavator.phases import PhaseParams
    from sa_gym.envs.excavator.soil import SoilParams
    from sa_gym.envs.indoor.tasks import TaskParams

    return [("task_params", TaskParams, INDOOR_IDS[1]), ("geometry", ExcavatorGeometry, ENV_IDS[-1]),
            ("hydraulics", HydraulicsParams, ENV_IDS[-1]), ("layout", SceneLayout, ENV_IDS[-1]),
            ("soil", SoilParams, ENV_IDS[-1]), ("phase_params", PhaseParams, ENV_IDS[-1]),
            ("counter_config", CounterConfig, ENV_IDS[-1])]


PARAM_DATACLASSES = _param_dataclasses()
BAD_NUMBERS = st.one_of(st.sampled_from([NAN, INF, -INF, np.float64(NAN), _np32(INF)]),
                        st.sampled_from(["0.5", None, True, [1.0], 1 + 0j]))


@st.composite
def bad_field(draw, cls):
    """A field of ``cls`` and a value no parameter may take: non-finite, non-numeric, a tuple
    with such an element or of the wrong length."""
    f = draw(st.sampled_from(dataclasses.fields(cls)))
    default = getattr(cls(), f.name)
    if isinstance(default, tuple):
        k = draw(st.integers(0, len(default) - 1))
        kind = draw(st.sampled_from(["element", "length", "scalar"]))
        if kind == "element":
            value = list(default)
            value[k] = draw(BAD_NUMBERS)
            return f.name, tuple(value)
        if kind == "length":
            return f.name, (tuple(default) + (default[0],) if draw(st.booleans()) else tuple(default[:-1]))
        return f.name, draw(BAD_NUMBERS)
    return f.name, draw(BAD_NUMBERS)


def _dataclass_property(data, helpers):
    arg, cls, env_id = data.draw(st.sampled_from(PARAM_DATACLASSES))
    field_name, value = data.draw(bad_field(cls))
    try:
        params = dataclasses.replace(cls(), **{field_name: value})
        env = gym.make(env_id, **{arg: params})
    except Exception as exc:  # noqa: BLE001
        helpers.assert_clear_error(exc, field_name)
        return
    env.close()
    pytest.fail(f"{cls.__name__}({field_name}={value!r}) accepted silently")


@given(data=st.data())
@settings(max_examples=40)
def test_parameter_dataclasses(data, fuzz_helpers):
    _dataclass_property(data, fuzz_helpers)


@deep
@given(data=st.data())
def test_parameter_dataclasses_deep(data, fuzz_helpers):
    _dataclass_property(data, fuzz_helpers)


EDGE_FIELD_VALUES = st.sampled_from([5e-324, 1e-300, 1e-9, 0.0, -0.0, -1e-9, 1e9, 1e300, -1e300])


@st.composite
def edge_field(draw, cls):
    """A numeric field of ``cls`` (or one element of a tuple field) at an edge of the range."""
    f = draw(st.sampled_from([f for f in dataclasses.fields(cls)
                              if isinstance(getattr(cls(), f.name), (float, int, tuple))]))
    default, value = getattr(cls(), f.name), draw(EDGE_FIELD_VALUES)
    if isinstance(default, tuple):
        k = draw(st.integers(0, len(default) - 1))
        return f.name, tuple(value if i == k else d for i, d in enumerate(default))
    return f.name, value


def _dataclass_edge_property(data, helpers):
    arg, cls, env_id = data.draw(st.sampled_from(PARAM_DATACLASSES))
    field_name, value = data.draw(edge_field(cls))
    try:
        params = dataclasses.replace(cls(), **{field_name: value})
        with helpers.memory_cap():
            env = env_class(env_id)(**{**gym.registry[env_id].kwargs, arg: params})
    except Exception as exc:  # noqa: BLE001 - refused: it must say which field
        helpers.assert_clear_error(exc, field_name)
        return
    try:  # accepted: the env runs finitely (a physics error truncates, documented)
        if _substeps_ok(env):
            with helpers.memory_cap():
                obs, info = env.reset(seed=0)
            check_result(env, obs, 0.0, info, helpers)
            env.action_space.seed(0)
            for _ in range(3):
                obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
                check_result(env, obs, reward, info, helpers)
                if terminated or truncated:
                    break
    finally:
        env.close()


@given(data=st.data())
@settings(max_examples=20)
def test_parameter_dataclass_edges(data, fuzz_helpers):
    _dataclass_edge_property(data, fuzz_helpers)


@deep
@given(data=st.data())
def test_parameter_dataclass_edges_deep(data, fuzz_helpers):
    _dataclass_edge_property(data, fuzz_helpers)

