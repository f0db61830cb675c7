"""SOGPClassifier: estimator contract, accuracy, probabilities and introspection."""

import pickle
import warnings

import numpy as np
import pytest
from scipy.stats import norm
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel
from sklearn.svm import SVC
from sklearn.utils.estimator_checks import parametrize_with_checks

from sa_gym.learning.metrics import normalized_entropy
from sa_gym.learning.sogp import SOGPClassifier

EXPECTED_FAILED_CHECKS = {
    "check_decision_proba_consistency": (
        "decision_function is the posterior mean mu (Gao et al. 2016, eq. 4) while "
        "predict_proba uses Phi(mu / sqrt(sigma^2(x) + sigma_n^2)): the per-point predictive "
        "variance rescales mu, so ranks ACROSS samples differ by design (the introspection "
        "property); within a sample the argmax of both agrees."
    ),
}


@parametrize_with_checks(
    [SOGPClassifier(random_state=0)],
    expected_failed_checks=lambda est: EXPECTED_FAILED_CHECKS,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def _blobs(n_per=120, n_classes=4, d=6, spread=0.5, seed=0):
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-4, 4, (n_classes, d)) * np.linspace(0.5, 3.0, d)  # mixed units
    y = np.repeat(np.arange(n_classes), n_per)
    X = centers[y] + spread * np.linspace(0.5, 3.0, d) * rng.standard_normal((len(y), d))
    perm = rng.permutation(len(y))
    return X[perm], y[perm], centers


def test_separable_data_high_accuracy_and_valid_probabilities():
    X, y, _ = _blobs(seed=1)
    Xt, yt, _ = _blobs(n_per=50, seed=1)  # same centers (same seed), fresh noise draws
    clf = SOGPClassifier(capacity=100, random_state=0).fit(X, y)
    assert clf.n_basis_ <= 100
    assert np.mean(clf.predict(Xt) == yt) >= 0.97
    P = clf.predict_proba(Xt)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(P >= 0)
    np.testing.assert_array_equal(clf.classes_[P.argmax(axis=1)], clf.predict(Xt))
    mu = clf.decision_function(Xt)
    assert mu.shape == (len(Xt), 4)
    np.testing.assert_array_equal(clf.classes_[mu.argmax(axis=1)], clf.predict(Xt))


