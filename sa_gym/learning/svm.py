"""SVM baseline of Gao, Kohlhaas & Zöllner (ICINCO 2016), Sec. 4: an RBF ("SE") SVC (LIBSVM).

The paper trains LIBSVM with the squared-exponential kernel and picks its parameters by grid
search. Here: ``sklearn.svm.SVC(kernel="rbf")`` (which wraps LIBSVM) after a
``StandardScaler`` in a ``Pipeline``; ``GridSearchCV`` over C and gamma on a seeded,
class-stratified subsample of at most ``n_grid_samples`` rows (accuracy, no probability
calibration during the search: it does not change the chosen C, gamma for accuracy and would
cost 5 extra fits per candidate), cross-validated by ``GroupKFold`` when trajectory ids are
given as ``groups`` (way points of one trajectory are strongly correlated), otherwise by
``StratifiedKFold``; then ONE refit with the best (C, gamma) on all the data, with
probability estimates.

Default grid (standardised features): C in {0.1, 1, 10, 100}, gamma in {0.01, 0.03, 0.1,
0.3, 1} — 20 candidates around sklearn's ``gamma="scale"`` (1 / n_features = 0.17 for
standardised 6-D features), a small version of the LIBSVM guide's exponential grid.

Probabilities (``probability_method``):
- ``"libsvm"`` (default, the paper's): ``SVC(probability=True)``, LIBSVM's Platt scaling of
  the one-vs-one decision values with internal 5-fold CV and pairwise coupling (Wu, Lin &
  Weng 2004). scikit-learn 1.9 deprecates the flag (removal planned in 1.11); its
  FutureWarning is silenced here.
- ``"sigmoid"``: ``CalibratedClassifierCV(SVC(), method="sigmoid", ensemble=False)``, the
  replacement scikit-learn recommends (one-vs-rest sigmoids, normalised).
"""

from __future__ import annotations

import numbers
import time
import warnings

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.calibration import CalibratedClassifierCV
from sklearn.model_selection import GridSearchCV, GroupKFold, StratifiedKFold
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

__all__ = ["SVMBaseline", "make_svm_pipeline", "DEFAULT_C_GRID", "DEFAULT_GAMMA_GRID"]

DEFAULT_C_GRID = (0.1, 1.0, 10.0, 100.0)
DEFAULT_GAMMA_GRID = (0.01, 0.03, 0.1, 0.3, 1.0)
_PROBABILITY_METHODS = ("libsvm", "sigmoid")


def make_svm_pipeline(C=1.0, gamma="scale", probability=True, probability_method="libsvm",
                      standardize=True, random_state=None) -> Pipeline:
    """``StandardScaler`` (optional) -> RBF SVC, with or without probability estimates."""
    if probability_method not in _PROBABILITY_METHODS:
        raise ValueError(
            f"probability_method must be one of {_PROBABILITY_METHODS}, got "
            f"{probability_method!r}."
        )
    steps = [("scaler", StandardScaler())] if standardize else []
    if probability and probability_method == "sigmoid":
        svc = CalibratedClassifierCV(
            SVC(kernel="rbf", C=C, gamma=gamma, random_state=random_state),
            method="sigmoid",
            ensemble=False,
        )
    elif probability:
        svc = SVC(kernel="rbf", C=C, gamma=gamma, probability=True, random_state=random_state)
    else:  # leave `probability` at its default: passing it at all is deprecated in sklearn 1.9
        svc = SVC(kernel="rbf", C=C, gamma=gamma, random_state=random_state)
    steps.append(("svc", svc))
    return Pipeline(steps)


