"""TaskStructure: cluster order, end poses and flash cards from a synthetic segmentation."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from sa_gym.assist import TaskStructure
from sa_gym.envs.excavator.model import ExcavatorGeometry, end_effector_pose

GEOM = ExcavatorGeometry()
# three joint-space key poses visited in the order 7 -> 3 -> 5 -> 7 ...
KEYS_Q = {7: np.array([0.0, 0.3, -1.5, -1.0]), 3: np.array([0.0, 0.6, -1.2, -2.0]),
          5: np.array([1.2, 0.6, -1.2, -2.0])}


def synthetic_demo(order, n=20, rng=None):
    """Straight joint-space moves ending at each cluster's key pose; labels = the cluster."""
    labels, poses = [], []
    q = KEYS_Q[order[-1]]
    for c in order:
        target = KEYS_Q[c]
        for s in np.linspace(0, 1, n + 1)[1:]:
            qs = q + s * (target - q) + (0 if rng is None else rng.normal(0, 1e-3, 4))
            labels.append(c)
            poses.append(end_effector_pose(qs, GEOM))
        q = target
    return np.array(labels), np.array(poses)


def test_structure_from_a_synthetic_segmentation():
    rng = np.random.default_rng(0)
    demos = [synthetic_demo([7, 3, 5, 7, 3, 5], rng=rng), synthetic_demo([7, 3, 5, 7], rng=rng)]
    st = TaskStructure.from_segmentation([d[0] for d in demos], [d[1] for d in demos])
    assert st.clusters_.tolist() == [3, 5, 7]
    # transitions counted by hand: demo 1: 7-3, 3-5, 5-7, 7-3, 3-5; demo 2: 7-3, 3-5, 5-7
    T = {(a, b): int(st.transition_counts_[st.index_of(a), st.index_of(b)]) for a in (3, 5, 7) for b in (3, 5, 7)}
    assert T[(7, 3)] == 3 and T[(3, 5)] == 3 and T[(5, 7)] == 2 and sum(T.values()) == 8
    assert st.order_ == (7, 3, 5)
    assert st.next_cluster(5) == 7 and st.predecessors(3) == (7,)
    # end poses: the mean pose at the segments' last samples = the key poses (small noise)
    for c, q in KEYS_Q.items():
        np.testing.assert_allclose(st.end_poses_[st.index_of(c)], end_effector_pose(q, GEOM), atol=3e-3)
        np.testing.assert_allclose(st.end_joint_pos_[st.index_of(c)], q, atol=1e-2)
    # the pose models re-identify a stretch of each primitive
    lab, poses = synthetic_demo([7, 3, 5])
    for c in (7, 3, 5):
        assert st.identify(poses[lab == c][5:15]) == c
    st2 = pickle.loads(pickle.dumps(st))
    np.testing.assert_array_equal(st2.transition_counts_, st.transition_counts_)


def test_short_segments_are_merged_into_the_previous_one():
    lab = np.array([1] * 10 + [2] * 2 + [1] * 5 + [3] * 10)
    poses = np.tile(end_effector_pose(KEYS_Q[7], GEOM), (lab.size, 1))
    st = TaskStructure.from_segmentation(lab, poses, min_segment_length=3)
    assert st.clusters_.tolist() == [1, 3]
    assert st.transition_counts_.sum() == 1


def test_flash_card_lever_directions_and_advance():
    lab, poses = synthetic_demo([7, 3, 5])
    st = TaskStructure.from_segmentation(lab, poses, lever_deadband=0.05, reach_tolerance=0.1)
    q = KEYS_Q[7] + np.array([0.0, 0.0, 0.03, 0.0])  # near 7's end pose, stick within the deadband
    # in cluster 3 (heading for 3's key pose): boom up (+), stick out (+), bucket curl (-)
    card = st.flash_card(q, 3)
    assert card.cluster == 3 and not card.reached and card.next_cluster == 5
    np.testing.assert_array_equal(card.levers, [0, 1, 1, -1])
    np.testing.assert_allclose(card.target_pose, st.end_poses_[st.index_of(3)])
    assert 0.0 <= card.progress < 0.2
    # at 3's end pose the card moves on to cluster 5: swing left only
    card = st.flash_card(KEYS_Q[3], 3)
    assert card.reached and card.cluster == 5
    np.testing.assert_array_equal(card.levers, [1, 0, 0, 0])
    assert card.progress == pytest.approx(0.0, abs=0.02)
    # halfway along 3 -> 5: progress about one half
    card = st.flash_card(0.5 * (KEYS_Q[3] + KEYS_Q[5]), 5)
    assert card.progress == pytest.approx(0.5, abs=0.05)
    # deadband: a joint error below it gives 0, above it the sign
    np.testing.assert_array_equal(st.lever_directions(np.zeros(4), [0.04, -0.06, 0.2, -0.05]), [0, -1, 1, 0])


