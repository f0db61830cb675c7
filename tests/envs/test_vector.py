"""The native vector envs (``gym.make_vec(id, vectorization_mode="vector_entry_point")``):
env ``i`` equals a single ``gym.make(id)`` env seeded the same way -- observations, rewards,
flags and the whole vector-form info -- over hundreds of steps with resets, on every id.

The reference is gymnasium's own ``SyncVectorEnv`` over ``gym.make`` envs (next-step
autoreset, ``_add_info`` merging): the native env must give what it gives, exactly. Exact
equality is legitimate: each env runs the single env's code, and where the native env
batches NumPy arithmetic across envs it is the same elementwise operations broadcast over the
env axis (heading cosines come from ``math.cos`` per env in both).
"""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import sa_gym
from sa_gym.envs._vector import merge_infos, stack_infos
from sa_gym.envs.excavator.vector import ExcavatorTruckLoadingVectorEnv
from sa_gym.envs.indoor.vector import IndoorTeleopVectorEnv

MAIN_IDS = ("sa_gym/IndoorTeleop-v0", "sa_gym/ExcavatorTruckLoading-v0")
OTHER_IDS = tuple(sorted(set(sa_gym.ENV_IDS) - set(MAIN_IDS)))


def assert_same(a, b, path="info"):
    """``a`` and ``b`` identical: the same keys, dtypes, shapes and values (bit for bit)."""
    if isinstance(b, dict):
        assert isinstance(a, dict) and a.keys() == b.keys(), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in b:
            assert_same(a[k], b[k], f"{path}[{k!r}]")
        return
    if isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray), f"{path}: {type(a).__name__} is not an array"
        assert a.dtype == b.dtype and a.shape == b.shape, f"{path}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        if b.dtype == object:
            for x, y in zip(a.tolist(), b.tolist()):
                assert_same(x, y, path)
        else:  # the bits: -0.0 is not 0.0, and a NaN is the NaN gymnasium writes for a None
            assert a.tobytes() == b.tobytes(), f"{path}: {a} != {b}"
        return
    if isinstance(b, float):
        assert type(a) is float and (a == b or (a != a and b != b)), f"{path}: {a!r} != {b!r}"
        assert math.copysign(1.0, a) == math.copysign(1.0, b), f"{path}: {a!r} != {b!r} (sign of zero)"
        return
    if isinstance(b, tuple):
        assert type(a) is tuple and len(a) == len(b), f"{path}: {a!r} != {b!r}"
        for x, y in zip(a, b):
            assert_same(x, y, path)
        return
    assert type(a) is type(b) and a == b, f"{path}: {a!r} != {b!r}"


def reference(env_id, n, **kwargs):
    return SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)],
                         autoreset_mode=AutoresetMode.NEXT_STEP)


def reset_pair(env_id, n, seed, num_threads=2):
    """A native vector env of ``n`` envs and its reference, both reset with ``seed``."""
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=num_threads)
    ref = reference(env_id, n)
    native.reset(seed=seed)
    ref.reset(seed=seed)
    return native, ref


def held_actions(space, steps, seed, hold=15):
    """Random batched actions, each held for ``hold`` steps (the robots travel, so episodes
    also end by success, not only by the time limit)."""
    rng = np.random.default_rng(seed)
    out, a = [], None
    for t in range(steps):
        if t % hold == 0:
            a = rng.uniform(-1.0, 1.0, space.shape)
        out.append(a)
    return out


def compare(env_id, n, steps, max_episode_steps, seed=3, num_threads=2):
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                          max_episode_steps=max_episode_steps, num_threads=num_threads)
    ref = reference(env_id, n, max_episode_steps=max_episode_steps)
    obs, info = native.reset(seed=seed)
    robs, rinfo = ref.reset(seed=seed)
    assert_same(obs, robs, "reset obs")
    assert_same(info, rinfo, "reset info")
    ends = terminations = 0
    for t, a in enumerate(held_actions(native.action_space, steps, seed)):
        out, rout = native.step(a), ref.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out, rout):
            assert_same(x, y, f"step {t} {name}")
        ends += int(np.sum(out[2] | out[3]))
        terminations += int(np.sum(out[2]))
    native.close()
    ref.close()
    return ends, terminations


