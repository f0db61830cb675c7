"""Metrics of Gao et al. 2016: small hand-computable cases."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from sa_gym.learning.metrics import (
    average_correspondence_rate,
    cluster_agreement,
    correspondence_rate,
    icad,
    micad,
    normalized_entropy,
    paired_t_test,
)


def test_correspondence_rates():
    assert correspondence_rate([1, 1, 2, 1], 1) == 0.75
    assert correspondence_rate(["a", "b"], ["a", "a"]) == 0.5
    # ACR weights trajectories, not way points: (1/4 + 1/1) / 2
    pred = [np.array([0, 1, 1, 1]), np.array([2])]
    assert average_correspondence_rate(pred, [0, 2]) == pytest.approx(0.625)
    acr, ids, rates = average_correspondence_rate(
        [0, 1, 1, 1, 2], [0, 0, 0, 0, 2], trajectory_ids=[7, 7, 7, 7, 3],
        return_per_trajectory=True,
    )
    assert acr == pytest.approx(0.625)
    assert ids.tolist() == [3, 7] and rates.tolist() == [1.0, 0.25]
    with pytest.raises(ValueError, match="same length"):
        average_correspondence_rate([0, 1], [0], trajectory_ids=[0, 0])
    with pytest.raises(ValueError, match="true_component has 2 entries"):
        correspondence_rate([0, 1, 2], [0, 1])


def test_icad_and_micad_hand_computed():
    cluster = np.array([[0.0, 0.0], [2.0, 0.0]])
    assert icad([1.0, 0.0], cluster) == pytest.approx(1.0)
    assert icad([0.0, 0.0], cluster) == pytest.approx(1.0)  # (0 + 2) / 2
    np.testing.assert_allclose(icad([[0.0, 3.0]], cluster), [(3.0 + np.sqrt(13.0)) / 2])
    feats = np.array([[0.0, 0.0], [2.0, 0.0], [10.0, 10.0]])
    labels = np.array([0, 0, 1])
    q = np.array([[1.0, 0.0], [10.0, 13.0]])
    value, per = micad(q, [0, 1], feats, labels, return_per_point=True)
    np.testing.assert_allclose(per, [1.0, 3.0])
    assert value == pytest.approx(2.0)


def test_micad_chunking_is_exact():
    rng = np.random.default_rng(0)
    feats = rng.standard_normal((300, 6))
    labels = rng.integers(0, 4, 300)
    q = rng.standard_normal((50, 6))
    a = rng.integers(0, 4, 50)
    ref = np.array([cdist(q[i : i + 1], feats[labels == a[i]]).mean() for i in range(50)])
    _, per = micad(q, a, feats, labels, chunk_size=7, return_per_point=True)
    np.testing.assert_allclose(per, ref, rtol=1e-12)
    with pytest.raises(ValueError, match="has no points"):
        micad(q[:1], [9], feats, labels)


def test_normalized_entropy():
    np.testing.assert_allclose(normalized_entropy([0.25, 0.25, 0.25, 0.25]), 1.0)
    np.testing.assert_allclose(normalized_entropy([[1.0, 0.0, 0.0], [0.5, 0.5, 0.0]]),
                               [0.0, np.log(2) / np.log(3)])
    np.testing.assert_allclose(normalized_entropy([[1.0], [1.0]]), [0.0, 0.0])  # M = 1
    np.testing.assert_allclose(normalized_entropy([2.0, 2.0], normalize=True), 1.0)
    with pytest.raises(ValueError, match="must sum to 1"):
        normalized_entropy([0.5, 0.6])
    with pytest.raises(ValueError, match="non-negative"):
        normalized_entropy([1.5, -0.5])


def test_cluster_agreement_and_t_test():
    same = cluster_agreement([1, 1, 0, 0], [0, 0, 1, 1])  # a relabelling
    assert same == {"ari": pytest.approx(1.0), "nmi": pytest.approx(1.0)}
    # ARI of [0,0,1,1] vs [0,1,0,1] is -0.5 (hand computed from the contingency table)
    assert cluster_agreement([0, 0, 1, 1], [0, 1, 0, 1])["ari"] == pytest.approx(-0.5)
    a = np.array([1.0, 2.0, 3.0, 4.0])
    b = np.array([0.0, 2.0, 1.0, 3.0])
    d = a - b  # [1, 0, 2, 1]: mean 1, sd sqrt(2/3), t = 1 / (sd / 2)
    res = paired_t_test(a, b)
    assert res.statistic == pytest.approx(2.0 / np.sqrt(2.0 / 3.0))
    assert res.df == 3 and 0 < res.pvalue < 0.2
    assert d.mean() == 1.0
    with pytest.raises(ValueError, match="equal lengths, got len\\(a\\)=4 and len\\(b\\)=3"):
        paired_t_test(a, b[:3])
    with pytest.raises(ValueError, match="at least 2 pairs"):
        paired_t_test([1.0], [2.0])
