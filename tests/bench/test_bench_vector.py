"""The scripted-operator drivers of the vector benchmark: the native vector env, refilled
episode by episode, runs exactly the episodes one env runs after another."""

from __future__ import annotations

import pytest

from sa_gym.bench.vector import EXCAVATOR, INDOOR, bench_scripted_novices, single_episodes, vector_episodes


def _novice(env, op_seed):
    from sa_gym.operators.excavator import ExcavatorNovice

    return ExcavatorNovice("novice", control_dt=env.control_dt, max_speed=env.hydraulics.max_speed, seed=op_seed)


def _indoor_expert(env, op_seed):
    from sa_gym.operators import make_operator

    return make_operator(env, profile="expert", seed=op_seed)


@pytest.mark.parametrize("env_id,make_op,kw,seeds", [
    (EXCAVATOR, _novice, {"n_cycles": 1, "max_episode_steps": 800}, [(11, 12), (13, 14), (19, 20)]),
    (INDOOR, _indoor_expert, {"max_episode_steps": 300}, [(11, 12), (13, 14), (15, 16), (17, 18), (19, 20)]),
])
def test_vector_driver_runs_the_same_episodes(env_id, make_op, kw, seeds):
    # more episodes than envs, so finished envs are refilled mid-run
    single = single_episodes(env_id, make_op, seeds, kw)
    stats = {}
    assert single == vector_episodes(env_id, make_op, seeds, 2, kw, stats)
    assert single == vector_episodes(env_id, make_op, seeds, 8, kw)  # more envs than episodes
    assert len(set(single)) > 1  # episodes of different lengths: a wrong slot or seed would show
    assert stats["env_steps"] - stats["idle_env_steps"] == sum(single) and stats["idle_env_steps"] >= 0


def test_bench_scripted_novices_needs_three_rounds():
    with pytest.raises(ValueError, match="rounds=2"):
        bench_scripted_novices(rounds=2)
