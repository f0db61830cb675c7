"""Shared check for the wrappers' action contract: a refused action raises at the step that
receives it and leaves no trace (the rollout equals the same rollout without it)."""

from __future__ import annotations

import numpy as np
import pytest


def bad_actions(dim: int) -> list[tuple[object, type, str]]:
    """(action, exception, regex on the message) for an action space of shape ``(dim,)``."""
    z = [0.0] * (dim - 1)
    return [
        (np.array([np.nan, *z]), ValueError, r"\[nan, 0\.0.*NaN or inf"),
        (np.array([*z, np.inf]), ValueError, r"inf\].*NaN or inf"),
        ([-np.inf, *z], ValueError, r"\[-inf.*NaN or inf"),
        (np.ones(dim, dtype=bool), TypeError, "bool"),
        ([0.5, True, *z[1:]], TypeError, "True.*bool"),
        (True, TypeError, "bool"),
        (np.array([1j, *z]), TypeError, "complex"),
        ([0.1, 2j, *z[1:]], TypeError, "complex"),
        ("0.5", TypeError, "string"),
        (["0.5"] * dim, TypeError, "'0.5'.*str"),
        (None, TypeError, "None"),
        (np.zeros(dim + 1), ValueError, rf"Action dimension mismatch\. Expected \({dim},\), found \({dim + 1},\)"),
        ([[0.0] * dim], ValueError, "Action dimension mismatch"),
    ]


def _outcome(out) -> tuple:
    obs, reward, terminated, truncated, info = out
    keys = ("u_exec", "u_human", "command_age", "packet_dropped", "alpha", "component", "uncertain_steps",
            "hint_step", "hint_cluster", "hint_target_pose", "hint_levers")
    return obs, reward, terminated, truncated, {k: info[k] for k in keys if k in info}


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


def check_refused_steps_leave_no_trace(make, commands, owner: str, *, seed: int, bad_at=(0, 5, 11),
                                       reset_options=None):
    """Roll ``make()`` over ``commands`` twice from the same seed; in the second run, before
    each step in ``bad_at`` every bad action is tried and must raise the documented error
    naming ``owner``. Both runs must then be identical, step by step (same code path, same
    process: exact equality is sound). Returns the two wrapped envs."""
    dim = len(commands[0])
    runs = []
    for inject in (False, True):
        env = make()
        env.reset(seed=seed, options=reset_options)
        outs = []
        for t, u in enumerate(commands):
            if inject and t in bad_at:
                for bad, exc, match in bad_actions(dim):
                    with pytest.raises(exc, match=owner) as err:
                        env.step(bad)
                    err.match(match)
            outs.append(_outcome(env.step(u)))
            if outs[-1][2] or outs[-1][3]:
                break
        runs.append((env, outs))
    (env_a, a), (env_b, b) = runs
    assert len(a) == len(b) == len(commands), "a run ended early: pick commands that keep it going"
    for t, (x, y) in enumerate(zip(a, b)):
        assert _same(x, y), f"step {t}: the run with refused actions differs from the one without"
    return env_a, env_b


@pytest.fixture
def refusal_check():
    return check_refused_steps_leave_no_trace


@pytest.fixture
def bad_action_cases():
    return bad_actions
