"""Sparse online Gaussian process regression and the one-vs-all SOGP classifier.

:class:`SparseOnlineGP` implements the sparse online GP of Csató & Opper (2002),
"Sparse on-line Gaussian processes", Neural Computation 14(3), in the parametrisation of
Csató's thesis (2002): a basis set ``B = {b_1..b_m}``, a weight matrix ``alpha``
(m, n_outputs), a matrix ``C`` (m, m, negative definite) and ``Q ≈ K_BB^{-1}``, with

    mean(x)  = k_B(x)^T alpha
    var(x)   = k(x, x) + k_B(x)^T C k_B(x)     (latent, without noise)

:class:`SOGPClassifier` is the classifier of Gao, Kohlhaas & Zöllner (ICINCO 2016), Sec. 3.4,
eqs. (2)-(4): one GP regression per class on ±1 labels, label = argmax of the posterior means.
With shared hyperparameters all one-vs-all outputs share the basis set, ``C`` and ``Q``, so
all classes are learnt in ONE :class:`SparseOnlineGP` pass with multi-output targets.

Only numpy/scipy/scikit-learn are used (no gymnasium, no MuJoCo).
"""

from __future__ import annotations

import numbers
import time

import numpy as np
from scipy.linalg import blas, cho_factor, cho_solve, lapack
from scipy.optimize import minimize
from scipy.special import log_ndtr
from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin, clone
from sklearn.gaussian_process.kernels import (
    RBF,
    ConstantKernel,
    Kernel,
    Product,
    Sum,
    WhiteKernel,
)
from sklearn.preprocessing import StandardScaler
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, column_or_1d, validate_data
from threadpoolctl import ThreadpoolController

__all__ = ["SparseOnlineGP", "SOGPClassifier", "log_marginal_likelihood", "maximize_evidence"]

# BLAS threads inside the SOGP update, prediction and evidence maximisation. The work is
# matrix-vector sized (m <= 500); on the 2-core target machine two OpenBLAS threads (and
# numpy's and scipy's separate pools) made a 20-row predict_proba p95 36 ms instead of 1 ms
# and a 1000-point Cholesky 4x slower.
_BLAS_THREADS = 1
_CONTROLLER: ThreadpoolController | None = None


def _one_blas_thread(limits: int | None = _BLAS_THREADS):
    """Context manager limiting BLAS threads (a cached threadpoolctl controller)."""
    global _CONTROLLER
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=limits, user_api="blas")


_VAR_FLOOR = 1e-12  # floor of the latent variance sigma_x^2 (docs/algorithms.md, SOGP step 1)
_PREDICT_CHUNK = 4096  # rows of k_B(X) evaluated at once in predict


def _default_kernel() -> Kernel:
    return ConstantKernel(1.0) * RBF(1.0)


def _check_kernel(kernel, name: str = "kernel") -> Kernel:
    if kernel is None:
        return _default_kernel()
    if not isinstance(kernel, Kernel):
        raise TypeError(
            f"{name} must be a sklearn.gaussian_process.kernels.Kernel or None, got "
            f"{type(kernel).__name__}; e.g. ConstantKernel(1.0) * RBF(1.0)."
        )
    return clone(kernel)


def _check_positive_float(value, name: str, *, allow_zero: bool = False) -> float:
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise TypeError(f"{name} must be a real number, got {value!r}.")
    value = float(value)
    ok = value >= 0.0 if allow_zero else value > 0.0
    if not np.isfinite(value) or not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}.")
    return value


def _check_capacity(capacity) -> int | None:
    if capacity is None:
        return None
    if not isinstance(capacity, numbers.Integral) or isinstance(capacity, bool) or capacity < 1:
        raise ValueError(
            f"capacity must be a positive integer (maximum number of basis vectors) or None "
            f"(unbounded), got {capacity!r}."
        )
    return int(capacity)


def _rbf_row_function(kernel: Kernel):
    """A fast k(x, B) for ``c * RBF``, ``RBF * c`` or ``RBF`` kernels, else None.

    Evaluating an sklearn kernel object costs tens of microseconds of Python overhead per call;
    the per-point SOGP step calls it once, so the common squared-exponential case is computed
    directly: c * exp(-0.5 * ||(x - b) / l||^2) (same formula as ``sklearn`` RBF).
    """
    # Exact type checks: Matern subclasses RBF in sklearn.
    const, rbf = 1.0, None
    if type(kernel) is RBF:
        rbf = kernel
    elif type(kernel) is Product:
        a, b = kernel.k1, kernel.k2
        if type(a) is ConstantKernel and type(b) is RBF:
            const, rbf = float(a.constant_value), b
        elif type(a) is RBF and type(b) is ConstantKernel:
            const, rbf = float(b.constant_value), a
    if rbf is None:
        return None
    inv_ls = 1.0 / np.asarray(rbf.length_scale, dtype=np.float64)

    def row(x: np.ndarray, B: np.ndarray) -> np.ndarray:
        d = (B - x) * inv_ls
        return const * np.exp(-0.5 * np.einsum("ij,ij->i", d, d))

    return row


def _validated(est, X) -> np.ndarray:
    """``validate_data(est, X, reset=False, dtype=float64)`` with a fast path for what the
    online recogniser passes every step: a finite 2-D float64 ndarray of the fitted width,
    fitted without feature names (sklearn's checks then cost more than the prediction)."""
    if (type(X) is np.ndarray and X.dtype == np.float64 and X.ndim == 2 and X.shape[0] > 0
            and X.shape[1] == getattr(est, "n_features_in_", -1) and not hasattr(est, "feature_names_in_")
            and np.isfinite(X).all()):
        return X
    return validate_data(est, X, reset=False, dtype=np.float64)


