"""Tests for Gaussian mixture regression (sa_gym.learning.gmr)."""

import pickle

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from sklearn.exceptions import NotFittedError
from sklearn.mixture import GaussianMixture

from sa_gym.learning.gmr import GaussianMixtureRegressor

IX, IY = [3, 0], [1, 4, 2]  # deliberately unordered, non-contiguous


def random_spd(rng, d, scale=1.0):
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T + d * np.eye(d) * 0.2)


def conditional_reference(mu, S, ix, iy, x):
    """Textbook Gaussian conditioning with explicit inverses (Bishop PRML Eqs. 2.81-2.82)."""
    Sxx_inv = np.linalg.inv(S[np.ix_(ix, ix)])
    m = mu[iy] + S[np.ix_(iy, ix)] @ Sxx_inv @ (x - mu[ix])
    C = S[np.ix_(iy, iy)] - S[np.ix_(iy, ix)] @ Sxx_inv @ S[np.ix_(ix, iy)]
    return m, C


@pytest.fixture()
def two_components():
    rng = np.random.default_rng(1)
    means = np.stack([np.zeros(5), np.full(5, 40.0)])
    covs = np.stack([random_spd(rng, 5), random_spd(rng, 5, 0.5)])
    return np.array([0.3, 0.7]), means, covs


