"""TaskRecognizer: the ground-truth component on easy synthetic data, batched == per step,
both classifiers, introspection on unknown patterns, life-long partial_fit, errors, pickle."""

import pickle

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from sa_gym.assist import Recognition, TaskRecognizer
from sa_gym.features import task_feature
from sa_gym.learning import MotionClusterer, SOGPClassifier, SVMBaseline

# Three easy motion patterns (target point s in the robot frame, joystick u):
#   0 "approach": target 2 m ahead, push forward;  1 "follow left": target 0.7 m on the left,
#   push forward;  2 "circle": target 1 m ahead, strafe right while turning left.
PATTERNS = [((2.0, 0.0), (0.8, 0.0, 0.0)), ((0.0, 0.7), (0.8, 0.0, 0.0)),
            ((1.0, 0.0), (0.0, -0.7, 0.6))]


def _pattern_points(k, n, rng):
    s, u = PATTERNS[k]
    pts = np.asarray(s) + 0.08 * rng.standard_normal((n, 2))
    cmd = np.asarray(u) + 0.05 * rng.standard_normal((n, 3))
    return pts, np.clip(cmd, -1, 1)


def _training(n_per=120, seed=0):
    rng = np.random.default_rng(seed)
    X, y = [], []
    for k in range(len(PATTERNS)):
        pts, cmd = _pattern_points(k, n_per, rng)
        X.append(task_feature(pts, cmd))
        y.append(np.full(n_per, k))
    return np.concatenate(X), np.concatenate(y)


def _way_points(n=40, n_distractors=4, seed=1):
    """Way points of random patterns; the true target is one of 1 + n_distractors candidates,
    the others are random points 3.5-8 m behind the robot (no pattern has its target there;
    every coordinate that could separate the patterns is far from the data, so the test does
    not depend on which features the evidence maximisation keeps)."""
    rng = np.random.default_rng(seed)
    M = 1 + n_distractors
    pts = np.empty((n, M, 2))
    u = np.empty((n, 3))
    truth = rng.integers(0, M, n)
    cluster = rng.integers(0, len(PATTERNS), n)
    for i in range(n):
        p, c = _pattern_points(cluster[i], 1, rng)
        pts[i] = np.c_[-rng.uniform(3.5, 8.0, M), rng.uniform(-6.0, 6.0, M)]
        pts[i, truth[i]] = p[0]
        u[i] = c[0]
    return pts, u, truth, cluster


def _sogp():
    return SOGPClassifier(capacity=100, n_hyperparameter_samples=200, shuffle=True,
                          random_state=0)


def _svm():
    return SVMBaseline(C_grid=(1.0, 10.0), gamma_grid=(0.1, 1.0), n_grid_samples=300,
                       random_state=0)


@pytest.fixture(scope="module")
def fitted():
    X, y = _training()
    return {name: TaskRecognizer(classifier=clf(), random_state=0).fit(X, cluster_labels=y)
            for name, clf in (("sogp", _sogp), ("svm", _svm))}


@pytest.mark.parametrize("name", ["sogp", "svm"])
def test_recognizes_the_ground_truth_component_and_cluster(fitted, name):
    rec = fitted[name]
    pts, u, truth, cluster = _way_points()
    hits = [rec.recognize(pts[i], u[i]) for i in range(len(u))]
    comp = np.array([h.component_index for h in hits])
    clus = np.array([h.cluster for h in hits])
    assert np.mean(comp == truth) >= 0.95
    assert np.mean(clus == cluster) >= 0.95
    r = hits[0]
    assert isinstance(r, Recognition)
    assert r.probabilities.shape == (pts.shape[1], 3) and r.features.shape == (pts.shape[1], 6)
    np.testing.assert_allclose(r.probabilities.sum(axis=1), 1.0, atol=1e-9)
    # the score is the max class probability of the chosen component (score="proba")
    assert r.score == pytest.approx(r.cluster_probabilities.max())
    assert r.scores.argmax() == r.component_index
    assert 0.0 <= r.normalized_entropy <= 1.0


@pytest.mark.parametrize("name", ["sogp", "svm"])
def test_batched_equals_per_step(fitted, name):
    rec = fitted[name]
    pts, u, _, _ = _way_points(n=25, seed=5)
    batch = rec.recognize_batch(pts, u)
    assert len(batch) == 25 and batch.probabilities.shape == (25, pts.shape[1], 3)
    for i in range(25):
        one = rec.recognize(pts[i], u[i])
        assert one.component_index == batch.component_index[i]
        assert one.cluster == batch.cluster[i]
        np.testing.assert_allclose(one.probabilities, batch.probabilities[i], rtol=1e-10,
                                   atol=1e-12)
        assert one.normalized_entropy == pytest.approx(batch.normalized_entropy[i], abs=1e-12)
        assert batch[i].component_index == one.component_index
    np.testing.assert_array_equal(batch.chosen_features,
                                  batch.features[np.arange(25), batch.component_index])


