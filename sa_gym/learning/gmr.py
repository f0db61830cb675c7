"""Gaussian mixture regression (GMR): conditionals of a Gaussian mixture over joint variables.

Given a mixture ``p(z) = sum_k w_k N(z | mu_k, Sigma_k)`` over joint variables ``z = (x, y)``
(for Gao et al. 2016 the task features ``q``, with ``x = (x_eta, y_eta)`` and
``y = (v_x, v_y, v_omega)`` the command), the conditional is again a mixture (Ghahramani &
Jordan 1994; Calinon et al. 2007, Eqs. 2-4):

    p(y | x) = sum_k h_k(x) N(y | mu_k^{y|x}(x), Sigma_k^{y|x})
    mu_k^{y|x}(x) = mu_k^y + Sigma_k^{yx} inv(Sigma_k^{xx}) (x - mu_k^x)
    Sigma_k^{y|x} = Sigma_k^{yy} - Sigma_k^{yx} inv(Sigma_k^{xx}) Sigma_k^{xy}
    h_k(x) = w_k N(x | mu_k^x, Sigma_k^{xx}) / sum_j w_j N(x | mu_j^x, Sigma_j^{xx})

with mixture moments ``E[y|x] = sum_k h_k mu_k^{y|x}`` and ``Cov[y|x] = sum_k h_k (Sigma_k^{y|x}
+ (mu_k^{y|x} - E[y|x])(mu_k^{y|x} - E[y|x])^T)``. The responsibilities ``h_k`` can be replaced
by a given cluster (one-hot) or by cluster probabilities from a classifier (e.g. the SOGP
classifier), which is how the autonomous command ``E[u | x_eta, y_eta, cluster]`` of the
assistance wrapper is produced.

:class:`GaussianMixtureRegressor` is a scikit-learn regressor: either a fixed model built from
given Gaussians (``fit()`` only conditions them) or a mixture learnt on the joint ``[X, y]`` by
``fit(X, y)``; it pickles and is cheap to fit from given Gaussians.
"""

from __future__ import annotations

import math
from numbers import Integral

import numpy as np
from scipy.linalg import solve_triangular
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.mixture import GaussianMixture
from sklearn.utils.validation import check_is_fitted, validate_data

__all__ = ["GaussianMixtureRegressor"]

_LOG_2PI = math.log(2.0 * math.pi)


