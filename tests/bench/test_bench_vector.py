"""The scripted-operator drivers of the vector benchmark: the native vector env, refilled
episode by episode, runs exactly the episodes one env runs after another."""

from __future__ import annotations

import numpy as np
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


# ------------------------------------------------------------------ the MuJoCo floor and ceilings
@pytest.mark.parametrize("env_id", [INDOOR, EXCAVATOR])
def test_floor_runner_runs_the_substeps_and_restores_the_start(env_id):
    from sa_gym.bench.vector import _FloorRunner

    runner = _FloorRunner(env_id)
    env = runner.env
    n_sub = getattr(env, "n_substeps", None) or env._n_sub
    dt = env.model.opt.timestep
    t_start = runner._start[3]
    if env_id == INDOOR:
        env._ray_dist[:] = -7.0  # no range the laser can give
    runner.k = 1  # next restore after 49 env-steps
    steps = 0
    while steps < 60:
        steps += runner.run(0.0)[0]
    # every env-step is n_sub physics steps; the restore at env-step 50 set the clock back
    since_restore = (runner.k - 1) % runner.RESTORE_EVERY + 1
    assert env.data.time == pytest.approx(t_start + since_restore * n_sub * dt, abs=1e-9)
    if env_id == INDOOR:
        assert (env._ray_dist != -7.0).all()  # the laser was cast
    # a chunk that starts with a restore: the same state as the start stepped by hand with the
    # chunk's commands (up to the solver's warm start, which the restore leaves alone)
    runner.k = 2 * runner.RESTORE_EVERY
    runner.run(0.0)
    after = env.data.qpos.copy()
    d, (qpos, qvel, act, t) = env.data, runner._start
    d.qpos[:], d.qvel[:], d.act[:], d.time = qpos, qvel, act, t
    for k in range(2 * runner.RESTORE_EVERY, runner.k):
        d.ctrl[:] = runner._ctrl[k % 64]
        runner._once()
    assert np.allclose(d.qpos, after, rtol=0, atol=1e-6)
    assert not np.allclose(after, qpos, rtol=0, atol=1e-3)  # and the chunk did move it
    runner.close()


@pytest.mark.parametrize("env_id", [INDOOR, EXCAVATOR])
def test_batch_floor_runner_steps_every_env_and_restores_the_starts(env_id):
    from sa_gym.bench.vector import _BatchFloorRunner

    runner = _BatchFloorRunner(env_id, 3, threads=2)
    vec = runner._vec
    first = vec._env_list[0]
    n_sub = getattr(first, "n_substeps", None) or first._n_sub
    saved = vec._batch.state.copy()
    vec._batch.state[:] = runner._start
    t_start = vec._b_time.copy()  # the clocks of the start states
    vec._batch.state[:] = saved
    if env_id == INDOOR:
        runner.ranges = None
    runner.k = 1
    steps = 0
    while steps < 60 * 3:
        steps += runner.run(0.0)[0]
    since_restore = (runner.k - 1) % runner.RESTORE_EVERY + 1
    assert np.allclose(vec._b_time, t_start + since_restore * n_sub * first.model.opt.timestep, atol=1e-9)
    assert len({tuple(q) for q in vec._b_qpos.round(6).tolist()}) == 3  # three envs, three states
    if env_id == INDOOR:
        beams = len(first.beam_angles)  # every env's laser was cast, and hit the walls
        assert runner.ranges.shape == (3, beams) and ((runner.ranges > 0.0).sum(axis=1) > beams // 2).all()
    runner.close()


def test_ceiling_is_the_floor_against_the_same_reference():
    from sa_gym.bench.vector import RatioRow, _row, format_ratios

    rates = [{"a": 10.0, "ref": 20.0, "floor": 30.0}, {"a": 12.0, "ref": 20.0, "floor": 50.0},
             {"a": 9.0, "ref": 10.0, "floor": 5.0}]
    row = _row("a / ref", rates, "a", "ref", 1.0, "floor")
    assert row.ratio == pytest.approx(0.6) and row.ceiling == pytest.approx(1.5) and row.ceiling_threads is None
    assert _row("a / ref", rates, "a", "ref", 1.0, "floor", "a").ceiling_threads == pytest.approx(0.6)
    assert _row("a / ref", rates, "a", "ref", 1.0).ceiling is None
    table = format_ratios([row, RatioRow("b", 1.0, 2.0, 0.5, 2.0, 3, 1.5), RatioRow("c", 1.0, 2.0, 0.5, None, 3)])
    lines = table.splitlines()
    assert "ceiling" in lines[0] and "1.50x (not ruled out)" in lines[2] and "missed" in lines[2]
    assert "1.50x (out of reach)" in lines[3]
    assert lines[4].rstrip(" |").endswith("-")


def test_vector_results_round_trip_through_json(tmp_path):
    """``sa-gym bench --vector --out``: the figures, the scaling table and the floor, saved with
    the machine, print the same report again when read back."""
    import json

    from sa_gym.bench.envs import write_results
    from sa_gym.training.vec import format_vector_results, vector_results

    results = vector_results(seconds=0.02, num_envs=2, ppo=False, assistance=False, scaling=(1, 2),
                             progress=False)
    assert [(r["num_envs"], r["threads"]) for r in results["scaling"]] == [(1, 1), (1, 2), (2, 1), (2, 2)]
    assert all(r["ceiling"] is not None and r["ratio"] > 0 for r in results["figures"])
    path = write_results(tmp_path / "vector.json", "vector", results)
    data = json.loads(path.read_text())
    assert data["benchmark"] == "vector" and data["machine"]["available_cores"] >= 1
    assert format_vector_results(data) == format_vector_results(results)
    assert "ceiling (1 thread)" in format_vector_results(data)
    for r in results["figures"]:  # the native env figures have a ceiling on their threads, the single env not
        assert (r["ceiling_threads"] is not None) == r["figure"].startswith("native"), r
    assert data["floor_threads_us"] > 0 and "on its" in format_vector_results(data)