@pytest.mark.parametrize("env_id", MAIN_IDS)
def test_main_ids_equal_single_envs_over_500_steps(env_id):
    ends, _ = compare(env_id, n=3, steps=500, max_episode_steps=70)
    assert ends >= 3 * 6  # every env went through several autoresets


@pytest.mark.parametrize("env_id", OTHER_IDS)
def test_every_other_id_equals_single_envs(env_id):
    ends, _ = compare(env_id, n=2, steps=120, max_episode_steps=40, seed=11)
    assert ends >= 2 * 2


def test_indoor_candidates_are_computed_when_read_and_equal_the_eager_ones(monkeypatch):
    """A batch step computes each env's target point only; info["candidates"] computes every
    candidate's when first read, however late, from that step's poses: read after 60 more
    steps (with resets, so that some steps have only part of the batch), they equal the
    reference's, taken at their step."""
    env_id, n = "sa_gym/IndoorTeleop-v0", 4
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=9)
    ref = reference(env_id, n, max_episode_steps=9)
    smap = native.unwrapped._smap
    calls = []
    every = smap.target_points_map_batch
    monkeypatch.setattr(smap, "target_points_map_batch", lambda p: calls.append(1) or every(p))
    native.reset(seed=5)
    ref.reset(seed=5)
    kept, partial, resetting = [], 0, np.zeros(n, bool)
    for t, a in enumerate(held_actions(native.action_space, 60, 5)):
        if t in (2, 5):  # stagger the episodes: later, some envs autoreset while the others step
            mask = np.arange(n) == t % n
            assert_same(native.reset(options={"reset_mask": mask}), ref.reset(options={"reset_mask": mask}))
        out, rout = native.step(a), ref.step(a)
        kept.append((out[4], rout[4]))
        partial += int(resetting.any() and not resetting.all())
        resetting = out[2] | out[3]
    assert partial > 5 and len(calls) == partial  # the stepping envs' candidates merged with the reset ones'
    calls.clear()
    for t, (info, rinfo) in enumerate(kept):
        assert_same(info, rinfo, f"step {t} info")
    assert len(calls) == len(kept) - partial
    native.close()
    ref.close()


def test_successful_episodes_terminate_and_autoreset_alike():
    """Expert operators drive single envs to success (terminated); the native env given the
    same actions gives the same rows, through the same autoresets."""
    from sa_gym.operators import make_operator

    env_id, n = "sa_gym/RobotDocking-v0", 2
    singles = [gym.make(env_id, max_episode_steps=200) for _ in range(n)]
    ops = [make_operator(e, "expert", seed=i) for i, e in enumerate(singles)]
    native = gym.make_vec(env_id, num_envs=n, max_episode_steps=200, num_threads=2)
    obs, _ = native.reset(seed=22)
    last = []
    for i, (e, op) in enumerate(zip(singles, ops)):
        o, info = e.reset(seed=22 + i)
        op.reset(seed=2 + i)
        last.append((o, info, False))
        assert_same({k: v[i] for k, v in obs.items()}, o, f"reset obs {i}")
    terminations = 0
    for t in range(160):
        actions = np.stack([op.act(o, info) for op, (o, info, _) in zip(ops, last)]).astype(np.float64)
        vobs, vrew, vterm, vtrunc, _ = native.step(actions)
        for i, (e, op) in enumerate(zip(singles, ops)):
            if last[i][2]:  # next-step autoreset
                o, info = e.reset()
                op.reset(seed=100 + t)
                r, term, trunc = 0.0, False, False
            else:
                o, r, term, trunc, info = e.step(actions[i])
            last[i] = (o, info, term or trunc)
            assert_same({k: v[i] for k, v in vobs.items()}, o, f"step {t} obs {i}")
            assert (vrew[i], vterm[i], vtrunc[i]) == (r, term, trunc), f"step {t} env {i}"
            terminations += int(term)
    assert terminations >= 1, "no robot docked: the success path went untested"
    native.close()


@pytest.mark.parametrize("vector_class", [IndoorTeleopVectorEnv, ExcavatorTruckLoadingVectorEnv])
def test_thread_count_changes_nothing(vector_class):
    runs = []
    for threads in (1, 3):
        env = vector_class(4, max_episode_steps=40, num_threads=threads)
        assert env.num_threads == threads
        obs, _ = env.reset(seed=7)
        trace = [obs]
        for a in held_actions(env.action_space, 90, 7):
            trace.append(env.step(a))
        runs.append(trace)
        env.close()
    assert_same(runs[0][0], runs[1][0], "reset obs")
    for t, (x, y) in enumerate(zip(runs[0][1:], runs[1][1:])):
        for k in range(5):
            assert_same(x[k], y[k], f"step {t} [{k}]")