class SVMBaseline(ClassifierMixin, BaseEstimator):
    """Grid-searched RBF SVC with probabilities: the paper's LIBSVM baseline (module doc).

    Parameters
    ----------
    C_grid, gamma_grid : sequences of float
        The grid searched (standardised features when ``standardize``).
    cv : int, default=3
        Number of CV folds of the grid search.
    n_grid_samples : int or None, default=3000
        Rows used by the grid search (class-stratified, seeded); None uses all rows.
    probability_method : {"libsvm", "sigmoid"}, default="libsvm"
    standardize : bool, default=True
    n_jobs : int or None, default=None
        Parallel jobs of the grid search.
    random_state : int, RandomState or None
        Seeds the subsample, the CV shuffling and LIBSVM's probability CV.

    Attributes
    ----------
    classes_, n_features_in_
    best_params_ : dict
        {"C": ..., "gamma": ...} chosen by the grid search.
    best_score_ : float
        Mean CV accuracy of the best candidate.
    cv_results_ : dict
        ``GridSearchCV.cv_results_``.
    pipeline_ : Pipeline
        The refitted scaler + SVC on all data.
    n_support_ : int
        Total number of support vectors (the paper's sparsity figure).
    n_support_per_class_ : ndarray
    grid_search_time_, refit_time_ : float
        Wall-clock seconds of the grid search and of the final refit.
    """

    def __init__(self, C_grid=DEFAULT_C_GRID, gamma_grid=DEFAULT_GAMMA_GRID, cv=3,
                 n_grid_samples=3000, probability_method="libsvm", standardize=True,
                 n_jobs=None, random_state=None):
        self.C_grid = C_grid
        self.gamma_grid = gamma_grid
        self.cv = cv
        self.n_grid_samples = n_grid_samples
        self.probability_method = probability_method
        self.standardize = standardize
        self.n_jobs = n_jobs
        self.random_state = random_state

    def _check_params(self):
        for name in ("C_grid", "gamma_grid"):
            grid = np.asarray(getattr(self, name), dtype=float).ravel()
            if grid.size == 0 or np.any(~np.isfinite(grid)) or np.any(grid <= 0):
                raise ValueError(
                    f"{name} must be a non-empty sequence of positive floats, got "
                    f"{getattr(self, name)!r}."
                )
        if not isinstance(self.cv, numbers.Integral) or self.cv < 2:
            raise ValueError(f"cv must be an integer >= 2, got {self.cv!r}.")
        n = self.n_grid_samples
        if n is not None and (not isinstance(n, numbers.Integral) or n < 2 * self.cv):
            raise ValueError(
                f"n_grid_samples must be None or an integer >= 2 * cv = {2 * self.cv}, "
                f"got {n!r}."
            )
        if self.probability_method not in _PROBABILITY_METHODS:
            raise ValueError(
                f"probability_method must be one of {_PROBABILITY_METHODS}, got "
                f"{self.probability_method!r}."
            )

    def _subsample(self, y, groups, rng):
        n = y.shape[0]
        if self.n_grid_samples is None or n <= self.n_grid_samples:
            return np.arange(n)
        # class-stratified: the same fraction of every class (at least 1 row per class)
        frac = self.n_grid_samples / n
        idx = []
        for c in np.unique(y):
            rows = np.flatnonzero(y == c)
            k = max(1, int(round(frac * rows.size)))
            idx.append(rng.choice(rows, size=min(k, rows.size), replace=False))
        return np.sort(np.concatenate(idx))

    def fit(self, X, y, groups=None):
        """Grid search on a subsample, then refit the best (C, gamma) on all rows.

        ``groups`` (n_samples,), e.g. trajectory ids, switches the CV to ``GroupKFold``.
        """
        self._check_params()
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        self.classes_ = np.unique(y)
        if self.classes_.shape[0] < 2:
            raise ValueError(
                f"SVMBaseline needs samples of at least 2 classes; got 1 class "
                f"({self.classes_[0]!r})."
            )
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (X.shape[0],):
                raise ValueError(
                    f"groups must have one entry per sample, shape ({X.shape[0]},), got "
                    f"{groups.shape}."
                )
        rng = check_random_state(self.random_state)
        idx = self._subsample(y, groups, rng)
        Xs, ys = X[idx], y[idx]
        if groups is not None:
            gs = groups[idx]
            n_groups = np.unique(gs).shape[0]
            if n_groups < self.cv:
                raise ValueError(
                    f"groups has {n_groups} distinct values in the grid-search sample, fewer "
                    f"than cv={self.cv}; lower cv or pass more trajectories."
                )
            splitter = GroupKFold(n_splits=self.cv)
            split_kw = {"groups": gs}
        else:
            splitter = StratifiedKFold(
                n_splits=self.cv, shuffle=True, random_state=rng.randint(2**31 - 1)
            )
            split_kw = {}
        search = GridSearchCV(
            make_svm_pipeline(probability=False, standardize=self.standardize),
            {"svc__C": list(map(float, self.C_grid)),
             "svc__gamma": list(map(float, self.gamma_grid))},
            scoring="accuracy",
            cv=splitter,
            refit=False,
            n_jobs=self.n_jobs,
        )
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            # a class smaller than cv in the subsample only weakens stratification
            warnings.filterwarnings("ignore", message="The least populated class")
            search.fit(Xs, ys, **split_kw)
        self.grid_search_time_ = time.perf_counter() - t0
        best = search.best_params_
        self.best_params_ = {"C": best["svc__C"], "gamma": best["svc__gamma"]}
        self.best_score_ = float(search.best_score_)
        self.cv_results_ = search.cv_results_
        self.pipeline_ = make_svm_pipeline(
            C=self.best_params_["C"],
            gamma=self.best_params_["gamma"],
            probability=True,
            probability_method=self.probability_method,
            standardize=self.standardize,
            random_state=rng.randint(2**31 - 1),
        )
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=FutureWarning,
                                    message=".*probability.*")
            self.pipeline_.fit(X, y)
        self.refit_time_ = time.perf_counter() - t0
        svc = self._svc()
        self.n_support_per_class_ = np.asarray(svc.n_support_)
        self.n_support_ = int(self.n_support_per_class_.sum())
        return self

    def _svc(self) -> SVC:
        est = self.pipeline_[-1]
        if isinstance(est, CalibratedClassifierCV):
            return est.calibrated_classifiers_[0].estimator
        return est

    def _X(self, X):
        check_is_fitted(self)
        return validate_data(self, X, reset=False, dtype=np.float64)

    def predict(self, X):
        X = self._X(X)  # before self.pipeline_ is looked up: NotFittedError when unfitted
        return self.pipeline_.predict(X)

    def predict_proba(self, X):
        X = self._X(X)
        return self.pipeline_.predict_proba(X)

    def __setstate__(self, state):
        super().__setstate__(state)
        # A model loaded memory-mapped read-only (joblib.load(..., mmap_mode="r")) holds
        # read-only arrays; LIBSVM's predict_proba refuses them ("buffer source array is
        # read-only"): give the fitted SVC writable copies.
        if "pipeline_" in state:
            svc = self._svc()
            for name, value in list(vars(svc).items()):
                if isinstance(value, np.ndarray) and not value.flags.writeable:
                    setattr(svc, name, value.copy())

    def decision_function(self, X):
        X = self._X(X)
        if self.standardize:
            X = self.pipeline_[0].transform(X)
        return self._svc().decision_function(X)