class _LazySym:
    """Symmetric (slots x slots) matrix M = M0 + U diag(w) U^T with deferred rank-one updates.

    The per-point SOGP step adds up to five rank-one terms to C and Q (docs/algorithms.md,
    SOGP steps 3 and 5). Applied one by one each is a memory-bound pass over an m x m matrix;
    here they are collected as columns of U (scale folded in, w = +-1) and applied every
    ``rank`` terms by one BLAS-3 product, so a step costs one symmetric matrix-vector product plus O(m * rank).
    Inactive slots are zero rows/columns, so full-size products on contiguous arrays are exact.

    Symmetry: every product with M0 (``dsymv``), its diagonal and its columns read the UPPER
    triangle only, so the operator in use is exactly symmetric whatever rounding the GEMM
    flush leaves in the lower triangle; ``block`` returns the symmetric matrix built from the
    upper triangle (in place of the usual "symmetrise after each step" safeguard).
    """

    def __init__(self, slots: int, rank: int = 64):
        self.M0 = np.zeros((slots, slots), order="F")
        self.U = np.zeros((slots, rank), order="F")
        self.w = np.zeros(rank)
        self.j = 0
        self.d = np.zeros(slots)  # diag(M), maintained exactly alongside the updates

    @property
    def slots(self) -> int:
        return self.M0.shape[0]

    def resize(self, slots: int, m: int) -> None:
        A = self.block(m)
        self.M0 = np.zeros((slots, slots), order="F")
        self.M0[:m, :m] = A
        self.U = np.zeros((slots, self.U.shape[1]), order="F")
        d = np.zeros(slots)
        d[:m] = self.d[:m]
        self.d = d

    def matvec(self, v: np.ndarray) -> np.ndarray:
        out = blas.dsymv(1.0, self.M0, v)
        j = self.j
        if j:
            Uj = self.U[:, :j]
            out += Uj @ (self.w[:j] * (v @ Uj))
        return out

    def add(self, v: np.ndarray, sign: float) -> None:
        """M += sign * v v^T (deferred)."""
        if self.j == self.U.shape[1]:
            self.flush()
        self.U[:, self.j] = v
        self.w[self.j] = sign
        self.j += 1
        self.d += sign * (v * v)

    def flush(self) -> None:
        j = self.j
        if not j:
            return
        Uj = self.U[:, :j]
        self.M0 = blas.dgemm(
            1.0, Uj * self.w[:j], Uj, beta=1.0, c=self.M0, trans_b=1, overwrite_c=1
        )
        self.U[:, :j] = 0.0
        self.j = 0

    def diagonal(self, m: int) -> np.ndarray:
        return self.d[:m]

    def column(self, i: int) -> np.ndarray:
        c = np.concatenate([self.M0[:i, i], self.M0[i, i:]])  # upper triangle
        j = self.j
        if j:
            c += self.U[:, :j] @ (self.w[:j] * self.U[i, :j])
        return c

    def move_slot(self, src: int, dst: int) -> None:
        """Move slot ``src`` into the cleared slot ``dst`` and clear ``src``."""
        M0 = self.M0
        col = np.concatenate([M0[:src, src], M0[src, src:]])  # upper triangle
        col[dst] = col[src]
        col[src] = 0.0
        M0[:, dst] = col
        M0[dst, :] = col
        self.U[dst] = self.U[src]
        self.d[dst] = self.d[src]
        self.clear_slot(src)

    def clear_slot(self, i: int) -> None:
        self.M0[i, :] = 0.0
        self.M0[:, i] = 0.0
        self.U[i, :] = 0.0
        self.d[i] = 0.0

    def block(self, m: int) -> np.ndarray:
        self.flush()
        up = np.triu(self.M0[:m, :m])
        return up + np.triu(up, 1).T

    def set_block(self, m: int, A: np.ndarray) -> None:
        self.flush()
        self.M0[:m, :m] = A
        self.d[:m] = np.diagonal(A)


def _se_white_parts(kernel: Kernel):
    """Decompose ``c * RBF + White`` (either order, c optional) or return None.

    Returns (has_const, const_first) describing the layout of ``kernel.theta``; the
    fast evidence gradient below is only used for this structure.
    """
    if type(kernel) is not Sum or type(kernel.k2) is not WhiteKernel:
        return None
    if any(h.fixed for h in kernel.hyperparameters):  # theta would omit them
        return None
    se = kernel.k1
    if type(se) is RBF:
        return (False, False)
    if type(se) is Product:
        if type(se.k1) is ConstantKernel and type(se.k2) is RBF:
            return (True, True)
        if type(se.k1) is RBF and type(se.k2) is ConstantKernel:
            return (True, False)
    return None


def log_marginal_likelihood(theta, kernel: Kernel, X: np.ndarray, Y: np.ndarray,
                            jitter: float = 1e-10):
    """Full-GP evidence log p(Y | X, theta) summed over the columns of Y, and its gradient.

    Rasmussen & Williams (2006), Alg. 2.1 and eq. (5.9), with the outputs sharing K:
    log p = -1/2 tr(Y^T K^-1 Y) - k/2 log|K| - n k/2 log(2 pi), and
    d log p / d theta_j = 1/2 tr(W dK/d theta_j), W = A A^T - k K^-1, A = K^-1 Y. Summing the
    outputs BEFORE the trace (one (n, n) W instead of one per output, as
    ``GaussianProcessRegressor`` does) makes the 1000-point, 16-output maximisation
    affordable. For ``c * RBF + White`` the gradient needs no (n, n, n_params) tensor: with
    G = W o (c K_rbf) (Hadamard), d/d log c = 1/2 sum G, d/d log l_d =
    1/2 sum_ij G_ij (x_id - x_jd)^2 / l_d^2 = (sum_i x_id^2 (G 1)_i - x_d^T G x_d) / l_d^2,
    d/d log s2 = 1/2 s2 tr(W). Equals
    ``GaussianProcessRegressor(kernel, alpha=jitter).log_marginal_likelihood(theta, True)``.
    ``theta`` is in the kernel's log space (``kernel.theta``). Returns (-inf, 0) if K is not
    positive definite.
    """
    theta = np.asarray(theta, dtype=np.float64)
    Y = Y.reshape(len(Y), -1)
    n, k = Y.shape
    kern = kernel.clone_with_theta(theta)
    parts = _se_white_parts(kern)
    diag = np.diag_indices(n)
    if parts is None:
        K, dK = kern(X, eval_gradient=True)
        K[diag] += jitter
    else:
        has_const, const_first = parts
        se = kern.k1
        rbf = se if not has_const else (se.k2 if const_first else se.k1)
        const = 1.0 if not has_const else float((se.k1 if const_first else se.k2).constant_value)
        s2 = float(kern.k2.noise_level)
        ls = np.atleast_1d(np.asarray(rbf.length_scale, dtype=np.float64))
        # c * exp(-|z_i - z_j|^2 / 2), z = x / l, with |z_i - z_j|^2 = |z_i|^2 + |z_j|^2 -
        # 2 z_i.z_j by one GEMM (sklearn's pdist path is 5x slower at n = 1000; the results
        # agree to rounding, ~1e-14 absolute in K)
        Z = X / ls
        sq = np.einsum("ij,ij->i", Z, Z)
        Kse = Z @ Z.T
        Kse *= -2.0
        Kse += sq[:, None]
        Kse += sq[None, :]
        Kse[diag] = 0.0
        np.maximum(Kse, 0.0, out=Kse)
        Kse *= -0.5
        np.exp(Kse, out=Kse)
        Kse *= const
        K = Kse.copy()
        K[diag] += s2 + jitter
    L, info = lapack.dpotrf(K, lower=1, clean=1, overwrite_a=1)
    if info != 0:
        return -np.inf, np.zeros_like(theta)
    A = cho_solve((L, True), Y, check_finite=False)
    lml = -0.5 * np.sum(Y * A) - k * np.log(np.diag(L)).sum() - 0.5 * n * k * np.log(2 * np.pi)
    Kinv, info = lapack.dpotri(L, lower=1, overwrite_c=1)
    if info != 0:
        return -np.inf, np.zeros_like(theta)
    # dpotri fills the lower triangle; the upper one is L's (zeros, clean=1): mirror it
    Kinv += Kinv.T
    Kinv[diag] *= 0.5
    W = A @ A.T
    Kinv *= k
    W -= Kinv
    if parts is None:
        grad = 0.5 * np.tensordot(W, dK, axes=([0, 1], [0, 1]))
        return float(lml), grad
    trace_w = float(np.trace(W))
    G = W
    G *= Kse
    G1 = G.sum(axis=1)
    quad = np.einsum("id,id->d", X, G @ X)  # x_d^T G x_d per feature
    dls = (X**2).T @ G1 - quad  # per feature (1/2 sum G_ij (x_id - x_jd)^2)
    if rbf.anisotropic:
        g_ls = dls / ls**2
    else:
        g_ls = np.array([np.sum(dls) / ls[0] ** 2])
    g_const = np.array([0.5 * G.sum()]) if has_const else np.zeros(0)
    g_white = np.array([0.5 * s2 * trace_w])
    # theta layout follows the kernel tree: k1 (Product: k1 then k2), then WhiteKernel.
    if not has_const:
        grad = np.concatenate([g_ls, g_white])
    elif const_first:
        grad = np.concatenate([g_const, g_ls, g_white])
    else:
        grad = np.concatenate([g_ls, g_const, g_white])
    return float(lml), grad