@pytest.mark.parametrize("corrupt", [np.nan, 1e12], ids=["non-finite", "mujoco-warning"])
@pytest.mark.parametrize("env_id", MAIN_IDS)
def test_a_physics_failure_is_reported_as_the_single_env_does(env_id, corrupt):
    """A failing env is truncated with the single env's own report, autoresets next step; the
    others go on. The excavator catches a NaN before the step; a velocity of 1e12 makes MuJoCo
    warn (bad qvel) and reset the state during it."""
    native = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", num_threads=2)
    ref = reference(env_id, 3)
    native.reset(seed=1)
    ref.reset(seed=1)
    actions = held_actions(native.action_space, 12, 1)
    for t, a in enumerate(actions):
        if t == 5:  # env 1 meets a non-finite state in this step
            for env in (native.unwrapped.envs[1], ref.envs[1].unwrapped):
                env.data.qvel[0] = corrupt
        out, rout = native.step(a), ref.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out, rout):
            assert_same(x, y, f"step {t} {name}")
        if t == 5:
            assert out[3].tolist() == [False, True, False]
            assert out[4]["_physics_error"].tolist() == [False, True, False]
            for i in range(3):  # the failed env's data too: MuJoCo's reset of it mid-step included
                assert_same_data(native.unwrapped.envs[i].data, ref.envs[i].unwrapped.data, f"step {t} data {i}")
            if "Excavator" in env_id:  # its check before the step, or MuJoCo's during it
                want = "before the step" if corrupt != corrupt else "MuJoCo warning: bad qvel"
                assert want in out[4]["physics_error"][1], out[4]["physics_error"][1]
        if t == 6:
            assert out[4]["_u_exec"].tolist() == [True, False, True]  # env 1 was reset instead


def test_make_vec_defaults_to_the_native_env_with_batched_spaces():
    env = gym.make_vec("sa_gym/IndoorTeleop-v0", num_envs=2)
    assert isinstance(env.unwrapped, IndoorTeleopVectorEnv)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.unwrapped.max_episode_steps == 600  # the registration's
    assert env.action_space.shape == (2, 3)
    assert env.observation_space["laser"].shape == (2, 180)
    assert env.single_observation_space == gym.make("sa_gym/IndoorTeleop-v0").observation_space
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()
    exc = gym.make_vec("sa_gym/ExcavatorTruckLoading-v0", num_envs=2, num_threads=1)
    assert isinstance(exc.unwrapped, ExcavatorTruckLoadingVectorEnv) and exc.action_space.shape == (2, 4)
    exc.close()


def test_reset_mask_resets_only_the_chosen_envs():
    env = IndoorTeleopVectorEnv(3, num_threads=1)
    env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.full((3, 3), 0.5))
    new, info = env.reset(options={"reset_mask": np.array([False, True, False])})
    assert info["_intent"].tolist() == [False, True, False]
    assert np.array_equal(new["pose"][[0, 2]], obs["pose"][[0, 2]])
    assert not np.array_equal(new["pose"][1], obs["pose"][1])
    env.close()


def test_bad_settings_and_inputs_are_named():
    with pytest.raises(ValueError, match="num_envs=0"):
        IndoorTeleopVectorEnv(0)
    with pytest.raises(TypeError, match="num_envs=True"):
        IndoorTeleopVectorEnv(True)
    with pytest.raises(ValueError, match="num_threads=0"):
        IndoorTeleopVectorEnv(2, num_threads=0)
    with pytest.raises(ValueError, match="max_episode_steps=0"):
        IndoorTeleopVectorEnv(2, max_episode_steps=0)
    with pytest.raises(ValueError, match="laser_beams"):
        IndoorTeleopVectorEnv(2, laser_beams=0)  # the single env's own check
    env = IndoorTeleopVectorEnv(2, num_threads=1)
    with pytest.raises(ValueError, match=r"seed=\[1\] has 1 seeds but num_envs=2"):
        env.reset(seed=[1])
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.array([1, 0])})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"Action dimension mismatch. Expected \(2, 3\), found \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.full((2, 3), np.nan))
    env.close()


