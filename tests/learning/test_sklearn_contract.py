"""The scikit-learn estimator contract of KRLS, VectorGP, VGPNBC, SVMBaseline and
GaussianMixtureRegressor: ``parametrize_with_checks`` and model selection without a scorer.

(``SparseOnlineGP`` and ``SOGPClassifier`` are checked in their own test files.)
"""

import numpy as np
import pytest
from sklearn.base import clone, is_classifier, is_regressor
from sklearn.gaussian_process.kernels import RBF
from sklearn.metrics import accuracy_score, r2_score
from sklearn.model_selection import (
    GridSearchCV,
    KFold,
    StratifiedKFold,
    cross_val_score,
)
from sklearn.utils.estimator_checks import parametrize_with_checks

from sa_gym.learning import (
    KRLS,
    VGPNBC,
    GaussianMixtureRegressor,
    SVMBaseline,
    VectorGP,
)

SMALL_SVM = dict(C_grid=[1.0], gamma_grid=[0.3], random_state=0)  # LIBSVM's probability CV is seeded

# One line per check that cannot apply to that configuration, with the reason.
_EXPECTED_FAILURES = {
    # An online segmenter: on the checks' i.i.d. 200-sample 10-D stream, VGPNBC() splits the
    # data into primitives and its current model (dictionary capped at 50) explains its own
    # segment only: R^2 over the whole training set 0.14, below the check's 0.5. With a
    # smoother kernel (VGPNBC(kernel=RBF(3.0)), slow checks below) R^2 is 0.77 and it passes.
    "VGPNBC": {
        "check_regressors_train": "online segmenter: the current primitive's model does not "
        "explain the whole i.i.d. training stream (R^2 0.14 < 0.5 by design)",
    },
    # The paper's LIBSVM baseline: predict is the one-vs-one vote of the decision values,
    # predict_proba LIBSVM's Platt scaling with internal CV and pairwise coupling; the two
    # disagree on points near a boundary (1 of 200 here), LIBSVM's documented behaviour.
    # probability_method="sigmoid" (argmax of calibrated probabilities) passes.
    "SVMBaseline-libsvm": {
        "check_classifiers_train": "LIBSVM's predict (one-vs-one vote) and predict_proba "
        "(Platt scaling + pairwise coupling) can disagree near a boundary",
    },
}


def _expected_failures(estimator):
    name = type(estimator).__name__
    if name == "VGPNBC" and estimator.kernel is None:
        return _EXPECTED_FAILURES["VGPNBC"]
    if name == "SVMBaseline" and estimator.probability_method == "libsvm":
        return _EXPECTED_FAILURES["SVMBaseline-libsvm"]
    return {}


CHECKED = [
    KRLS(),
    VectorGP(),
    VGPNBC(),
    SVMBaseline(**SMALL_SVM),
    GaussianMixtureRegressor(),
]
# The configurations that pass the checks the defaults are expected to fail (~1.5 min).
CHECKED_SLOW = [
    VGPNBC(kernel=RBF(3.0)),
    SVMBaseline(**SMALL_SVM, probability_method="sigmoid"),
]


@parametrize_with_checks(CHECKED, expected_failed_checks=_expected_failures)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


@pytest.mark.slow
@parametrize_with_checks(CHECKED_SLOW, expected_failed_checks=_expected_failures)
def test_sklearn_estimator_checks_other_configurations(estimator, check):
    check(estimator)


def _regression_data(n=90, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 2))
    y = np.sin(2 * X[:, 0]) + X[:, 1] ** 2 + 0.05 * rng.standard_normal(n)
    return X, y


def _classification_data(n_per=30, seed=0):
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(3), n_per)
    X = np.array([[0.0, 0.0], [2.5, 0.0], [0.0, 2.5]])[y] + rng.standard_normal((len(y), 2))
    return X, y


# (estimator, a small grid) for model selection; regressors first.
SELECTION = [
    (KRLS(kernel=RBF(0.5)), {"ald_threshold": [1e-3, 1e-1]}),
    (VectorGP(kernel=RBF(0.5)), {"noise": [1e-2, 1e-1]}),
    (VGPNBC(kernel=RBF(0.5), noise=0.01), {"eta": [0.5, 5.0]}),
    (GaussianMixtureRegressor(random_state=0), {"n_components": [1, 2]}),
    (SVMBaseline(**SMALL_SVM), {"probability_method": ["libsvm", "sigmoid"]}),
]
_IDS = [type(est).__name__ for est, _ in SELECTION]


@pytest.mark.parametrize("estimator, grid", SELECTION, ids=_IDS)
def test_cross_val_score_without_a_scorer_is_the_default_score(estimator, grid):
    """``cross_val_score`` without ``scoring`` uses ``estimator.score``: R^2 of ``predict``
    for the regressors (``is_regressor``), accuracy for the classifier."""
    if is_classifier(estimator):
        X, y = _classification_data()
        cv, metric = StratifiedKFold(3, shuffle=True, random_state=0), accuracy_score
    else:
        assert is_regressor(estimator)
        X, y = _regression_data()
        cv, metric = KFold(3, shuffle=True, random_state=0), r2_score
    scores = cross_val_score(estimator, X, y, cv=cv, error_score="raise")
    expected = [metric(y[test], clone(estimator).fit(X[train], y[train]).predict(X[test]))
                for train, test in cv.split(X, y)]
    np.testing.assert_allclose(scores, expected, rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(scores))


@pytest.mark.parametrize("estimator, grid", SELECTION, ids=_IDS)
def test_grid_search_without_a_scorer(estimator, grid):
    X, y = _classification_data() if is_classifier(estimator) else _regression_data()
    search = GridSearchCV(estimator, grid, cv=3, error_score="raise").fit(X, y)
    name, values = next(iter(grid.items()))
    assert search.best_params_[name] in values
    means = search.cv_results_["mean_test_score"]
    assert means.shape == (len(values),) and np.all(np.isfinite(means))
    assert search.best_score_ == means.max()
    # refit on all rows with the chosen value; its predictions are the search's
    best = clone(estimator).set_params(**search.best_params_).fit(X, y)
    np.testing.assert_allclose(search.predict(X), best.predict(X), rtol=1e-12, atol=1e-12)