def maximize_evidence(kernel: Kernel, X: np.ndarray, Y: np.ndarray, *, n_restarts: int = 0,
                      random_state=None, jitter: float = 1e-10, blas_threads: int | None = 1):
    """Maximise the full-GP evidence over ``kernel``'s hyperparameters (L-BFGS-B, log space).

    Starts from ``kernel.theta``, then ``n_restarts`` starts drawn uniformly (in log space)
    within ``kernel.bounds``, as ``GaussianProcessRegressor`` does; keeps the best.
    ``blas_threads`` limits the BLAS threads meanwhile (None: leave the global setting; on a
    busy 2-core machine one thread was 4x faster for a 1000-point Cholesky than two).
    Returns (fitted kernel, log marginal likelihood at the optimum).
    """
    rng = check_random_state(random_state)
    bounds = kernel.bounds

    def objective(theta):
        lml, grad = log_marginal_likelihood(theta, kernel, X, Y, jitter)
        if not np.isfinite(lml):
            return np.inf, np.zeros_like(theta)
        return -lml, -grad

    starts = [kernel.theta]
    starts += [rng.uniform(bounds[:, 0], bounds[:, 1]) for _ in range(n_restarts)]
    best_theta, best_value = kernel.theta, np.inf
    with _one_blas_thread(blas_threads):
        for theta0 in starts:
            res = minimize(objective, theta0, jac=True, method="L-BFGS-B", bounds=bounds)
            if res.fun < best_value:
                best_theta, best_value = res.x, float(res.fun)
    if not np.isfinite(best_value):
        raise ValueError(
            "Evidence maximisation failed: the kernel matrix is not positive definite at "
            "any start; increase the noise (WhiteKernel) lower bound or the jitter."
        )
    return kernel.clone_with_theta(best_theta), -best_value



def _forget_fit(estimator) -> None:
    """Drop every fitted attribute (names ending in ``_``) so ``fit`` starts afresh."""
    for attr in [a for a in vars(estimator) if a.endswith("_") and not a.startswith("__")]:
        delattr(estimator, attr)