def test_stack_infos_is_gymnasiums_add_info_in_one_pass():
    infos = [
        {"a": 1, "b": 0.5, "c": True, "d": np.arange(3.0), "e": "x", "f": ("p", "q"), "g": {"h": np.float32(2)}},
        {"a": 2, "b": 1.5, "c": False, "d": np.ones(3), "e": "y", "f": ("p", "q"), "g": {"h": np.float32(3)},
         "only": 7},
    ]
    ids = [0, 2]
    ref = SyncVectorEnv([lambda: gym.make("CartPole-v1") for _ in range(3)])
    expected: dict = {}
    for i, info in zip(ids, infos):
        expected = ref._add_info(expected, info, i)
    assert_same(stack_infos(infos, ids, 3), expected)
    # merging the vector infos of disjoint envs = adding them all
    part = merge_infos(stack_infos(infos[:1], ids[:1], 3), stack_infos(infos[1:], ids[1:], 3))
    assert_same(part, expected)
    ref.close()


def drive_excavators(native, ref, ops, steps, seed, before_step=None):
    """Operators drive the native env and gymnasium's SyncVectorEnv ``ref`` with the same
    actions (from the native env's rows); every step must agree bit for bit. Yields each
    step's native output; ``before_step(t)`` runs before step ``t``."""
    from sa_gym.envs._vector import info_row

    obs, info = native.reset(seed=seed)
    robs, rinfo = ref.reset(seed=seed)
    assert_same(obs, robs, "reset obs")
    assert_same(info, rinfo, "reset info")
    for t in range(steps):
        if before_step is not None:
            before_step(t)
        actions = np.stack([op.act({k: v[i] for k, v in obs.items()}, info_row(info, i))
                            for i, op in enumerate(ops)]).astype(np.float64)
        out, rout = native.step(actions), ref.step(actions)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out, rout):
            assert_same(x, y, f"step {t} {name}")
        obs, info = out[0], out[4]
        for i, op in enumerate(ops):
            if out[2][i] or out[3][i]:
                op.reset(seed=100 + t)
        yield t, out


def assert_same_data(a, b, path):
    """Two MjData alike: the state a step continues from, and the derived fields of the last
    substep (positions, contacts, warnings) that the single env leaves in its data. (Not the
    memory high-water marks, ``maxuse_*``: the vector env's data comes from the batch's, on
    which the laser does not cast.)"""
    for name in ("time", "qpos", "qvel", "act", "ctrl", "qacc_warmstart", "qacc", "xpos", "xquat", "geom_xpos",
                 "actuator_force", "qfrc_constraint"):
        assert_same(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), f"{path}.{name}")
    assert a.ncon == b.ncon, f"{path}.ncon {a.ncon} != {b.ncon}"
    assert_same(a.contact.geom.copy(), b.contact.geom.copy(), f"{path}.contact.geom")
    assert_same(a.contact.dist.copy(), b.contact.dist.copy(), f"{path}.contact.dist")
    assert [(w.lastinfo, w.number) for w in a.warning] == [(w.lastinfo, w.number) for w in b.warning], path


def test_excavators_through_whole_cycles_equal_single_envs():
    """Experts and novices load trucks: digging, pouring into the truck, back onto the pile and
    onto the ground, spill events, completed cycles (new key poses, per-cycle counters), success
    and the autoreset after it. The batched soil, phase and counter code of the native env gives
    what the single envs give, every step, bit for bit."""
    from sa_gym.operators.excavator import ExcavatorExpert, ExcavatorNovice

    env_id, n = "sa_gym/ExcavatorTruckLoading-v0", 4
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=2)
    ref = reference(env_id, n)
    base = native.unwrapped.envs[0]
    speed, dt = base.hydraulics.max_speed, base.control_dt
    ops = [ExcavatorExpert(cycle_time=14.0, control_dt=dt, max_speed=speed, lever_noise=0.05, seed=0),
           ExcavatorNovice("novice", control_dt=dt, max_speed=speed, seed=1),
           ExcavatorExpert(cycle_time=11.0, control_dt=dt, max_speed=speed, seed=2),
           ExcavatorNovice("novice", control_dt=dt, max_speed=speed, seed=3)]
    seen = {"cycles": 0, "successes": 0, "spill_events": 0, "returned": 0.0, "dug": 0.0}
    for _, out in drive_excavators(native, ref, ops, 900, seed=40):
        info = out[4]
        terms = info["reward_terms"]
        seen["successes"] += int(np.sum(out[2]))
        seen["spill_events"] += int(np.sum(info["spill"] & info["_spill"]))
        seen["dug"] += float(np.sum(terms["dig"][terms["dig"] > 0]))
        seen["returned"] += float(np.sum(terms["dig"] < 0))
        counters = info["counters"]  # a cycle just completed: its clock restarted, past cycle 0
        seen["cycles"] += int(np.sum((counters["current_cycle_time"] == 0.0) & (info["cycle"] > 0) & info["_cycle"]))
    native.close()
    ref.close()
    # every path of the batched step was taken
    assert seen["successes"] >= 1 and seen["spill_events"] >= 1 and seen["returned"] >= 1, seen
    assert seen["cycles"] >= 2 and seen["dug"] > 0, seen


