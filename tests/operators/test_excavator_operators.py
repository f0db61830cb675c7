"""Scripted excavator operators: expert success rate, Fig. 7 paces, novices vs expert, hints."""

from __future__ import annotations

import numpy as np
import pytest

from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
from sa_gym.envs.excavator.model import ExcavatorGeometry, end_effector_pose
from sa_gym.operators.excavator import (
    FIG7_VARIANTS,
    NOVICE_PROFILES,
    ExcavatorExpert,
    ExcavatorNovice,
    ExcavatorNoviceProfile,
    GuidedExcavatorNovice,
    novice_profile,
)

MAX_STEPS = 3000  # the registration's time limit


def run_episode(operator, seed, max_steps=MAX_STEPS, **env_kwargs):
    env = ExcavatorTruckLoadingEnv(**env_kwargs)
    obs, info = env.reset(seed=seed)
    operator.reset(seed=seed + 10_000)
    for _ in range(max_steps):
        obs, _, term, trunc, info = env.step(operator.act(obs, info))
        if term or trunc:
            break
    c = info["counters"]
    return {
        "success": info["success"],
        "cycles": info["cycle"],
        "time": c["completion_time"] if info["success"] else c["time"],
        "actions": c["actions"],
        "errors": c["erroneous_actions"],
    }


def test_expert_completes_two_cycles_in_at_least_95_percent_of_50_episodes():
    results = [run_episode(ExcavatorExpert(), seed) for seed in range(50)]
    ok = [r["success"] and r["cycles"] == 2 for r in results]
    assert np.mean(ok) >= 0.95
    assert np.mean([r["errors"] for r in results]) < 0.5


@pytest.mark.parametrize("name", sorted(FIG7_VARIANTS))
def test_fig7_variants_take_the_papers_durations(name):
    v = FIG7_VARIANTS[name]
    r = run_episode(ExcavatorExpert(cycle_time=v["cycle_time"]), seed=3, **v["env_kwargs"])
    assert r["success"] and r["cycles"] == v["env_kwargs"]["n_cycles"]
    assert r["time"] == pytest.approx(v["total_time"], rel=0.1)


def _lower_phase_lengths(operator, seed, **env_kwargs):
    env = ExcavatorTruckLoadingEnv(**env_kwargs)
    obs, info = env.reset(seed=seed)
    operator.reset(seed=seed)
    phases = [info["phase_index"]]
    for _ in range(MAX_STEPS):
        obs, _, term, trunc, info = env.step(operator.act(obs, info))
        phases.append(info["phase_index"])
        if term or trunc:
            break
    ph = np.asarray(phases)
    b = np.r_[0, np.flatnonzero(ph[1:] != ph[:-1]) + 1, ph.size]
    return [int(e - a) for a, e in zip(b[:-1], b[1:]) if ph[a] == 5]  # 5 = lower


def test_expert_approaches_the_pile_slowly_whatever_its_pace():
    """``approach_time`` keeps the lower phase (approach to the soil) long enough to be a
    motion primitive of its own even in the fast Fig. 7 variant; 0 restores the old pacing."""
    fast = FIG7_VARIANTS["two_cycles_30s"]["cycle_time"]
    slow_approach = _lower_phase_lengths(ExcavatorExpert(cycle_time=fast), seed=1)
    no_approach = _lower_phase_lengths(ExcavatorExpert(cycle_time=fast, approach_time=0.0), seed=1)
    assert min(slow_approach) >= 15  # samples at 10 Hz
    assert max(no_approach) < min(slow_approach)
    T = ExcavatorExpert(cycle_time=fast).segment_durations(
        ExcavatorTruckLoadingEnv().reset(seed=0)[1]["key_poses"])
    assert T[5] == pytest.approx(4.0)


def test_a_slower_expert_takes_longer():
    fast = run_episode(ExcavatorExpert(cycle_time=14.0), seed=0)
    slow = run_episode(ExcavatorExpert(cycle_time=28.0), seed=0)
    assert fast["success"] and slow["success"]
    assert slow["time"] > 1.6 * fast["time"]


def test_novices_are_slower_and_make_more_errors_than_the_expert():
    seeds = range(5)
    expert = [run_episode(ExcavatorExpert(), s) for s in seeds]
    novice = [run_episode(ExcavatorNovice("novice"), s) for s in seeds]
    guided = [run_episode(GuidedExcavatorNovice("novice"), s) for s in seeds]

    def mean(rs, key):
        return float(np.mean([r[key] for r in rs]))

    for rs in (novice, guided):
        assert mean(rs, "time") > 1.5 * mean(expert, "time")
        assert mean(rs, "errors") > mean(expert, "errors") + 2
        assert mean(rs, "actions") > mean(expert, "actions")
    # the paper's Fig. 8 direction: guidance makes novices faster and less error-prone
    assert mean(guided, "time") < mean(novice, "time")
    assert mean(guided, "errors") < mean(novice, "errors")


