"""Tests for the DP-GMM motion clusterer and its full ELBO (sa_gym.learning.dpgmm)."""

import pickle
import warnings

import numpy as np
import pytest
from scipy.special import betaln, logsumexp
from scipy.stats import multivariate_t
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.metrics import adjusted_rand_score
from sklearn.mixture import BayesianGaussianMixture
from sklearn.utils.estimator_checks import parametrize_with_checks

from sa_gym.learning.dpgmm import (
    DPGMMPosterior,
    MotionClusterer,
    dpgmm_e_step,
    dpgmm_elbo,
    elbo_sklearn_offset,
    normal_wishart_log_evidence,
    posterior_from_sklearn,
)


# ------------------------------------------------------------------ references and data
def nw_log_evidence_chain_rule(X, beta0, m0, nu0, W0_inv):
    """ln p(X) of the Normal-Wishart model by the chain rule of Student-t posterior
    predictives (Murphy 2007, Eq. 232), an independent route to the closed form."""
    n, d = X.shape
    beta, m, nu, S = beta0, np.array(m0, float), nu0, np.array(W0_inv, float)
    total = 0.0
    for x in X:
        dof = nu - d + 1
        shape = S * (beta + 1) / (beta * dof)
        total += multivariate_t(loc=m, shape=shape, df=dof).logpdf(x)
        # rank-one conjugate update
        S = S + beta / (beta + 1) * np.outer(x - m, x - m)
        m = (beta * m + x) / (beta + 1)
        beta, nu = beta + 1, nu + 1
    return total


def make_blobs(rng, n_per, centres, scale, units):
    X, y = [], []
    for k, c in enumerate(centres):
        A = rng.normal(size=(len(c), len(c))) * scale
        X.append(rng.normal(size=(n_per, len(c))) @ A + c)
        y.append(np.full(n_per, k))
    return np.concatenate(X) * units, np.concatenate(y)