def test_sogp_is_uncertain_on_an_unknown_pattern(fitted):
    rec = fitted["sogp"]
    # far from every training pattern: target 8 m behind-right, full reverse + turn
    unknown = task_feature(np.array([[-6.0, -5.0]]), np.array([-1.0, 1.0, -1.0]))
    known = task_feature(np.array([[2.0, 0.0]]), np.array([0.8, 0.0, 0.0]))
    h_unknown = rec.recognize_features(unknown).normalized_entropy[0]
    h_known = rec.recognize_features(known).normalized_entropy[0]
    assert h_unknown > 0.95
    assert h_known < 0.5


def test_mean_score_is_eq4_max_posterior_mean():
    X, y = _training()
    rec = TaskRecognizer(classifier=_sogp(), score="mean").fit(X, cluster_labels=y)
    pts, u, _, _ = _way_points(n=10, seed=2)
    b = rec.recognize_batch(pts, u)
    mu, _ = rec.classifier_.predict_latent(b.features.reshape(-1, 6))
    mu = mu.reshape(10, pts.shape[1], 3)
    np.testing.assert_allclose(b.scores, mu.max(axis=2))
    np.testing.assert_array_equal(b.component_index, mu.max(axis=2).argmax(axis=1))
    np.testing.assert_array_equal(b.cluster, mu[np.arange(10), b.component_index].argmax(axis=1))


def test_max_candidate_distance_excludes_far_candidates(fitted):
    rec = TaskRecognizer(classifier=_svm(), max_candidate_distance=1.0)
    X, y = _training()
    rec.fit(X, cluster_labels=y)
    # the approach pattern's target (2 m ahead) is beyond reach: the near candidate wins
    r = rec.recognize(np.array([[2.0, 0.0], [0.0, 0.7]]), np.array([0.8, 0.0, 0.0]))
    assert r.component_index == 1 and r.scores[0] == -np.inf


def test_fit_clusters_with_the_dpgmm_when_no_labels_are_given():
    X, y = _training(n_per=100)
    clu = MotionClusterer(truncations=(1, 3, 6), n_restarts=1, random_state=0)
    rec = TaskRecognizer(clusterer=clu, classifier=_svm(), random_state=0).fit(X)
    assert rec.n_clusters_ == 3
    from sklearn.metrics import adjusted_rand_score

    assert adjusted_rand_score(y, rec.y_) > 0.95
    assert rec.clusterer_ is not clu  # cloned, the argument is untouched
    assert not hasattr(clu, "labels_")


def test_partial_fit_assign_streams_into_the_sogp():
    X, y = _training()
    rec = TaskRecognizer(classifier=_sogp()).fit(X[::2], cluster_labels=y[::2])
    n_seen = rec.classifier_.gp_.n_seen_
    rec.partial_fit(X[1::2])
    assert rec.classifier_.gp_.n_seen_ == n_seen + len(X[1::2])
    assert rec.X_.shape == X.shape and rec.n_clusters_ == 3  # no new clusters in "assign"
    # without a clusterer, new points are labelled by the classifier: here the true pattern
    np.testing.assert_array_equal(rec.y_[len(X[::2]):], y[1::2])


def test_partial_fit_refit_discovers_a_new_pattern():
    X, y = _training(n_per=100)
    keep = y < 2  # demonstrations of patterns 0 and 1 only
    clu = MotionClusterer(truncations=(1, 3, 6), n_restarts=1, random_state=0)
    rec = TaskRecognizer(clusterer=clu, classifier=_svm(), new_clusters="refit",
                         min_new_cluster_size=50, random_state=0).fit(X[keep])
    assert rec.n_clusters_ == 2
    rec.partial_fit(X[~keep][:30])  # novel, pending: fewer than min_new_cluster_size
    assert len(rec.pending_features_) == 30 and rec.n_refits_ == 0 and rec.n_clusters_ == 2
    rec.partial_fit(X[~keep][30:])
    assert rec.n_refits_ == 1 and len(rec.pending_features_) == 0
    assert rec.n_clusters_ == 3 and rec.X_.shape[0] == X.shape[0]
    # the new pattern now has a cluster of its own
    new = rec.recognize_features(X[~keep]).cluster
    old = rec.recognize_features(X[keep]).cluster
    assert np.unique(new).size == 1 and new[0] not in set(old)