def test_single_gaussian_matches_closed_form():
    rng = np.random.default_rng(0)
    mu, S = rng.normal(size=5), random_spd(rng, 5)
    g = GaussianMixtureRegressor([1.0], mu[None], S[None], IX, IY).fit()
    X = rng.normal(size=(7, 2)) * 2
    mean, cov = g.predict(X, return_cov=True)
    for x, m, c in zip(X, mean, cov):
        m_ref, c_ref = conditional_reference(mu, S, IX, IY, x)
        np.testing.assert_allclose(m, m_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(c, c_ref, rtol=1e-10, atol=1e-12)
    assert mean.shape == (7, 3) and cov.shape == (7, 3, 3)


def test_conditional_matches_monte_carlo_slice():
    """Independent of the formula: samples of the joint with x near x0 have the predicted
    conditional mean (a loose statistical check)."""
    rng = np.random.default_rng(5)
    mu = np.array([0.0, 1.0, -1.0])
    S = np.array([[1.0, 0.6, 0.2], [0.6, 2.0, -0.5], [0.2, -0.5, 1.5]])
    Z = rng.multivariate_normal(mu, S, size=400_000)
    sel = np.abs(Z[:, 0] - 0.5) < 0.02
    g = GaussianMixtureRegressor([1.0], mu[None], S[None], [0], [1, 2]).fit()
    m, c = (a[0] for a in g.predict([[0.5]], return_cov=True))
    np.testing.assert_allclose(m, Z[sel, 1:].mean(axis=0), atol=0.05)
    np.testing.assert_allclose(c, np.cov(Z[sel, 1:].T), atol=0.1)


def test_responsibilities_match_scipy(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY).fit()
    rng = np.random.default_rng(2)
    X = rng.normal(size=(6, 2)) * 20 + 20
    dens = np.stack(
        [
            w[k] * multivariate_normal(means[k, IX], covs[k][np.ix_(IX, IX)]).pdf(X)
            for k in range(2)
        ],
        axis=1,
    )
    ref = dens / dens.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(g.responsibilities(X), ref, rtol=1e-8, atol=1e-300)


def test_mixture_near_each_component_equals_it(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY).fit()
    for k in range(2):
        x = means[k, IX] + 0.3
        m, c = (a[0] for a in g.predict(x[None], return_cov=True))
        m_ref, c_ref = conditional_reference(means[k], covs[k], IX, IY, x)
        np.testing.assert_allclose(m, m_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(c, c_ref, rtol=1e-9, atol=1e-9)


def test_given_cluster_or_one_hot_probabilities(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY).fit()
    X = np.array([[20.0, 20.0], [0.0, 1.0], [40.0, 39.0]])  # also ambiguous points
    for k in range(2):
        onehot = np.eye(2)[k]
        m1, c1 = g.predict(X, return_cov=True, cluster=k)
        m2, c2 = g.predict(X, return_cov=True, cluster_proba=np.tile(onehot, (3, 1)))
        np.testing.assert_allclose(m1, m2)
        np.testing.assert_allclose(c1, c2)
        for x, m, c in zip(X, m1, c1):
            m_ref, c_ref = conditional_reference(means[k], covs[k], IX, IY, x)
            np.testing.assert_allclose(m, m_ref, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(c, c_ref, rtol=1e-9, atol=1e-9)
    # per-point clusters
    m = g.predict(X, cluster=np.array([0, 1, 1]))
    np.testing.assert_allclose(m[1], g.predict(X[1:2], cluster=1)[0])


def test_mixed_probabilities_law_of_total_covariance(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY).fit()
    x = np.array([10.0, 12.0])
    p = np.array([0.25, 0.75])
    m, c = (a[0] for a in g.predict(x[None], return_cov=True, cluster_proba=p * 4))  # renormalised
    refs = [conditional_reference(means[k], covs[k], IX, IY, x) for k in range(2)]
    m_ref = sum(p[k] * refs[k][0] for k in range(2))
    second = sum(p[k] * (refs[k][1] + np.outer(refs[k][0], refs[k][0])) for k in range(2))
    np.testing.assert_allclose(m, m_ref, rtol=1e-10)
    np.testing.assert_allclose(c, second - np.outer(m_ref, m_ref), rtol=1e-7, atol=1e-8)


def test_predict_components_and_far_points_are_stable(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY).fit()
    X = np.array([[1e4, -1e4], [-5e3, 3e3]])
    H = g.responsibilities(X)
    assert np.all(np.isfinite(H)) and np.allclose(H.sum(axis=1), 1.0)
    mean, cov = g.predict(X, return_cov=True)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    mu_k, cov_k = g.predict_components(X)
    assert mu_k.shape == (2, 2, 3) and cov_k.shape == (2, 3, 3)


def test_zero_weight_component_is_ignored(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor([1.0, 0.0], means, covs, IX, IY).fit()
    x = means[1, IX][None]  # at the zero-weight component's mean
    np.testing.assert_allclose(g.predict(x), g.predict(x, cluster=0))


def test_from_mixture_sklearn_and_motion_clusterer():
    rng = np.random.default_rng(4)
    X = np.concatenate([rng.normal(size=(200, 3)), rng.normal(size=(200, 3)) + 6])
    X[:, 2] += 2.0 * X[:, 0]  # output depends on the input
    gm = GaussianMixture(2, random_state=0).fit(X)
    g = GaussianMixtureRegressor.from_mixture(gm, [0, 1], [2])
    pred = g.predict(X[:, :2])
    assert np.mean((pred[:, 0] - X[:, 2]) ** 2) < 1.5

    from sa_gym.learning.dpgmm import MotionClusterer

    mc = MotionClusterer(truncations=(1, 4), n_restarts=1, random_state=0).fit(X)
    g2 = GaussianMixtureRegressor.from_mixture(mc, [0, 1], [2])
    assert g2.n_components == mc.n_clusters_
    assert np.mean((g2.predict(X[:, :2])[:, 0] - X[:, 2]) ** 2) < 1.5
    with pytest.raises(TypeError, match="fit it first"):
        GaussianMixtureRegressor.from_mixture(MotionClusterer(), [0], [1])
    with pytest.raises(ValueError, match="full covariances"):
        GaussianMixtureRegressor.from_mixture(
            GaussianMixture(2, covariance_type="diag", random_state=0).fit(X), [0], [1]
        )


def test_pickle_round_trip(two_components):
    g = GaussianMixtureRegressor(*two_components, IX, IY).fit()
    g2 = pickle.loads(pickle.dumps(g))
    X = np.array([[1.0, 2.0], [39.0, 41.0]])
    for a, b in zip(g2.predict(X, return_cov=True), g.predict(X, return_cov=True)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "kw, err, match",
    [
        (dict(input_dims=[0, 1], output_dims=[1, 2]), ValueError, "overlap"),
        (dict(input_dims=[0, 9]), ValueError, "out of range"),
        (dict(input_dims=[]), ValueError, "must not be empty"),
        (dict(input_dims=[0, 0]), ValueError, "duplicates"),
        (dict(input_dims=[0.5]), TypeError, "ints"),
        (dict(weights=[1.0]), ValueError, "weights must have shape"),
        (dict(weights=[-1.0, 2.0]), ValueError, "nonnegative"),
        (dict(means=np.zeros(5)), ValueError, "means must have shape"),
        (dict(covariances=np.zeros((2, 4, 4))), ValueError, "covariances must have shape"),
    ],
)
def test_bad_construction(two_components, kw, err, match):
    w, means, covs = two_components
    args = dict(weights=w, means=means, covariances=covs, input_dims=IX, output_dims=IY)
    args.update(kw)
    model = GaussianMixtureRegressor(**args)  # __init__ only stores the parameters
    with pytest.raises(err, match=match):
        model.fit()


def test_bad_covariances(two_components):
    w, means, covs = two_components
    bad = covs.copy()
    bad[1][np.ix_(IX, IX)] = [[1.0, 2.0], [2.0, 1.0]]  # indefinite input block
    with pytest.raises(ValueError, match="not positive definite"):
        GaussianMixtureRegressor(w, means, bad, IX, IY).fit()
    nan = covs.copy()
    nan[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        GaussianMixtureRegressor(w, means, nan, IX, IY).fit()
    asym = covs.copy()
    asym[0, 0, 1] += 1.0
    with pytest.raises(ValueError, match="symmetric"):
        GaussianMixtureRegressor(w, means, asym, IX, IY).fit()


def test_bad_queries(two_components):
    g = GaussianMixtureRegressor(*two_components, IX, IY)
    with pytest.raises(NotFittedError, match="not fitted yet"):
        g.predict([[0.0, 0.0]])
    g.fit()
    with pytest.raises(ValueError, match="X has 5 features, but GaussianMixtureRegressor is expecting 2"):
        g.predict(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="Reshape your data"):
        g.predict([0.0, 0.0])  # one point is X[None]: a 1-D X is ambiguous
    with pytest.raises(ValueError, match="NaN"):
        g.predict([[np.nan, 0.0]])
    with pytest.raises(ValueError, match="cluster out of range"):
        g.predict([[0.0, 0.0]], cluster=2)
    with pytest.raises(TypeError, match="cluster must be an int"):
        g.predict([[0.0, 0.0]], cluster=0.5)
    with pytest.raises(ValueError, match="cluster_proba must have shape"):
        g.predict(np.zeros((3, 2)), cluster_proba=np.ones((3, 3)))
    with pytest.raises(ValueError, match="positive sum"):
        g.predict([[0.0, 0.0]], cluster_proba=[0.0, 0.0])
    with pytest.raises(ValueError, match="at most one"):
        g.predict([[0.0, 0.0]], cluster=0, cluster_proba=[1.0, 0.0])


def test_learnt_mixture_is_the_conditional_of_a_joint_gaussian_mixture():
    """Without given Gaussians, fit(X, y) learns a full-covariance GaussianMixture on [X, y]
    and conditions it on the columns of X (Calinon et al. 2007)."""
    rng = np.random.default_rng(6)
    X = np.r_[rng.normal(size=(150, 2)), rng.normal(size=(150, 2)) + 5]
    y = np.c_[2 * X[:, 0] - X[:, 1], np.sin(X[:, 1])] + 0.1 * rng.normal(size=(300, 2))
    g = GaussianMixtureRegressor(n_components=2, random_state=0).fit(X, y)
    gm = GaussianMixture(2, covariance_type="full", reg_covar=1e-6, random_state=0)
    ref = GaussianMixtureRegressor.from_mixture(gm.fit(np.c_[X, y]), [0, 1], [2, 3])
    np.testing.assert_allclose(g.means_, gm.means_, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(g.predict(X), ref.predict(X), rtol=1e-10, atol=1e-10)
    assert g.n_features_in_ == 2 and g.n_components_ == 2 and g.n_iter_ >= 1
    assert g.input_dims_.tolist() == [0, 1] and g.output_dims_.tolist() == [2, 3]
    # the output linear in x within each cluster is recovered (measured R^2 0.999)
    from sklearn.metrics import r2_score
    assert r2_score(y[:, 0], g.predict(X)[:, 0]) > 0.95
    one = GaussianMixtureRegressor(n_components=2, random_state=0).fit(X, y[:, 0])
    assert one.predict(X).shape == (300,)


def test_init_only_stores_and_fit_with_data_checks_a_fixed_model(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY)
    assert not [a for a in vars(g) if a.endswith("_")]  # nothing computed in __init__
    assert g.get_params()["weights"] is w
    ref = GaussianMixtureRegressor(w, means, covs, IX, IY).fit()
    g.fit(np.zeros((4, 2)), np.zeros((4, 3)))  # fixed Gaussians: the data is only checked
    np.testing.assert_array_equal(g.gain_, ref.gain_)
    np.testing.assert_array_equal(g.weights_, w / w.sum())
    with pytest.raises(ValueError, match="X has 3 columns and y 3, but the given Gaussians"):
        g.fit(np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="pass both X and y"):
        g.fit(np.zeros((4, 2)))


@pytest.mark.parametrize(
    "kw, data, match",
    [
        (dict(weights=[1.0]), False, "must be given together"),
        (dict(input_dims=[0]), True, "input_dims=.* needs given Gaussians"),
        (dict(), False, "fit needs X and y to learn the mixture"),
        (dict(n_components=0), True, "n_components must be None or an int >= 1"),
        (dict(n_components=True), True, "n_components must be None or an int >= 1"),
        (dict(n_components=9), True, "needs at least 9 samples"),
    ],
)
def test_bad_learnt_mode(kw, data, match):
    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(5, 2)), rng.normal(size=5)
    g = GaussianMixtureRegressor(**kw)
    with pytest.raises(ValueError, match=match):
        g.fit(X, y) if data else g.fit()
    with pytest.raises(ValueError, match="requires y to be passed"):
        GaussianMixtureRegressor().fit(X)


def test_bad_given_mode(two_components):
    w, means, covs = two_components
    with pytest.raises(ValueError, match="n_components=3 but the given Gaussians have K = 2"):
        GaussianMixtureRegressor(w, means, covs, IX, IY, n_components=3).fit()
    with pytest.raises(ValueError, match="input_dims and output_dims must be given"):
        GaussianMixtureRegressor(w, means, covs).fit()