def test_excavator_steps_from_perturbed_states_equal_single_envs():
    """Every few steps the soil, phase, contact and lever state of each env is set to random
    values, the same in the native env (through ``envs``, which the next step reads back) and in
    the single envs; the steps after it still agree bit for bit. This reaches the branches a
    driven run rarely takes (a second spill event in an episode, a phase left by reaching its
    pose, a full or empty bucket in the soil)."""
    from sa_gym.operators.excavator import ExcavatorExpert

    env_id, n = "sa_gym/ExcavatorTruckLoading-v0", 6
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=2)
    ref = reference(env_id, n)
    base = native.unwrapped.envs[0]
    ops = [ExcavatorExpert(cycle_time=12.0 + i, control_dt=base.control_dt, max_speed=base.hydraulics.max_speed,
                           lever_noise=0.3, seed=i) for i in range(n)]
    rng = np.random.default_rng(5)

    def perturb(t):
        if t % 5:
            return
        for i in range(n):
            draw = dict(fill=float(rng.choice([0.0, 0.04, 0.3, 0.99, 1.0, rng.uniform()])),
                        spill_run=float(rng.choice([0.0, 0.01, 0.05])), spill_counted=bool(rng.integers(2)),
                        phase=int(rng.integers(6)), contact=[bool(rng.integers(2)), bool(rng.integers(2))],
                        levers=rng.integers(-1, 2, 4).tolist(), truck_load=float(rng.uniform(0.0, 1.3)),
                        pile_height=float(rng.uniform(0.11, 0.15)), success=bool(rng.uniform() < 0.05))
            for env in (native.unwrapped.envs[i], ref.envs[i].unwrapped):
                if env.soil is None:
                    continue
                env.soil.fill, env.soil.spill_run = draw["fill"], draw["spill_run"]
                env.soil.spill_counted = draw["spill_counted"]
                env._phase, env._contact = draw["phase"], list(draw["contact"])
                env._counters._lever_state = list(draw["levers"])
                env.soil.truck_load, env.soil.pile_height = draw["truck_load"], draw["pile_height"]
                env._success = draw["success"]

    for t, _ in drive_excavators(native, ref, ops, 600, seed=9, before_step=perturb):
        if t % 50 == 7:  # what the envs hold between steps is their current state
            assert native.get_attr("phase") == ref.get_attr("phase")
            assert [c.as_dict() for c in native.get_attr("_counters")] == [c.as_dict() for c in ref.get_attr("_counters")]
            for i in range(n):
                a, b = native.unwrapped.envs[i], ref.envs[i].unwrapped
                assert_same(dataclasses.asdict(a.soil), dataclasses.asdict(b.soil), f"step {t} soil {i}")
                assert_same((tuple(a._tip_prev), a._contact == b._contact, a._cycle, a._success, a._phase),
                            (tuple(b._tip_prev), True, b._cycle, b._success, b._phase), f"step {t} state {i}")
                assert_same(a._last_obs, b._last_obs, f"step {t} last obs {i}")
                assert_same(a._counters._lever_state == b._counters._lever_state, True, f"step {t} levers {i}")
                assert_same_data(a.data, b.data, f"step {t} data {i}")
    native.close()
    ref.close()