def _as_dims(dims, n_features: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(list(dims) if not isinstance(dims, Integral) else [dims])
    except TypeError as exc:
        raise TypeError(f"{name} must be a sequence of ints, got {dims!r}.") from exc
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty.")
    if arr.dtype.kind not in "iu" or arr.ndim != 1:
        raise TypeError(f"{name} must be a 1-D sequence of ints, got {dims!r}.")
    if np.any(arr < 0) or np.any(arr >= n_features):
        raise ValueError(
            f"{name} = {arr.tolist()} out of range for Gaussians over {n_features} variables "
            f"(valid indices 0..{n_features - 1})."
        )
    if np.unique(arr).size != arr.size:
        raise ValueError(f"{name} = {arr.tolist()} contains duplicates.")
    return arr.astype(int)


class GaussianMixtureRegressor(RegressorMixin, BaseEstimator):
    """Conditional mean and covariance of output variables given input variables under a
    Gaussian mixture (Calinon et al. 2007, Eqs. 2-4; see the module docstring).

    Two ways to a fitted model (``__init__`` only stores the parameters):

    * **Given Gaussians** (``weights``, ``means``, ``covariances``, ``input_dims``,
      ``output_dims``; or :meth:`from_mixture`): ``fit()`` validates them and conditions the
      mixture; nothing is learnt. ``fit(X, y)`` does the same and only checks that ``X`` has
      ``len(input_dims)`` and ``y`` ``len(output_dims)`` columns (a fixed model scored on data).
    * **Learnt**: with the Gaussians left ``None``, ``fit(X, y)`` fits a full-covariance
      ``sklearn.mixture.GaussianMixture`` of ``n_components`` over the joint ``[X, y]``
      (``reg_covar``, ``max_iter``, ``n_init``, ``random_state``), inputs = the columns of ``X``.

    ``predict`` (``score`` = R² of the conditional mean), ``responsibilities``,
    ``log_marginal_components`` and ``predict_components`` take ``X`` of shape
    ``(n_samples, d_x)``, the input variables in the order of ``input_dims``.

    Parameters
    ----------
    weights : (K,) nonnegative mixture weights (renormalised to sum to 1), or None.
    means : (K, D) component means over the joint variables, or None.
    covariances : (K, D, D) symmetric positive-definite component covariances, or None.
    input_dims : sequence of int, indices of the conditioning variables ``x`` (length d_x);
        given Gaussians only.
    output_dims : sequence of int, indices of the predicted variables ``y`` (length d_y),
        disjoint from ``input_dims``; given Gaussians only.
    n_components : int or None, default=None
        Number of Gaussians: learnt (None means 1), or, with given Gaussians, None or K.
    reg_covar, max_iter, n_init, random_state :
        Of the learnt ``GaussianMixture`` (defaults 1e-6, 100, 1, None).

    Attributes
    ----------
    weights_, means_, covariances_ : the joint mixture, (K,), (K, D), (K, D, D).
    input_dims_, output_dims_ : (d_x,), (d_y,) int arrays.
    n_components_, n_inputs_, n_outputs_, n_features_in_ (= d_x) : int
    gain_ : (K, d_y, d_x) ``Sigma^{yx} inv(Sigma^{xx})``; ``offset_`` : (K, d_y);
    conditional_covariances_ : (K, d_y, d_y) ``Sigma_k^{y|x}`` (independent of ``x``).
    n_iter_, converged_ : EM iterations and convergence of the learnt mixture (0, True for
        given Gaussians).
    """

    def __init__(self, weights=None, means=None, covariances=None, input_dims=None,
                 output_dims=None, n_components=None, reg_covar=1e-6, max_iter=100, n_init=1,
                 random_state=None):
        self.weights = weights
        self.means = means
        self.covariances = covariances
        self.input_dims = input_dims
        self.output_dims = output_dims
        self.n_components = n_components
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.n_init = n_init
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    # ------------------------------------------------------------------ fitting
    def fit(self, X=None, y=None):
        """Condition the given Gaussians, or learn a joint mixture on ``[X, y]`` (class doc).

        Returns self.
        """
        given = [g is not None for g in (self.weights, self.means, self.covariances)]
        if any(given) and not all(given):
            raise ValueError(
                "weights, means and covariances must be given together (a fixed mixture) or "
                "all left None (the mixture is learnt by fit(X, y)); got only "
                f"{[n for n, g in zip(('weights', 'means', 'covariances'), given) if g]}."
            )
        if all(given):
            self._condition(self.weights, self.means, self.covariances, self.input_dims,
                            self.output_dims)
            self.n_iter_, self.converged_ = 0, True  # nothing learnt
            self._y_1d = False
            if X is None and y is None:
                if hasattr(self, "feature_names_in_"):
                    del self.feature_names_in_
                self.n_features_in_ = self.n_inputs_
                return self
            if X is None or y is None:
                raise ValueError("pass both X and y to fit (they are only checked), or neither.")
            X, Y, self._y_1d = self._fit_data(X, y)
            if X.shape[1] != self.n_inputs_ or Y.shape[1] != self.n_outputs_:
                raise ValueError(
                    f"X has {X.shape[1]} columns and y {Y.shape[1]}, but the given Gaussians "
                    f"have input_dims {self.input_dims_.tolist()} and output_dims "
                    f"{self.output_dims_.tolist()}: pass X of shape (n, {self.n_inputs_}) and "
                    f"y of shape (n, {self.n_outputs_})."
                )
            return self
        for name in ("input_dims", "output_dims"):
            if getattr(self, name) is not None:
                raise ValueError(
                    f"{name}={getattr(self, name)!r} needs given Gaussians (weights, means, "
                    f"covariances); a mixture learnt by fit(X, y) conditions on the columns of "
                    f"X: leave {name}=None."
                )
        if X is None:
            raise ValueError(
                "fit needs X and y to learn the mixture (no Gaussians were given); pass "
                "fit(X, y) or give weights, means, covariances, input_dims, output_dims."
            )
        X, Y, y_1d = self._fit_data(X, y)
        K = 1 if self.n_components is None else self.n_components
        if not isinstance(K, Integral) or isinstance(K, bool) or K < 1:
            raise ValueError(f"n_components must be None or an int >= 1, got {K!r}.")
        if X.shape[0] < K:
            raise ValueError(
                f"n_components={K} needs at least {K} samples to learn the mixture, got "
                f"n_samples = {X.shape[0]}; lower n_components or pass more samples."
            )
        Z = np.hstack([X, Y])
        gm = GaussianMixture(n_components=K, covariance_type="full", reg_covar=self.reg_covar,
                             max_iter=self.max_iter, n_init=self.n_init,
                             random_state=self.random_state).fit(Z)
        dx = X.shape[1]
        self._condition(gm.weights_, gm.means_, gm.covariances_, np.arange(dx),
                        np.arange(dx, Z.shape[1]))
        self.n_iter_, self.converged_ = int(gm.n_iter_), bool(gm.converged_)
        self._y_1d = y_1d
        return self

    def _fit_data(self, X, y):
        if y is None:
            raise ValueError(
                f"{type(self).__name__} requires y to be passed, but the target y is None; "
                "pass y of shape (n_samples,) or (n_samples, n_outputs)."
            )
        X, Y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        y_1d = Y.ndim == 1
        return X, (Y[:, None] if y_1d else Y), y_1d

    def _condition(self, weights, means, covariances, input_dims, output_dims) -> None:
        """Validate the Gaussians and precompute the per-component conditionals (Eqs. 2-3)."""
        means = np.asarray(means, dtype=float)
        if means.ndim != 2:
            raise ValueError(f"means must have shape (K, D), got {means.shape}.")
        K, D = means.shape
        weights = np.asarray(weights, dtype=float).reshape(-1)
        covariances = np.asarray(covariances, dtype=float)
        if weights.shape != (K,):
            raise ValueError(f"weights must have shape ({K},) to match means, got {weights.shape}.")
        if covariances.shape != (K, D, D):
            raise ValueError(
                f"covariances must have shape ({K}, {D}, {D}) to match means, got "
                f"{covariances.shape}."
            )
        for name, arr in (("weights", weights), ("means", means), ("covariances", covariances)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contains NaN or inf.")
        if np.any(weights < 0) or not weights.sum() > 0:
            raise ValueError(f"weights must be nonnegative with a positive sum, got {weights}.")
        if not np.allclose(covariances, np.swapaxes(covariances, 1, 2), rtol=1e-8, atol=1e-12):
            raise ValueError("covariances must be symmetric.")
        if input_dims is None or output_dims is None:
            raise ValueError(
                "input_dims and output_dims must be given with the Gaussians (indices of the "
                f"conditioning and predicted variables among the {D} joint variables)."
            )
        ix = _as_dims(input_dims, D, "input_dims")
        iy = _as_dims(output_dims, D, "output_dims")
        if np.intersect1d(ix, iy).size:
            raise ValueError(
                f"input_dims {ix.tolist()} and output_dims {iy.tolist()} overlap; they must be "
                "disjoint."
            )
        n = self.n_components
        if n is not None and n != K and self.means is not None:
            raise ValueError(
                f"n_components={n!r} but the given Gaussians have K = {K} components; pass "
                f"n_components=None or {K}."
            )

        self.weights_ = weights / weights.sum()
        self.means_ = means
        self.covariances_ = covariances
        self.input_dims_ = ix
        self.output_dims_ = iy
        self.n_components_, self.n_inputs_, self.n_outputs_ = K, ix.size, iy.size

        with np.errstate(divide="ignore"):
            self._log_weights = np.log(self.weights_)
        self._chol_xx = np.empty((K, ix.size, ix.size))
        self.gain_ = np.empty((K, iy.size, ix.size))
        self.offset_ = np.empty((K, iy.size))
        self.conditional_covariances_ = np.empty((K, iy.size, iy.size))
        for k in range(K):
            S = covariances[k]
            Sxx = S[np.ix_(ix, ix)]
            Syx = S[np.ix_(iy, ix)]
            Syy = S[np.ix_(iy, iy)]
            try:
                L = np.linalg.cholesky(Sxx)
            except np.linalg.LinAlgError as exc:
                raise ValueError(
                    f"The input block of covariances[{k}] is not positive definite; add a small "
                    "ridge to the covariances (e.g. 1e-9 * I)."
                ) from exc
            self._chol_xx[k] = L
            # gain = Syx inv(Sxx) via two triangular solves: inv(Sxx) = L^-T L^-1
            tmp = solve_triangular(L, Syx.T, lower=True)  # L^-1 Sxy
            self.gain_[k] = solve_triangular(L.T, tmp, lower=False).T
            cond = Syy - tmp.T @ tmp  # Syy - Syx inv(Sxx) Sxy
            self.conditional_covariances_[k] = 0.5 * (cond + cond.T)
            self.offset_[k] = means[k, iy] - self.gain_[k] @ means[k, ix]

    @classmethod
    def from_mixture(cls, mixture, input_dims, output_dims, components=None):
        """Build from any fitted object with ``weights_``, ``means_``, ``covariances_`` (full),
        e.g. :class:`~sa_gym.learning.dpgmm.MotionClusterer` (original units) or
        ``sklearn.mixture.GaussianMixture``. ``components`` selects a subset of components.
        Returns the fitted (conditioned) model."""
        for attr in ("weights_", "means_", "covariances_"):
            if not hasattr(mixture, attr):
                raise TypeError(
                    f"from_mixture needs a fitted mixture with weights_, means_, covariances_; "
                    f"{type(mixture).__name__} has no {attr} (fit it first)."
                )
        w, m, c = mixture.weights_, mixture.means_, np.asarray(mixture.covariances_)
        if c.ndim != 3:
            raise ValueError(
                f"from_mixture needs full covariances of shape (K, D, D), got {c.shape}."
            )
        if components is not None:
            components = np.asarray(components, dtype=int)
            w, m, c = w[components], m[components], c[components]
        return cls(w, m, c, input_dims, output_dims, n_components=len(w)).fit()

    # ------------------------------------------------------------------ helpers
    def _check_X(self, X) -> np.ndarray:
        """``validate_data(self, X, reset=False)``: a finite 2-D array ``(n, d_x)``. A finite
        2-D float64 ndarray of the fitted width, fitted without feature names, skips sklearn's
        checks (the per-step path of the assistance wrapper)."""
        check_is_fitted(self, "gain_")
        if (type(X) is np.ndarray and X.dtype == np.float64 and X.ndim == 2 and X.shape[0] > 0
                and X.shape[1] == self.n_features_in_ and not hasattr(self, "feature_names_in_")
                and np.isfinite(X).all()):
            return X
        return validate_data(self, X, reset=False, dtype=np.float64)

    def _weights_for(self, X, cluster, cluster_proba) -> np.ndarray:
        n, K = X.shape[0], self.n_components_
        if cluster is not None and cluster_proba is not None:
            raise ValueError("Give at most one of cluster and cluster_proba.")
        if cluster is not None:
            c = np.asarray(cluster)
            if c.dtype.kind not in "iu":
                raise TypeError(f"cluster must be an int or int array, got {cluster!r}.")
            c = np.broadcast_to(c, (n,)) if c.ndim == 0 else c
            if c.shape != (n,):
                raise ValueError(f"cluster must be an int or have shape ({n},), got {c.shape}.")
            if np.any(c < 0) or np.any(c >= K):
                raise ValueError(f"cluster out of range 0..{K - 1}: {np.unique(c).tolist()}.")
            H = np.zeros((n, K))
            H[np.arange(n), c] = 1.0
            return H
        if cluster_proba is not None:
            P = np.asarray(cluster_proba, dtype=float)
            if P.ndim == 1:
                P = np.broadcast_to(P, (n, P.shape[0]))
            if P.shape != (n, K):
                raise ValueError(
                    f"cluster_proba must have shape ({n}, {K}) or ({K},), got "
                    f"{np.shape(cluster_proba)}."
                )
            if not np.all(np.isfinite(P)) or np.any(P < 0):
                raise ValueError("cluster_proba must be finite and nonnegative.")
            s = P.sum(axis=1, keepdims=True)
            if np.any(s <= 0):
                raise ValueError("every row of cluster_proba must have a positive sum.")
            return P / s
        return self.responsibilities(X)

    # ------------------------------------------------------------------ API
    def log_marginal_components(self, X) -> np.ndarray:
        """``ln w_k + ln N(x | mu_k^x, Sigma_k^{xx})``, shape (n, K) (Cholesky, no inverse)."""
        X = self._check_X(X)
        out = np.empty((X.shape[0], self.n_components_))
        for k in range(self.n_components_):
            L = self._chol_xx[k]
            z = solve_triangular(L, (X - self.means_[k, self.input_dims_]).T, lower=True)
            out[:, k] = (
                self._log_weights[k]
                - 0.5 * np.sum(z * z, axis=0)
                - np.sum(np.log(np.diag(L)))
                - 0.5 * self.n_inputs_ * _LOG_2PI
            )
        return out

    def responsibilities(self, X) -> np.ndarray:
        """``h_k(x)`` of Eq. 4 (log-sum-exp normalised), shape (n, K)."""
        lp = self.log_marginal_components(X)
        return np.exp(lp - logsumexp(lp, axis=1, keepdims=True))

    def predict_components(self, X):
        """Per-component conditional means (n, K, d_y) and covariances (K, d_y, d_y)."""
        X = self._check_X(X)
        mu = np.einsum("kyx,nx->nky", self.gain_, X) + self.offset_[None, :, :]
        return mu, self.conditional_covariances_.copy()

    def predict(self, X, return_cov=False, cluster=None, cluster_proba=None):
        """``E[y | x]`` (and ``Cov[y | x]`` if ``return_cov``) for each row of ``X``.

        Parameters
        ----------
        X : (n, d_x) input variables, in the order of ``input_dims`` (one point: ``x[None]``).
        cluster : int or (n,) int, condition on one component (replaces ``h_k`` by one-hot).
        cluster_proba : (n, K) or (K,) probabilities that replace ``h_k`` (renormalised),
            e.g. a classifier's ``predict_proba`` over the same clusters.

        Returns
        -------
        mean : (n, d_y) (``(n,)`` if learnt by ``fit(X, y)`` on a 1-D ``y``);
        cov : (n, d_y, d_y).
        """
        X = self._check_X(X)
        H = self._weights_for(X, cluster, cluster_proba)
        mu_k, cov_k = self.predict_components(X)
        mean = np.einsum("nk,nky->ny", H, mu_k)
        out = mean[:, 0] if self._y_1d else mean
        if not return_cov:
            return out
        dev = mu_k - mean[:, None, :]
        cov = np.einsum("nk,kab->nab", H, cov_k) + np.einsum("nk,nka,nkb->nab", H, dev, dev)
        return out, cov