class SparseOnlineGP(RegressorMixin, BaseEstimator):
    """Sparse online GP regression (Csató & Opper 2002) with KL-score deletion.

    Each point (x, y) is processed once (``fit`` and ``partial_fit`` stream the rows in the
    given order). With ``k = k_B(x)``, ``k* = k(x, x)`` and sigma_n^2 = ``noise``
    (Csató & Opper 2002, Sec. 3-4; notation of ``docs/algorithms.md``):

    1. sigma_x^2 = max(k* + k^T C k, 1e-12); q = (y - k^T alpha) / (sigma_n^2 + sigma_x^2);
       r = -1 / (sigma_n^2 + sigma_x^2).
    2. e_hat = Q k; gamma = max(k* - k^T e_hat, 0) (novelty of x w.r.t. the basis).
    3. If gamma >= novelty_threshold * k* (and gamma > 0), full update: s = [C k; 1],
       alpha <- [alpha; 0] + s q^T, C <- [C 0; 0 0] + r s s^T,
       Q <- [Q 0; 0 0] + (1/gamma) [e_hat; -1][e_hat; -1]^T, x joins the basis.
       Otherwise projection onto the basis: eta = 1 / (1 + gamma r), s = C k + e_hat,
       alpha <- alpha + eta s q^T, C <- C + r eta s s^T (the basis does not grow).
       The first point is the full update with an empty basis:
       alpha = y / (k* + sigma_n^2), C = -1 / (k* + sigma_n^2), Q = 1 / k*.
    4. If the basis exceeds ``capacity``, delete i = argmin ||alpha_i,:||^2 / (Q_ii + C_ii)
       (the KL score, summed over outputs) with the deletion update of Csató & Opper (2002), Sec. 4:
       alpha <- alpha_-i - a*(Q* + C*)/(q* + c*);
       C <- C_-i-i + Q* Q*^T / q* - (Q* + C*)(Q* + C*)^T / (q* + c*);
       Q <- Q_-i-i - Q* Q*^T / q*.
       The scores after the full update are computed beforehand in O(m k); when the new
       point would be the one deleted, the projection update is applied instead, which is
       exactly equivalent (Csató & Opper 2002, Sec. 4) and about 5x cheaper; on trajectory
       data ~90% of the deletions at capacity are of this kind.

    Multi-output targets y of shape (n, k) share one basis set, one C and one Q (sigma_x^2,
    r, gamma do not depend on the outputs); only alpha has k columns.

    With ``capacity >= n`` and distinct inputs every point takes the full update, alpha =
    (K + sigma_n^2 I)^{-1} y and C = -(K + sigma_n^2 I)^{-1}: the model equals the full GP
    posterior (``GaussianProcessRegressor(kernel, alpha=noise, optimizer=None)``).

    Numerical safeguards: every product with C or Q reads its upper triangle only, so the
    operators are exactly symmetric, and ``C_``, ``Q_`` are returned symmetrised (see
    ``_LazySym``; this replaces "symmetrise after each step"); ``novelty_threshold > 0`` so that a duplicate input is projected instead of dividing by a
    zero gamma; every ``refresh_every`` points Q is recomputed as inv(K_BB + jitter I)
    (Cholesky); denominators q* and q* + c* of the deletion are floored at 1e-12.

    Adaptive exact refresh (``refresh_tolerance``). The recursive Q update is the block-inverse
    (Schur complement) formula; its rounding error grows with cond(K_BB), and trajectory data
    (way points at 10 Hz, nearly collinear, constant joystick input) drive cond(K_BB) past
    1e10 long before ``capacity`` is reached. Once the error of gamma = k* - k^T Q k exceeds
    ``novelty_threshold * k*`` the novelty test is decided by rounding, a wrong 1/gamma enters
    Q, and Q, then C and alpha, may diverge (observed on 1724 real task features with one
    BLAS kernel: diag(Q + C) -9e10 at step 948, 310 basis vectors, no deletion; whether and
    when it happens depends on the rounding of the BLAS kernel the CPU selects). Since
    gamma >= 0 in exact arithmetic, a computed gamma < -refresh_tolerance * novelty_threshold
    * k* measures that error: Q is then recomputed exactly (O(m^3) Cholesky) before the point
    is processed, provided the recursion changed Q since the last exact refresh (otherwise the
    point is projected). On the 1724-point case: 22 refreshes at capacity 500 (one periodic;
    the count varies with the rounding), stable, where ``refresh_every=100`` alone needed 17
    and was not a guarantee.
    After every ``fit``/``partial_fit`` the state is checked (finite, diag(Q + C) > 0) and a
    ``FloatingPointError`` names the remedies if it is broken.

    Parameters
    ----------
    kernel : sklearn.gaussian_process.kernels.Kernel or None, default=None
        Covariance function, used as given (no hyperparameter fitting here; see
        :class:`SOGPClassifier`). None means ``ConstantKernel(1.0) * RBF(1.0)``.
    noise : float, default=0.1
        Observation noise VARIANCE sigma_n^2 (> 0), the ``alpha`` of
        ``GaussianProcessRegressor``.
    capacity : int or None, default=500
        Maximum number of basis vectors; None means unbounded (no deletion).
    novelty_threshold : float, default=1e-6
        Relative novelty epsilon (> 0): x joins the basis when gamma >= epsilon * k(x, x).
    refresh_every : int or None, default=1000
        Recompute Q = inv(K_BB + jitter I) after every ``refresh_every`` processed points;
        None or 0 disables the periodic refresh.
    refresh_tolerance : float or None, default=1e-2
        Adaptive refresh (above): recompute Q exactly when the computed novelty is below
        ``-refresh_tolerance * novelty_threshold * k*``, i.e. when the recursion's error
        reaches 1% of the novelty threshold. None disables it (the pure recursion, which
        diverges on trajectory data).
    jitter : float, default=1e-10
        Diagonal jitter added to K_BB in the Q refresh (multiplied by 100 up to
        1e-6 mean k(b, b) while the Cholesky factorisation fails).

    Attributes
    ----------
    kernel_ : Kernel
        The kernel in use (a clone of ``kernel``).
    basis_vectors_ : ndarray of shape (m, n_features)
        The basis set (order is not insertion order: a deletion moves the last basis vector
        into the freed slot).
    alpha_ : ndarray of shape (m,) or (m, n_outputs)
    C_ : ndarray of shape (m, m)
    Q_ : ndarray of shape (m, m)
    n_basis_ : int
        Current basis size m.
    n_features_in_ : int
    n_outputs_ : int
    n_seen_ : int
        Number of points processed since the last ``fit``.
    n_deleted_ : int
        Number of basis vectors deleted (KL score) since the last ``fit``.
    n_refreshes_ : int
        Number of exact Q refreshes (periodic and adaptive) since the last ``fit``.
    """

    # Score the deletion before the full update (see _stream_points); False runs the literal
    # "full update, then delete the argmin" path (kept as the reference for the tests).
    _lookahead = True

    def __init__(
        self,
        kernel=None,
        noise=0.1,
        capacity=500,
        novelty_threshold=1e-6,
        refresh_every=1000,
        refresh_tolerance=1e-2,
        jitter=1e-10,
    ):
        self.kernel = kernel
        self.noise = noise
        self.capacity = capacity
        self.novelty_threshold = novelty_threshold
        self.refresh_every = refresh_every
        self.refresh_tolerance = refresh_tolerance
        self.jitter = jitter

    # ----------------------------------------------------------------------- fitting
    def fit(self, X, y):
        """Reset the model and stream all rows of (X, y) through the online update."""
        _forget_fit(self)
        return self.partial_fit(X, y)

    def partial_fit(self, X, y):
        """Stream the rows of (X, y) through the online update (initialises if unfitted)."""
        first = not hasattr(self, "n_features_in_")
        X, y = validate_data(
            self, X, y, reset=first, multi_output=True, y_numeric=True, dtype=np.float64
        )
        y2 = y.reshape(len(y), -1) if y.ndim == 1 else y
        if first:
            self._init_state(X.shape[1], y2.shape[1], y.ndim == 1)
        elif y2.shape[1] != self.n_outputs_:
            raise ValueError(
                f"y has {y2.shape[1]} outputs, but {type(self).__name__} was fitted with "
                f"{self.n_outputs_}; pass targets of shape (n_samples, {self.n_outputs_})."
            )
        self._stream(X, np.ascontiguousarray(y2, dtype=np.float64))
        return self

    def _init_state(self, n_features: int, n_outputs: int, y_1d: bool) -> None:
        self.kernel_ = _check_kernel(self.kernel)
        self._noise = _check_positive_float(self.noise, "noise")
        self._capacity = _check_capacity(self.capacity)
        self._eps = _check_positive_float(self.novelty_threshold, "novelty_threshold")
        tol = self.refresh_tolerance
        self._refresh_tol = np.inf if tol is None else _check_positive_float(
            tol, "refresh_tolerance")
        self._jitter = _check_positive_float(self.jitter, "jitter", allow_zero=True)
        refresh = self.refresh_every
        if refresh is not None and (
            not isinstance(refresh, numbers.Integral) or isinstance(refresh, bool) or refresh < 0
        ):
            raise ValueError(
                f"refresh_every must be a non-negative integer or None, got {refresh!r}."
            )
        self._refresh = int(refresh) if refresh else 0
        self.n_outputs_ = int(n_outputs)
        self._y_1d = bool(y_1d)
        # Slot buffers: slots [0, m) are active; inactive rows/columns are zero (see _LazySym).
        slots = 64 if self._capacity is None else min(64, self._capacity + 1)
        self._m = 0
        self._C = _LazySym(slots)
        self._Q = _LazySym(slots)
        self._A = np.zeros((slots, self.n_outputs_), order="F")
        self._B = np.zeros((slots, n_features))
        self.n_seen_ = 0
        self.n_deleted_ = 0
        self.n_refreshes_ = 0
        self._q_dirty = False  # Q changed by the recursion since the last exact refresh

    def _ensure_slot(self) -> None:
        """Make room for one more basis vector (doubling growth, up to capacity + 1)."""
        slots = self._C.slots
        if self._m < slots:
            return
        new = 2 * slots if self._capacity is None else min(2 * slots, self._capacity + 1)
        m = self._m
        self._C.resize(new, m)
        self._Q.resize(new, m)
        A = np.zeros((new, self.n_outputs_), order="F")
        A[:m] = self._A[:m]
        B = np.zeros((new, self._B.shape[1]))
        B[:m] = self._B[:m]
        self._A, self._B = A, B

    def _stream(self, X: np.ndarray, Y: np.ndarray) -> None:
        self._C_sym = None  # prediction cache of the symmetric C block
        # One BLAS thread: the per-point work is matrix-vector sized and thread hand-offs
        # (two OpenBLAS pools: numpy's and scipy's) cost more than they bring.
        with _one_blas_thread():
            self._stream_points(X, Y)
        self._check_invariants()

    def _check_invariants(self) -> None:
        """Raise if the streamed state is numerically broken (O(m k) check after each batch).

        In exact arithmetic alpha, C, Q are finite and diag(Q + C) > 0 (Q + C is positive
        semi-definite: Q ~ K_BB^-1 and C ~ -(K_BB + sigma_n^2 I)^-1 without pruning).
        """
        m = self._m
        qc = self._Q.diagonal(m) + self._C.diagonal(m)
        if np.all(np.isfinite(self._A[:m])) and np.all(np.isfinite(qc)) and np.all(qc > 0):
            return
        bad = qc[np.isfinite(qc)]
        raise FloatingPointError(
            f"SparseOnlineGP diverged after {self.n_seen_} points (basis size {m}, "
            f"min diag(Q + C) = {bad.min() if bad.size else float('nan'):.3g}, expected > 0; "
            "non-finite values: "
            f"{not (np.all(np.isfinite(self._A[:m])) and np.all(np.isfinite(qc)))}). "
            "The recursive Q = K_BB^-1 lost accuracy on an ill-conditioned basis: pass a "
            "larger novelty_threshold (e.g. 1e-4), a smaller refresh_tolerance or "
            "refresh_every, or a larger noise."
        )

    def _stream_points(self, X: np.ndarray, Y: np.ndarray) -> None:
        kern = self.kernel_
        kdiag = kern.diag(X)
        fast_row = _rbf_row_function(kern)
        noise, eps = self._noise, self._eps
        tol = self._refresh_tol * eps
        lookahead = self._lookahead
        Cm, Qm = self._C, self._Q
        for t in range(X.shape[0]):
            x = X[t : t + 1]
            y = Y[t]
            kstar = float(kdiag[t])
            m = self._m
            slots = Cm.slots
            if m:
                kv = np.zeros(slots)
                if fast_row is None:
                    kv[:m] = kern(x, self._B[:m])[0]
                else:
                    kv[:m] = fast_row(x, self._B[:m])
                Ck = Cm.matvec(kv)  # zero outside the active slots
                e_hat = Qm.matvec(kv)
                sx2 = kstar + kv @ Ck
                gamma = kstar - kv @ e_hat
                resid = y - kv @ self._A
            else:
                Ck = np.zeros(slots)
                e_hat = np.zeros(slots)
                sx2 = kstar
                gamma = kstar
                resid = y.copy()
            if m and gamma < -tol * kstar and self._q_dirty:
                # In exact arithmetic gamma >= 0: a negative value of this size measures the
                # error of the recursive Q (it grows with cond(K_BB), >1e10 on trajectory
                # data). Recompute Q exactly before it decides a novelty test or scales a
                # 1/gamma update, then redo step 2 for this point. Only when Q changed since
                # the last exact refresh (otherwise a refresh reproduces the same Q and the
                # negative gamma is intrinsic to the basis: the point is projected).
                self._refresh_Q()
                self.n_refreshes_ += 1
                e_hat = Qm.matvec(kv)
                gamma = kstar - kv @ e_hat
            sx2 = max(sx2, _VAR_FLOOR)  # step 1
            gamma = max(gamma, 0.0)  # step 2
            denom = noise + sx2
            q = resid / denom  # (n_outputs,)
            r = -1.0 / denom
            full = gamma > 0.0 and gamma >= eps * kstar
            victim = -1
            if full and self._capacity is not None and m >= self._capacity and not lookahead:
                victim = None  # reference path: full update, then delete the argmin
            elif full and self._capacity is not None and m >= self._capacity:
                # KL scores (step 5) AFTER the full update, computed in O(m k) without doing
                # it: alpha'_i = alpha_i + s_i q, C'_ii = C_ii + r s_i^2,
                # Q'_ii = Q_ii + e_hat_i^2 / gamma; the new point scores ||q||^2/(1/gamma + r).
                # If the new point would be deleted, "full update + delete it" equals the
                # projection update (Csató & Opper 2002, Sec. 4; tested), which is far cheaper.
                a = self._A[:m]
                sk = Ck[:m]
                num = np.einsum("ij,ij->i", a, a) + 2.0 * sk * (a @ q) + sk**2 * (q @ q)
                den = self._Q.diagonal(m) + e_hat[:m] ** 2 / gamma + self._C.diagonal(m)
                den += r * sk**2
                scores = num / np.maximum(den, _VAR_FLOOR)
                new_score = (q @ q) / max(1.0 / gamma + r, _VAR_FLOOR)
                victim = int(np.argmin(scores))
                if new_score <= scores[victim]:
                    full = False
                    self.n_deleted_ += 1
            if full:  # step 3, full update
                self._ensure_slot()
                if Cm.slots != slots:  # buffers grew: pad the work vectors
                    pad = Cm.slots - slots
                    Ck = np.concatenate([Ck, np.zeros(pad)])
                    e_hat = np.concatenate([e_hat, np.zeros(pad)])
                s = Ck
                s[m] = 1.0
                self._A = blas.dger(1.0, s, q, a=self._A, overwrite_a=1)
                Cm.add(np.sqrt(-r) * s, -1.0)
                u = e_hat
                u[m] = -1.0
                Qm.add(u / np.sqrt(gamma), 1.0)
                self._q_dirty = True
                self._B[m] = x[0]
                self._m = m + 1
                if victim is None:
                    victim = self._kl_argmin()
                if victim >= 0:
                    self._delete(victim)  # step 5
            else:  # step 3, projection onto the basis
                eta = 1.0 / max(1.0 + gamma * r, _VAR_FLOOR)
                s = Ck + e_hat
                self._A = blas.dger(eta, s, q, a=self._A, overwrite_a=1)
                Cm.add(np.sqrt(-r * eta) * s, -1.0)
            self.n_seen_ += 1
            if self._refresh and self.n_seen_ % self._refresh == 0:
                self._refresh_Q()
                self.n_refreshes_ += 1

    def _kl_argmin(self) -> int:
        """argmin_i ||alpha_i,:||^2 / (Q_ii + C_ii) (Csató & Opper 2002, Sec. 4, KL score)."""
        m = self._m
        num = np.einsum("ij,ij->i", self._A[:m], self._A[:m])
        den = np.maximum(self._Q.diagonal(m) + self._C.diagonal(m), _VAR_FLOOR)
        return int(np.argmin(num / den))

    def _delete(self, i: int) -> None:
        """Remove basis vector i (Csató & Opper 2002, Sec. 4; docs/algorithms.md, SOGP step 5).

        The last active slot then moves into slot i (so basis order is not insertion order).
        """
        last = self._m - 1
        a_star = self._A[i].copy()
        Cs = self._C.column(i)
        Qs = self._Q.column(i)
        c_star = float(Cs[i])
        q_star = max(float(Qs[i]), _VAR_FLOOR)
        self._C.clear_slot(i)
        self._Q.clear_slot(i)
        self._A[i] = 0.0
        Cs[i] = 0.0
        Qs[i] = 0.0
        qc = max(q_star + c_star, _VAR_FLOOR)
        QC = Qs + Cs
        self._A = blas.dger(-1.0 / qc, QC, a_star, a=self._A, overwrite_a=1)
        Qn = Qs / np.sqrt(q_star)
        self._C.add(Qn, 1.0)
        self._C.add(QC / np.sqrt(qc), -1.0)
        self._Q.add(Qn, -1.0)
        self._q_dirty = True
        if i != last:
            self._C.move_slot(last, i)
            self._Q.move_slot(last, i)
            self._A[i] = self._A[last]
            self._B[i] = self._B[last]
        self._A[last] = 0.0
        self._B[last] = 0.0
        self._m = last
        self.n_deleted_ += 1

    def _refresh_Q(self) -> None:
        """Q <- inv(K_BB + jitter I) by Cholesky (kept as is if K_BB is not PD)."""
        m = self._m
        if m == 0:
            return
        K = self.kernel_(self._B[:m])
        scale = float(np.mean(np.diagonal(K)))
        jitter = self._jitter
        while True:
            Kj = K.copy()
            Kj[np.diag_indices_from(Kj)] += jitter
            try:
                factor = cho_factor(Kj, lower=True, check_finite=False)
                break
            except np.linalg.LinAlgError:
                # not PD in floating point: escalate the jitter (x100) up to 1e-6 k(x, x)
                jitter = max(100.0 * jitter, 1e-14 * scale)
                if jitter > 1e-6 * scale:
                    self._q_dirty = False  # no exact Q available: keep the recursive one
                    return
        Qn = cho_solve(factor, np.eye(m), check_finite=False)
        self._Q.set_block(m, 0.5 * (Qn + Qn.T))
        self._q_dirty = False

    # -------------------------------------------------------------------- prediction
    def predict(self, X, return_std=False, return_cov=False):
        """Posterior mean, and optionally the latent std or covariance (no noise term).

        Shapes follow ``GaussianProcessRegressor.predict``: mean (n,) for 1-D training
        targets, else (n, n_outputs); std (n,) or (n, n_outputs) (equal columns: the
        variance is shared by all outputs); cov (n, n) or (n, n, n_outputs).
        """
        if return_std and return_cov:
            raise RuntimeError(
                "At most one of return_std or return_cov can be requested; pass only one."
            )
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        mean, var = self._predict_mean_var(X, with_var=return_std)
        if self._y_1d:
            mean = mean[:, 0]
        if return_std:
            std = np.sqrt(var)
            if not self._y_1d:
                std = np.repeat(std[:, None], self.n_outputs_, axis=1)
            return mean, std
        if return_cov:
            cov = self.kernel_(X)
            m = self._m
            if m:
                Ks = self.kernel_(X, self._B[:m])
                cov = cov + Ks @ self._C.block(m) @ Ks.T
            if not self._y_1d:
                cov = np.repeat(cov[:, :, None], self.n_outputs_, axis=2)
            return mean, cov
        return mean

    def _predict_mean_var(self, X: np.ndarray, with_var: bool = True):
        """Mean (n, n_outputs) and latent variance (n,) (clipped at 0)."""
        n = X.shape[0]
        m = self._m
        mean = np.zeros((n, self.n_outputs_))
        var = self.kernel_.diag(X).astype(np.float64, copy=True) if with_var else None
        if m == 0:
            return mean, var
        with _one_blas_thread():
            return self._predict_mean_var_active(X, mean, var, with_var)

    def _predict_mean_var_active(self, X, mean, var, with_var):
        n, m = X.shape[0], self._m
        B = self._B[:m]
        A = self._A[:m]
        C = None
        if with_var:
            C = getattr(self, "_C_sym", None)
            if C is None:
                C = self._C_sym = self._C.block(m)
        for start in range(0, n, _PREDICT_CHUNK):
            sl = slice(start, min(start + _PREDICT_CHUNK, n))
            Ks = self.kernel_(X[sl], B)
            mean[sl] = Ks @ A
            if with_var:
                var[sl] += np.einsum("ij,ij->i", Ks @ C, Ks)
        if with_var:
            np.maximum(var, 0.0, out=var)
        return mean, var

    # ----------------------------------------------------------------- introspection
    @property
    def n_basis_(self) -> int:
        check_is_fitted(self)
        return int(self._m)

    @property
    def basis_vectors_(self) -> np.ndarray:
        check_is_fitted(self)
        return self._B[: self._m].copy()

    @property
    def alpha_(self) -> np.ndarray:
        check_is_fitted(self)
        a = np.ascontiguousarray(self._A[: self._m])
        return a[:, 0].copy() if self._y_1d else a

    @property
    def C_(self) -> np.ndarray:
        check_is_fitted(self)
        return self._C.block(self._m)

    @property
    def Q_(self) -> np.ndarray:
        check_is_fitted(self)
        return self._Q.block(self._m)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    def __getstate__(self):
        state = dict(super().__getstate__())  # a copy: the default state IS self.__dict__
        if "_C" in state:  # pickle the active block only (buffers regrow on demand)
            m = state["_m"]
            keep = max(m, 1)
            for key in ("_C", "_Q"):
                lazy = _LazySym(keep, state[key].U.shape[1])
                lazy.set_block(m, state[key].block(m))
                state[key] = lazy
            state["_A"] = np.asfortranarray(state["_A"][:keep])
            state["_B"] = np.ascontiguousarray(state["_B"][:keep])
        return state


