"""Vector-valued Gaussian process with a separable kernel ``k(x, x')·B`` on a KRLS dictionary.

Excavator VGP-NBC paper, Section 3.1, Eq. 1–3 (after Álvarez, Rosasco & Lawrence 2012,
"Kernels for vector-valued functions", separable kernels). Model, for training inputs
``X`` (``m`` rows, e.g. a :class:`~sa_gym.learning.krls.KRLS` dictionary) and targets ``Y``
(``m × D``)::

    f ~ GP(μ₀, k(x, x')·B),      y_i = f(x_i) + ε_i,   ε_i ~ N(0, Σ_n)

With the output-major ordering ``vec(Y) = [y_{:,1}; …; y_{:,D}]`` (stacking columns) the
prior covariance is ``kron(B, K) + kron(Σ_n, I_m)``. The noise is ``Σ_n = noise·B``
(``noise_model="proportional"``, the paper's Eq. 3 form, where the mean
``μ(X*) = K(X, X*)ᵀ (K(X, X) + ω_n² I)⁻¹ Y`` does not depend on ``B`` and the predictive
covariance of one point is ``(σ²(x) + noise)·B``), ``Σ_n = noise·I`` (``"isotropic"``), or a
full ``D × D`` matrix passed as ``noise``.

Exact computation by a change of output basis: with ``V`` solving the generalised eigenproblem
``Vᵀ Σ_n V = I``, ``Vᵀ B V = diag(λ)``, the rotated outputs ``z = Vᵀ(y − μ₀)`` are ``D``
independent scalar GPs with kernel ``λ_d k`` and unit noise, so everything costs ``D`` scalar
GPs (one when the noise is proportional) instead of one ``mD × mD`` solve.

Log-likelihood of a point set ``(X*, Y*)`` (Eq. 3): the joint Gaussian density of
``vec(Y*)`` under the predictive distribution (Eq. 1–2) plus the noise,

* ``kind="scalar"``: ``log N(vec(Y*); vec(μ(X*)), Σ*)`` with
  ``Σ* = kron(B, K**|X) + kron(Σ_n, I_n)`` — the full multivariate log-density;
* ``kind="matrix"``: the ``D × D`` matrix ``L = −½ M + (c / D)·I`` where
  ``M = Eᵀ C⁻¹ E`` is Eq. 3's quadratic form evaluated on the ``n × D`` residual matrix
  after whitening the outputs by the noise, ``E = (Y* − μ(X*)) Σ_n^{-1/2}``, generalised to
  the non-separable case as ``M = A Wᵀ W Aᵀ`` (``W``: residuals of the rotated outputs
  whitened by their own predictive Cholesky factors, ``A = Σ_n^{1/2} V`` orthogonal), and
  ``c`` collects the log-determinant and ``2π`` terms. Entry ``(d, d')`` is the cross term of
  outputs ``d`` and ``d'`` in the quadratic form; the diagonal holds one log-likelihood per
  (whitened) output and ``trace(L)`` equals the scalar log-density exactly. With ``B = I``
  and isotropic noise, ``L`` is diagonal-dominant and ``L_dd`` is the ordinary scalar GP
  log-likelihood of output ``d``;
* ``kind="point"``: one marginal log-density per row (no cross-covariance between points).

``B`` is either given or estimated (``B="estimate"``) as a shrinkage estimate of the
covariance of the training targets around their mean,
``B = (Σ_i (y_i − ȳ)(y_i − ȳ)ᵀ + w·B₀) / (m + w)`` with ``B₀ = B_prior`` and
``w = B_prior_weight`` (an inverse-Wishart-style MAP that stays positive definite for one
sample). Kernel hyperparameters are used as given (no optimiser).
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.gaussian_process.kernels import RBF, Kernel
from sklearn.utils.validation import check_is_fitted

from sa_gym.learning.krls import KRLS, check_xy, validate_X, validate_Y

__all__ = ["VectorGP"]

_LOG_2PI = float(np.log(2.0 * np.pi))
_NOISE_MODELS = ("proportional", "isotropic")
_MEANS = ("zero", "constant")


def _sym_eig(M: np.ndarray):
    w, U = np.linalg.eigh(0.5 * (M + M.T))
    return w, U


class VectorGP(RegressorMixin, BaseEstimator):
    """Vector-valued GP regression with a separable kernel ``k(x, x')·B`` (paper Eq. 1–3).

    Parameters
    ----------
    kernel : sklearn kernel, default=None
        Scalar kernel ``k``; ``None`` means ``RBF(1.0)``. Not optimised.
    B : "estimate" or array-like of shape (D, D), default="estimate"
        Output covariance. ``None`` is the same as ``"estimate"`` (see module docstring).
    noise : float or array-like of shape (D, D), default=1e-2
        Observation-noise variance ``ω_n²`` (a scalar, interpreted through ``noise_model``)
        or a full ``D × D`` noise covariance ``Σ_n`` (then ``noise_model`` is ignored).
    noise_model : {"proportional", "isotropic"}, default="proportional"
        ``Σ_n = noise·B`` (paper Eq. 3) or ``Σ_n = noise·I``.
    mean : {"zero", "constant"}, default="constant"
        Prior mean ``μ₀``: zero, or the column means of the training targets.
    B_prior : float or array-like of shape (D, D), default=1.0
        ``B₀`` of the shrinkage estimate (a float means ``B_prior·I``).
    B_prior_weight : float, default=1.0
        Pseudo-count ``w`` of ``B₀`` (``0`` gives the plain empirical covariance, which is
        singular for fewer than ``D + 1`` distinct targets).
    jitter : float, default=1e-10
        Relative floor on the eigenvalues of ``B`` (times its largest eigenvalue) so that
        ``Σ_n = noise·B`` stays positive definite.

    Attributes
    ----------
    X_train_, y_train_ : training inputs and targets (``y_train_`` is 2-D, ``(m, D)``).
    B_ : (D, D) output covariance used; noise_cov_ : (D, D) ``Σ_n``; mean_ : (D,) ``μ₀``.
    n_features_in_, n_outputs_ : int

    Inputs are validated as scikit-learn does; fitted on a 1-D ``Y`` (one output),
    :meth:`predict` returns a 1-D mean. ``score`` is the R² of the predictive mean.
    """

    def __init__(
        self,
        kernel: Kernel | None = None,
        B="estimate",
        noise=1e-2,
        noise_model: str = "proportional",
        mean: str = "constant",
        B_prior=1.0,
        B_prior_weight: float = 1.0,
        jitter: float = 1e-10,
    ):
        self.kernel = kernel
        self.B = B
        self.noise = noise
        self.noise_model = noise_model
        self.mean = mean
        self.B_prior = B_prior
        self.B_prior_weight = B_prior_weight
        self.jitter = jitter

    # ------------------------------------------------------------------ fitting
    def fit(self, X, Y) -> "VectorGP":
        """Condition the GP on ``(X, Y)`` (Eq. 1–2). ``Y`` of shape ``(m, D)`` or ``(m,)``."""
        X = validate_X(self, X, reset=True)
        Y, y_1d = validate_Y(self, Y, X.shape[0])
        self._check_params(Y.shape[1])
        gram = self._kernel()(X)
        self._fit_gram(X, Y, gram)
        self._y_1d = y_1d
        return self

    def fit_dictionary(self, krls: KRLS, targets: str = "fitted") -> "VectorGP":
        """Fit on a fitted :class:`KRLS` dictionary (the paper's "VGP on the KRLS dictionary").

        ``targets="fitted"`` uses the KRLS predictions at the dictionary inputs ``K̃ α̃``
        (they summarise every sample KRLS has seen, not only the dictionary points);
        ``targets="observed"`` uses the targets observed when each point entered.
        The dictionary Gram matrix maintained by KRLS is reused (no kernel call).
        """
        check_is_fitted(krls, "alpha_")
        if targets not in ("fitted", "observed"):
            raise ValueError(f"targets must be 'fitted' or 'observed', got {targets!r}.")
        Y = krls.dictionary_fitted_ if targets == "fitted" else krls.dictionary_targets_
        if hasattr(self, "feature_names_in_"):  # of an earlier fit on a DataFrame
            del self.feature_names_in_
        self._fit_gram(krls.dictionary_, Y, krls.gram_)
        return self

    def _kernel(self) -> Kernel:
        return RBF(length_scale=1.0) if self.kernel is None else self.kernel

    def _check_params(self, D: int) -> None:
        if self.kernel is not None and not isinstance(self.kernel, Kernel):
            raise TypeError(
                "kernel must be a sklearn.gaussian_process.kernels.Kernel or None, got "
                f"{type(self.kernel).__name__}."
            )
        if self.noise_model not in _NOISE_MODELS:
            raise ValueError(
                f"noise_model must be one of {_NOISE_MODELS}, got {self.noise_model!r}."
            )
        if self.mean not in _MEANS:
            raise ValueError(f"mean must be one of {_MEANS}, got {self.mean!r}.")
        w = self.B_prior_weight
        if not isinstance(w, numbers.Real) or not np.isfinite(w) or w < 0:
            raise ValueError(f"B_prior_weight must be a finite float >= 0, got {w!r}.")

    def _resolve_B(self, Yc: np.ndarray) -> np.ndarray:
        D = Yc.shape[1]
        if self.B is None or (isinstance(self.B, str) and self.B == "estimate"):
            B0 = _matrix_param(self.B_prior, D, "B_prior")
            return (Yc.T @ Yc + self.B_prior_weight * B0) / (Yc.shape[0] + self.B_prior_weight)
        if isinstance(self.B, str):
            raise ValueError(f"B must be 'estimate', None or a (D, D) array, got {self.B!r}.")
        B = np.asarray(self.B, dtype=float)
        if B.shape != (D, D) or not np.all(np.isfinite(B)):
            raise ValueError(
                f"B must be a finite ({D}, {D}) array for {D} outputs, got shape {B.shape}."
            )
        if not np.allclose(B, B.T, atol=1e-12 * max(1.0, np.abs(B).max())):
            raise ValueError("B must be symmetric; pass (B + B.T) / 2.")
        if np.linalg.eigvalsh(B).min() < -1e-10 * max(1.0, np.abs(B).max()):
            raise ValueError("B must be positive semi-definite (it has a negative eigenvalue).")
        return B

    def _fit_gram(self, X, Y, gram, gram_inv_cache=None) -> None:
        """Core of ``fit``: everything from a precomputed Gram matrix ``k(X, X)``.

        ``gram_inv_cache``: optional dict used by :class:`VGPNBC` to reuse
        ``(λK + I)⁻¹`` across refits while the dictionary and ``λ`` are unchanged.
        """
        m, D = Y.shape
        self._check_params(D)
        mean = Y.mean(axis=0) if self.mean == "constant" else np.zeros(D)
        Yc = Y - mean
        B = self._resolve_B(Yc)
        scalar_noise = np.ndim(self.noise) == 0
        if scalar_noise:
            s = float(self.noise)
            if not np.isfinite(s) or s <= 0:
                raise ValueError(f"noise must be a float > 0 (a variance), got {self.noise!r}.")
        if scalar_noise and self.noise_model == "proportional":
            b, U = _sym_eig(B)
            b = np.maximum(b, self.jitter * max(b.max(), 1e-300))
            B = (U * b) @ U.T
            lam = np.full(D, 1.0 / s)
            V = U / np.sqrt(s * b)  # Vᵀ Σ_n V = I, Vᵀ B V = I/s
            Vinv = (U * np.sqrt(s * b)).T
            A = U
            logdetV = -0.5 * float(np.sum(np.log(s * b)))
            noise_cov = s * B
            shared = True
        else:
            noise_cov = s * np.eye(D) if scalar_noise else _matrix_param(self.noise, D, "noise")
            try:
                Ln = np.linalg.cholesky(noise_cov)
            except np.linalg.LinAlgError as exc:
                raise ValueError("noise covariance must be positive definite.") from exc
            Lninv = np.linalg.inv(Ln)
            lam, U = _sym_eig(Lninv @ B @ Lninv.T)
            lam = np.maximum(lam, 0.0)
            V = Lninv.T @ U
            Vinv = U.T @ Ln.T
            wn, Un = _sym_eig(noise_cov)
            A = (Un * np.sqrt(wn)) @ Un.T @ V
            logdetV = -float(np.sum(np.log(np.diag(Ln))))
            shared = False
        # (λ_d K + I)⁻¹, one per rotated output (one shared matrix when λ is constant).
        lam_groups = lam[:1] if shared else lam
        key = None
        if gram_inv_cache is not None and shared:
            key = float(lam[0])
            if gram_inv_cache.get("key") == key:
                Ainv = gram_inv_cache["inv"]
            else:
                Ainv = _inv_stack(gram, lam_groups)
                gram_inv_cache["key"], gram_inv_cache["inv"] = key, Ainv
        else:
            Ainv = _inv_stack(gram, lam_groups)
        Z = Yc @ V  # rotated centred targets, (m, D)
        if shared:
            beta = lam[0] * (Ainv[0] @ Z)
        else:
            beta = lam * np.einsum("dij,jd->id", Ainv, Z)
        self.X_train_ = X
        self.y_train_ = Y
        self.mean_ = mean
        self.B_ = B
        self.noise_cov_ = noise_cov
        self.n_features_in_ = X.shape[1]
        self.n_outputs_ = D
        self._y_1d = False
        self._lam = lam
        self._V, self._Vinv, self._A, self._logdetV = V, Vinv, A, logdetV
        self._Ainv, self._shared = Ainv, shared
        self._beta = beta

    # ------------------------------------------------------------------ prediction
    def _check_X(self, X) -> np.ndarray:
        check_is_fitted(self, "B_")
        return validate_X(self, X, reset=False)

    def _rotated(self, Ks: np.ndarray, kss_diag: np.ndarray):
        """Rotated predictive means (n, D) and latent variances (n, D) from k(X*, X)."""
        mz = Ks @ self._beta
        lam = self._lam
        if self._shared:
            q = np.einsum("ij,jk,ik->i", Ks, self._Ainv[0], Ks)[:, None]
        else:
            q = np.einsum("ij,djk,ik->id", Ks, self._Ainv, Ks)
        var = lam * kss_diag[:, None] - lam**2 * q
        return mz, np.maximum(var, 0.0)

    def predict(self, X, return_cov: bool = False, include_noise: bool = False):
        """Predictive mean ``μ(X*)`` (Eq. 2), shape ``(n, D)`` (``(n,)`` if fitted on a 1-D Y).

        With ``return_cov=True`` also the per-point ``D × D`` covariances ``(n, D, D)`` of the
        latent ``f(x*)`` (Eq. 2), plus ``Σ_n`` when ``include_noise=True``.
        """
        X = self._check_X(X)
        kern = self._kernel()
        Ks = kern(X, self.X_train_)
        mz, var = self._rotated(Ks, kern.diag(X))
        mu = self.mean_ + mz @ self._Vinv
        if getattr(self, "_y_1d", False):  # (absent from a model pickled before it existed)
            mu = mu[:, 0]
        if not return_cov:
            return mu
        c = var + (1.0 if include_noise else 0.0)
        cov = np.einsum("di,nd,dj->nij", self._Vinv, c, self._Vinv)
        return mu, cov

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    def predict_joint(self, X, include_noise: bool = False):
        """Mean ``vec(μ(X*))`` and the full ``nD × nD`` covariance, output-major ordering.

        Dense reference object (``O((nD)²)`` memory); used for checks and small sets.
        """
        X = self._check_X(X)
        mu, C = self._joint_rotated(X, include_noise)
        n, D = mu.shape[0], self.n_outputs_
        # y = μ₀ + Vinvᵀ z per point: vec_y = kron(Vinvᵀ, I_n) vec_z
        T = np.kron(self._Vinv.T, np.eye(n))
        Cz = np.zeros((n * D, n * D))
        for d in range(D):
            Cz[d * n : (d + 1) * n, d * n : (d + 1) * n] = C[d]
        return mu.T.reshape(-1), T @ Cz @ T.T

    def _joint_rotated(self, X, include_noise: bool):
        kern = self._kernel()
        Ks = kern(X, self.X_train_)
        Kss = kern(X)
        lam = self._lam
        mz = Ks @ self._beta
        mu = self.mean_ + mz @ self._Vinv
        n, D = X.shape[0], self.n_outputs_
        if self._shared:
            Q = Ks @ self._Ainv[0] @ Ks.T
            C = np.broadcast_to(lam[0] * Kss - lam[0] ** 2 * Q, (D, n, n)).copy()
        else:
            Q = np.einsum("ij,djk,lk->dil", Ks, self._Ainv, Ks)
            C = lam[:, None, None] * Kss[None] - (lam**2)[:, None, None] * Q
        if include_noise:
            C = C + np.eye(n)[None]
        return mu, C

    def log_evidence(self, X, Y, kind: str = "scalar"):
        """Log marginal likelihood of ``(X, Y)`` under the *prior* ``GP(μ₀, k·B) + Σ_n``.

        Uses this model's ``μ₀``, ``B`` and ``Σ_n`` but not its training data:
        ``log N(vec(Y); vec(μ₀), kron(B, k(X, X)) + kron(Σ_n, I))``; ``kind`` as in
        :meth:`log_likelihood` (``"scalar"`` or ``"matrix"``).
        """
        check_is_fitted(self, "B_")
        X, Y, _ = check_xy(X, Y, n_features=self.n_features_in_, n_outputs=self.n_outputs_)
        if kind not in ("scalar", "matrix"):
            raise ValueError(f"kind must be 'scalar' or 'matrix', got {kind!r}.")
        n = X.shape[0]
        Kss = self._kernel()(X)
        C = self._lam[:, None, None] * Kss[None] + np.eye(n)[None]
        mu = np.broadcast_to(self.mean_, Y.shape)
        return self._set_loglik(mu, C, Y, kind)

    def log_likelihood(self, X, Y, kind: str = "scalar"):
        """Eq. 3: log-likelihood of the set ``(X*, Y*)`` under the predictive model + noise.

        ``kind``: ``"scalar"`` (joint log-density of ``vec(Y*)``), ``"matrix"`` (the ``D × D``
        matrix defined in the module docstring, ``trace == scalar``) or ``"point"`` (per-row
        marginal log-densities, shape ``(n,)``).
        """
        check_is_fitted(self, "B_")
        X, Y, _ = check_xy(X, Y, n_features=self.n_features_in_, n_outputs=self.n_outputs_)
        if kind == "point":
            kern = self._kernel()
            Ks = kern(X, self.X_train_)
            return self._point_loglik(Ks, kern.diag(X), Y)
        if kind not in ("scalar", "matrix"):
            raise ValueError(f"kind must be 'scalar', 'matrix' or 'point', got {kind!r}.")
        mu, C = self._joint_rotated(X, include_noise=True)
        return self._set_loglik(mu, C, Y, kind)

    def _set_loglik(self, mu, C, Y, kind):
        n, D = Y.shape
        E = (Y - mu) @ self._V  # rotated residuals (n, D)
        L = np.linalg.cholesky(C)  # (D, n, n)
        W = np.linalg.solve(L, E.T[:, :, None])[:, :, 0]  # (D, n)
        logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum()
        const = -0.5 * logdet - 0.5 * n * D * _LOG_2PI + n * self._logdetV
        if kind == "scalar":
            return float(-0.5 * np.sum(W * W) + const)
        WA = W.T @ self._A.T  # (n, D)
        return -0.5 * (WA.T @ WA) + (const / D) * np.eye(D)

    def _point_loglik(self, Ks, kss_diag, Y):
        mz, var = self._rotated(Ks, kss_diag)
        c = var + 1.0
        E = (Y - self.mean_) @ self._V - mz
        D = self.n_outputs_
        return (
            -0.5 * np.sum(E * E / c + np.log(c), axis=1)
            - 0.5 * D * _LOG_2PI
            + self._logdetV
        )


def _matrix_param(value, D: int, name: str) -> np.ndarray:
    if np.ndim(value) == 0:
        v = float(value)
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{name} must be > 0 or a ({D}, {D}) matrix, got {value!r}.")
        return v * np.eye(D)
    M = np.asarray(value, dtype=float)
    if M.shape != (D, D) or not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be a finite ({D}, {D}) matrix, got shape {M.shape}.")
    return 0.5 * (M + M.T)


def _inv_stack(gram: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """``(λ_d K + I)⁻¹`` for each ``λ_d`` (shape ``(len(lam), m, m)``), via Cholesky."""
    m = gram.shape[0]
    eye = np.eye(m)
    A = lam[:, None, None] * gram[None] + eye[None]
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError as exc:
        raise ValueError(
            "the kernel matrix plus noise is not positive definite; try increasing noise."
        ) from exc
    Linv = np.linalg.solve(L, np.broadcast_to(eye, A.shape))
    return np.swapaxes(Linv, 1, 2) @ Linv
