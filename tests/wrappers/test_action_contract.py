"""The action contract (``sa_gym.envs._contract.check_action``) and the wrappers that receive
actions: a bad action raises at the step that receives it, naming the wrapper and the value,
and leaves no trace (the rollout equals the same rollout without it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import sa_gym  # noqa: F401
from sa_gym.envs._contract import check_action
from sa_gym.wrappers import CommandLatency, DemonstrationRecorder, IntentObservation, ObservationDelay

BOX3 = spaces.Box(-1.0, 1.0, (3,), np.float32)
INDOOR, EXCAVATOR = "sa_gym/DoorwayCrossing-v0", "sa_gym/ExcavatorTruckLoading-v0"


def test_check_action_accepts_real_numbers_and_returns_a_fresh_float_copy():
    for good in ([5, -3, 0], (0.1, 0.2, 0.3), np.array([1, 2, 3], np.int8), [np.float32(0.5), 1, np.int64(2)],
                 np.array([0.25, -0.5, 2.0], np.float32)):
        u = check_action(good, BOX3, "X")
        assert u.dtype == np.float64 and u.shape == (3,)
        np.testing.assert_array_equal(u, np.asarray(good, dtype=np.float64))  # out of range: left to the env
    a = np.zeros(3)
    u = check_action(a, BOX3, "X")
    assert u is not a and not np.shares_memory(u, a)
    assert check_action(a, BOX3, "X", dtype=np.float32).dtype == np.float32


def test_check_action_refuses_what_numpy_would_coerce(bad_action_cases):
    for bad, exc, match in bad_action_cases(3):
        with pytest.raises(exc, match="Receiver") as err:
            check_action(bad, BOX3, "Receiver")
        err.match(match)
    with pytest.raises(ValueError, match=r"Receiver: action .* is not an array of numbers of shape \(3,\)"):
        check_action([[0.0, 1.0], [2.0]], BOX3, "Receiver")  # ragged


def test_check_action_refuses_a_finite_value_that_overflows_the_dtype():
    np.testing.assert_array_equal(check_action([1e39, 0, 0], BOX3, "X"), [1e39, 0, 0])  # float64: fine
    with pytest.raises(ValueError, match=r"CommandLatency: action \[1e\+39, 0\.0, 0\.0\] overflows float32"):
        check_action(np.array([1e39, 0.0, 0.0]), BOX3, "CommandLatency", dtype=np.float32)


def test_check_action_property_over_random_arrays():
    """Any real array of the right shape comes back equal as float64; one NaN or inf anywhere,
    a wrong shape or a non-real dtype raises; nothing else ever happens."""
    rng = np.random.default_rng(0)
    dtypes = [np.float16, np.float32, np.float64, np.int8, np.int64, np.uint16, bool, np.complex64]
    for _ in range(300):
        shape = (3,) if rng.random() < 0.8 else (int(rng.integers(1, 6)),)  # [] is a float array
        dtype = dtypes[rng.integers(len(dtypes))]
        a = rng.normal(0, 10.0 ** rng.integers(0, 4), size=shape).astype(dtype)  # float16-safe magnitudes
        poison = np.dtype(dtype).kind == "f" and rng.random() < 0.3
        if poison:
            a[rng.integers(shape[0])] = rng.choice([np.nan, np.inf, -np.inf])
        given = a.tolist() if rng.random() < 0.5 else a
        if np.dtype(dtype).kind in "bc":
            with pytest.raises(TypeError, match="not coerced"):
                check_action(given, BOX3, "X")
        elif shape != (3,):
            with pytest.raises(ValueError, match="Action dimension mismatch"):
                check_action(given, BOX3, "X")
        elif poison:
            with pytest.raises(ValueError, match="NaN or inf"):
                check_action(given, BOX3, "X")
        else:
            u = check_action(given, BOX3, "X")
            assert u.dtype == np.float64 and np.isfinite(u).all()
            np.testing.assert_array_equal(u, a.astype(np.float64))


def _commands(dim, n=30, seed=0):
    # inside the range, small enough that no run ends within n steps
    return np.random.default_rng(seed).uniform(-0.3, 0.3, size=(n, dim)).astype(np.float32)


WRAPPERS = {
    "latency": (lambda env: CommandLatency(env, delay=3), "CommandLatency"),
    "latency_jitter_drop": (lambda env: CommandLatency(env, delay=1, jitter=2, drop_prob=0.8), "CommandLatency"),
    "observation_delay": (lambda env: ObservationDelay(env, delay=2), "ObservationDelay"),
    "intent": (IntentObservation, "IntentObservation"),
    "recorder_over_latency": (lambda env: DemonstrationRecorder(CommandLatency(env, delay=2, drop_prob=0.5)),
                              "CommandLatency"),
}


@pytest.mark.parametrize("env_id", [INDOOR, EXCAVATOR])
@pytest.mark.parametrize("name", list(WRAPPERS))
def test_bad_actions_raise_at_the_receiving_step_and_leave_no_trace(refusal_check, env_id, name):
    wrap, owner = WRAPPERS[name]
    dim = gym.make(env_id).action_space.shape[0]
    a, b = refusal_check(lambda: wrap(gym.make(env_id)), _commands(dim), owner, seed=3)
    if isinstance(a, DemonstrationRecorder):  # the recorder recorded nothing of the refused steps
        a.close()
        b.close()
        (ea,), (eb,) = a.episodes, b.episodes
        assert ea.n_steps == eb.n_steps == 30
        for field in ("actions", "executed", "rewards"):
            np.testing.assert_array_equal(getattr(ea, field), getattr(eb, field))


def test_a_nan_command_is_refused_at_once_not_steps_later():
    """``CommandLatency(env, delay=3).step([nan, 0, 0])``: refused at that step; the three
    steps after it run the valid commands (before, the NaN surfaced three steps later)."""
    env = CommandLatency(gym.make(INDOOR), delay=3, drop_prob=0.8)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"CommandLatency: action \[nan, 0\.0, 0\.0\] contains NaN or inf"):
        env.step([np.nan, 0.0, 0.0])
    for _ in range(30):
        _, _, _, _, info = env.step(np.full(3, 0.2, np.float32))
        assert np.isfinite(info["u_exec"]).all()