class SOGPClassifier(ClassifierMixin, BaseEstimator):
    """One-vs-all sparse online GP classifier (Gao, Kohlhaas & Zöllner, ICINCO 2016, Sec. 3.4).

    For every class c a GP regression on the labels t^(c) in {-1, +1} (eq. 3) gives a
    posterior mean mu_c(q) and latent variance sigma_c^2(q); the predicted label is
    argmax_c mu_c (eq. 4). The paper sparsifies with Csató & Opper (2002) at capacity 500.
    Here all classes share the hyperparameters (sigma_f^2, lengthscales, sigma_n^2), so they
    share the basis set, C and Q: the targets form one (n, n_classes) ±1 matrix learnt by a
    single :class:`SparseOnlineGP` pass; sigma_c^2(q) is then the same for every c.
    (The paper allows a noise variance per cluster, sigma^2_(c); sharing it is our choice.)

    Hyperparameters (``optimize_hyperparameters=True``): "maximising the evidence of the full
    GP" — the kernel ``ConstantKernel * RBF(length_scale per feature if anisotropic) +
    WhiteKernel`` is fitted by :func:`maximize_evidence` (L-BFGS-B on the log marginal
    likelihood, the same objective and optimum as ``GaussianProcessRegressor.fit``, ~20x
    faster for many outputs) on a seeded random subsample of ``n_hyperparameter_samples``
    rows of the (standardised) features against the ±1 target matrix; the evidence is
    summed over the outputs, i.e. the shared-hyperparameter evidence. Bounds: sigma_f^2 in
    [1e-3, 1e3], lengthscales in [1e-2, 1e3] (standardised units), sigma_n^2 in
    ``noise_bounds`` (default [1e-3, 10]).
    The fitted ConstantKernel * RBF becomes the SOGP kernel and the WhiteKernel noise level
    its ``noise`` (sigma_n^2). ``kernel`` / ``noise``, if given, are the starting point of
    that optimisation (kept fixed when ``optimize_hyperparameters=False``; defaults then
    ``ConstantKernel(1.0) * RBF(1.0)`` and 0.1). With ``partial_fit`` the optimisation and
    the standardisation use the first batch only.

    Probabilities (the paper does not state how it builds the distribution whose normalised
    entropy it reports): with s = sqrt(sigma^2(q) + sigma_n^2) (predictive std of a label),

        p_c(q) = Phi(mu_c / s) / sum_j Phi(mu_j / s)

    computed in log space (``scipy.special.log_ndtr``). Far from the data mu_c -> 0 and
    sigma^2 -> sigma_f^2, so p -> uniform and the normalised entropy -> 1 (introspection,
    the paper's Table 3). Since s is shared by all classes the argmax of p equals the argmax
    of mu. For two classes mu_0 = -mu_1 exactly, so p_1 = Phi(mu_1 / s).

    Parameters
    ----------
    kernel : Kernel or None, default=None
        SOGP kernel (or starting kernel of the evidence maximisation).
    noise : float or None, default=None
        Noise variance sigma_n^2 (or its starting value); None means 0.1.
    capacity : int or None, default=500
        Basis-set size of the SOGP (the paper's "capacity").
    novelty_threshold : float, default=1e-6
        See :class:`SparseOnlineGP`.
    refresh_every : int or None, default=1000
        See :class:`SparseOnlineGP`.
    refresh_tolerance : float or None, default=1e-2
        See :class:`SparseOnlineGP` (adaptive exact refresh of Q).
    optimize_hyperparameters : bool, default=True
        Maximise the full-GP evidence on a subsample (see above).
    n_hyperparameter_samples : int, default=1000
        Size of the seeded subsample for the evidence maximisation (all rows if fewer).
    anisotropic : bool, default=True
        One RBF lengthscale per feature (True) or a single one (False) in the optimisation.
    noise_bounds : (float, float), default=(1e-3, 10.0)
        Bounds of sigma_n^2 in the evidence maximisation. Cluster labels from a clustering
        are an almost noiseless function of the features, so the full-GP evidence drives
        sigma_n^2 to its lower bound; on ~8k real task features (trajectories of highly
        correlated way points, capacity 500) the sparse online updates overflowed to NaN at
        sigma_n^2 = 1e-6 and lost training accuracy at 1e-5, and were stable from 1e-4 on;
        the default floor 1e-3 keeps a margin.
    n_restarts_optimizer : int, default=0
        Extra random restarts of the evidence maximisation.
    standardize : bool, default=True
        Standardise the features (zero mean, unit variance, fitted on the first
        ``fit``/``partial_fit`` batch) before the GP; the six task features have different
        units.
    shuffle : bool, default=False
        Stream the rows of ``fit`` in a seeded random order instead of the given order
        (with pruning the SOGP result depends on the order).
    random_state : int, RandomState or None, default=None
        Seeds the hyperparameter subsample, the optimiser restarts and ``shuffle``.

    Attributes
    ----------
    classes_ : ndarray of shape (n_classes,)
    gp_ : SparseOnlineGP
        The fitted multi-output SOGP (outputs ordered as ``classes_``).
    kernel_ : Kernel
        Kernel in use (fitted if optimised), in standardised feature units.
    noise_ : float
        Noise variance sigma_n^2 in use.
    scaler_ : StandardScaler or None
    log_marginal_likelihood_value_ : float or None
        Evidence of the subsample GP at the optimum (None when not optimised).
    fit_timings_ : dict
        Wall-clock seconds: "hyperparameters" (first batch) and "sogp" (all SOGP passes).
    n_features_in_ : int
    """

    def __init__(
        self,
        kernel=None,
        noise=None,
        capacity=500,
        novelty_threshold=1e-6,
        refresh_every=1000,
        refresh_tolerance=1e-2,
        optimize_hyperparameters=True,
        n_hyperparameter_samples=1000,
        anisotropic=True,
        noise_bounds=(1e-3, 10.0),
        n_restarts_optimizer=0,
        standardize=True,
        shuffle=False,
        random_state=None,
    ):
        self.kernel = kernel
        self.noise = noise
        self.capacity = capacity
        self.novelty_threshold = novelty_threshold
        self.refresh_every = refresh_every
        self.refresh_tolerance = refresh_tolerance
        self.optimize_hyperparameters = optimize_hyperparameters
        self.n_hyperparameter_samples = n_hyperparameter_samples
        self.anisotropic = anisotropic
        self.noise_bounds = noise_bounds
        self.n_restarts_optimizer = n_restarts_optimizer
        self.standardize = standardize
        self.shuffle = shuffle
        self.random_state = random_state

    # ----------------------------------------------------------------------- fitting
    def fit(self, X, y):
        """Fit on (X, y): standardise, (optionally) optimise hyperparameters, one SOGP pass."""
        _forget_fit(self)
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        classes = np.unique(y)
        if classes.shape[0] < 2:
            raise ValueError(
                f"SOGPClassifier needs samples of at least 2 classes; got 1 class "
                f"({classes[0]!r}). Pass data containing at least two labels."
            )
        order = np.arange(X.shape[0])
        if self.shuffle:
            order = check_random_state(self.random_state).permutation(X.shape[0])
        self._first_batch(X, y, classes)
        self._stream(X[order], y[order])
        return self

    def partial_fit(self, X, y, classes=None):
        """Stream (X, y) into the model; ``classes`` (all labels) is required on the first call.

        The first call fits the standardisation and (if enabled) the hyperparameters on its
        batch; later calls only update the SOGP.
        """
        first = not hasattr(self, "classes_")
        X, y = validate_data(self, X, y, reset=first, dtype=np.float64)
        check_classification_targets(y)
        if first:
            if classes is None:
                raise ValueError(
                    "classes must be passed on the first call to partial_fit (all labels that "
                    "will ever appear), e.g. partial_fit(X, y, classes=np.unique(y_all))."
                )
            classes = np.unique(column_or_1d(np.asarray(classes)))
            if classes.shape[0] < 2:
                raise ValueError(
                    f"SOGPClassifier needs at least 2 classes; classes={classes!r} has 1 class."
                )
            self._first_batch(X, y, classes)
        elif classes is not None and not np.array_equal(
            np.unique(column_or_1d(np.asarray(classes))), self.classes_
        ):
            raise ValueError(
                f"classes={classes!r} differs from the classes of the first partial_fit call "
                f"{self.classes_!r}; the label set cannot change (call fit to restart)."
            )
        self._stream(X, y)
        return self

    def _targets(self, y: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.classes_, y)
        idx = np.clip(idx, 0, len(self.classes_) - 1)
        bad = self.classes_[idx] != y
        if np.any(bad):
            raise ValueError(
                f"y contains labels {np.unique(y[bad])!r} not in classes_ {self.classes_!r}; "
                "pass every label in `classes` on the first partial_fit call."
            )
        T = -np.ones((y.shape[0], self.classes_.shape[0]))
        T[np.arange(y.shape[0]), idx] = 1.0
        return T

    def _first_batch(self, X, y, classes) -> None:
        self.classes_ = classes
        if self.standardize:
            self.scaler_ = StandardScaler().fit(X)
        else:
            self.scaler_ = None
        Z = self._transform(X)
        T = self._targets(y)
        capacity = _check_capacity(self.capacity)
        if self.noise is not None:
            _check_positive_float(self.noise, "noise")
        t0 = time.perf_counter()
        if self.optimize_hyperparameters:
            self.kernel_, self.noise_, self.log_marginal_likelihood_value_ = self._optimise(Z, T)
        else:
            self.kernel_ = _check_kernel(self.kernel)
            self.noise_ = 0.1 if self.noise is None else float(self.noise)
            self.log_marginal_likelihood_value_ = None
        self.gp_ = SparseOnlineGP(
            kernel=self.kernel_,
            noise=self.noise_,
            capacity=capacity,
            novelty_threshold=self.novelty_threshold,
            refresh_every=self.refresh_every,
            refresh_tolerance=self.refresh_tolerance,
        )
        self.fit_timings_ = {"hyperparameters": time.perf_counter() - t0, "sogp": 0.0}

    def _optimise(self, Z: np.ndarray, T: np.ndarray):
        n_sub = self.n_hyperparameter_samples
        if not isinstance(n_sub, numbers.Integral) or isinstance(n_sub, bool) or n_sub < 2:
            raise ValueError(
                f"n_hyperparameter_samples must be an integer >= 2, got {n_sub!r}."
            )
        n_restarts = self.n_restarts_optimizer
        if not isinstance(n_restarts, numbers.Integral) or n_restarts < 0:
            raise ValueError(
                f"n_restarts_optimizer must be a non-negative integer, got {n_restarts!r}."
            )
        rng = check_random_state(self.random_state)
        if Z.shape[0] > n_sub:
            idx = np.sort(rng.choice(Z.shape[0], size=n_sub, replace=False))
            Z, T = Z[idx], T[idx]
        if self.kernel is None:
            ls = np.ones(Z.shape[1]) if self.anisotropic else 1.0
            base = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(ls, (1e-2, 1e3))
        else:
            base = _check_kernel(self.kernel)
        noise0 = 0.1 if self.noise is None else float(self.noise)
        fitted, lml = maximize_evidence(
            base + WhiteKernel(noise0, self._noise_bounds(noise0)), Z, T,
            n_restarts=int(n_restarts), random_state=rng,
        )
        return clone(fitted.k1), float(fitted.k2.noise_level), lml

    def _noise_bounds(self, noise0: float) -> tuple[float, float]:
        try:
            lo, hi = (float(b) for b in self.noise_bounds)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"noise_bounds must be a pair (low, high) of positive floats, got "
                f"{self.noise_bounds!r}."
            ) from exc
        if not (0.0 < lo < hi and np.isfinite(hi)):
            raise ValueError(
                f"noise_bounds must satisfy 0 < low < high < inf, got {self.noise_bounds!r}."
            )
        if not lo <= noise0 <= hi:
            raise ValueError(
                f"the starting noise {noise0!r} is outside noise_bounds {self.noise_bounds!r}; "
                "pass a noise within the bounds."
            )
        return lo, hi

    def _transform(self, X: np.ndarray) -> np.ndarray:
        sc = self.scaler_
        if sc is None:
            return X
        # StandardScaler.transform without its per-call validation (X is validated already):
        # the same two array operations, so bit-identical results
        return (X - sc.mean_) / sc.scale_

    def _stream(self, X: np.ndarray, y: np.ndarray) -> None:
        if X.shape[0] == 0:
            return
        t0 = time.perf_counter()
        self.gp_.partial_fit(self._transform(X), self._targets(y))
        self.fit_timings_["sogp"] += time.perf_counter() - t0

    # -------------------------------------------------------------------- prediction
    def _latent(self, X):
        check_is_fitted(self)
        X = _validated(self, X)
        mu, var = self.gp_._predict_mean_var(self._transform(X))
        return mu, var

    def predict_latent(self, X):
        """Posterior means and latent variances per class, both (n_samples, n_classes).

        The variance columns are equal (shared basis and hyperparameters), kept per class
        for the interface of eq. (3).
        """
        mu, var = self._latent(X)
        return mu, np.repeat(var[:, None], mu.shape[1], axis=1)

    def decision_function(self, X):
        """Posterior means mu_c (eq. 4): (n, n_classes); for 2 classes (n,) = mu of classes_[1]."""
        mu, _ = self._latent(X)
        return mu[:, 1] if mu.shape[1] == 2 else mu

    def predict_variance(self, X):
        """Latent posterior variance sigma_c^2(q) per class, (n_samples, n_classes)."""
        return self.predict_latent(X)[1]

    def predict_log_proba(self, X):
        """log p_c with p_c proportional to Phi(mu_c / sqrt(sigma^2 + sigma_n^2))."""
        mu, var = self._latent(X)
        z = mu / np.sqrt(var + self.noise_)[:, None]
        logp = log_ndtr(z)
        logp -= logp.max(axis=1, keepdims=True)
        logp -= np.log(np.exp(logp).sum(axis=1, keepdims=True))
        return logp

    def predict_proba(self, X):
        """Class probabilities p_c proportional to Phi(mu_c / sqrt(sigma^2 + sigma_n^2))."""
        p = np.exp(self.predict_log_proba(X))
        return p / p.sum(axis=1, keepdims=True)

    def predict(self, X):
        """Label of the largest posterior mean (Gao et al. 2016, eq. 4)."""
        mu, _ = self._latent(X)
        return self.classes_[np.argmax(mu, axis=1)]

    @property
    def n_basis_(self) -> int:
        """Number of basis vectors in use (<= capacity)."""
        check_is_fitted(self)
        return self.gp_.n_basis_