def test_bad_input_raises():
    lab, poses = synthetic_demo([7, 3])
    with pytest.raises(ValueError, match="poses\\[0\\] must be a finite"):
        TaskStructure.from_segmentation([lab], [poses[:, :3]])
    with pytest.raises(ValueError, match="same length"):
        TaskStructure.from_segmentation([lab, lab], [poses])
    with pytest.raises(ValueError, match="lever_deadband"):
        TaskStructure(lever_deadband=-1.0)
    st = TaskStructure.from_segmentation(lab, poses)
    with pytest.raises(ValueError, match="cluster 99 is not in this structure"):
        st.flash_card(np.zeros(4), 99)
    with pytest.raises(ValueError, match="joint_pos must be 4 finite"):
        st.flash_card(np.zeros(3), 7)
    with pytest.raises(RuntimeError, match="from_segmentation"):
        TaskStructure().flash_card(np.zeros(4), 7)


def _fill_profile(order, n=20):
    """Bucket fill along synthetic_demo(order): cluster 3 fills (0 -> 0.8), 5 carries, 7 empties."""
    f, level = [], 0.0
    for c in order:
        for s in np.linspace(0, 1, n + 1)[1:]:
            if c == 3:
                f.append(0.8 * s)
            elif c == 7:
                f.append(level * (1 - s))
            else:
                f.append(level)
        level = f[-1]
    return np.array(f)


def test_segment_sequence_keeps_repeated_clusters_apart_and_loops_after_emptying():
    order = [3, 5, 7, 3, 5, 7]
    lab, poses = synthetic_demo(order)
    st = TaskStructure.from_segmentation([lab, lab], [poses, poses], fills=[_fill_profile(order)] * 2)
    assert st.sequence_clusters_.tolist() == order and st.n_steps == 6 and st.n_sequence_demos_ == 2
    assert st.sequence_kinds().tolist() == [1, 0, -1, 1, 0, -1]
    assert st.sequence_loop_ == 3  # after the first emptying step
    for j, c in enumerate(order):
        np.testing.assert_allclose(st.sequence_end_joint_pos_[j], KEYS_Q[c], atol=1e-6)
    card = st.sequence_card(KEYS_Q[7], 0)
    assert card.cluster == 3 and card.next_cluster == 5 and not card.reached
    np.testing.assert_allclose(card.target_pose, st.sequence_end_poses_[0])
    # a pose-only step (5): done when its pose is reached
    assert st.sequence_advance(1, KEYS_Q[3], fill=0.8) == 1
    assert st.sequence_advance(1, KEYS_Q[5], fill=0.8) == 2
    # a filling step (3): pose reached with enough fill -> next; with an empty bucket -> back
    assert st.sequence_advance(3, KEYS_Q[3], fill=0.5) == 4
    assert st.sequence_advance(3, KEYS_Q[3], fill=0.0) == 2
    assert st.sequence_advance(0, KEYS_Q[3], fill=0.0) == 0  # nothing before the first step
    # an emptying step (7): done once the bucket is emptied, wherever the arm is
    assert st.sequence_advance(2, KEYS_Q[5], fill=0.7) == 2
    assert st.sequence_advance(2, KEYS_Q[5], fill=0.05) == 3
    assert st.sequence_advance(5, KEYS_Q[5], fill=0.0) == 3  # the last step loops to the next cycle
    # a spill while carrying (step 4, loaded at its start): back to the approach before the dig
    assert st.sequence_advance(4, KEYS_Q[3], fill=0.1) == 2
    assert st.sequence_advance(4, KEYS_Q[3], fill=0.6) == 4
    with pytest.raises(ValueError, match="step=6"):
        st.sequence_advance(6, KEYS_Q[3], fill=0.0)
    with pytest.raises(ValueError, match="fills must hold"):
        TaskStructure.from_segmentation(lab, poses, fills=np.zeros(3))


def test_segment_sequence_without_fills_advances_on_the_pose_and_uses_the_typical_demo():
    lab, poses = synthetic_demo([7, 3, 5])
    lab2, poses2 = synthetic_demo([7, 3])  # a shorter, untypical demonstration
    st = TaskStructure.from_segmentation([lab, lab2, lab], [poses, poses2, poses])
    assert st.sequence_clusters_.tolist() == [7, 3, 5] and st.n_sequence_demos_ == 2
    assert st.sequence_kinds().tolist() == [0, 0, 0]
    assert st.sequence_advance(1, KEYS_Q[3], fill=0.5) == 2
    assert st.sequence_advance(2, KEYS_Q[5]) == 0  # no emptying step: loop to the start
    assert "sequence" in st.summary() and st.summary()["sequence_end_fill"] == [None, None, None]