def test_partial_fit_buffer_keeps_novel_points_until_refit():
    X, y = _training(n_per=100)
    keep = y < 2
    clu = MotionClusterer(truncations=(1, 3, 6), n_restarts=1, random_state=0)
    rec = TaskRecognizer(clusterer=clu, classifier=_svm(), new_clusters="buffer",
                         min_new_cluster_size=10, random_state=0).fit(X[keep])
    rec.partial_fit(X[~keep])
    assert len(rec.pending_features_) == (~keep).sum() and rec.n_clusters_ == 2
    rec.refit()
    assert rec.n_clusters_ == 3 and len(rec.pending_features_) == 0


def test_pickle_round_trip(fitted):
    pts, u, _, _ = _way_points(n=8, seed=3)
    for rec in fitted.values():
        clone = pickle.loads(pickle.dumps(rec))
        a, b = rec.recognize_batch(pts, u), clone.recognize_batch(pts, u)
        np.testing.assert_array_equal(a.component_index, b.component_index)
        np.testing.assert_allclose(a.probabilities, b.probabilities, rtol=1e-12)


def test_bad_input_raises_clear_errors(fitted):
    X, y = _training(n_per=20)
    with pytest.raises(NotFittedError, match="not fitted"):
        TaskRecognizer().recognize(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(NotFittedError, match="not fitted"):
        TaskRecognizer().partial_fit(X)
    with pytest.raises(ValueError, match=r"\(n_samples, 6\) task features"):
        TaskRecognizer(classifier=_svm()).fit(X[:, :5], cluster_labels=y)
    with pytest.raises(ValueError, match="NaN"):
        TaskRecognizer(classifier=_svm()).fit(np.where(X == X[0, 0], np.nan, X), cluster_labels=y)
    with pytest.raises(ValueError, match="one label per row"):
        TaskRecognizer(classifier=_svm()).fit(X, cluster_labels=y[:-1])
    with pytest.raises(ValueError, match="at least 2"):
        TaskRecognizer(classifier=_svm()).fit(X, cluster_labels=np.zeros(len(X)))
    with pytest.raises(ValueError, match="classifier='knn'"):
        TaskRecognizer(classifier="knn").fit(X, cluster_labels=y)
    with pytest.raises(TypeError, match="predict_proba"):
        TaskRecognizer(classifier=object()).fit(X, cluster_labels=y)
    with pytest.raises(ValueError, match="score='best'"):
        TaskRecognizer(score="best").fit(X, cluster_labels=y)
    with pytest.raises(ValueError, match="predict_latent"):
        TaskRecognizer(classifier=_svm(), score="mean").fit(X, cluster_labels=y)
    rec = fitted["svm"]
    with pytest.raises(ValueError, match=r"target_points must be \(M, 2\)"):
        rec.recognize(np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"u must be a \(3,\)"):
        rec.recognize(np.zeros((3, 2)), np.zeros(2))
    with pytest.raises(ValueError, match=r"features must be \(N, M, 6\)"):
        rec.recognize_features(np.zeros((4, 3, 5)))
    with pytest.raises(ValueError, match=r"u must be \(N, 3\)"):
        rec.recognize_batch(np.zeros((4, 3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"\(n_samples, 6\)"):
        rec.partial_fit(np.zeros((4, 7)))


class _BrokenClassifier:
    classes_ = np.array([0, 1])

    def fit(self, X, y):
        return self

    def predict_proba(self, X):
        return np.full((len(X), 2), np.nan)


def test_non_finite_probabilities_raise_a_clear_error():
    X, y = _training(n_per=10)
    rec = TaskRecognizer(classifier=_BrokenClassifier())
    rec._make_classifier = lambda seed: _BrokenClassifier()  # no clone for this stub
    rec.fit(X, cluster_labels=y % 2)
    with pytest.raises(ValueError, match="numerically broken"):
        rec.recognize(np.zeros((2, 2)), np.zeros(3))


def test_a_prefit_classifier_through_frozen_estimator_and_latency_helper(fitted):
    from sklearn.frozen import FrozenEstimator

    from sa_gym.bench.learning import recognizer_latency

    X, y = _training()
    inner = fitted["svm"].classifier_
    rec = TaskRecognizer(classifier=FrozenEstimator(inner)).fit(X, cluster_labels=y)
    pts, u, _, _ = _way_points(n=6, seed=4)
    np.testing.assert_array_equal(rec.recognize_batch(pts, u).component_index,
                                  fitted["svm"].recognize_batch(pts, u).component_index)
    F = rec.recognize_batch(pts, u).features
    lat = recognizer_latency(rec, F, n_repeats=5)
    assert lat["n_candidates"] == pts.shape[1] and lat["median_ms"] > 0
