"""Kernel recursive least squares with the approximate-linear-dependence test.

Engel, Mannor & Meir (2004), "The kernel recursive least-squares algorithm", IEEE TSP 52(8),
Table 1 ("KRLS with ALD sparsification"). Multi-output: the dictionary (and therefore the ALD
test, ``K̃⁻¹`` and ``P``) is shared by all outputs; only the weights ``α̃`` have one column per
output, so a ``D``-output run equals ``D`` single-output runs column by column.

Notation (see also ``docs/algorithms.md``, section "KRLS")::

    k = k_D(x_t)            kernel vector against the dictionary
    a = K̃⁻¹ k               ALD coefficients
    δ = k(x_t, x_t) − kᵀ a   ALD residual (squared distance of φ(x_t) to span(φ(D)))
    e = y_t − kᵀ α̃           a-priori error (one entry per output)
    δ > ν : add x_t;  K̃⁻¹ ← (1/δ)[[δK̃⁻¹ + aaᵀ, −a], [−aᵀ, 1]];  P ← diag(P, 1);
            α̃ ← [α̃ − a eᵀ/δ ; eᵀ/δ]
    else  : q = P a / (1 + aᵀ P a);  P ← P − q aᵀ P;  α̃ ← α̃ + K̃⁻¹ q eᵀ

Closed form (Engel et al. 2004, Eq. 3.8–3.10): with ``A`` the ``t × m`` matrix whose row ``i``
is the ALD coefficient vector ``a_i`` computed at time ``i`` (zero-padded; a unit vector for a
point that entered the dictionary), KRLS returns ``α̃ = K̃⁻¹ (AᵀA)⁻¹ Aᵀ Y``, i.e. the
least-squares solution of ``min_α ‖Y − A K̃ α‖²`` on the dictionary, and ``P = (AᵀA)⁻¹``.
KRLS is unregularised: with ``ν = 0`` on distinct points every point enters the dictionary
and the model interpolates (``α̃ = K⁻¹ Y``).
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.gaussian_process.kernels import RBF, Kernel
from sklearn.utils.validation import check_array, check_is_fitted, validate_data

__all__ = ["KRLS"]

_POLICIES = ("freeze", "fifo")


def _as_2d_float(value, name: str, *, n_cols: int | None = None) -> np.ndarray:
    """Validate a finite 2-D float array (1-D is read as one column)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}.") from exc
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 2-D (n_samples, n_features), got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name} contains NaN or inf (first at row {bad[0]}, column {bad[1]}); "
            "remove or impute those samples first."
        )
    if n_cols is not None and arr.shape[1] != n_cols:
        raise ValueError(
            f"{name} has {arr.shape[1]} columns but the model was fitted with {n_cols}; "
            "pass arrays of the same width as the first call."
        )
    return arr


def check_xy(X, Y, *, n_features: int | None = None, n_outputs: int | None = None):
    """Validate paired inputs/targets; return 2-D float arrays and whether ``Y`` was 1-D."""
    y_was_1d = np.ndim(Y) == 1
    X = _as_2d_float(X, "X", n_cols=n_features)
    Y = _as_2d_float(Y, "Y", n_cols=n_outputs)
    if X.shape[0] != Y.shape[0]:
        raise ValueError(
            f"X and Y have different numbers of samples: X has {X.shape[0]} rows, "
            f"Y has {Y.shape[0]}; pass one target row per input row."
        )
    return X, Y, y_was_1d


def validate_X(est, X, *, reset: bool) -> np.ndarray:
    """``validate_data(est, X, reset=reset, dtype=float64)``: a dense, finite, non-empty 2-D
    numeric array of the fitted width (sets ``n_features_in_`` when ``reset``). A finite 2-D
    float64 ndarray of the fitted width, fitted without feature names, skips sklearn's checks
    (the per-sample streaming path: they cost more than one KRLS update)."""
    if (not reset and type(X) is np.ndarray and X.dtype == np.float64 and X.ndim == 2
            and X.shape[0] > 0 and X.shape[1] == getattr(est, "n_features_in_", -1)
            and not hasattr(est, "feature_names_in_") and np.isfinite(X).all()):
        return X
    return validate_data(est, X, reset=reset, dtype=np.float64)