def test_probabilities_follow_the_documented_formula():
    X, y, _ = _blobs(n_per=40, n_classes=3, seed=2)
    clf = SOGPClassifier(optimize_hyperparameters=False, capacity=30).fit(X, y)
    Xt = X[:25] + 0.3
    mu, var = clf.predict_latent(Xt)
    z = mu / np.sqrt(var + clf.noise_)
    expected = norm.cdf(z) / norm.cdf(z).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(clf.predict_proba(Xt), expected, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(clf.predict_variance(Xt), var)
    assert np.all(var[:, :1] == var)  # shared basis: one variance for every class


def test_matches_full_gp_one_vs_all_without_pruning():
    """capacity >= n: decision_function equals k^T (K + s2 I)^-1 t^(c) (eq. 4) per class."""
    X, y, _ = _blobs(n_per=30, n_classes=3, seed=3)
    kernel = ConstantKernel(1.2) * RBF(1.5)
    clf = SOGPClassifier(
        kernel=kernel, noise=0.2, optimize_hyperparameters=False, capacity=None
    ).fit(X, y)
    Z = clf.scaler_.transform(X)
    T = np.where(y[:, None] == clf.classes_[None, :], 1.0, -1.0)
    gpr = GaussianProcessRegressor(kernel, alpha=0.2, optimizer=None).fit(Z, T)
    Xt = X[:20] + 0.5
    mean, std = gpr.predict(clf.scaler_.transform(Xt), return_std=True)
    np.testing.assert_allclose(clf.decision_function(Xt), mean, atol=1e-8)
    np.testing.assert_allclose(np.sqrt(clf.predict_variance(Xt)), std, atol=1e-8)


def test_far_from_data_entropy_goes_to_one_while_svc_stays_confident():
    """Introspection (Gao et al. 2016, Table 3): beyond the data the SOGP's distribution goes
    to uniform (k_B(x) -> 0 so mu -> 0), while an RBF SVC with a wide kernel (small gamma, as
    grid searches pick for well separated classes) extrapolates its Platt probabilities."""
    rng = np.random.default_rng(0)
    centers = rng.uniform(-3, 3, (5, 6))
    y = np.repeat(np.arange(5), 80)
    X = centers[y] + rng.standard_normal((len(y), 6))
    clf = SOGPClassifier(capacity=150, random_state=0).fit(X, y)
    Z = clf.scaler_.transform(X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # SVC(probability=True) deprecation
        svc = SVC(kernel="rbf", gamma=0.05, probability=True, random_state=0).fit(Z, y)
    far_z = 4.0 * clf.scaler_.transform(centers)  # beyond each class, away from the data
    far = clf.scaler_.inverse_transform(far_z)
    h_near = normalized_entropy(clf.predict_proba(X))
    h_far = normalized_entropy(clf.predict_proba(far))
    h_svc_far = normalized_entropy(svc.predict_proba(far_z))
    assert h_near.mean() < 0.2
    assert h_far.min() > 0.99
    assert h_svc_far.mean() < 0.8
    very_far = X.mean(axis=0) + 40.0 * X.std(axis=0) * np.sign(rng.standard_normal((20, 6)))
    np.testing.assert_allclose(normalized_entropy(clf.predict_proba(very_far)), 1.0, atol=1e-9)


def test_partial_fit_streaming():
    X, y, _ = _blobs(n_per=60, seed=5)
    # exact: no standardisation, fixed hyperparameters, no pruning -> same as fit
    kw = dict(optimize_hyperparameters=False, standardize=False, capacity=None,
              kernel=ConstantKernel(1.0) * RBF(3.0))
    full = SOGPClassifier(**kw).fit(X, y)
    stream = SOGPClassifier(**kw)
    for start in range(0, len(X), 37):
        stream.partial_fit(X[start : start + 37], y[start : start + 37],
                           classes=np.unique(y) if start == 0 else None)
    np.testing.assert_allclose(stream.decision_function(X), full.decision_function(X),
                               atol=1e-10)
    # defaults (standardisation + evidence on the first batch, pruning): approaches fit
    full = SOGPClassifier(capacity=60, random_state=0).fit(X, y)
    stream = SOGPClassifier(capacity=60, random_state=0)
    stream.partial_fit(X[:120], y[:120], classes=np.unique(y))
    for start in range(120, len(X), 40):
        stream.partial_fit(X[start : start + 40], y[start : start + 40])
    agree = np.mean(stream.predict(X) == full.predict(X))
    assert agree >= 0.97


def test_bad_input_raises_clear_errors():
    X, y, _ = _blobs(n_per=20, n_classes=3, seed=6)
    clf = SOGPClassifier(optimize_hyperparameters=False)
    with pytest.raises(Exception, match="not fitted"):
        clf.predict(X)
    with pytest.raises(ValueError, match="at least 2 classes; got 1 class"):
        SOGPClassifier().fit(X, np.zeros(len(X)))
    with pytest.raises(ValueError, match="classes must be passed on the first call"):
        SOGPClassifier().partial_fit(X, y)
    bad = X.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        SOGPClassifier().fit(bad, y)
    bad[3, 2] = np.inf
    with pytest.raises(ValueError, match="infinity"):
        SOGPClassifier().fit(bad, y)
    clf.fit(X, y)
    with pytest.raises(ValueError, match="X has 5 features, but SOGPClassifier is expecting 6"):
        clf.predict(X[:, :5])
    with pytest.raises(ValueError, match="not in classes_"):
        clf.partial_fit(X[:3], np.array([7, 7, 7]))
    with pytest.raises(ValueError, match="capacity must be a positive integer"):
        SOGPClassifier(capacity=-1).fit(X, y)
    with pytest.raises(ValueError, match="n_hyperparameter_samples must be an integer"):
        SOGPClassifier(n_hyperparameter_samples=1).fit(X, y)


def test_pickle_round_trip_and_determinism():
    X, y, _ = _blobs(n_per=60, seed=7)
    clf = SOGPClassifier(capacity=40, n_hyperparameter_samples=100, shuffle=True,
                         random_state=3).fit(X, y)
    again = SOGPClassifier(capacity=40, n_hyperparameter_samples=100, shuffle=True,
                           random_state=3).fit(X, y)
    np.testing.assert_array_equal(clf.predict_proba(X), again.predict_proba(X))
    restored = pickle.loads(pickle.dumps(clf))
    np.testing.assert_array_equal(restored.predict_proba(X), clf.predict_proba(X))
    np.testing.assert_array_equal(restored.decision_function(X), clf.decision_function(X))


def test_fast_validation_path_gives_the_same_predictions_as_sklearns():
    """The recogniser's per-step path (a finite float64 ndarray of the fitted width) skips
    sklearn's validate_data and StandardScaler.transform; any other input goes through them.
    Both must give bit-identical outputs, and bad input must still be refused."""
    X, y, _ = _blobs(n_per=40)
    clf = SOGPClassifier(capacity=60, random_state=0).fit(X, y)
    Q = X[:7] + 0.1
    fast = clf.predict_proba(Q)  # ndarray float64: fast path
    slow = clf.predict_proba(Q.tolist())  # list: sklearn's validation
    # Exact equality is sound on any CPU: both paths do the same element-wise subtract and
    # divide as StandardScaler.transform (correctly rounded, so SIMD-independent), then the
    # same BLAS calls on C-contiguous arrays of the same shape (identical on default,
    # Haswell, Sandybridge and AVX2-only numpy dispatch).
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_array_equal(clf.scaler_.transform(Q), clf._transform(Q))
    bad = Q.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        clf.predict_proba(bad)
    with pytest.raises(ValueError, match="features"):
        clf.predict_proba(Q[:, :3])