def test_novices_improve_over_cycles():
    p = NOVICE_PROFILES["novice"]
    q = p.after_cycles(2)
    assert q.hesitation_prob < p.hesitation_prob and q.wrong_lever_prob < p.wrong_lever_prob
    assert q.reaction_delay < p.reaction_delay
    assert p.sequence_knowledge < q.sequence_knowledge < 1.0
    assert p.after_cycles(0) == p


def _fake_obs_info(env_seed=0):
    env = ExcavatorTruckLoadingEnv()
    obs, info = env.reset(seed=env_seed)
    return obs, info


@pytest.mark.parametrize("make", [ExcavatorExpert, lambda: ExcavatorNovice("beginner"),
                                  lambda: GuidedExcavatorNovice("trained")])
def test_operators_read_only_obs_and_info(make):
    """Operators work from copies of (obs, info) alone and return valid levers."""
    obs, info = _fake_obs_info()
    op = make()
    op.reset(seed=0)
    for _ in range(30):
        a = op.act({k: v.copy() for k, v in obs.items()}, dict(info))
        assert a.shape == (4,) and a.dtype == np.float32
        assert np.all(np.abs(a) <= 1.0) and np.all(np.isfinite(a))


def test_operator_noise_is_seeded():
    obs, info = _fake_obs_info()

    def actions(op, seed):
        op.reset(seed=seed)
        return np.array([op.act(obs, info) for _ in range(40)])

    noisy = ExcavatorExpert(lever_noise=0.05)
    np.testing.assert_array_equal(actions(noisy, 1), actions(noisy, 1))
    assert not np.array_equal(actions(noisy, 1), actions(noisy, 2))
    nov = ExcavatorNovice("novice")
    np.testing.assert_array_equal(actions(nov, 5), actions(nov, 5))


def test_guided_novice_follows_an_observation_hint():
    geom = ExcavatorGeometry()
    obs, info = _fake_obs_info()
    q_target = np.array([0.8, 0.7, -1.2, -1.6])
    hint = np.concatenate([end_effector_pose(q_target, geom), [7.0, 7.0]])  # extra entries
    op = GuidedExcavatorNovice(ExcavatorNoviceProfile(hesitation_prob=0.0, wrong_lever_prob=0.0),
                               oracle_hint=False)
    op.reset(seed=0)
    a = op.act(dict(obs, hint=hint.astype(np.float32)), info)
    np.testing.assert_allclose(op._target, q_target, atol=1e-5)
    # the longest full-lever travel here is the swing: the novice starts there, to the left
    assert a[0] > 0.5 and np.all(a[1:] == 0)


def test_guided_novice_without_a_hint_is_the_unguided_novice():
    obs, info = _fake_obs_info()
    info = {k: v for k, v in info.items() if k != "target_pose"}
    a, b = ExcavatorNovice("novice"), GuidedExcavatorNovice("novice", oracle_hint=False)
    a.reset(seed=3)
    b.reset(seed=3)
    for _ in range(30):
        np.testing.assert_array_equal(a.act(obs, info), b.act(obs, info))


def test_guided_novice_uses_the_oracle_target_by_default():
    obs, info = _fake_obs_info()
    op = GuidedExcavatorNovice("novice")
    op.reset(seed=0)
    op.act(obs, info)
    np.testing.assert_allclose(op._target, info["target_joint_pos"], atol=1e-9)


def test_bad_operator_arguments_and_inputs():
    with pytest.raises(ValueError, match="approach_time"):
        ExcavatorExpert(approach_time=-1.0)
    with pytest.raises(ValueError, match="cycle_time"):
        ExcavatorExpert(cycle_time=0.0)
    with pytest.raises(ValueError, match="unknown novice profile"):
        novice_profile("expert")
    with pytest.raises(ValueError, match="wrong_lever_prob"):
        ExcavatorNoviceProfile(wrong_lever_prob=1.5)
    with pytest.raises(ValueError, match="max_levers"):
        ExcavatorNoviceProfile(max_levers=0)
    with pytest.raises(ValueError, match="hint_space"):
        GuidedExcavatorNovice(hint_space="pixels")
    obs, info = _fake_obs_info()
    with pytest.raises(ValueError, match="phase_index"):
        ExcavatorExpert().act(obs, {})
    with pytest.raises(ValueError, match="4 finite numbers"):
        GuidedExcavatorNovice().act(dict(obs, hint=np.array([1.0, np.nan, 0.0, 0.0])), info)