def validate_Y(est, Y, n_samples: int, *, n_outputs: int | None = None) -> tuple[np.ndarray, bool]:
    """Targets paired with ``n_samples`` validated inputs: a finite numeric array of shape
    ``(n_samples,)`` or ``(n_samples, n_outputs)``; returns the 2-D array and whether ``Y``
    was 1-D."""
    if Y is None:
        raise ValueError(
            f"{type(est).__name__} requires y to be passed, but the target y is None; pass the "
            "targets Y of shape (n_samples,) or (n_samples, n_outputs)."
        )
    if type(Y) is np.ndarray and Y.dtype == np.float64 and Y.ndim in (1, 2) and np.isfinite(Y).all():
        pass  # fast path (streaming), the same checks as below
    else:
        Y = check_array(Y, ensure_2d=False, dtype=np.float64, input_name="Y")
    y_was_1d = Y.ndim == 1
    if y_was_1d:
        Y = Y[:, None]
    if Y.shape[0] != n_samples:
        raise ValueError(
            f"X and Y have different numbers of samples: X has {n_samples} rows, "
            f"Y has {Y.shape[0]}; pass one target row per input row."
        )
    if n_outputs is not None and Y.shape[1] != n_outputs:
        raise ValueError(
            f"Y has {Y.shape[1]} columns but the model was fitted with {n_outputs}; "
            "pass arrays of the same width as the first call."
        )
    return Y, y_was_1d


