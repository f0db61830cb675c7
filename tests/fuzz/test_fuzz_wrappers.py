"""Property-based fuzzing of actions through the command channel and the recorder.

For stacks of ``CommandLatency`` (delay, jitter, drops), ``ObservationDelay`` and
``DemonstrationRecorder`` over one indoor id and the excavator: a bad action (NaN/inf, wrong
shape, bool/complex/string/object) is refused at the step that receives it with a clear error
naming the action, and leaves no trace — the same seed without the bad actions gives the same
observations and the same recorded episode; good actions give finite observations inside the
observation space.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import sa_gym  # noqa: F401
from sa_gym.wrappers import CommandLatency, DemonstrationRecorder, ObservationDelay

DEEP = settings.get_profile("sa_gym-fuzz-deep")
ENV_IDS = ("sa_gym/DoorwayCrossing-v0", "sa_gym/ExcavatorTruckLoading-v0")
STACKS = {
    "latency": lambda env: CommandLatency(env, delay=2, jitter=1, drop_prob=0.3, seed=0),
    "observation_delay": lambda env: ObservationDelay(env, delay=2),
    "recorder_over_latency": lambda env: DemonstrationRecorder(CommandLatency(env, delay=1, drop_prob=0.2, seed=0)),
}
_BASE: dict[str, gym.Env] = {}


def deep(test):
    return pytest.mark.slow(settings(DEEP)(test))


def base_env(env_id):
    if env_id not in _BASE:
        _BASE[env_id] = gym.make(env_id)
    return _BASE[env_id]


FLOATS = st.one_of(st.floats(-3.0, 3.0), st.sampled_from([math.nan, math.inf, -math.inf, 1e300]))


@st.composite
def actions(draw, shape):
    kind = draw(st.sampled_from(["good", "good", "good", "float", "bool", "complex", "shape", "text", "none"]))
    if kind == "good":
        return draw(hnp.arrays(np.float64, shape, elements=st.floats(-2.0, 2.0)))
    if kind == "float":
        return draw(hnp.arrays(np.float64, shape, elements=FLOATS))
    if kind == "bool":
        return draw(hnp.arrays(np.bool_, shape))
    if kind == "complex":
        return np.zeros(shape, dtype=np.complex128)
    if kind == "shape":
        return np.zeros(shape[0] + draw(st.sampled_from([-1, 1])))
    if kind == "text":
        return ["0.5"] * shape[0]
    return None


#: stacks whose outermost command buffer stores actions as float32: a finite value beyond
#: float32's range is refused there (documented in ``sa_gym.envs._contract.check_action``)
FLOAT32_BUFFERS = {"latency", "recorder_over_latency"}


def is_valid(a, shape, stack) -> bool:
    if a is None or isinstance(a, str):
        return False
    arr = np.asarray(a)
    if not (arr.dtype.kind in "iuf" and arr.shape == shape and bool(np.all(np.isfinite(arr)))):
        return False
    return stack not in FLOAT32_BUFFERS or bool(np.all(np.abs(arr) <= np.finfo(np.float32).max))


def rollout(env_id, stack, seed, acts, helpers):
    env = STACKS[stack](base_env(env_id))
    shape = env.action_space.shape
    env.reset(seed=seed)
    out = []
    for a in acts:
        try:
            obs, reward, terminated, truncated, info = env.step(a)
        except Exception as exc:  # noqa: BLE001 - the property is about which exception
            assert not is_valid(a, shape, stack), f"a valid action {a!r} raised {type(exc).__name__}: {exc}"
            helpers.assert_clear_error(exc, "action")
            continue
        assert is_valid(a, shape, stack), f"the bad action {a!r} was accepted silently by {stack}"
        bad = helpers.nonfinite_paths({"obs": obs, "reward": reward})
        assert not bad and env.observation_space.contains(obs), f"non-finite or out-of-space values {bad}"
        out.append(obs)
        if terminated or truncated:
            break
    episodes = ()
    if isinstance(env, DemonstrationRecorder):
        env.close()
        episodes = env.episodes
    return out, episodes


def _property(env_id, stack, data, helpers):
    shape = base_env(env_id).action_space.shape
    seed = data.draw(st.integers(0, 2**16))
    acts = data.draw(st.lists(actions(shape), min_size=1, max_size=6))
    got, eps = rollout(env_id, stack, seed, acts, helpers)
    again, eps_again = rollout(env_id, stack, seed, [a for a in acts if is_valid(a, shape, stack)], helpers)
    assert len(got) == len(again)
    for o1, o2 in zip(got, again):
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k], err_msg=f"obs[{k!r}] differs after a refused action")
    assert len(eps) == len(eps_again) and all(a == b for a, b in zip(eps, eps_again)), (
        "the recorded episode differs after a refused action")


@pytest.mark.parametrize("stack", sorted(STACKS))
@pytest.mark.parametrize("env_id", ENV_IDS)
@given(data=st.data())
def test_wrapped_actions(env_id, stack, data, fuzz_helpers):
    _property(env_id, stack, data, fuzz_helpers)


@pytest.mark.parametrize("stack", sorted(STACKS))
@pytest.mark.parametrize("env_id", ENV_IDS)
@deep
@given(data=st.data())
def test_wrapped_actions_deep(env_id, stack, data, fuzz_helpers):
    _property(env_id, stack, data, fuzz_helpers)