def test_the_tabulated_phase_machine_is_next_phase():
    """The excavator vector env's phase step (``next_phase`` tabulated) gives ``next_phase``'s
    answer for random inputs, thresholds hit exactly included."""
    from sa_gym.envs.excavator.phases import PhaseParams, next_phase
    from sa_gym.envs.excavator.vector import next_phases, phase_table

    rng = np.random.default_rng(0)
    for params in (PhaseParams(), PhaseParams(loaded_fill=0.6, empty_fill=0.2, swing_tolerance=0.4)):
        lf, ef, tol = params.loaded_fill, params.empty_fill, params.swing_tolerance
        k = 4000
        phase = rng.integers(0, 6, k)
        in_soil, pouring, reached = (rng.integers(0, 2, k).astype(bool) for _ in range(3))
        fill = rng.choice([0.0, ef, lf, 1.0, np.nextafter(ef, 0), np.nextafter(lf, 0)], k)
        fill[: k // 2] = rng.uniform(0, 1, k // 2)
        offset = rng.choice([0.0, tol, -tol, np.nextafter(tol, 0), -np.nextafter(tol, 0), 3.0, -3.0], k)
        offset[: k // 2] = rng.uniform(-3, 3, k // 2)
        got = next_phases(phase_table(params), phase, in_soil, fill, offset, pouring, reached,
                          (lf, ef, tol, params.pose_tolerance))
        want = [next_phase(int(p), in_soil=bool(s), fill=float(f), swing_offset=float(o), pouring_to_truck=bool(t),
                           reached=bool(r), params=params)
                for p, s, f, o, t, r in zip(phase, in_soil, fill, offset, pouring, reached)]
        assert got.tolist() == want


def test_sum_terms_is_the_single_envs_sum_on_this_python():
    """Rewards of the vector envs: per env exactly ``sum()`` of the terms, whatever this
    Python's ``sum`` does with floats (left to right before 3.12, compensated from 3.12)."""
    from sa_gym.envs._vector import sum_terms

    rng = np.random.default_rng(1)
    terms = [rng.normal(0, 10.0 ** e, 500) for e in (8, 0, -8, 3, -3, 0)]
    terms[1][:50] = -0.0
    for t in terms:
        t[50:60] = 0.0
    want = [sum(row) for row in zip(*(t.tolist() for t in terms))]
    assert_same(tuple(np.asarray(sum_terms(terms)).tolist()), tuple(want), "rewards")


def test_excavator_completion_time_typed_as_gymnasium_types_it_across_resets():
    """``counters.completion_time`` is None before success and a float after: when env 0
    autoresets (None) in the step env 1 succeeds (a float), gymnasium types the key by env 0 (an
    object array); the native env's merged info must too, and the other way round."""
    env_id = "sa_gym/ExcavatorTruckLoading-v0"
    native = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", num_threads=1)
    ref = reference(env_id, 2)
    native.reset(seed=0)
    ref.reset(seed=0)

    def finish_a_cycle_loaded(i):  # the next step completes a cycle with the load target reached
        for env in (native.unwrapped.envs[i], ref.envs[i].unwrapped):
            env._phase, env.soil.fill, env.soil.truck_load = 3, 0.0, 2.0

    a = np.zeros((2, 4))
    kinds = []
    for t, i in enumerate((0, 1, None, 0)):
        if i is not None:
            finish_a_cycle_loaded(i)
        out, rout = native.step(a), ref.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out, rout):
            assert_same(x, y, f"step {t} {name}")
        kinds.append(out[4]["counters"]["completion_time"].dtype.kind)
    assert kinds == ["f", "O", "O", "f"], kinds  # typed by env 0: a float, then None (reset), ...
    native.close()
    ref.close()


def test_excavator_settings_set_on_every_env_are_taken_over_and_differing_ones_refused():
    """The batch steps every env with one setting: one set on all envs (``set_attr``) is taken
    over at the next step; envs that differ are refused, naming the setting."""
    env_id = "sa_gym/ExcavatorTruckLoading-v0"
    native = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", num_threads=1)
    ref = reference(env_id, 2)
    native.reset(seed=0)
    ref.reset(seed=0)
    for v in (native, ref):
        v.set_attr("terminate_on_success", False)
    for env in (native.unwrapped.envs[0], ref.envs[0].unwrapped):
        env._phase, env.soil.fill, env.soil.truck_load = 3, 0.0, 2.0
    out, rout = native.step(np.zeros((2, 4))), ref.step(np.zeros((2, 4)))
    assert out[4]["success"].tolist() == [True, False] and not out[2].any()
    for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out, rout):
        assert_same(x, y, f"{name}")
    native.unwrapped.envs[1]._w = (2.0,) + native.unwrapped.envs[1]._w[1:]
    with pytest.raises(ValueError, match=r"envs\[0\] and envs\[1\] differ in _w"):
        native.step(np.zeros((2, 4)))
    native.close()
    ref.close()