class KRLS(RegressorMixin, BaseEstimator):
    """Kernel recursive least squares (Engel, Mannor & Meir 2004) with a shared dictionary.

    Parameters
    ----------
    kernel : sklearn.gaussian_process.kernels.Kernel, default=None
        Covariance function ``k``; ``None`` means ``RBF(length_scale=1.0)``. Its
        hyperparameters are used as given (KRLS does not optimise them).
    ald_threshold : float, default=1e-3
        ALD threshold ``ν`` (Engel et al. 2004, Table 1): a sample enters the dictionary when
        its ALD residual ``δ`` exceeds ``ν``. ``ν = 0`` keeps every distinct point.
    max_dictionary : int or None, default=None
        Dictionary cap. ``None`` means unbounded.
    dictionary_policy : {"freeze", "fifo"}, default="freeze"
        What happens to a sample that passes the ALD test when the dictionary is full.
        ``"freeze"``: it is treated as approximately dependent (the ``P``/``α̃`` branch of
        Table 1 with its ALD coefficients), so the dictionary stops growing but the weights
        keep learning. ``"fifo"``: the oldest dictionary element is removed first and the new
        sample is added; the removed element's weight is projected onto the remaining
        elements (``α̃_rest += K_rest⁻¹ k_rest(x_old) α̃_old``), ``K̃⁻¹`` is downdated exactly
        (Schur complement) and its row/column of ``P`` is dropped (an approximation: after a
        removal the closed form above no longer holds exactly).

    Attributes
    ----------
    dictionary_ : ndarray of shape (m, n_features)
        Dictionary inputs, in insertion order.
    dictionary_targets_ : ndarray of shape (m, n_outputs)
        The observed target of each dictionary point at the time it was added.
    dictionary_indices_ : ndarray of shape (m,)
        Sample index (over all ``fit``/``partial_fit`` calls) of each dictionary point.
    alpha_ : ndarray of shape (m, n_outputs)
        Weights ``α̃``; predictions are ``k_D(x)ᵀ α̃``.
    kinv_ : ndarray of shape (m, m)
        ``K̃⁻¹``, the inverse of the dictionary Gram matrix.
    gram_ : ndarray of shape (m, m)
        ``K̃``, the dictionary Gram matrix.
    P_ : ndarray of shape (m, m)
        ``(AᵀA)⁻¹`` of the closed form.
    n_features_in_, n_outputs_, n_samples_seen_ : int

    Inputs are validated as scikit-learn does (dense, finite, 2-D, the fitted width);
    ``score`` is the R² of :meth:`predict` (``RegressorMixin``).
    """

    def __init__(
        self,
        kernel: Kernel | None = None,
        ald_threshold: float = 1e-3,
        max_dictionary: int | None = None,
        dictionary_policy: str = "freeze",
    ):
        self.kernel = kernel
        self.ald_threshold = ald_threshold
        self.max_dictionary = max_dictionary
        self.dictionary_policy = dictionary_policy

    # ------------------------------------------------------------------ validation
    def _validate_params(self) -> None:
        if self.kernel is not None and not isinstance(self.kernel, Kernel):
            raise TypeError(
                "kernel must be a sklearn.gaussian_process.kernels.Kernel or None, got "
                f"{type(self.kernel).__name__}; e.g. kernel=RBF(length_scale=1.0)."
            )
        nu = self.ald_threshold
        if not isinstance(nu, numbers.Real) or not np.isfinite(nu) or nu < 0:
            raise ValueError(f"ald_threshold must be a finite float >= 0, got {nu!r}.")
        cap = self.max_dictionary
        if cap is not None and (not isinstance(cap, numbers.Integral) or cap < 1):
            raise ValueError(f"max_dictionary must be None or an int >= 1, got {cap!r}.")
        if self.dictionary_policy not in _POLICIES:
            raise ValueError(
                f"dictionary_policy must be one of {_POLICIES}, got {self.dictionary_policy!r}."
            )

    # ------------------------------------------------------------------ public API
    def fit(self, X, Y) -> "KRLS":
        """Run the recursion over ``X, Y`` from scratch (Engel et al. 2004, Table 1)."""
        for attr in [a for a in vars(self) if a.endswith("_") and not a.startswith("__")]:
            delattr(self, attr)
        return self.partial_fit(X, Y)

    def partial_fit(self, X, Y) -> "KRLS":
        """Continue the recursion with the rows of ``X, Y`` in order."""
        self._validate_params()
        fitted = hasattr(self, "alpha_")
        X = validate_X(self, X, reset=not fitted)
        Y, y1d = validate_Y(self, Y, X.shape[0], n_outputs=self.n_outputs_ if fitted else None)
        if not fitted:
            self._y_1d = y1d
        kern = self._kernel()
        start = 0
        if not fitted:
            self._init_first(X[0], Y[0], kern)
            start = 1
        for i in range(start, X.shape[0]):
            x = X[i]
            kvec = kern(x[None, :], self.dictionary_)[0]
            ktt = float(kern.diag(x[None, :])[0])
            self._update(x, Y[i], kvec, ktt)
        return self

    def predict(self, X) -> np.ndarray:
        """Return ``k_D(X) α̃`` (shape ``(n, n_outputs)``, or ``(n,)`` if fitted on 1-D y)."""
        check_is_fitted(self, "alpha_")
        X = validate_X(self, X, reset=False)
        out = self._kernel()(X, self.dictionary_) @ self.alpha_
        return out[:, 0] if self._y_1d else out

    @property
    def dictionary_fitted_(self) -> np.ndarray:
        """KRLS predictions at the dictionary inputs, ``K̃ α̃`` (smoothed dictionary targets)."""
        check_is_fitted(self, "alpha_")
        return self.gram_ @ self.alpha_

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    # ------------------------------------------------------------------ recursion
    def _kernel(self) -> Kernel:
        return RBF(length_scale=1.0) if self.kernel is None else self.kernel

    def _init_first(self, x: np.ndarray, y: np.ndarray, kern: Kernel) -> None:
        k11 = float(kern.diag(x[None, :])[0])
        if not k11 > 0:
            raise ValueError(
                f"kernel gives k(x, x) = {k11} <= 0 for the first sample; KRLS needs a "
                "positive-definite kernel (e.g. RBF or RBF + WhiteKernel)."
            )
        self.n_features_in_ = x.shape[0]
        self.n_outputs_ = y.shape[0]
        self.dictionary_ = x[None, :].copy()
        self.dictionary_targets_ = y[None, :].copy()
        self.dictionary_indices_ = np.array([0], dtype=np.int64)
        self.gram_ = np.array([[k11]])
        self.kinv_ = np.array([[1.0 / k11]])
        self.P_ = np.ones((1, 1))
        self.alpha_ = (y / k11)[None, :]
        self.n_samples_seen_ = 1
        self._version_counter = 0
        self.dictionary_version_ = 0

    def _update(self, x: np.ndarray, y: np.ndarray, kvec: np.ndarray, ktt: float) -> bool:
        """One step of Table 1 given ``k = k_D(x)`` and ``k(x, x)``; return True if added."""
        a = self.kinv_ @ kvec
        delta = ktt - kvec @ a
        e = y - kvec @ self.alpha_
        t = self.n_samples_seen_
        self.n_samples_seen_ = t + 1
        m = self.dictionary_.shape[0]
        if delta > self.ald_threshold:
            if self.max_dictionary is None or m < self.max_dictionary:
                self._add(x, y, kvec, ktt, a, delta, e, t)
                return True
            if self.dictionary_policy == "fifo":
                self._remove_oldest()
                kvec = kvec[1:]
                a = self.kinv_ @ kvec
                delta = ktt - kvec @ a
                e = y - kvec @ self.alpha_
                if delta > 0:
                    self._add(x, y, kvec, ktt, a, delta, e, t)
                    return True
        # Approximately dependent (or dictionary frozen): recursive LS on the weights.
        Pa = self.P_ @ a
        q = Pa / (1.0 + a @ Pa)
        self.P_ -= np.outer(q, Pa)
        self.alpha_ += np.outer(self.kinv_ @ q, e)
        return False

    def _add(self, x, y, kvec, ktt, a, delta, e, t) -> None:
        m = a.shape[0]
        kinv = np.empty((m + 1, m + 1))
        kinv[:m, :m] = self.kinv_ + np.outer(a, a) / delta
        kinv[:m, m] = -a / delta
        kinv[m, :m] = -a / delta
        kinv[m, m] = 1.0 / delta
        gram = np.empty((m + 1, m + 1))
        gram[:m, :m] = self.gram_
        gram[:m, m] = kvec
        gram[m, :m] = kvec
        gram[m, m] = ktt
        P = np.zeros((m + 1, m + 1))
        P[:m, :m] = self.P_
        P[m, m] = 1.0
        alpha = np.empty((m + 1, self.alpha_.shape[1]))
        alpha[:m] = self.alpha_ - np.outer(a, e) / delta
        alpha[m] = e / delta
        self.kinv_, self.gram_, self.P_, self.alpha_ = kinv, gram, P, alpha
        self.dictionary_ = np.vstack([self.dictionary_, x[None, :]])
        self.dictionary_targets_ = np.vstack([self.dictionary_targets_, y[None, :]])
        self.dictionary_indices_ = np.append(self.dictionary_indices_, t)
        self._bump_version()

    def _remove_oldest(self) -> None:
        """Drop dictionary element 0 ("fifo" policy), projecting its weight onto the rest."""
        Q = self.kinv_
        q00 = Q[0, 0]
        c = -Q[1:, 0] / q00  # = K_rest⁻¹ k_rest(x_0)
        self.alpha_ = self.alpha_[1:] + np.outer(c, self.alpha_[0])
        self.kinv_ = Q[1:, 1:] - np.outer(Q[1:, 0], Q[0, 1:]) / q00
        self.gram_ = self.gram_[1:, 1:].copy()
        self.P_ = self.P_[1:, 1:].copy()
        self.dictionary_ = self.dictionary_[1:].copy()
        self.dictionary_targets_ = self.dictionary_targets_[1:].copy()
        self.dictionary_indices_ = self.dictionary_indices_[1:].copy()
        self._bump_version()

    def _bump_version(self) -> None:
        # A counter that rollbacks never rewind: the version identifies one dictionary.
        self._version_counter += 1
        self.dictionary_version_ = self._version_counter

    # ------------------------------------------------------------------ state (for rollback)
    def _get_state(self) -> tuple:
        return (
            self.dictionary_,
            self.dictionary_targets_,
            self.dictionary_indices_,
            self.gram_,
            self.kinv_,
            self.P_.copy(),
            self.alpha_.copy(),
            self.n_samples_seen_,
            self.dictionary_version_,
        )

    def _set_state(self, state: tuple) -> None:
        (
            self.dictionary_,
            self.dictionary_targets_,
            self.dictionary_indices_,
            self.gram_,
            self.kinv_,
            P,
            alpha,
            self.n_samples_seen_,
            self.dictionary_version_,
        ) = state
        self.P_ = P.copy()
        self.alpha_ = alpha.copy()