def fit_bgm(X, K, **kw):
    d = X.shape[1]
    params = dict(
        n_components=K,
        covariance_type="full",
        weight_concentration_prior_type="dirichlet_process",
        weight_concentration_prior=1.5,
        mean_precision_prior=0.3,
        mean_prior=np.zeros(d),
        degrees_of_freedom_prior=d + 1.5,
        covariance_prior=0.8 * np.eye(d),
        reg_covar=0.0,
        random_state=0,
    )
    params.update(kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return BayesianGaussianMixture(**params).fit(X)


@pytest.fixture(scope="module")
def two_blobs():
    rng = np.random.default_rng(3)
    return np.concatenate([rng.normal(size=(120, 3)), rng.normal(size=(80, 3)) * 0.5 + 3.0])


@pytest.fixture(scope="module")
def eight_clusters():
    rng = np.random.default_rng(7)
    d = 6
    centres = np.zeros((8, d))
    centres[np.arange(8), np.arange(8) % d] = 8.0
    centres[6:, :] *= -1.0  # clusters 6 and 7 on the negative axes
    units = np.array([1.0, 2.0, 0.5, 3.0, 1e-2, 1e2])  # mixed units: standardisation matters
    return make_blobs(rng, 100, centres, 0.5, units)


# ------------------------------------------------------------------ ELBO checks
@pytest.mark.parametrize("d", [1, 3])
def test_normal_wishart_evidence_closed_form_matches_chain_rule(d):
    rng = np.random.default_rng(d)
    X = rng.normal(size=(40, d)) * 1.7 + 0.4
    bgm = fit_bgm(X, 1)
    prior, _ = posterior_from_sklearn(bgm)
    ref = nw_log_evidence_chain_rule(
        X, prior.beta0, prior.mean_prior, prior.nu0, prior.covariance_prior
    )
    assert normal_wishart_log_evidence(X, prior) == pytest.approx(ref, rel=1e-10)


def test_elbo_at_k1_equals_closed_form_evidence():
    """(a) With one component q(Z) is exact and q(mu, Lambda) is the exact posterior."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(150, 4)) @ rng.normal(size=(4, 4)) * 0.7 + 1.0
    bgm = fit_bgm(X, 1)
    prior, post = posterior_from_sklearn(bgm)
    ref = nw_log_evidence_chain_rule(
        X, prior.beta0, prior.mean_prior, prior.nu0, prior.covariance_prior
    )
    n, alpha = X.shape[0], prior.alpha
    # "model" truncation (v_1 = 1): exactly the Normal-Wishart evidence.
    assert dpgmm_elbo(X, prior, post, stick_truncation="model") == pytest.approx(ref, rel=1e-6)
    # "variational" truncation (infinite DP, q truncated): plus ln P(all n points on stick 1)
    # = ln E[v^n] under Beta(1, alpha) = ln B(n + 1, alpha) - ln B(1, alpha).
    expected = ref + betaln(n + 1, alpha) - betaln(1.0, alpha)
    assert dpgmm_elbo(X, prior, post) == pytest.approx(expected, rel=1e-6)


def test_elbo_unchanged_by_empty_components_at_prior(two_blobs):
    """(b) Appending components with zero responsibility whose factors sit at the prior."""
    X = two_blobs
    bgm = fit_bgm(X, 4)
    prior, post = posterior_from_sklearn(bgm)
    resp = dpgmm_e_step(X, post)
    base = dpgmm_elbo(X, prior, post, resp=resp)
    big = post.append_prior_components(prior, 3)
    assert big.n_components == 7
    padded = np.hstack([resp, np.zeros((X.shape[0], 3))])
    assert dpgmm_elbo(X, prior, big, resp=padded) == pytest.approx(base, rel=1e-9, abs=1e-9)
    # the optimal E-step on the extended posterior can only raise the bound
    assert dpgmm_elbo(X, prior, big) >= base - 1e-9


def test_model_truncation_empty_components_cost_beta_term(two_blobs):
    """Under the truncated-model convention an appended empty component frees the last stick:
    the bound changes by exactly ln B(1 + N_K, alpha) - ln B(1, alpha)."""
    X = two_blobs
    bgm = fit_bgm(X, 3)
    prior, post = posterior_from_sklearn(bgm)
    resp = dpgmm_e_step(X, post, stick_truncation="model")
    nk = resp.sum(axis=0)
    # stick factors that are optimal for these responsibilities (PRML-style M-step)
    a = 1.0 + nk
    b = prior.alpha + np.concatenate([np.cumsum(nk[::-1])[-2::-1], [0.0]])
    post = DPGMMPosterior(a, b, post.beta, post.means, post.nu, post.W_inv)
    base = dpgmm_elbo(X, prior, post, resp=resp, stick_truncation="model")
    big = post.append_prior_components(prior, 2)
    padded = np.hstack([resp, np.zeros((X.shape[0], 2))])
    got = dpgmm_elbo(X, prior, big, resp=padded, stick_truncation="model")
    expected = betaln(1 + nk[-1], prior.alpha) - betaln(1, prior.alpha)
    assert got - base == pytest.approx(expected, rel=1e-8)


def test_elbo_offset_to_sklearn_lower_bound_and_monotone_cavi(two_blobs):
    """(c) ELBO(r_t, M(r_t)) - lower_bound_ is the K-dependent constant of elbo_sklearn_offset
    at every iteration, and the bound with optimal responsibilities never decreases."""
    X = two_blobs
    K = 5
    bgm = BayesianGaussianMixture(
        n_components=K,
        covariance_type="full",
        weight_concentration_prior_type="dirichlet_process",
        weight_concentration_prior=1.0,
        mean_precision_prior=0.5,
        mean_prior=np.zeros(3),
        degrees_of_freedom_prior=5.0,
        covariance_prior=np.eye(3),
        reg_covar=0.0,
        max_iter=1,
        warm_start=True,
        random_state=1,
    )
    elbos = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        bgm.fit(X)  # initialisation + one iteration
        prior, post = posterior_from_sklearn(bgm)
        offset = elbo_sklearn_offset(prior, K, X.shape[0])
        elbos.append(dpgmm_elbo(X, prior, post))
        for _ in range(25):
            resp = dpgmm_e_step(X, post)  # the E-step sklearn performs next
            bgm.fit(X)
            prior, post = posterior_from_sklearn(bgm)
            got = dpgmm_elbo(X, prior, post, resp=resp) - bgm.lower_bound_
            assert got == pytest.approx(offset, rel=1e-9, abs=1e-8)
            elbos.append(dpgmm_elbo(X, prior, post))
    assert np.all(np.diff(elbos) >= -1e-8 * np.abs(elbos[:-1]))
    assert elbos[-1] > elbos[0]
    # the constant depends on K, so lower_bound_ is not comparable across truncations
    assert elbo_sklearn_offset(prior, K + 1, X.shape[0]) != pytest.approx(offset)


def test_e_step_matches_sklearn_predict_proba(two_blobs):
    bgm = fit_bgm(two_blobs, 4, reg_covar=1e-6)
    _, post = posterior_from_sklearn(bgm)
    np.testing.assert_allclose(
        dpgmm_e_step(two_blobs, post), bgm.predict_proba(two_blobs), atol=1e-10
    )


def test_elbo_collapses_to_logsumexp_with_optimal_resp(two_blobs):
    """With the optimal r: E[ln p(X|Z)] + E[ln p(Z|v)] - E[ln q(Z)] = sum_n logsumexp_k rho."""
    bgm = fit_bgm(two_blobs, 4)
    prior, post = posterior_from_sklearn(bgm)
    _, terms = dpgmm_elbo(two_blobs, prior, post, return_terms=True)
    from sa_gym.learning.dpgmm import _log_rho

    lse = logsumexp(_log_rho(two_blobs, post, "variational"), axis=1).sum()
    got = terms["e_log_lik"] + terms["e_log_pz"] - terms["e_log_qz"]
    assert got == pytest.approx(lse, rel=1e-10)


# ------------------------------------------------------------------ MotionClusterer
SMALL = dict(truncations=(1, 4, 8, 12, 16), n_restarts=2, random_state=0)


def test_recovers_eight_separated_clusters(eight_clusters):
    X, y = eight_clusters
    m = MotionClusterer(**SMALL).fit(X)
    assert m.n_clusters_ == 8
    assert adjusted_rand_score(y, m.labels_) >= 0.95
    # per-cluster Gaussians are in original units: each true cluster mean is found
    true_means = np.array([X[y == k].mean(axis=0) for k in range(8)])
    for mu in true_means:
        err = np.min(np.linalg.norm((m.means_ - mu) / X.std(axis=0), axis=1))
        assert err < 0.05
    # the selected fit is the one with the highest full ELBO
    assert m.elbo_ == pytest.approx(m.selection_["elbo"].max())
    assert m.selection_["elbo"][m.best_index_] == m.elbo_


def test_single_gaussian_gives_one_cluster():
    rng = np.random.default_rng(11)
    A = rng.normal(size=(6, 6))
    X = rng.normal(size=(600, 6)) @ A * [1, 10, 0.1, 1, 1, 5]
    m = MotionClusterer(**SMALL).fit(X)
    assert m.n_clusters_ == 1
    # the larger truncations only add empty components: their bound ties with K = 1 up to
    # rounding, and a tie goes to the smaller truncation on every BLAS kernel
    assert m.selection_["truncation"][m.best_index_] == 1
    np.testing.assert_array_equal(m.labels_, 0)
    assert m.weights_ == pytest.approx([1.0])
    # one cluster with a weak prior: the posterior Gaussian is the sample Gaussian
    np.testing.assert_allclose(m.means_[0], X.mean(axis=0), atol=1e-2 * X.std(axis=0).max())
    C = np.cov(X.T, bias=True)
    np.testing.assert_allclose(m.covariances_[0], C, rtol=0.05, atol=1e-2 * np.abs(C).max())


def test_api_relabelling_and_predictions(eight_clusters):
    X, _ = eight_clusters
    m = MotionClusterer(truncations=(10,), n_restarts=1, random_state=0).fit(X)
    assert m.labels_.shape == (X.shape[0],)
    assert set(np.unique(m.labels_)) == set(range(m.n_clusters_))
    assert np.all(np.diff(m.weights_) <= 1e-12)  # decreasing weight order
    assert m.weights_.sum() == pytest.approx(1.0)
    assert m.means_.shape == (m.n_clusters_, 6)
    assert m.covariances_.shape == (m.n_clusters_, 6, 6)
    np.testing.assert_array_equal(m.predict(X), m.labels_)
    P = m.predict_proba(X)
    assert P.shape == (X.shape[0], m.n_clusters_)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    np.testing.assert_array_equal(m.fit_predict(X), m.labels_)
    assert np.isfinite(m.score(X))
    sel = m.selection_
    assert set(sel) >= {"truncation", "restart", "elbo", "n_effective"}
    assert len(sel["elbo"]) == 1 and sel["truncation"][0] == 10


def test_effective_clusters_by_mass():
    from sa_gym.learning.dpgmm import _effective_components

    resp = np.array([[0.9, 0.1, 0.0, 0.0]] * 6 + [[0.1, 0.0, 0.0, 0.9]] * 3)
    resp[0] = [0.4, 0.6, 0.0, 0.0]  # comp 1 wins one point but its mass is 1.1 > 1
    np.testing.assert_array_equal(_effective_components(resp, 1.0), [0, 3, 1])
    # with a larger threshold component 1 drops and its point goes to component 0
    np.testing.assert_array_equal(_effective_components(resp, 2.0), [0, 3])
    # ordering by given weights instead of mass
    np.testing.assert_array_equal(_effective_components(resp, 1.0, [0.2, 0.5, 0.0, 0.3]), [1, 3, 0])


def test_deterministic_and_independent_of_n_jobs(two_blobs):
    kw = dict(truncations=(1, 3, 6), n_restarts=2, random_state=5)
    a = MotionClusterer(**kw).fit(two_blobs)
    b = MotionClusterer(**kw).fit(two_blobs)
    c = MotionClusterer(n_jobs=2, **kw).fit(two_blobs)
    for other in (b, c):
        np.testing.assert_array_equal(a.selection_["elbo"], other.selection_["elbo"])
        np.testing.assert_array_equal(a.labels_, other.labels_)
        np.testing.assert_array_equal(a.means_, other.means_)


def test_saturated_grid_warns(eight_clusters):
    X, _ = eight_clusters
    with pytest.warns(UserWarning, match="Add larger truncations"):
        m = MotionClusterer(truncations=(1, 4), n_restarts=1, random_state=0).fit(X)
    assert m.saturated_ and m.n_clusters_ == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        assert not MotionClusterer(**SMALL).fit(X).saturated_


def test_truncations_clipped_to_n_samples():
    X = np.random.default_rng(0).normal(size=(6, 2))
    m = MotionClusterer(truncations=(1, 3, 40), n_restarts=1, random_state=0).fit(X)
    assert m.selection_["truncation"].tolist() == [1, 3, 6]


def test_pickle_round_trip(two_blobs):
    m = MotionClusterer(truncations=(1, 4), n_restarts=1, random_state=0).fit(two_blobs)
    m2 = pickle.loads(pickle.dumps(m))
    np.testing.assert_array_equal(m2.predict_proba(two_blobs), m.predict_proba(two_blobs))
    assert m2.elbo_ == m.elbo_


def test_progress_bar(two_blobs, capsys):
    MotionClusterer(truncations=(1, 4), n_restarts=1, progress=True, random_state=0).fit(two_blobs)
    assert "DP-GMM" in capsys.readouterr().err


# ------------------------------------------------------------------ bad input
def test_predict_before_fit():
    with pytest.raises(NotFittedError):
        MotionClusterer().predict(np.zeros((3, 2)))


def test_bad_data(two_blobs):
    m = MotionClusterer(truncations=(1, 4), n_restarts=1, random_state=0)
    with pytest.raises(ValueError, match="NaN"):
        m.fit(np.array([[0.0, np.nan], [1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(ValueError, match="minimum of 2"):
        m.fit(np.zeros((1, 3)))
    m.fit(two_blobs)
    with pytest.raises(ValueError, match="3 features"):
        m.predict(np.zeros((4, 5)))
    with pytest.raises(ValueError, match="NaN"):
        m.predict_proba(np.full((2, 3), np.nan))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(truncations=(0, 3)), "truncations"),
        (dict(truncations=()), "truncations"),
        (dict(n_restarts=0), "n_restarts"),
        (dict(weight_concentration=0.0), "weight_concentration"),
        (dict(mean_precision_prior=-1.0), "mean_precision_prior"),
        (dict(degrees_of_freedom_prior=1.0), "degrees_of_freedom_prior"),
        (dict(covariance_prior=-1.0), "covariance_prior"),
        (dict(covariance_prior=np.eye(2)), "covariance_prior"),
        (dict(mean_prior=[0.0, 1.0]), "mean_prior"),
        (dict(stick_truncation="exact"), "stick_truncation"),
        (dict(max_iter=0), "max_iter"),
    ],
)
def test_bad_parameters(two_blobs, kw, match):
    with pytest.raises(ValueError, match=match):
        MotionClusterer(**kw).fit(two_blobs)


# ------------------------------------------------------------------ sklearn contract
def _expected_failed_checks(estimator):
    return {}


@parametrize_with_checks(
    [MotionClusterer(truncations=(1, 3, 8), n_restarts=1, max_iter=30, random_state=0)],
    expected_failed_checks=_expected_failed_checks,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


# ------------------------------------------------------------------ paper size (slow)
@pytest.mark.slow
def test_default_grid_at_paper_size_recovers_clusters():
    """~14.5k 6-D points, the default grid: 10 clusters recovered, and the full ELBO ranks
    truncations where scikit-learn's lower_bound_ would pick the largest."""
    rng = np.random.default_rng(1)
    centres = rng.normal(scale=3.0, size=(10, 6))
    X, y = make_blobs(rng, 1450, centres, 0.4, np.ones(6))
    m = MotionClusterer(random_state=0, n_jobs=2).fit(X)
    assert m.n_clusters_ == 10
    assert adjusted_rand_score(y, m.labels_) >= 0.95
    sel = m.selection_
    assert sel["truncation"][np.argmax(sel["lower_bound"])] == max(sel["truncation"])
    assert sel["truncation"][m.best_index_] < max(sel["truncation"])
