"""Dirichlet-process Gaussian mixture clustering of task features with honest model selection.

Gao, Kohlhaas & Zöllner (ICINCO 2016, Sec. 3.3, Eq. 1) cluster unlabelled task features
``q = (x_eta, y_eta, theta, v_x, v_y, v_omega)`` with a DP-GMM (stick-breaking prior
``v_k ~ Beta(1, alpha_0)``, Normal-Wishart base measure ``H``) and, "iterating the initial
number of clusters from 1 to 100", keep the run with the highest evidence.

Here the variational fits are scikit-learn's
``BayesianGaussianMixture(weight_concentration_prior_type="dirichlet_process",
covariance_type="full")`` (truncated coordinate-ascent VI, Blei & Jordan 2006), run on
standardised features with explicit priors, for several truncation levels ``K`` and restarts.
scikit-learn's ``lower_bound_`` drops constants that depend on ``K`` (and is only valid right
after an M-step), so it cannot rank fits of different truncations. :func:`dpgmm_elbo` computes
the full evidence lower bound from the fitted variational parameters (Bishop, PRML 2006,
Eqs. 10.70-10.77, with the Dirichlet weight terms replaced by stick-breaking Beta terms), all
constants included, and :class:`MotionClusterer` keeps the fit with the highest full ELBO.

Stick truncation (``stick_truncation``)
--------------------------------------
``"variational"`` (default, the convention of scikit-learn's updates): the model is the
*infinite* DP-GMM; only the variational family is truncated, ``q(z_n > K) = 0`` and every stick
and component beyond ``K`` stays at its prior (so its KL term is exactly 0). All ``K`` sticks
``v_1..v_K`` have Beta posteriors ``q(v_k) = Beta(1 + N_k, alpha + sum_{j>k} N_j)``; the mass
``prod_{k<=K}(1 - v_k)`` belongs to components that receive no data. The ELBO is then a lower
bound on the log evidence of one and the same model for every ``K`` (comparable across
truncations), and appending empty components at the prior leaves it unchanged. At ``K = 1``
it equals ``log p_NW(X) + log B(N + 1, alpha) - log B(1, alpha)``: the closed-form
Normal-Wishart evidence plus the log prior probability ``E[v_1^N]`` that all points pick
stick 1.

``"model"`` (Ishwaran & James 2001 truncated DP, as in Blei & Jordan 2006): the *model* has
``v_K = 1``, so the ``K`` weights sum to one and the ELBO bounds the evidence of a different,
``K``-truncated model for each ``K``; at ``K = 1`` it equals the Normal-Wishart evidence
exactly. Appending an empty component changes it by ``log B(1 + N_K, alpha) - log B(1, alpha)
<= 0`` (biased toward small truncations). The fits themselves always use scikit-learn's
updates; only the E-step used for the final responsibilities and the bound differ.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.special import betaln, digamma, gammaln, logsumexp, multigammaln, xlogy
from sklearn.base import BaseEstimator, ClusterMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import BayesianGaussianMixture
from sklearn.utils.validation import check_is_fitted, validate_data
from threadpoolctl import threadpool_limits

__all__ = [
    "DPGMMPosterior",
    "DPGMMPrior",
    "MotionClusterer",
    "dpgmm_e_step",
    "dpgmm_elbo",
    "elbo_sklearn_offset",
    "normal_wishart_log_evidence",
    "posterior_from_sklearn",
]

_LOG_2PI = math.log(2.0 * math.pi)
_STICK_TRUNCATIONS = ("variational", "model")


# --------------------------------------------------------------------------------------------
# Variational parameters and the full ELBO
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DPGMMPrior:
    """Priors of the stick-breaking DP-GMM (Gao et al. 2016, Eq. 1).

    ``v_k ~ Beta(1, alpha)``; ``Lambda_k ~ Wishart(W0, nu0)`` with ``W0 = inv(covariance_prior)``;
    ``mu_k | Lambda_k ~ N(mean_prior, inv(beta0 * Lambda_k))`` (PRML Eq. 10.40).
    ``covariance_prior`` is the Wishart *inverse* scale ``W0^{-1}`` (scikit-learn's meaning).
    """

    alpha: float
    beta0: float
    mean_prior: np.ndarray  # (d,)
    nu0: float
    covariance_prior: np.ndarray  # (d, d) = W0^{-1}


@dataclass(frozen=True)
class DPGMMPosterior:
    """Variational factors ``q(v_k) = Beta(a_k, b_k)``, ``q(mu_k, Lambda_k) = NW(m_k, beta_k,
    W_k, nu_k)`` for ``k = 1..K`` (PRML Eqs. 10.59-10.63). ``W_inv[k] = W_k^{-1}``."""

    a: np.ndarray  # (K,)
    b: np.ndarray  # (K,)
    beta: np.ndarray  # (K,)
    means: np.ndarray  # (K, d)
    nu: np.ndarray  # (K,)
    W_inv: np.ndarray  # (K, d, d)

    @property
    def n_components(self) -> int:
        return int(self.a.shape[0])

    def append_prior_components(self, prior: DPGMMPrior, n: int) -> "DPGMMPosterior":
        """Return a copy with ``n`` empty components at the prior appended (for checks)."""
        d = self.means.shape[1]
        return DPGMMPosterior(
            a=np.concatenate([self.a, np.ones(n)]),
            b=np.concatenate([self.b, np.full(n, prior.alpha)]),
            beta=np.concatenate([self.beta, np.full(n, prior.beta0)]),
            means=np.concatenate([self.means, np.tile(prior.mean_prior, (n, 1))]),
            nu=np.concatenate([self.nu, np.full(n, prior.nu0)]),
            W_inv=np.concatenate(
                [self.W_inv, np.broadcast_to(prior.covariance_prior, (n, d, d))]
            ),
        )


#: relative difference of two ELBOs that is a tie (rounding, not evidence)
_ELBO_TIE_TOL = 1e-9


def posterior_from_sklearn(bgm: BayesianGaussianMixture) -> tuple[DPGMMPrior, DPGMMPosterior]:
    """Read prior and variational parameters from a fitted ``BayesianGaussianMixture``
    (``dirichlet_process``, ``full``). scikit-learn stores ``covariances_ = W_k^{-1} / nu_k``."""
    if bgm.weight_concentration_prior_type != "dirichlet_process" or bgm.covariance_type != "full":
        raise ValueError(
            "posterior_from_sklearn needs weight_concentration_prior_type='dirichlet_process' "
            f"and covariance_type='full', got {bgm.weight_concentration_prior_type!r}, "
            f"{bgm.covariance_type!r}."
        )
    d = bgm.means_.shape[1]
    prior = DPGMMPrior(
        alpha=float(bgm.weight_concentration_prior_),
        beta0=float(bgm.mean_precision_prior_),
        mean_prior=np.asarray(bgm.mean_prior_, dtype=float).reshape(d),
        nu0=float(bgm.degrees_of_freedom_prior_),
        covariance_prior=np.asarray(bgm.covariance_prior_, dtype=float).reshape(d, d),
    )
    a, b = bgm.weight_concentration_
    post = DPGMMPosterior(
        a=np.asarray(a, dtype=float),
        b=np.asarray(b, dtype=float),
        beta=np.asarray(bgm.mean_precision_, dtype=float),
        means=np.asarray(bgm.means_, dtype=float),
        nu=np.asarray(bgm.degrees_of_freedom_, dtype=float),
        W_inv=np.asarray(bgm.covariances_, dtype=float) * bgm.degrees_of_freedom_[:, None, None],
    )
    return prior, post


def _check_truncation(stick_truncation: str) -> None:
    if stick_truncation not in _STICK_TRUNCATIONS:
        raise ValueError(
            f"stick_truncation must be one of {_STICK_TRUNCATIONS}, got {stick_truncation!r}."
        )


def _stick_expectations(post: DPGMMPosterior, stick_truncation: str):
    """``E[log v_k]``, ``E[log(1 - v_k)]`` and ``E[log pi_k]`` (stick-breaking weights)."""
    dsum = digamma(post.a + post.b)
    e_log_v = digamma(post.a) - dsum
    e_log_1mv = digamma(post.b) - dsum
    if stick_truncation == "model":  # v_K = 1 in the model and in q
        e_log_v = e_log_v.copy()
        e_log_1mv = e_log_1mv.copy()
        e_log_v[-1] = 0.0
        e_log_1mv[-1] = -np.inf  # never used: no stick beyond K
    e_log_pi = e_log_v + np.concatenate([[0.0], np.cumsum(e_log_1mv[:-1])])
    return e_log_v, e_log_1mv, e_log_pi


def _wishart_log_B(logdet_W: np.ndarray, nu: np.ndarray, d: int) -> np.ndarray:
    """``ln B(W, nu)``, the Wishart normaliser (PRML Eq. B.79), from ``ln|W|``."""
    return -0.5 * nu * logdet_W - 0.5 * nu * d * math.log(2.0) - multigammaln_vec(0.5 * nu, d)


def multigammaln_vec(a: np.ndarray, d: int) -> np.ndarray:
    """Vectorised ``ln Gamma_d(a)``."""
    a = np.atleast_1d(np.asarray(a, dtype=float))
    return d * (d - 1) / 4.0 * math.log(math.pi) + np.sum(
        gammaln(a[:, None] - 0.5 * np.arange(d)[None, :]), axis=1
    )


def _component_terms(X: np.ndarray, post: DPGMMPosterior):
    """Per component: ``ln|W_k|``, ``E[ln|Lambda_k|]`` (PRML 10.65), and the expected
    Mahalanobis terms ``E[(x_n - mu_k)^T Lambda_k (x_n - mu_k)] = d/beta_k + nu_k (x_n - m_k)^T
    W_k (x_n - m_k)`` (PRML 10.64), computed with Cholesky factors of ``W_k^{-1}``."""
    n, d = X.shape
    K = post.n_components
    logdet_W = np.empty(K)
    maha = np.empty((n, K))
    chols = []
    for k in range(K):
        try:
            L = np.linalg.cholesky(post.W_inv[k])
        except np.linalg.LinAlgError as exc:
            raise ValueError(
                f"W_k^-1 of component {k} is not positive definite; increase reg_covar or "
                "covariance_prior."
            ) from exc
        chols.append(L)
        logdet_W[k] = -2.0 * np.sum(np.log(np.diag(L)))
        z = solve_triangular(L, (X - post.means[k]).T, lower=True)
        maha[:, k] = d / post.beta[k] + post.nu[k] * np.sum(z * z, axis=0)
    e_logdet_lambda = (
        np.sum(digamma(0.5 * (post.nu[:, None] - np.arange(d)[None, :])), axis=1)
        + d * math.log(2.0)
        + logdet_W
    )
    return logdet_W, e_logdet_lambda, maha, chols


def _log_rho(X, post, stick_truncation):
    """``ln rho_nk`` of the variational E-step (PRML Eq. 10.46 with stick-breaking weights)."""
    d = X.shape[1]
    _, e_logdet, maha, _ = _component_terms(X, post)
    _, _, e_log_pi = _stick_expectations(post, stick_truncation)
    return e_log_pi[None, :] + 0.5 * e_logdet[None, :] - 0.5 * d * _LOG_2PI - 0.5 * maha


def dpgmm_e_step(
    X: np.ndarray, post: DPGMMPosterior, stick_truncation: str = "variational"
) -> np.ndarray:
    """Optimal responsibilities ``r_nk`` given the other factors (PRML Eqs. 10.46-10.49)."""
    _check_truncation(stick_truncation)
    log_rho = _log_rho(np.asarray(X, dtype=float), post, stick_truncation)
    return np.exp(log_rho - logsumexp(log_rho, axis=1, keepdims=True))


def dpgmm_elbo(
    X: np.ndarray,
    prior: DPGMMPrior,
    post: DPGMMPosterior,
    resp: np.ndarray | None = None,
    stick_truncation: str = "variational",
    return_terms: bool = False,
):
    """Full evidence lower bound of the stick-breaking DP-GMM, all constants included.

    ``L = E[ln p(X|Z,mu,Lambda)] + E[ln p(Z|v)] + E[ln p(v)] + E[ln p(mu,Lambda)]
    - E[ln q(Z)] - E[ln q(v)] - E[ln q(mu,Lambda)]`` (PRML Eq. 10.70). The Gaussian-Wishart terms
    are PRML Eqs. 10.71, 10.74, 10.77 (with the entropy of a Wishart, Eq. B.82); the weight
    terms replace Eqs. 10.72, 10.73, 10.76 by ``E[ln p(z_n = k | v)] = E[ln v_k] +
    sum_{l<k} E[ln(1 - v_l)]``, ``ln Beta(v_k | 1, alpha)`` and ``ln Beta(v_k | a_k, b_k)``.
    See the module docstring for ``stick_truncation``.

    Parameters
    ----------
    X : (n, d) data on the scale the mixture was fitted on.
    prior, post : from :func:`posterior_from_sklearn` (or built by hand).
    resp : (n, K) responsibilities; ``None`` uses the optimal E-step from ``post``
        (:func:`dpgmm_e_step`), which can only raise the bound.
    return_terms : also return the dict of the seven terms.
    """
    _check_truncation(stick_truncation)
    X = np.asarray(X, dtype=float)
    n, d = X.shape
    K = post.n_components
    if resp is None:
        log_rho = _log_rho(X, post, stick_truncation)
        resp = np.exp(log_rho - logsumexp(log_rho, axis=1, keepdims=True))
    resp = np.asarray(resp, dtype=float)
    if resp.shape != (n, K):
        raise ValueError(f"resp must have shape {(n, K)}, got {resp.shape}.")

    logdet_W, e_logdet, maha, chols = _component_terms(X, post)
    e_log_v, e_log_1mv, e_log_pi = _stick_expectations(post, stick_truncation)
    nk = resp.sum(axis=0)

    # E[ln p(X | Z, mu, Lambda)]  (PRML 10.71, written per point)
    e_log_lik = float(
        np.sum(resp * (0.5 * e_logdet[None, :] - 0.5 * d * _LOG_2PI - 0.5 * maha))
    )
    # E[ln p(Z | v)]
    e_log_pz = float(np.sum(nk * e_log_pi))
    # E[ln q(Z)]
    e_log_qz = float(np.sum(xlogy(resp, resp)))

    # Stick terms over the sticks that are random under q.
    n_sticks = K - 1 if stick_truncation == "model" else K
    alpha = prior.alpha
    sl = slice(0, n_sticks)
    # ln Beta(v | 1, alpha) = ln(alpha) + (alpha - 1) ln(1 - v)
    e_log_pv = float(np.sum(math.log(alpha) + (alpha - 1.0) * e_log_1mv[sl]))
    a, b = post.a[sl], post.b[sl]
    e_log_qv = float(
        np.sum(-betaln(a, b) + (a - 1.0) * e_log_v[sl] + (b - 1.0) * e_log_1mv[sl])
    )

    # E[ln p(mu, Lambda)]  (PRML 10.74)
    W0_inv = np.asarray(prior.covariance_prior, dtype=float)
    L0 = np.linalg.cholesky(W0_inv)
    logdet_W0 = -2.0 * np.sum(np.log(np.diag(L0)))
    log_B0 = float(_wishart_log_B(np.array([logdet_W0]), np.array([prior.nu0]), d)[0])
    quad_m = np.empty(K)
    tr_W0inv_W = np.empty(K)
    for k in range(K):
        z = solve_triangular(chols[k], post.means[k] - prior.mean_prior, lower=True)
        quad_m[k] = z @ z  # (m_k - m0)^T W_k (m_k - m0)
        tr_W0inv_W[k] = np.trace(cho_solve((chols[k], True), W0_inv))  # Tr(W_k W0^{-1})
    beta0 = prior.beta0
    e_log_pmul = float(
        np.sum(
            0.5
            * (
                d * math.log(beta0 / (2.0 * math.pi))
                + e_logdet
                - d * beta0 / post.beta
                - beta0 * post.nu * quad_m
            )
        )
        + K * log_B0
        + 0.5 * (prior.nu0 - d - 1.0) * np.sum(e_logdet)
        - 0.5 * np.sum(post.nu * tr_W0inv_W)
    )
    # E[ln q(mu, Lambda)]  (PRML 10.77; Wishart entropy B.82)
    log_B = _wishart_log_B(logdet_W, post.nu, d)
    entropy_W = -log_B - 0.5 * (post.nu - d - 1.0) * e_logdet + 0.5 * post.nu * d
    e_log_qmul = float(
        np.sum(
            0.5 * e_logdet + 0.5 * d * np.log(post.beta / (2.0 * math.pi)) - 0.5 * d - entropy_W
        )
    )
    terms = {
        "e_log_lik": e_log_lik,
        "e_log_pz": e_log_pz,
        "e_log_pv": e_log_pv,
        "e_log_pmulambda": e_log_pmul,
        "e_log_qz": e_log_qz,
        "e_log_qv": e_log_qv,
        "e_log_qmulambda": e_log_qmul,
    }
    elbo = e_log_lik + e_log_pz + e_log_pv + e_log_pmul - e_log_qz - e_log_qv - e_log_qmul
    return (elbo, terms) if return_terms else elbo


def elbo_sklearn_offset(prior: DPGMMPrior, n_components: int, n_samples: int) -> float:
    """``full ELBO - BayesianGaussianMixture.lower_bound_`` (``stick_truncation="variational"``).

    Valid when the variational factors are the M-step update of the responsibilities the bound
    is evaluated at (which is how scikit-learn computes ``lower_bound_`` in each iteration).
    At that point the bound collapses to ``-sum r ln r + sum_k [ln B(a_k, b_k) - ln B(1, alpha)
    + ln B(W0, nu0) - ln B(W_k, nu_k) + d/2 ln(beta0 / beta_k)] - n d/2 ln(2 pi)``; scikit-learn
    keeps ``-sum r ln r + sum_k [ln B(a_k, b_k) - ln B(W_k, nu_k) - d(d-1)/4 ln(pi) - d/2 ln
    beta_k]``, so the difference is ``K [ln B(W0, nu0) + d/2 ln beta0 + ln alpha + d(d-1)/4
    ln pi] - n d/2 ln(2 pi)``: it grows with ``K`` whenever the bracket is positive, which is why
    ``lower_bound_`` cannot rank truncations.
    """
    d = prior.mean_prior.shape[0]
    logdet_W0 = -np.linalg.slogdet(prior.covariance_prior)[1]
    log_B0 = float(_wishart_log_B(np.array([logdet_W0]), np.array([prior.nu0]), d)[0])
    per_component = (
        log_B0
        + 0.5 * d * math.log(prior.beta0)
        + math.log(prior.alpha)
        + d * (d - 1) / 4.0 * math.log(math.pi)
    )
    return n_components * per_component - 0.5 * n_samples * d * _LOG_2PI


def normal_wishart_log_evidence(X: np.ndarray, prior: DPGMMPrior) -> float:
    """Closed-form ``ln p(X)`` of one Gaussian with a Normal-Wishart prior (Murphy 2007,
    "Conjugate Bayesian analysis of the Gaussian distribution", Eq. 266)."""
    X = np.asarray(X, dtype=float)
    n, d = X.shape
    xbar = X.mean(axis=0)
    S = (X - xbar).T @ (X - xbar)
    beta_n = prior.beta0 + n
    nu_n = prior.nu0 + n
    diff = xbar - prior.mean_prior
    S_n = prior.covariance_prior + S + prior.beta0 * n / beta_n * np.outer(diff, diff)
    return float(
        -0.5 * n * d * math.log(math.pi)
        + multigammaln(0.5 * nu_n, d)
        - multigammaln(0.5 * prior.nu0, d)
        + 0.5 * prior.nu0 * np.linalg.slogdet(prior.covariance_prior)[1]
        - 0.5 * nu_n * np.linalg.slogdet(S_n)[1]
        + 0.5 * d * math.log(prior.beta0 / beta_n)
    )


# --------------------------------------------------------------------------------------------
# MotionClusterer
# --------------------------------------------------------------------------------------------
def _fit_one(Xs, K, seed, params):
    """Fit one truncation level with one seed; return the estimator and diagnostics."""
    bgm = BayesianGaussianMixture(
        n_components=K,
        covariance_type="full",
        weight_concentration_prior_type="dirichlet_process",
        weight_concentration_prior=params["alpha"],
        mean_precision_prior=params["beta0"],
        mean_prior=params["mean_prior"],
        degrees_of_freedom_prior=params["nu0"],
        covariance_prior=params["covariance_prior"],
        max_iter=params["max_iter"],
        tol=params["tol"] * Xs.shape[0],
        reg_covar=params["reg_covar"],
        init_params=params["init_params"],
        n_init=1,
        random_state=seed,
    )
    t0 = time.perf_counter()
    # One BLAS thread per fit: the matrices are tiny (d x d), and a multi-threaded BLAS on
    # them is several times slower; parallelism comes from n_jobs over the grid instead.
    with warnings.catch_warnings(), threadpool_limits(limits=params["blas_threads"]):
        warnings.simplefilter("ignore", ConvergenceWarning)
        bgm.fit(Xs)
        prior, post = posterior_from_sklearn(bgm)
        resp = dpgmm_e_step(Xs, post, params["stick_truncation"])
        elbo = dpgmm_elbo(
            Xs, prior, post, resp=resp, stick_truncation=params["stick_truncation"]
        )
    seconds = time.perf_counter() - t0
    return bgm, resp, elbo, seconds


def _effective_components(
    resp: np.ndarray, min_cluster_mass: float, weights: np.ndarray | None = None
) -> np.ndarray:
    """Indices of the effective components, ordered by decreasing ``weights`` (default: the
    total responsibility ``N_k``), ties broken by component index.

    Effective: ``N_k = sum_n r_nk > min_cluster_mass`` *and* the argmax (among those) of at
    least one training point, so ``labels_`` uses exactly ``n_clusters_`` distinct labels."""
    nk = resp.sum(axis=0)
    keep = np.flatnonzero(nk > min_cluster_mass)
    if keep.size == 0:  # degenerate (tiny data): fall back to the heaviest component
        keep = np.array([int(np.argmax(nk))])
    winners = np.unique(keep[np.argmax(resp[:, keep], axis=1)])
    key = nk if weights is None else np.asarray(weights)
    return winners[np.lexsort((winners, -key[winners]))]


class MotionClusterer(ClusterMixin, BaseEstimator):
    """DP-GMM motion clustering with the paper's model selection (Gao et al. 2016, Sec. 3.3).

    For every truncation level ``K`` in ``truncations`` and every restart, fits scikit-learn's
    ``BayesianGaussianMixture`` (Dirichlet-process prior, full covariances) on standardised
    features, computes the full ELBO (:func:`dpgmm_elbo`) and keeps the fit with the highest
    one. This replaces the paper's memoized online VI with birth/merge moves (bnpy, Hughes &
    Sudderth 2013) by restarts over truncations.

    Priors (all on the standardised scale when ``standardize=True``)
    ----------------------------------------------------------------
    ``v_k ~ Beta(1, weight_concentration)``; ``Lambda_k ~ Wishart(inv(C), nu0)``;
    ``mu_k | Lambda_k ~ N(mean_prior, inv(mean_precision_prior * Lambda_k))`` where ``C`` is
    ``covariance_prior`` (a float means ``C = c * I``; scikit-learn's meaning: the Wishart inverse
    scale, so the prior mean precision is ``nu0 * inv(C)`` and ``E[Sigma_k] = C / (nu0 - d - 1)``)
    and ``nu0`` is ``degrees_of_freedom_prior`` (``None`` = ``n_features + 2``, the smallest
    integer for which ``E[Sigma_k]`` exists). The resolved values are in ``prior_``.

    Parameters
    ----------
    truncations : sequence of int
        Truncation levels ``K`` tried (the paper tried 1..100). Levels above ``n_samples`` are
        clipped to ``n_samples``; duplicates are dropped.
    n_restarts : int
        Seeds per truncation level (k-means initialisations). ``K = 1`` is fitted once (every
        initialisation gives the same fit).
    weight_concentration : float
        DP concentration ``alpha_0`` (set explicitly: scikit-learn's default is ``1/K``).
    mean_precision_prior : float
        ``beta0``, the prior precision of a component mean relative to its precision matrix.
    mean_prior : float or array of shape (n_features,)
        Prior mean ``m0`` (0 = the data mean when standardised).
    degrees_of_freedom_prior : float or None
        ``nu0 > n_features - 1``; ``None`` means ``n_features + 2``.
    covariance_prior : float or array of shape (n_features, n_features)
        Wishart inverse scale ``W0^{-1}``; a float ``c`` means ``c * I``.
    standardize : bool
        Fit on ``(X - mean) / std`` (a zero std is replaced by 1). Results are reported in
        original units either way.
    stick_truncation : {"variational", "model"}
        How the truncated stick-breaking prior enters the ELBO; see the module docstring.
    min_cluster_mass : float
        A component is effective when its total responsibility exceeds this (and it wins the
        argmax for at least one training point).
    max_iter, reg_covar, init_params :
        Passed to ``BayesianGaussianMixture``.
    tol : float
        Convergence threshold on the change of scikit-learn's lower bound *per sample*
        between iterations (passed as ``tol * n_samples``; scikit-learn's own ``tol`` is on the
        total). ``1e-4`` keeps the default grid on ~14.5k 6-D points well under a minute on
        2 cores; ``1e-5`` fits tighter (higher ELBOs, empty components pruned further) at
        about 1.5x the time.
    random_state : int, RandomState or None
        Seeds every (K, restart) fit through one ``SeedSequence``; results do not depend on
        ``n_jobs``.
    n_jobs : int or None
        Parallel fits over the grid with joblib (``None`` = 1).
    progress : bool
        Show a tqdm bar over the (K, restart) grid.

    Attributes
    ----------
    n_clusters_ : int
        Effective clusters, relabelled ``0..n_clusters_-1`` by decreasing ``E[pi_k]``.
    labels_ : (n_samples,) int
    elbo_ : float, full ELBO of the selected fit (on the standardised scale; standardising
        shifts the evidence of the original data by ``-n * sum(log std)``).
    selection_ : dict of arrays, one row per fit: ``truncation``, ``restart``, ``elbo``,
        ``n_effective``, ``n_iter``, ``converged``, ``lower_bound`` (scikit-learn's),
        ``seconds``.
    best_index_ : int, row of ``selection_`` that was kept.
    n_iter_ : int, variational iterations of the kept fit.
    saturated_ : bool, the kept fit is at the largest truncation and uses all its components
        (the grid may be too small: add larger truncations; a ``UserWarning`` says so).
    weights_ : (n_clusters_,) ``E[pi_k]`` of the effective clusters, renormalised to sum to 1.
    means_ : (n_clusters_, n_features) posterior means ``m_k`` in original units.
    covariances_ : (n_clusters_, n_features, n_features) ``E[Lambda_k]^{-1} = W_k^{-1}/nu_k``
        in original units.
    estimator_ : the selected ``BayesianGaussianMixture`` (standardised scale, all K comps).
    prior_ : DPGMMPrior; posterior_ : DPGMMPosterior (standardised scale, all components).
    components_ : (n_clusters_,) indices of the effective components in ``posterior_``.
    scale_mean_, scale_std_ : standardisation (zeros and ones when ``standardize=False``).
    """

    def __init__(
        self,
        truncations=(1, 5, 10, 20, 30, 40),
        n_restarts=2,
        weight_concentration=1.0,
        mean_precision_prior=0.1,
        mean_prior=0.0,
        degrees_of_freedom_prior=None,
        covariance_prior=1.0,
        standardize=True,
        stick_truncation="variational",
        min_cluster_mass=1.0,
        max_iter=200,
        tol=1e-4,
        reg_covar=1e-6,
        init_params="kmeans",
        random_state=None,
        n_jobs=None,
        progress=False,
    ):
        self.truncations = truncations
        self.n_restarts = n_restarts
        self.weight_concentration = weight_concentration
        self.mean_precision_prior = mean_precision_prior
        self.mean_prior = mean_prior
        self.degrees_of_freedom_prior = degrees_of_freedom_prior
        self.covariance_prior = covariance_prior
        self.standardize = standardize
        self.stick_truncation = stick_truncation
        self.min_cluster_mass = min_cluster_mass
        self.max_iter = max_iter
        self.tol = tol
        self.reg_covar = reg_covar
        self.init_params = init_params
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.progress = progress

    # ---------------------------------------------------------------- validation
    def _resolve_params(self, n_samples: int, d: int) -> dict:
        def positive(name, value):
            if isinstance(value, bool) or not isinstance(value, Real) or not value > 0:
                raise ValueError(f"{name} must be a positive float, got {value!r}.")
            return float(value)

        trunc = self.truncations
        if isinstance(trunc, Integral):
            trunc = (trunc,)
        try:
            trunc = [int(k) for k in trunc]
        except TypeError as exc:
            raise TypeError(
                f"truncations must be a sequence of positive ints, got {self.truncations!r}."
            ) from exc
        if len(trunc) == 0 or any(k < 1 for k in trunc):
            raise ValueError(
                f"truncations must be a non-empty sequence of ints >= 1, got {self.truncations!r}."
            )
        trunc = sorted({min(k, n_samples) for k in trunc})
        if (
            isinstance(self.n_restarts, bool)
            or not isinstance(self.n_restarts, Integral)
            or self.n_restarts < 1
        ):
            raise ValueError(f"n_restarts must be an int >= 1, got {self.n_restarts!r}.")
        _check_truncation(self.stick_truncation)
        alpha = positive("weight_concentration", self.weight_concentration)
        beta0 = positive("mean_precision_prior", self.mean_precision_prior)
        nu0 = d + 2.0 if self.degrees_of_freedom_prior is None else self.degrees_of_freedom_prior
        if isinstance(nu0, bool) or not isinstance(nu0, Real) or not nu0 > d - 1:
            raise ValueError(
                f"degrees_of_freedom_prior must be > n_features - 1 = {d - 1}, got {nu0!r}; "
                "use None for n_features + 2."
            )
        m0 = np.asarray(self.mean_prior, dtype=float)
        if m0.ndim == 0:
            m0 = np.full(d, float(m0))
        if m0.shape != (d,) or not np.all(np.isfinite(m0)):
            raise ValueError(
                f"mean_prior must be a float or a finite array of shape ({d},), got shape "
                f"{m0.shape}."
            )
        C = np.asarray(self.covariance_prior, dtype=float)
        if C.ndim == 0:
            if not C > 0:
                raise ValueError(f"covariance_prior must be > 0, got {self.covariance_prior!r}.")
            C = float(C) * np.eye(d)
        if C.shape != (d, d) or not np.allclose(C, C.T):
            raise ValueError(
                f"covariance_prior must be a float or a symmetric ({d}, {d}) matrix, got shape "
                f"{C.shape}."
            )
        try:
            cho_factor(C)
        except np.linalg.LinAlgError as exc:
            raise ValueError("covariance_prior must be positive definite.") from exc
        if not isinstance(self.min_cluster_mass, Real) or self.min_cluster_mass < 0:
            raise ValueError(f"min_cluster_mass must be >= 0, got {self.min_cluster_mass!r}.")
        if (
            isinstance(self.max_iter, bool)
            or not isinstance(self.max_iter, Integral)
            or self.max_iter < 1
        ):
            raise ValueError(f"max_iter must be an int >= 1, got {self.max_iter!r}.")
        return {
            "truncations": trunc,
            "alpha": alpha,
            "beta0": beta0,
            "nu0": float(nu0),
            "mean_prior": m0,
            "covariance_prior": C,
            "max_iter": int(self.max_iter),
            "tol": float(self.tol),
            "reg_covar": float(self.reg_covar),
            "init_params": self.init_params,
            "stick_truncation": self.stick_truncation,
            "blas_threads": 1,
        }

    def _standardise(self, X):
        return (X - self.scale_mean_) / self.scale_std_

    # ---------------------------------------------------------------- fit
    def fit(self, X, y=None):
        """Fit every (K, restart) of the grid and keep the highest full ELBO. ``y`` is ignored."""
        X = validate_data(self, X, dtype=np.float64, ensure_min_samples=2)
        n, d = X.shape
        params = self._resolve_params(n, d)
        if self.standardize:
            self.scale_mean_ = X.mean(axis=0)
            std = X.std(axis=0)
            self.scale_std_ = np.where(std > 0, std, 1.0)
        else:
            self.scale_mean_ = np.zeros(d)
            self.scale_std_ = np.ones(d)
        Xs = self._standardise(X)

        grid = [
            (K, r) for K in params["truncations"] for r in range(1 if K == 1 else self.n_restarts)
        ]
        if isinstance(self.random_state, np.random.RandomState):
            entropy = int(self.random_state.randint(0, 2**31 - 1))
        else:
            entropy = self.random_state
        children = np.random.SeedSequence(entropy).spawn(len(grid))
        seeds = [int(c.generate_state(1)[0]) for c in children]

        # Dispatch the largest truncations first (better load balance with n_jobs > 1); rows
        # of selection_ stay in (K, restart) order and the selection does not depend on it.
        order = sorted(range(len(grid)), key=lambda i: (-grid[i][0], i))
        n_jobs = 1 if self.n_jobs is None else self.n_jobs
        if n_jobs == 1:
            results = (_fit_one(Xs, grid[i][0], seeds[i], params) for i in order)
        else:
            from joblib import Parallel, delayed

            results = Parallel(n_jobs=n_jobs, return_as="generator")(
                delayed(_fit_one)(Xs, grid[i][0], seeds[i], params) for i in order
            )
        if self.progress:
            from tqdm.auto import tqdm

            results = tqdm(results, total=len(grid), desc="DP-GMM model selection (K, restart)")
        fits = dict(zip(order, results))

        rows = {k: [] for k in ("truncation", "restart", "elbo", "n_effective", "n_iter",
                                "converged", "lower_bound", "seconds")}
        best = None
        for i, (K, r) in enumerate(grid):
            bgm, resp, elbo, sec = fits[i]
            n_eff = _effective_components(resp, self.min_cluster_mass).size
            for key, val in (("truncation", K), ("restart", r), ("elbo", elbo),
                             ("n_effective", n_eff), ("n_iter", bgm.n_iter_),
                             ("converged", bgm.converged_), ("lower_bound", bgm.lower_bound_),
                             ("seconds", sec)):
                rows[key].append(val)
            # Ties go to the smaller (K, restart): the grid runs in that order and a later fit
            # must beat the best by more than rounding (empty components leave the bound equal
            # in exact arithmetic; the BLAS kernel can put either side ahead by ~1e-12 and
            # would otherwise decide the selection, CPU by CPU).
            if best is None or elbo > best[0] + _ELBO_TIE_TOL * max(1.0, abs(best[0])):
                best = (elbo, i, bgm, resp)
        del fits
        self.selection_ = {
            "truncation": np.array(rows["truncation"], dtype=int),
            "restart": np.array(rows["restart"], dtype=int),
            "elbo": np.array(rows["elbo"], dtype=float),
            "n_effective": np.array(rows["n_effective"], dtype=int),
            "n_iter": np.array(rows["n_iter"], dtype=int),
            "converged": np.array(rows["converged"], dtype=bool),
            "lower_bound": np.array(rows["lower_bound"], dtype=float),
            "seconds": np.array(rows["seconds"], dtype=float),
        }
        self.elbo_, self.best_index_, self.estimator_, resp = best
        self.n_iter_ = int(self.estimator_.n_iter_)
        self.prior_, self.posterior_ = posterior_from_sklearn(self.estimator_)
        post = self.posterior_
        expected_w = _expected_weights(post, self.stick_truncation)
        self.components_ = _effective_components(resp, self.min_cluster_mass, expected_w)
        self.n_clusters_ = int(self.components_.size)
        self.labels_ = np.argmax(resp[:, self.components_], axis=1)

        # Gaussians of the effective clusters in original units.
        c = self.components_
        w = expected_w[c]
        self.weights_ = w / w.sum()
        s = self.scale_std_
        self.means_ = post.means[c] * s + self.scale_mean_
        cov_std = post.W_inv[c] / post.nu[c, None, None]
        self.covariances_ = cov_std * s[None, :, None] * s[None, None, :]

        K_best = int(self.selection_["truncation"][self.best_index_])
        self.saturated_ = bool(
            K_best == max(params["truncations"]) and self.n_clusters_ >= K_best and K_best < n
        )
        if self.saturated_:
            warnings.warn(
                f"MotionClusterer: the best fit uses all {K_best} components of the largest "
                f"truncation in truncations={tuple(params['truncations'])}; the data may "
                "support more clusters. Add larger truncations.",
                UserWarning,
                stacklevel=2,
            )
        return self

    # ---------------------------------------------------------------- predict
    def _log_resp(self, X):
        check_is_fitted(self, "components_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        log_rho = _log_rho(self._standardise(X), self.posterior_, self.stick_truncation)
        log_rho = log_rho[:, self.components_]
        return log_rho - logsumexp(log_rho, axis=1, keepdims=True)

    def predict_proba(self, X):
        """Variational responsibilities over the effective clusters (PRML Eq. 10.49),
        renormalised over them; shape (n_samples, n_clusters_)."""
        return np.exp(self._log_resp(X))

    def predict(self, X):
        """Most responsible effective cluster (labels ``0..n_clusters_-1``)."""
        return np.argmax(self._log_resp(X), axis=1)

    def fit_predict(self, X, y=None):
        """Fit and return ``labels_``."""
        return self.fit(X).labels_

    def score(self, X, y=None):
        """Mean log density of ``X`` (original units) under the effective clusters' Gaussians
        ``sum_k weights_k N(x | means_k, covariances_k)`` (a plug-in, not the evidence)."""
        check_is_fitted(self, "components_")
        X = validate_data(self, X, dtype=np.float64, reset=False)
        lp = np.empty((X.shape[0], self.n_clusters_))
        for k in range(self.n_clusters_):
            L = np.linalg.cholesky(self.covariances_[k])
            z = solve_triangular(L, (X - self.means_[k]).T, lower=True)
            lp[:, k] = (
                np.log(self.weights_[k])
                - 0.5 * np.sum(z * z, axis=0)
                - np.sum(np.log(np.diag(L)))
                - 0.5 * X.shape[1] * _LOG_2PI
            )
        return float(np.mean(logsumexp(lp, axis=1)))

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.non_deterministic = False
        return tags


def _expected_weights(post: DPGMMPosterior, stick_truncation: str) -> np.ndarray:
    """``E[pi_k] = E[v_k] prod_{l<k} E[1 - v_l]`` (independent sticks under q)."""
    ev = post.a / (post.a + post.b)
    if stick_truncation == "model":
        ev = ev.copy()
        ev[-1] = 1.0
    return ev * np.concatenate([[1.0], np.cumprod(1.0 - ev[:-1])])
