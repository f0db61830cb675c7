"""SubgoalHintWrapper: flash-card hints from a learned task structure, followed by a guided novice."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sa_gym.assist import TaskStructure
from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
from sa_gym.envs.excavator.model import ExcavatorGeometry, joint_angles_from_pose
from sa_gym.evaluation.segmentation import DEFAULT_SEGMENTERS, collect_expert_demos, segment_demos
from sa_gym.operators.excavator import ExcavatorNovice, GuidedExcavatorNovice
from sa_gym.wrappers import SubgoalHintWrapper


@pytest.fixture(scope="module")
def demos():
    return collect_expert_demos("two_cycles_30s", 3, seed=0)


@pytest.fixture(scope="module")
def phase_structure(demos):
    """A structure from a perfect (ground-truth) segmentation: independent of the segmenter."""
    labs = [np.asarray(ep.ground_truth["phase_index"][:ep.n_steps], dtype=np.int64) for ep in demos]
    poses = [np.c_[ep.observations["end_effector"][:ep.n_steps], ep.observations["bucket_angle"][:ep.n_steps]]
             for ep in demos]
    fills = [np.asarray(ep.observations["bucket_fill"][:ep.n_steps], dtype=np.float64).reshape(-1) for ep in demos]
    return TaskStructure.from_segmentation(labs, poses, fills=fills)


@pytest.fixture(scope="module")
def learned_structure(demos):
    """A structure learned without ground truth: VGP-NBC (lever-direction map) over the demos."""
    seg, fs, lab = segment_demos(demos, DEFAULT_SEGMENTERS["levers"])
    eps = np.unique(fs.episode)
    return TaskStructure.from_segmentation([lab[fs.episode == e] for e in eps],
                                           [fs.pose[fs.episode == e] for e in eps],
                                           segmenter=seg, feature_kwargs=DEFAULT_SEGMENTERS["levers"]["features"])


def test_check_env_space_and_pickle(phase_structure):
    env = SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the one accepted warning: the checker notes that it is checking a wrapper
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        check_env(env, skip_render_check=True)
    space = env.observation_space["hint"]
    assert space.shape == (9,) and space.dtype == np.float32
    assert set(env.observation_space.spaces) == set(ExcavatorTruckLoadingEnv().observation_space.spaces) | {"hint"}
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs["hint"][0:4], info["hint_target_pose"], rtol=1e-6)
    np.testing.assert_array_equal(obs["hint"][4:8], info["hint_levers"])
    clone = pickle.loads(pickle.dumps(env))
    a = np.array([0.3, -0.2, 0.1, 0.0], np.float32)
    np.testing.assert_array_equal(env.step(a)[0]["hint"], clone.step(a)[0]["hint"])


@pytest.mark.parametrize("track", ["sequence", "cluster"])
def test_hint_follows_the_task_with_a_perfect_structure(phase_structure, track):
    """With the phases as clusters the card must name the phase the env is in most of the time."""
    from sa_gym.operators.excavator import FIG7_VARIANTS, ExcavatorExpert

    env = SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure, track=track)
    op = ExcavatorExpert(cycle_time=FIG7_VARIANTS["two_cycles_30s"]["cycle_time"])
    obs, info = env.reset(seed=5)
    op.reset(seed=5)
    agree, steps = [], []
    for _ in range(400):
        obs, _, term, trunc, info = env.step(op.act(obs, info))
        agree.append(info["hint_cluster"] == info["phase_index"])
        steps.append(info["hint_step"])
        if term or trunc:
            break
    assert np.mean(agree) > 0.8
    if track == "sequence":  # the whole two-cycle sequence was walked step by step, then looped
        assert steps[0] == 0 and max(steps) == phase_structure.n_steps - 1
        moves = [(a, b) for a, b in zip(steps[:-1], steps[1:]) if a != b]
        assert all(b == a + 1 or (a == phase_structure.n_steps - 1 and b == phase_structure.sequence_loop_)
                   for a, b in moves), moves
    else:
        assert set(steps) == {-1}


def test_sequence_card_sends_an_empty_bucket_back_to_dig(phase_structure):
    """Fill-aware sequence: at the dig's end pose with an empty bucket the card goes back to the
    approach (the step before), with a loaded bucket it moves on."""
    st = phase_structure
    dig = int(np.flatnonzero(st.sequence_kinds() > 0)[0])
    q = st.sequence_end_joint_pos_[dig]
    assert st.sequence_advance(dig, q, fill=0.0) == dig - 1
    assert st.sequence_advance(dig, q, fill=float(st.sequence_end_fill_[dig])) == dig + 1

def test_modes_share_the_space_and_zero_their_parts(phase_structure):
    out = {}
    for mode in ("pose+levers", "pose", "none"):
        env = SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure, mode=mode)
        obs, info = env.reset(seed=1)
        obs, *_, info = env.step(np.array([0.0, 0.5, 0.0, 0.0], np.float32))
        assert env.observation_space.contains(obs)
        out[mode] = (obs["hint"], info)
    full, pose, none = out["pose+levers"][0], out["pose"][0], out["none"][0]
    assert np.any(full[4:8] != 0)
    np.testing.assert_array_equal(pose[0:4], full[0:4])
    np.testing.assert_array_equal(pose[8], full[8])
    np.testing.assert_array_equal(pose[4:8], 0)
    np.testing.assert_array_equal(none, 0)
    assert out["none"][1]["hint_cluster"] == out["pose+levers"][1]["hint_cluster"]  # telemetry stays


def test_key_collision_and_bad_arguments(phase_structure):
    env = SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure)
    with pytest.raises(ValueError, match="'hint' already exists"):
        SubgoalHintWrapper(env, phase_structure)
    with pytest.raises(ValueError, match="mode='levers'"):
        SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure, mode="levers")
    with pytest.raises(ValueError, match="window=0"):
        SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure, window=0)
    with pytest.raises(ValueError, match="needs structure.segmenter"):
        SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure, reidentify="segmenter")
    with pytest.raises(ValueError, match="fitted TaskStructure"):
        SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), TaskStructure())
    with pytest.raises(ValueError, match="track='phases'"):
        SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure, track="phases")


def test_guided_novice_ignores_a_blank_card(phase_structure):
    """Mode "none" zeroes the hint: the guided novice then behaves exactly like the unguided one
    (with oracle_hint=False), not like one steering to the pose (0, 0, 0, 0)."""
    runs = []
    for op in (GuidedExcavatorNovice("novice", oracle_hint=False, seed=4), ExcavatorNovice("novice", seed=4)):
        env = SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), phase_structure, mode="none")
        obs, info = env.reset(seed=4)
        op.reset(seed=4)
        acts = []
        for _ in range(300):
            a = op.act(obs, info)
            acts.append(a)
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        runs.append(np.array(acts))
    np.testing.assert_array_equal(runs[0], runs[1])


def _episode(op, seed, structure=None, **kw):
    env = ExcavatorTruckLoadingEnv()
    if structure is not None:
        env = SubgoalHintWrapper(env, structure, **kw)
    obs, info = env.reset(seed=seed)
    op.reset(seed=seed + 1000)
    used_hint = not_oracle = advances = 0
    geom = ExcavatorGeometry()
    card = info.get("hint_cluster")
    for _ in range(3000):
        obs, _, term, trunc, info = env.step(op.act(obs, info))
        advances += int(info.get("hint_cluster") != card)
        card = info.get("hint_cluster")
        if "hint" in obs and op._target is not None:
            used_hint += int(np.allclose(op._target, joint_angles_from_pose(*obs["hint"][0:4], geom), atol=1e-4))
            not_oracle += int(not np.allclose(obs["hint"][0:4], info["target_pose"], atol=1e-3))
        if term or trunc:
            break
    c = info["counters"]
    return {"time": c["completion_time"] if info["success"] else c["time"], "errors": c["erroneous_actions"],
            "used_hint": used_hint, "not_oracle": not_oracle, "advances": advances, "success": info["success"]}


def test_guided_novice_follows_learned_hints(learned_structure):
    """The guided novice steers by the learned flash cards (not the oracle) and reaches them: the
    card advances through at least one cycle's worth of subgoals. Whether the learned cards make
    novices better than unguided ones is the guidance study's question (sa_gym.evaluation.guidance),
    not a unit-test assertion."""
    guided = [_episode(GuidedExcavatorNovice("novice", oracle_hint=False), s, learned_structure) for s in range(3)]
    assert all(g["used_hint"] > 100 and g["not_oracle"] > 100 for g in guided)  # the hint, not the oracle
    assert all(g["advances"] >= len(learned_structure.clusters_) for g in guided), [g["advances"] for g in guided]


@pytest.mark.parametrize("track, reidentify", [("sequence", "pose"), ("cluster", "segmenter")])
def test_bad_actions_raise_at_the_receiving_step_and_leave_no_trace(phase_structure, learned_structure,
                                                                     refusal_check, track, reidentify):
    """Refused before the env steps; the tracker (with the segmenter: its window of levers)
    is left as it was."""
    structure = learned_structure if reidentify == "segmenter" else phase_structure
    cmds = np.random.default_rng(1).uniform(-0.5, 0.5, size=(30, 4))
    refusal_check(lambda: SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), structure, track=track,
                                             reidentify=reidentify, window=5),
                  cmds, "SubgoalHintWrapper", seed=2)


def test_segmenter_reidentification_runs(learned_structure):
    """The segmenter's own models can score the window (lever-direction features of the stream)."""
    env = SubgoalHintWrapper(ExcavatorTruckLoadingEnv(), learned_structure, reidentify="segmenter", window=5,
                             track="cluster")
    obs, info = env.reset(seed=2)
    for _ in range(20):
        obs, *_, info = env.step(np.array([0.0, -0.5, 0.5, 0.2], np.float32))
        assert env.observation_space.contains(obs)
        assert info["hint_cluster"] in learned_structure.clusters_.tolist()
