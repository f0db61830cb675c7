"""TaskRecognizer's novelty detector: the per-way-point scores, the alarm threshold chosen for
a false-alarm rate on tuning data, novel points flagged, determinism and bad input."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from sa_gym.assist import TaskRecognizer
from sa_gym.assist.recognition import NOVELTY_SCORES
from sa_gym.learning import MotionClusterer, SOGPClassifier

CENTRES = np.array([[2.0, 0.0, 0.0, 0.5, 0.0, 0.0], [-2.0, 1.0, 1.0, -0.5, 0.2, 0.0],
                    [0.0, -2.0, -1.0, 0.0, -0.5, 0.3]])


def _blobs(n_per, seed):
    rng = np.random.default_rng(seed)
    X = np.concatenate([c + 0.3 * rng.standard_normal((n_per, 6)) for c in CENTRES])
    return X, np.repeat(np.arange(3), n_per)


def _recognizer(seed=0):
    X, _ = _blobs(80, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # small truncation grid
        return TaskRecognizer(
            clusterer=MotionClusterer(truncations=(3, 6), n_restarts=1, max_iter=100, random_state=seed),
            classifier=SOGPClassifier(capacity=100, n_hyperparameter_samples=100, shuffle=True, random_state=seed),
            random_state=seed).fit(X)


@pytest.fixture(scope="module")
def rec():
    return _recognizer(0)


@pytest.mark.parametrize("score", NOVELTY_SCORES)
def test_threshold_reaches_its_false_alarm_rate_on_the_tuning_data(rec, score):
    X_tune, _ = _blobs(200, seed=1)  # held-out way points of the known patterns
    fa = 0.1
    rec = copy.deepcopy(rec).fit_novelty(X_tune, false_alarm=fa, score=score)
    rate = float(np.mean(rec.is_novel(X_tune)))
    # at most fa of the tuning points above the (1 - fa) quantile, and short of fa by no more than
    # the points tied with the threshold (plus one): saturated probabilities tie (margin 0)
    s = rec.novelty_scores(X_tune)
    ties = int(np.sum(s == rec.novelty_alarm_threshold_))
    assert rate <= fa
    assert rate >= fa - (ties + 1.0) / X_tune.shape[0]
    assert rec.novelty_tuning_false_alarm_ == pytest.approx(rate)
    assert rec.novelty_score_ == score and rec.novelty_false_alarm_ == fa


@pytest.mark.parametrize("score", NOVELTY_SCORES)
def test_points_far_from_every_pattern_are_novel(rec, score):
    X_tune, _ = _blobs(200, seed=1)
    rec = copy.deepcopy(rec).fit_novelty(X_tune, false_alarm=0.05, score=score)
    far = np.full((20, 6), 8.0) + np.random.default_rng(3).standard_normal((20, 6))
    assert rec.is_novel(far).all()
    s_far, s_known = rec.novelty_scores(far), rec.novelty_scores(X_tune)
    assert np.median(s_far) > np.quantile(s_known, 0.95)


def test_score_ranges_and_the_entropy_is_tables_3s(rec):
    X, _ = _blobs(50, seed=2)
    b = rec.recognize_features(X)
    np.testing.assert_allclose(rec.novelty_scores(X, "entropy"), b.normalized_entropy, rtol=1e-12, atol=1e-12)
    for score in ("entropy", "probit_entropy", "variance", "margin"):
        s = rec.novelty_scores(X, score)
        assert s.shape == (X.shape[0],) and np.all((s >= -1e-12) & (s <= 1 + 1e-12)), score
    assert rec.novelty_scores(np.zeros((0, 6)), "density").shape == (0,)


def test_same_seed_same_scores():
    X, _ = _blobs(30, seed=4)
    a, b = _recognizer(5), _recognizer(5)
    for score in NOVELTY_SCORES:
        np.testing.assert_array_equal(a.novelty_scores(X, score), b.novelty_scores(X, score))


def test_fit_forgets_the_alarm_and_partial_fit_keeps_it(rec):
    X_tune, _ = _blobs(50, seed=1)
    r = copy.deepcopy(rec).fit_novelty(X_tune, score="density")
    thr = r.novelty_alarm_threshold_
    r.partial_fit(X_tune[:10])
    assert r.novelty_alarm_threshold_ == thr
    X, _ = _blobs(40, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        r.fit(X)
    assert not hasattr(r, "novelty_alarm_threshold_")
    with pytest.raises(NotFittedError, match="fit_novelty"):
        r.is_novel(X)


def test_bad_input_raises_clear_errors(rec):
    X, y = _blobs(30, seed=1)
    r = copy.deepcopy(rec)
    for fa in (0.0, 1.0, 1.5, True, "0.05"):
        with pytest.raises(ValueError, match=r"false_alarm=.*must be a rate in \(0, 1\)"):
            r.fit_novelty(X, false_alarm=fa)
    with pytest.raises(ValueError, match=r"score='wobble' is not a novelty score"):
        r.fit_novelty(X, score="wobble")
    with pytest.raises(ValueError, match="at least 2 tuning way points"):
        r.fit_novelty(X[:1])
    with pytest.raises(ValueError, match=r"features must be \(n_samples, 6\)"):
        r.novelty_scores(X[:, :4])
    svm = TaskRecognizer(classifier="svm", random_state=0)
    from sa_gym.learning import SVMBaseline

    svm = TaskRecognizer(classifier=SVMBaseline(C_grid=(1.0,), gamma_grid=(0.5,), cv=2, random_state=0),
                         random_state=0).fit(X, cluster_labels=y)
    with pytest.raises(ValueError, match="score='variance' needs a classifier with predict_latent"):
        svm.novelty_scores(X, "variance")
    with pytest.raises(ValueError, match="score='density' needs the recogniser's own DP-GMM"):
        svm.novelty_scores(X, "density")
    assert svm.novelty_scores(X, "entropy").shape == (X.shape[0],)
