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

:class:`GaussianMixtureRegressor` is a fixed model built from given Gaussians (it is not
trained from data, so it has no ``fit``); it pickles and is cheap to construct.
"""

from __future__ import annotations

import math
from numbers import Integral

import numpy as np
from scipy.linalg import solve_triangular
from scipy.special import logsumexp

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


class GaussianMixtureRegressor:
    """Conditional mean and covariance of output variables given input variables under a
    Gaussian mixture (Calinon et al. 2007, Eqs. 2-4; see the module docstring).

    Parameters
    ----------
    weights : (K,) nonnegative mixture weights (renormalised to sum to 1).
    means : (K, D) component means over the joint variables.
    covariances : (K, D, D) symmetric positive-definite component covariances.
    input_dims : sequence of int, indices of the conditioning variables ``x`` (length d_x).
    output_dims : sequence of int, indices of the predicted variables ``y`` (length d_y),
        disjoint from ``input_dims``.

    Attributes
    ----------
    n_components, n_inputs, n_outputs : int
    gain_ : (K, d_y, d_x) ``Sigma^{yx} inv(Sigma^{xx})``; ``offset_`` : (K, d_y);
    conditional_covariances_ : (K, d_y, d_y) ``Sigma_k^{y|x}`` (independent of ``x``).
    """

    def __init__(self, weights, means, covariances, input_dims, output_dims):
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
        ix = _as_dims(input_dims, D, "input_dims")
        iy = _as_dims(output_dims, D, "output_dims")
        if np.intersect1d(ix, iy).size:
            raise ValueError(
                f"input_dims {ix.tolist()} and output_dims {iy.tolist()} overlap; they must be "
                "disjoint."
            )

        self.weights = weights / weights.sum()
        self.means = means
        self.covariances = covariances
        self.input_dims = ix
        self.output_dims = iy
        self.n_components, self.n_inputs, self.n_outputs = K, ix.size, iy.size

        with np.errstate(divide="ignore"):
            self._log_weights = np.log(self.weights)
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
        ``sklearn.mixture.GaussianMixture``. ``components`` selects a subset of components."""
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
        return cls(w, m, c, input_dims, output_dims)

    # ------------------------------------------------------------------ helpers
    def _check_X(self, X) -> tuple[np.ndarray, bool]:
        X = np.asarray(X, dtype=float)
        single = X.ndim == 1
        if single:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.n_inputs:
            raise ValueError(
                f"X must have shape (n_samples, {self.n_inputs}) (the input_dims "
                f"{self.input_dims.tolist()}), got {np.shape(X)}."
            )
        if not np.all(np.isfinite(X)):
            raise ValueError("X contains NaN or inf.")
        return X, single

    def _weights_for(self, X, cluster, cluster_proba) -> np.ndarray:
        n, K = X.shape[0], self.n_components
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
        X, _ = self._check_X(X)
        out = np.empty((X.shape[0], self.n_components))
        for k in range(self.n_components):
            L = self._chol_xx[k]
            z = solve_triangular(L, (X - self.means[k, self.input_dims]).T, lower=True)
            out[:, k] = (
                self._log_weights[k]
                - 0.5 * np.sum(z * z, axis=0)
                - np.sum(np.log(np.diag(L)))
                - 0.5 * self.n_inputs * _LOG_2PI
            )
        return out

    def responsibilities(self, X) -> np.ndarray:
        """``h_k(x)`` of Eq. 4 (log-sum-exp normalised), shape (n, K)."""
        lp = self.log_marginal_components(X)
        return np.exp(lp - logsumexp(lp, axis=1, keepdims=True))

    def predict_components(self, X):
        """Per-component conditional means (n, K, d_y) and covariances (K, d_y, d_y)."""
        X, _ = self._check_X(X)
        mu = np.einsum("kyx,nx->nky", self.gain_, X) + self.offset_[None, :, :]
        return mu, self.conditional_covariances_.copy()

    def predict(self, X, return_cov=False, cluster=None, cluster_proba=None):
        """``E[y | x]`` (and ``Cov[y | x]`` if ``return_cov``) for each row of ``X``.

        Parameters
        ----------
        X : (n, d_x) or (d_x,) input variables, in the order of ``input_dims``.
        cluster : int or (n,) int, condition on one component (replaces ``h_k`` by one-hot).
        cluster_proba : (n, K) or (K,) probabilities that replace ``h_k`` (renormalised),
            e.g. a classifier's ``predict_proba`` over the same clusters.

        Returns
        -------
        mean : (n, d_y) (or (d_y,) for a 1-D ``X``); cov : (n, d_y, d_y) (or (d_y, d_y)).
        """
        X, single = self._check_X(X)
        H = self._weights_for(X, cluster, cluster_proba)
        mu_k, cov_k = self.predict_components(X)
        mean = np.einsum("nk,nky->ny", H, mu_k)
        if not return_cov:
            return mean[0] if single else mean
        dev = mu_k - mean[:, None, :]
        cov = np.einsum("nk,kab->nab", H, cov_k) + np.einsum("nk,nka,nkb->nab", H, dev, dev)
        return (mean[0], cov[0]) if single else (mean, cov)