def test_excavator_model_edits_through_envs_are_stepped():
    """Each env's physics runs on that env's own model: a model edited through ``envs`` (here
    the boom's damping of env 1) is what the next steps simulate, as in a single env."""
    native, ref = reset_pair("sa_gym/ExcavatorTruckLoading-v0", 2, seed=4)
    actions = held_actions(native.action_space, 60, 4, hold=10)
    for a in actions[:20]:
        native.step(a)
        ref.step(a)
    for env in (native.unwrapped.envs[1], ref.envs[1].unwrapped):
        env.model.dof_damping[1] *= 5.0
    before = native.unwrapped.envs[0].data.qpos.copy(), native.unwrapped.envs[1].data.qpos.copy()
    for t, a in enumerate(actions[20:]):
        out, rout = native.step(a), ref.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out, rout):
            assert_same(x, y, f"step {t} {name}")
    for i in range(2):
        assert_same_data(native.unwrapped.envs[i].data, ref.envs[i].unwrapped.data, f"data {i}")
    assert not np.array_equal(before[1], native.unwrapped.envs[1].data.qpos)
    native.close()
    ref.close()


@pytest.mark.parametrize("env_id", MAIN_IDS)
def test_the_envs_data_is_the_single_envs_after_steps_and_resets(env_id):
    """What ``envs[i].data`` holds is what the single env's data holds: after steps (the
    batch's data written back whole, derived fields included) and after a reset of some envs
    (their own data, from the reset, is the newer)."""
    native, ref = reset_pair(env_id, 3, seed=2)
    actions = held_actions(native.action_space, 40, 2, hold=8)

    def same(when):
        for i in range(3):
            assert_same_data(native.unwrapped.envs[i].data, ref.envs[i].unwrapped.data, f"{when}: data {i}")

    for a in actions[:30]:
        native.step(a)
        ref.step(a)
    mask = np.array([False, True, False])
    for v in (native, ref):
        v.reset(seed=[None, 9, None], options={"reset_mask": mask})
    same("after 30 steps and resetting env 1")
    for a in actions[30:]:
        native.step(a)
        ref.step(a)
    same("after 10 more steps")
    native.close()
    ref.close()


def test_a_model_of_another_layout_is_refused_by_name():
    native = gym.make_vec("sa_gym/IndoorTeleop-v0", num_envs=2, vectorization_mode="vector_entry_point",
                          num_threads=1)
    native.reset(seed=0)
    native.unwrapped.envs[1].model = gym.make("sa_gym/IndoorTeleop-v0", scenario="cluttered").unwrapped.model
    with pytest.raises(ValueError, match="model 1 .*another layout.*edit the models' parameters in place"):
        native.step(np.zeros((2, 3)))
    native.close()


def test_indoor_settings_and_models_changed_through_envs_are_stepped():
    """Speeds set per env, a static geom moved in one env's model and a laser setting changed on
    every env, all through ``envs``: the next steps are what the single envs give. A setting the
    batch reads once for all envs that differs between them is refused, naming it."""
    native, ref = reset_pair("sa_gym/IndoorTeleop-v0", 3, seed=6)
    actions = held_actions(native.action_space, 60, 6, hold=6)

    def run(steps):
        for t, a in enumerate(steps):
            out, rout = native.step(a), ref.step(a)
            for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), out, rout):
                assert_same(x, y, f"step {t} {name}")

    run(actions[:10])
    singles = [ref.envs[i].unwrapped for i in range(3)]
    for envs in (native.unwrapped.envs, singles):
        envs[0].max_linear_speed = 0.25
        envs[1].max_angular_speed = 0.5
        m = envs[2].model
        m.geom_pos[m.geom_bodyid == 0, 0] += 0.3  # every static geom 0.3 m east: the laser sees it
    run(actions[10:30])
    for v in (native, ref):
        v.set_attr("laser_noise_std", 0.05)
    run(actions[30:45])
    native.unwrapped.envs[1].laser_noise_std = 0.0
    with pytest.raises(ValueError, match=r"envs\[0\] and envs\[1\] differ in laser_noise_std"):
        native.step(actions[45])
    native.close()
    ref.close()
