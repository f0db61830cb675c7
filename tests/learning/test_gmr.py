"""Tests for Gaussian mixture regression (sa_gym.learning.gmr)."""

import pickle

import numpy as np
import pytest
from scipy.stats import multivariate_normal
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
    g = GaussianMixtureRegressor([1.0], mu[None], S[None], IX, IY)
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
    g = GaussianMixtureRegressor([1.0], mu[None], S[None], [0], [1, 2])
    m, c = g.predict([0.5], return_cov=True)
    np.testing.assert_allclose(m, Z[sel, 1:].mean(axis=0), atol=0.05)
    np.testing.assert_allclose(c, np.cov(Z[sel, 1:].T), atol=0.1)


def test_responsibilities_match_scipy(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY)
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
    g = GaussianMixtureRegressor(w, means, covs, IX, IY)
    for k in range(2):
        x = means[k, IX] + 0.3
        m, c = g.predict(x, return_cov=True)
        m_ref, c_ref = conditional_reference(means[k], covs[k], IX, IY, x)
        np.testing.assert_allclose(m, m_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(c, c_ref, rtol=1e-9, atol=1e-9)


def test_given_cluster_or_one_hot_probabilities(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY)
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
    np.testing.assert_allclose(m[1], g.predict(X[1], cluster=1))


def test_mixed_probabilities_law_of_total_covariance(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY)
    x = np.array([10.0, 12.0])
    p = np.array([0.25, 0.75])
    m, c = g.predict(x, return_cov=True, cluster_proba=p * 4)  # renormalised
    refs = [conditional_reference(means[k], covs[k], IX, IY, x) for k in range(2)]
    m_ref = sum(p[k] * refs[k][0] for k in range(2))
    second = sum(p[k] * (refs[k][1] + np.outer(refs[k][0], refs[k][0])) for k in range(2))
    np.testing.assert_allclose(m, m_ref, rtol=1e-10)
    np.testing.assert_allclose(c, second - np.outer(m_ref, m_ref), rtol=1e-7, atol=1e-8)


def test_predict_components_and_far_points_are_stable(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor(w, means, covs, IX, IY)
    X = np.array([[1e4, -1e4], [-5e3, 3e3]])
    H = g.responsibilities(X)
    assert np.all(np.isfinite(H)) and np.allclose(H.sum(axis=1), 1.0)
    mean, cov = g.predict(X, return_cov=True)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    mu_k, cov_k = g.predict_components(X)
    assert mu_k.shape == (2, 2, 3) and cov_k.shape == (2, 3, 3)


def test_zero_weight_component_is_ignored(two_components):
    w, means, covs = two_components
    g = GaussianMixtureRegressor([1.0, 0.0], means, covs, IX, IY)
    x = means[1, IX]  # at the zero-weight component's mean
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
    g = GaussianMixtureRegressor(*two_components, IX, IY)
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
    with pytest.raises(err, match=match):
        GaussianMixtureRegressor(**args)


def test_bad_covariances(two_components):
    w, means, covs = two_components
    bad = covs.copy()
    bad[1][np.ix_(IX, IX)] = [[1.0, 2.0], [2.0, 1.0]]  # indefinite input block
    with pytest.raises(ValueError, match="not positive definite"):
        GaussianMixtureRegressor(w, means, bad, IX, IY)
    nan = covs.copy()
    nan[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        GaussianMixtureRegressor(w, means, nan, IX, IY)
    asym = covs.copy()
    asym[0, 0, 1] += 1.0
    with pytest.raises(ValueError, match="symmetric"):
        GaussianMixtureRegressor(w, means, asym, IX, IY)


def test_bad_queries(two_components):
    g = GaussianMixtureRegressor(*two_components, IX, IY)
    with pytest.raises(ValueError, match=r"shape \(n_samples, 2\)"):
        g.predict(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="NaN"):
        g.predict([np.nan, 0.0])
    with pytest.raises(ValueError, match="cluster out of range"):
        g.predict([0.0, 0.0], cluster=2)
    with pytest.raises(TypeError, match="cluster must be an int"):
        g.predict([0.0, 0.0], cluster=0.5)
    with pytest.raises(ValueError, match="cluster_proba must have shape"):
        g.predict(np.zeros((3, 2)), cluster_proba=np.ones((3, 3)))
    with pytest.raises(ValueError, match="positive sum"):
        g.predict([0.0, 0.0], cluster_proba=[0.0, 0.0])
    with pytest.raises(ValueError, match="at most one"):
        g.predict([0.0, 0.0], cluster=0, cluster_proba=[1.0, 0.0])
