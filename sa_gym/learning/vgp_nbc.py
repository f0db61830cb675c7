"""VGP-NBC: online segmentation of a demonstration stream into motion primitives.

Excavator co-robot paper, Section 3.1, Algorithm 1 ("VGP Clustering") and Eq. 3–4, built on
GP-NBC (Grande, Walsh & How 2014, "Sample efficient reinforcement learning with Gaussian
processes"; non-Bayesian clustering after Grande's thesis and reference code, see
``docs/algorithms.md`` section "GP-NBC and VGP-NBC"). Each model is a :class:`~sa_gym.learning.krls.KRLS`
dictionary with a :class:`~sa_gym.learning.vgp.VectorGP` on it (separable kernel ``k·B``).

Per sample ``(x_t, y_t)`` (``order="update_then_test"``, the paper's order):

1. update the current model ``M_c``'s KRLS dictionary with the sample and re-condition its VGP
   ("Update the KRLS data dictionary / Expand the current VGP model");
2. point log-likelihood ``ℓ_t = log N(y_t; μ_c(x_t), Σ_c(x_t) + Σ_n)``; if
   ``ℓ_t < likelihood_tolerance`` the sample is *unlikely* and joins the set ``S`` (FIFO of
   size ``l = set_size``; samples older than ``set_window`` steps are dropped from ``S``);
3. when ``|S| = l``: build ``M_S`` (KRLS + VGP on ``S`` alone) and, for every model ``M_i``,
   the ``D × D`` log-likelihood matrix ``L(S | M_i)`` of Eq. 3 (joint over the ``l`` points;
   :meth:`VectorGP.log_likelihood` with ``kind="matrix"``: ``trace(L)`` is the joint
   log-density) and ``KL_i = (1/l)(L(S | M_S) − L(S | M_i))``; the test statistic of model
   ``i`` is ``‖KL_i‖_F`` (``statistic="frobenius"``, the paper) or ``trace(KL_i)``
   (``"scalar"``: the per-point average log-likelihood ratio of the full vector density);
4. decision (Eq. 4 with the Frobenius norm; η compared in the log domain, ``stat > η``, or
   the linear domain, ``exp(stat) > η``): with ``prefer_current=True`` (GP-NBC) nothing
   changes while ``M_c`` passes the test; otherwise the best existing model ``M_h``
   (smallest statistic) is re-identified if it passes, else ``M_S`` is added as a new model.
   ``prefer_current=False`` is the paper's Algorithm 1 literally: ``M_h`` is chosen among
   all models first (so a re-identification can happen even while ``M_c`` passes);
5. on a switch, the change point ``τ`` is located (``locate_change``), ``M_c`` is rolled back
   to its state before ``τ`` (it absorbed those samples in step 1), ``labels_`` of the samples
   since ``τ`` are re-assigned (``online_labels_`` keeps the labels emitted online), the new
   or re-identified model absorbs the samples, and ``S`` is emptied.

Every ambiguous step of the paper is a parameter (see the class docstring). Work per sample is
``O(m² D)`` for the current model (``m ≤ max_dictionary``); the set test costs
``O(n_models · l³ D)`` and runs once per ``l`` unlikely samples.
"""

from __future__ import annotations

import copy
import numbers
import warnings
from collections import deque

import numpy as np
from scipy.stats import chi2
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.gaussian_process.kernels import RBF, Kernel
from sklearn.utils.validation import check_is_fitted

from sa_gym.learning.krls import KRLS, check_xy, validate_X, validate_Y
from sa_gym.learning.vgp import VectorGP

__all__ = ["VGPNBC"]

_LOG_2PI = float(np.log(2.0 * np.pi))

_CHOICES = {
    "domain": ("log", "linear"),
    "order": ("update_then_test", "test_then_update"),
    "statistic": ("frobenius", "scalar"),
    "threshold_offset": ("none", "running_mean"),
    "reidentify_by": ("statistic", "loglik_frobenius"),
    "on_no_change": ("clear", "slide"),
    "rollback": ("change_point", "set_size", "none"),
    "locate_change": ("split", "set_start"),
    "set_likelihood": ("predictive", "evidence"),
    "seed_new_model": ("set", "window"),
    "dictionary_targets": ("fitted", "observed"),
    "dictionary_policy": ("freeze", "fifo"),
    "noise_model": ("proportional", "isotropic"),
    "mean": ("zero", "constant"),
}


class _Model:
    """One primitive: a KRLS dictionary and the VGP conditioned on it (refreshed lazily)."""

    def __init__(self, krls: KRLS, gp: VectorGP, created_at: int, targets: str):
        self.krls = krls
        self.gp = gp
        self.created_at = created_at
        self.targets = targets
        self.dirty = True
        self.cache: dict = {}

    def refresh(self) -> VectorGP:
        if self.dirty:
            k = self.krls
            if self.cache.get("version") != k.dictionary_version_:
                self.cache = {"version": k.dictionary_version_}
            Y = k.gram_ @ k.alpha_ if self.targets == "fitted" else k.dictionary_targets_
            self.gp._fit_gram(k.dictionary_, Y, k.gram_, self.cache)
            self.dirty = False
        return self.gp


class VGPNBC(RegressorMixin, BaseEstimator):
    """Online vector-valued GP non-Bayesian clustering (excavator paper, Algorithm 1).

    ``fit(X, Y)`` / ``partial_fit`` segment the stream of pairs (inputs ``X``, observations
    ``Y``); the segmentation is ``labels_`` (:meth:`fit_segment` returns it) and
    :meth:`segment` gives the most likely model of new pairs. As a scikit-learn regressor,
    :meth:`predict` is the predictive mean of the current model (the primitive the stream ends
    in) and ``score`` its R², so model selection (``cross_val_score``, ``GridSearchCV``) scores
    how well the last primitive is learnt.

    Parameters
    ----------
    kernel : sklearn kernel, default=None
        Scalar kernel ``k`` of the separable kernel ``k·B`` (``None``: ``RBF(1.0)``). Shared by
        the KRLS ALD test and every VGP; not optimised. Scale the inputs to it.
    noise : float, default=1e-2
        Observation-noise variance ``ω_n²`` of every VGP (see ``noise_model``).
    noise_model : {"proportional", "isotropic"}, default="isotropic"
        ``Σ_n = noise·B`` (the paper's Eq. 3) or ``noise·I``; see :class:`VectorGP`. The
        default is the absolute sensor-noise model: with ``"proportional"`` and an estimated
        ``B`` the effective noise scales with each model's ``B`` (on the parabola test vector
        that produced many spurious models).
    B : "estimate" or (D, D) array, default="estimate"
        Output covariance of every model; ``"estimate"`` re-estimates it per model from its
        dictionary targets (shrinkage towards ``B_prior`` with weight ``B_prior_weight``).
    B_prior, B_prior_weight : see :class:`VectorGP`.
    mean : {"zero", "constant"}, default="constant"
        Prior mean of each VGP (zero or the mean of its dictionary targets).
    ald_threshold : float, default=1e-3
        KRLS ALD threshold ``ν``.
    max_dictionary : int, default=50
        Dictionary cap of each model (bounds the per-sample cost).
    dictionary_policy : {"freeze", "fifo"}, default="freeze"
        KRLS policy once the cap is reached (see :class:`KRLS`).
    dictionary_targets : {"fitted", "observed"}, default="fitted"
        VGP targets at the dictionary inputs: KRLS predictions ``K̃α̃`` or the raw samples.
    set_size : int, default=10
        ``l``, size of the set ``S`` of least probable points.
    eta : float, default=0.5
        Decision threshold ``η`` of Eq. 4 (log or linear domain, see ``domain``).
    likelihood_tolerance : "auto" or float, default="auto"
        A sample is unlikely when ``ℓ_t`` is below this log-density. ``"auto"`` uses, per
        model, the log-density that a sample would have at squared Mahalanobis radius
        ``chi2.ppf(unlikely_quantile, D)`` if the model's mean were exact:
        ``−½(D log 2π + log|Σ_n| + q)``. Samples in unexplored input regions (large
        predictive variance) therefore count as unlikely too, as in GP-NBC.
    unlikely_quantile : float, default=0.95
        Quantile for ``likelihood_tolerance="auto"``.
    domain : {"log", "linear"}, default="log"
        ``"log"``: change when ``stat > η`` (``stat`` is an average log-likelihood ratio per
        point); ``"linear"``: when ``exp(stat) > η`` (η is a likelihood-ratio / prior-odds
        threshold ``(1 − p)/p``).
    statistic : {"frobenius", "scalar"}, default="frobenius"
        ``‖KL‖_F`` of the ``D × D`` matrix (paper) or its trace (full vector density).
    signed : bool, default=True
        Multiply the Frobenius statistic by ``sign(trace(KL))``, so that a set that the
        existing model explains *better* than ``M_S`` never triggers a change (the plain
        norm discards the sign). ``False`` is the paper literally.
    threshold_offset : {"none", "running_mean"}, default="none"
        ``"running_mean"`` adds the mean of the current model's statistics of the tests that
        did not lead to a switch since the last switch (GP-NBC reference code).
    order : {"update_then_test", "test_then_update"}, default="update_then_test"
        Whether ``ℓ_t`` is computed after the sample was absorbed by ``M_c`` (paper,
        Algorithm 1) or before it (a predictive test).
    absorb_unlikely : bool, default=True
        With ``order="test_then_update"``, whether unlikely samples are absorbed by ``M_c``
        too (``False`` keeps them out; they only feed ``S``). Must be True with
        ``"update_then_test"``.
    prefer_current : bool, default=True
        See step 4 in the module docstring.
    reidentify_by : {"statistic", "loglik_frobenius"}, default="statistic"
        How the best existing model ``M_h`` is chosen: smallest test statistic (equivalently,
        for ``statistic="scalar"``, the highest log-likelihood of ``S``), or the paper's
        literal "lowest Frobenius norm of the log-likelihood matrix ``L(S | M_i)``" (only
        meaningful when the log-likelihoods are negative).
    on_no_change : {"clear", "slide"}, default="clear"
        After a test without switch, empty ``S`` or keep it as a sliding FIFO (a new test at
        every new unlikely sample).
    set_window : int or None, default=None
        Samples older than ``set_window`` steps leave ``S`` (``None``: ``5 * set_size``). It
        also bounds the rollback and the re-labelling.
    rollback : {"change_point", "set_size", "none"}, default="change_point"
        On a switch, restore ``M_c`` to its state before the located change point, before
        the sample ``l`` steps ago (GP-NBC reference; never before the change point), or not
        at all.
    locate_change : {"split", "set_start"}, default="split"
        Where the switch is placed: ``"set_start"`` — at the first sample of ``S``;
        ``"split"`` — at the ``τ`` (among the samples since the last switch, within
        ``set_window``) maximising ``Σ_{i<τ} ℓ_old(i) + Σ_{i≥τ} ℓ_new(i)``, with ``ℓ_old``
        under ``M_c`` as it was before those samples and ``ℓ_new`` under the new or
        re-identified model (a retrospective maximum-likelihood split; stale outliers in
        ``S`` do not drag the change point back).
    seed_new_model : {"set", "window"}, default="window"
        Data of a new model (and what a re-identified model absorbs): the ``l`` samples of
        ``S`` (paper; the young model then often fails the next test) or every sample since
        the located change point.
    set_likelihood : {"evidence", "predictive"}, default="evidence"
        ``log p(S | M_S)``: the marginal likelihood of ``S`` under a fresh GP prior whose
        mean and ``B`` are estimated from ``S`` (:meth:`VectorGP.log_evidence`), or the
        posterior-predictive density of ``S`` under the GP conditioned on ``S``
        (GP-NBC). The predictive form overfits ``S`` — a set of *outliers* by construction —
        and declares spurious changes with several outputs; the evidence penalises that, but
        is less sensitive to small shifts (parabola test: predictive is better).
    rescore_reidentification : bool, default=True
        When no model passes the test on the whole of ``S``, score the existing models again
        on the samples of ``S`` after the located change point before creating a new model
        (``S`` can hold stale outliers from before the change).
    update_reidentified : bool, default=True
        Whether a re-identified model absorbs those samples.
    min_segment : int, default=0
        For this many samples after a switch no sample joins ``S`` (lets a young model learn).
    max_models : int or None, default=None
        Cap on the number of models; when reached, the best existing model is re-identified.

    Attributes
    ----------
    labels_ : ndarray (n_samples,) model index per sample (change placed at the first sample
        of ``S``). online_labels_ : the model that was active when each sample arrived.
    change_points_ : ndarray, sample indices ``i`` with ``labels_[i] != labels_[i-1]``.
    models_ : list of VectorGP; krls_models_ : list of KRLS; n_models_ : int.
    current_model_ : int; n_samples_seen_ : int; point_log_likelihood_ : ndarray (n,)
    events_ : list of dicts, one per set test (time, statistic, decision).
    """

    def __init__(
        self,
        kernel: Kernel | None = None,
        noise: float = 1e-2,
        noise_model: str = "isotropic",
        B="estimate",
        B_prior=1.0,
        B_prior_weight: float = 1.0,
        mean: str = "constant",
        ald_threshold: float = 1e-3,
        max_dictionary: int = 50,
        dictionary_policy: str = "freeze",
        dictionary_targets: str = "fitted",
        set_size: int = 10,
        eta: float = 0.5,
        likelihood_tolerance="auto",
        unlikely_quantile: float = 0.95,
        domain: str = "log",
        statistic: str = "frobenius",
        signed: bool = True,
        threshold_offset: str = "none",
        order: str = "update_then_test",
        absorb_unlikely: bool = True,
        prefer_current: bool = True,
        reidentify_by: str = "statistic",
        on_no_change: str = "clear",
        set_window: int | None = None,
        rollback: str = "change_point",
        locate_change: str = "split",
        set_likelihood: str = "evidence",
        rescore_reidentification: bool = True,
        seed_new_model: str = "window",
        update_reidentified: bool = True,
        min_segment: int = 0,
        max_models: int | None = None,
    ):
        self.kernel = kernel
        self.noise = noise
        self.noise_model = noise_model
        self.B = B
        self.B_prior = B_prior
        self.B_prior_weight = B_prior_weight
        self.mean = mean
        self.ald_threshold = ald_threshold
        self.max_dictionary = max_dictionary
        self.dictionary_policy = dictionary_policy
        self.dictionary_targets = dictionary_targets
        self.set_size = set_size
        self.eta = eta
        self.likelihood_tolerance = likelihood_tolerance
        self.unlikely_quantile = unlikely_quantile
        self.domain = domain
        self.statistic = statistic
        self.signed = signed
        self.threshold_offset = threshold_offset
        self.order = order
        self.absorb_unlikely = absorb_unlikely
        self.prefer_current = prefer_current
        self.reidentify_by = reidentify_by
        self.on_no_change = on_no_change
        self.set_window = set_window
        self.rollback = rollback
        self.locate_change = locate_change
        self.set_likelihood = set_likelihood
        self.rescore_reidentification = rescore_reidentification
        self.seed_new_model = seed_new_model
        self.update_reidentified = update_reidentified
        self.min_segment = min_segment
        self.max_models = max_models

    # ------------------------------------------------------------------ validation
    def _validate_params(self) -> None:
        for name, allowed in _CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}.")
        if self.kernel is not None and not isinstance(self.kernel, Kernel):
            raise TypeError(
                "kernel must be a sklearn.gaussian_process.kernels.Kernel or None, got "
                f"{type(self.kernel).__name__}; e.g. kernel=RBF(length_scale=1.0)."
            )
        _check_int(self.set_size, "set_size", 1)
        _check_int(self.max_dictionary, "max_dictionary", 1)
        _check_int(self.min_segment, "min_segment", 0)
        if self.set_window is not None:
            _check_int(self.set_window, "set_window", self.set_size)
        if self.max_models is not None:
            _check_int(self.max_models, "max_models", 1)
        if not isinstance(self.eta, numbers.Real) or not np.isfinite(self.eta):
            raise ValueError(f"eta must be a finite float, got {self.eta!r}.")
        if self.domain == "linear" and self.eta <= 0:
            raise ValueError(
                f"eta must be > 0 with domain='linear' (a likelihood ratio), got {self.eta!r}."
            )
        tol = self.likelihood_tolerance
        if not (isinstance(tol, str) and tol == "auto"):
            if not isinstance(tol, numbers.Real) or not np.isfinite(tol):
                raise ValueError(
                    f"likelihood_tolerance must be 'auto' or a finite float, got {tol!r}."
                )
        q = self.unlikely_quantile
        if not isinstance(q, numbers.Real) or not 0 < q < 1:
            raise ValueError(f"unlikely_quantile must be in (0, 1), got {q!r}.")
        if self.order == "update_then_test" and not self.absorb_unlikely:
            raise ValueError(
                "absorb_unlikely=False needs order='test_then_update' (with "
                "'update_then_test' every sample is absorbed before it is tested)."
            )

    # ------------------------------------------------------------------ public API
    def fit(self, X, Y) -> "VGPNBC":
        """Segment one stream from scratch (same result as ``partial_fit`` chunk by chunk)."""
        for attr in [a for a in vars(self) if a.endswith("_") and not a.startswith("__")]:
            delattr(self, attr)
        return self.partial_fit(X, Y)

    def fit_segment(self, X, Y) -> np.ndarray:
        """``fit(X, Y)`` and return the segmentation ``labels_``."""
        return self.fit(X, Y).labels_

    def fit_predict(self, X, Y) -> np.ndarray:
        """Deprecated: ``fit_segment(X, Y)`` (``predict`` is the regression mean, not labels)."""
        warnings.warn(
            "VGPNBC.fit_predict(X, Y) is deprecated and will be removed: it returns the "
            "segmentation labels_, use fit_segment(X, Y).", FutureWarning, stacklevel=2)
        return self.fit_segment(X, Y)

    def partial_fit(self, X, Y) -> "VGPNBC":
        """Continue the stream with the rows of ``X`` (inputs) and ``Y`` (observations).

        An empty chunk ``(0, n_features)`` of a started stream changes nothing.
        """
        self._validate_params()
        started = hasattr(self, "n_samples_seen_")
        if started and np.ndim(X) == 2 and np.shape(X)[0] == 0 and np.shape(Y)[:1] == (0,):
            return self
        X = validate_X(self, X, reset=not started)
        Y, y_1d = validate_Y(self, Y, X.shape[0], n_outputs=self.n_outputs_ if started else None)
        if not started:
            self._start(X.shape[1], Y.shape[1])
            self._y_1d = y_1d
        for i in range(X.shape[0]):
            self._step(X[i], Y[i])
        return self

    @property
    def labels_(self) -> np.ndarray:
        check_is_fitted(self, "n_samples_seen_")
        return self._labels[: self.n_samples_seen_].copy()

    @property
    def online_labels_(self) -> np.ndarray:
        check_is_fitted(self, "n_samples_seen_")
        return self._online[: self.n_samples_seen_].copy()

    @property
    def point_log_likelihood_(self) -> np.ndarray:
        check_is_fitted(self, "n_samples_seen_")
        return self._ll[: self.n_samples_seen_].copy()

    @property
    def change_points_(self) -> np.ndarray:
        lab = self.labels_
        return np.flatnonzero(lab[1:] != lab[:-1]) + 1

    @property
    def models_(self) -> list[VectorGP]:
        check_is_fitted(self, "n_samples_seen_")
        return [m.refresh() for m in self._models]

    @property
    def krls_models_(self) -> list[KRLS]:
        check_is_fitted(self, "n_samples_seen_")
        return [m.krls for m in self._models]

    @property
    def n_models_(self) -> int:
        check_is_fitted(self, "n_samples_seen_")
        return len(self._models)

    def score_models(self, X, Y) -> np.ndarray:
        """Per-sample marginal log-likelihood under every model, shape ``(n, n_models)``."""
        check_is_fitted(self, "n_samples_seen_")
        X, Y, _ = check_xy(X, Y, n_features=self.n_features_in_, n_outputs=self.n_outputs_)
        return np.column_stack([gp.log_likelihood(X, Y, kind="point") for gp in self.models_])

    def segment(self, X, Y) -> np.ndarray:
        """Most likely model of each ``(x, y)`` pair (argmax of :meth:`score_models`)."""
        return np.argmax(self.score_models(X, Y), axis=1)

    def predict(self, X, Y=None) -> np.ndarray:
        """Predictive mean of the current model ``models_[current_model_]`` at ``X``.

        Shape ``(n, n_outputs)``, or ``(n,)`` when fitted on a 1-D ``Y``. (``predict(X, Y)``,
        the segmentation of pairs, is deprecated: use :meth:`segment`.)
        """
        if Y is not None:
            warnings.warn(
                "VGPNBC.predict(X, Y) is deprecated and will be removed: predict(X) is the "
                "current model's mean; the most likely model of each (x, y) pair is "
                "segment(X, Y).", FutureWarning, stacklevel=2)
            return self.segment(X, Y)
        check_is_fitted(self, "n_samples_seen_")
        X = validate_X(self, X, reset=False)
        mean = self._models[self.current_model_].refresh().predict(X)
        return mean[:, 0] if getattr(self, "_y_1d", False) else mean

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    # ------------------------------------------------------------------ internals
    def _kern(self) -> Kernel:
        return RBF(length_scale=1.0) if self.kernel is None else self.kernel

    def _new_krls(self) -> KRLS:
        return KRLS(
            kernel=self._kern(),
            ald_threshold=self.ald_threshold,
            max_dictionary=self.max_dictionary,
            dictionary_policy=self.dictionary_policy,
        )

    def _new_gp(self) -> VectorGP:
        return VectorGP(
            kernel=self._kern(),
            B=self.B,
            noise=self.noise,
            noise_model=self.noise_model,
            mean=self.mean,
            B_prior=self.B_prior,
            B_prior_weight=self.B_prior_weight,
        )

    def _make_model(self, Xs: np.ndarray, Ys: np.ndarray, t: int) -> _Model:
        return _Model(self._new_krls().fit(Xs, Ys), self._new_gp(), t, self.dictionary_targets)

    def _start(self, n_features: int, n_outputs: int) -> None:
        self.n_features_in_ = n_features
        self.n_outputs_ = n_outputs
        self.n_samples_seen_ = 0
        self.current_model_ = 0
        self.events_ = []
        self._models: list[_Model] = []
        self._labels = np.zeros(64, dtype=np.int64)
        self._online = np.zeros(64, dtype=np.int64)
        self._ll = np.zeros(64)
        win = self.set_window if self.set_window is not None else 5 * self.set_size
        self._win = int(win)
        self._S: deque = deque(maxlen=self.set_size)
        self._history: deque = deque(maxlen=self._win + 1)
        self._recent: deque = deque(maxlen=self._win + 1)
        self._stat_history: list[float] = []
        self._last_switch = 0
        self._chi2_q = float(chi2.ppf(self.unlikely_quantile, n_outputs))

    def _grow(self) -> None:
        n = self._labels.shape[0]
        if self.n_samples_seen_ >= n:
            for name in ("_labels", "_online", "_ll"):
                old = getattr(self, name)
                new = np.zeros(2 * n, dtype=old.dtype)
                new[:n] = old
                setattr(self, name, new)

    def _tolerance(self, gp: VectorGP) -> float:
        if isinstance(self.likelihood_tolerance, str):
            # −½(D log 2π + log|Σ_n| + q), with log|Σ_n| = −2 log|V| (Vᵀ Σ_n V = I)
            return gp._logdetV - 0.5 * (self.n_outputs_ * _LOG_2PI + self._chi2_q)
        return float(self.likelihood_tolerance)

    def _point_ll(self, model: _Model, x: np.ndarray, y: np.ndarray, kvec, ktt) -> float:
        gp = model.refresh()
        if kvec is None or kvec.shape[0] != gp.X_train_.shape[0]:
            kvec = self._kern()(x[None, :], gp.X_train_)[0]
        return float(gp._point_loglik(kvec[None, :], np.array([ktt]), y[None, :])[0])

    def _step(self, x: np.ndarray, y: np.ndarray) -> None:
        t = self.n_samples_seen_
        self._grow()
        if not self._models:
            self._models.append(self._make_model(x[None, :], y[None, :], t))
            self._labels[t] = self._online[t] = 0
            self._ll[t] = np.nan
            self.n_samples_seen_ = t + 1
            self._history.append((t, None))
            self._recent.append((t, x, y))
            return
        c = self.current_model_
        model = self._models[c]
        kern = self._kern()
        kvec = kern(x[None, :], model.krls.dictionary_)[0]
        ktt = float(kern.diag(x[None, :])[0])
        if self.rollback != "none":
            self._history.append((t, model.krls._get_state()))
        self._recent.append((t, x, y))
        if self.order == "update_then_test":
            version = model.krls.dictionary_version_
            model.krls._update(x, y, kvec, ktt)
            model.dirty = True
            if model.krls.dictionary_version_ != version:
                kvec = None
            ll = self._point_ll(model, x, y, kvec, ktt)
            unlikely = ll < self._tolerance(model.gp)
        else:
            ll = self._point_ll(model, x, y, kvec, ktt)
            unlikely = ll < self._tolerance(model.gp)
            if self.absorb_unlikely or not unlikely:
                model.krls._update(x, y, kvec, ktt)
                model.dirty = True
        self._labels[t] = self._online[t] = c
        self._ll[t] = ll
        self.n_samples_seen_ = t + 1
        if unlikely and t - self._last_switch >= self.min_segment:
            self._S.append((t, x, y))
            while self._S and self._S[0][0] <= t - self._win:
                self._S.popleft()
            if len(self._S) == self.set_size:
                self._test(t)

    def _rescore(self, t, XS, YS, cand, thr, others, event):
        """Re-identification on the part of ``S`` after the located change point.

        ``S`` may hold stale unlikely samples from before the change (within
        ``set_window``); they would penalise the model that explains the new samples. The
        change point ``τ`` is located with ``M_S`` and the other models are scored on the
        samples of ``S`` at or after ``τ`` (all of ``S`` if fewer than ``l/2`` remain).
        """
        tau = self._locate(t, self._S[0][0], cand)
        keep = np.array([ts >= tau for (ts, _, _) in self._S])
        if keep.sum() >= max(2, self.set_size // 2) and not keep.all():
            XS, YS = XS[keep], YS[keep]
        n = XS.shape[0]
        L_S = self._set_ll_S(cand, XS, YS)
        stats = {i: self._stat((L_S - _set_matrix(self._models[i].refresh(), XS, YS)) / n)
                 for i in others}
        if self.reidentify_by == "statistic":
            h = min(others, key=lambda i: stats[i])
        else:
            h = min(others, key=lambda i: np.linalg.norm(
                _set_matrix(self._models[i].refresh(), XS, YS)))
        event["rescored"] = {int(i): float(v) for i, v in stats.items()}
        return ("reidentify", h) if stats[h] <= thr else ("new", None)

    def _set_ll_S(self, cand, XS, YS):
        if self.set_likelihood == "predictive":
            return _set_matrix(cand.refresh(), XS, YS)
        return cand.refresh().log_evidence(XS, YS, kind="matrix")

    def _locate(self, t: int, t0: int, target: _Model) -> int:
        """Sample index where the switch is placed (``locate_change``)."""
        if self.locate_change == "set_start":
            return t0
        snaps = [(ts, st) for (ts, st) in self._history if st is not None]
        rows = [(ts, x, y) for (ts, x, y) in self._recent if ts > self._last_switch]
        if snaps:
            rows = [r for r in rows if r[0] >= snaps[0][0]]
        if len(rows) < 2 or not snaps:
            return t0
        X = np.array([r[1] for r in rows])
        Y = np.array([r[2] for r in rows])
        old = copy.copy(self._models[self.current_model_].krls)
        old._set_state(snaps[0][1])
        gp_old = _Model(old, self._new_gp(), 0, self.dictionary_targets).refresh()
        gp_new = target.refresh()
        ll_old = gp_old.log_likelihood(X, Y, kind="point")
        ll_new = gp_new.log_likelihood(X, Y, kind="point")
        return int(rows[_split_point(ll_old, ll_new)][0])

    def _stat(self, KL: np.ndarray) -> float:
        tr = float(np.trace(KL))
        if self.statistic == "scalar":
            return tr
        fro = float(np.linalg.norm(KL))
        return fro * (np.sign(tr) if self.signed else 1.0)

    def _test(self, t: int) -> None:
        l = self.set_size
        XS = np.array([s[1] for s in self._S])
        YS = np.array([s[2] for s in self._S])
        t0 = self._S[0][0]
        cand = self._make_model(XS, YS, t)
        L_S = self._set_ll_S(cand, XS, YS)
        L = [_set_matrix(m.refresh(), XS, YS) for m in self._models]
        stats = np.array([self._stat((L_S - Li) / l) for Li in L])
        thr = self.eta if self.domain == "log" else float(np.log(self.eta))
        if self.threshold_offset == "running_mean" and self._stat_history:
            thr += float(np.mean(self._stat_history))
        c = self.current_model_
        if self.reidentify_by == "statistic":
            score = stats
        else:
            score = np.array([np.linalg.norm(Li) for Li in L])
        event = {"t": t, "start": t0, "current": c, "statistics": stats.tolist(),
                 "threshold": thr}
        if self.prefer_current:
            if stats[c] <= thr:
                decision, target = "none", c
            else:
                others = [i for i in range(len(L)) if i != c]
                h = min(others, key=lambda i: score[i]) if others else None
                if h is not None and stats[h] <= thr:
                    decision, target = "reidentify", h
                else:
                    decision, target = "new", None
                if decision == "new" and others and self.rescore_reidentification:
                    decision, target = self._rescore(t, XS, YS, cand, thr, others, event)
        else:
            h = int(np.argmin(score))
            if stats[h] > thr:
                decision, target = "new", None
            elif h != c:
                decision, target = "reidentify", h
            else:
                decision, target = "none", c
        if decision == "new" and self.max_models is not None and len(L) >= self.max_models:
            decision, target = "reidentify", int(np.argmin(score))
            if target == c:
                decision = "none"
        event["decision"] = decision
        if decision == "none":
            self._stat_history.append(float(stats[c]))
            if self.on_no_change == "clear":
                self._S.clear()
            event["to"] = c
            self.events_.append(event)
            return
        # ---- switch: locate the change, roll back M_c, create or update the target
        if decision == "new":
            new_model = cand if self.seed_new_model == "set" else None
        tau = self._locate(t, t0, cand if decision == "new" else self._models[target])
        if self.rollback != "none":
            start = tau if self.rollback == "change_point" else max(t - l + 1, tau)
            for (ts, state) in self._history:
                if ts >= start and state is not None:
                    self._models[c].krls._set_state(state)
                    self._models[c].dirty = True
                    break
        if self.seed_new_model == "set":
            rows = [(x, y) for (ts, x, y) in self._S if ts >= tau]
        else:
            rows = [(x, y) for (ts, x, y) in self._recent if ts >= tau]
        if rows:
            Xn = np.array([r[0] for r in rows])
            Yn = np.array([r[1] for r in rows])
        if decision == "new":
            new = new_model if new_model is not None else self._make_model(Xn, Yn, t)
            self._models.append(new)
            target = len(self._models) - 1
        elif self.update_reidentified and rows:
            m = self._models[target]
            m.krls.partial_fit(Xn, Yn)
            m.dirty = True
        event["change_point"] = tau
        self._labels[tau : t + 1] = target
        self.current_model_ = target
        self._last_switch = t
        self._S.clear()
        self._history.clear()
        self._stat_history = []
        event["to"] = target
        self.events_.append(event)


def _split_point(ll_old: np.ndarray, ll_new: np.ndarray) -> int:
    """``argmax_τ Σ_{i<τ} ℓ_old(i) + Σ_{i≥τ} ℓ_new(i)`` over ``τ = 0 … n − 1``."""
    before = np.concatenate([[0.0], np.cumsum(ll_old)[:-1]])
    after = np.cumsum(ll_new[::-1])[::-1]
    return int(np.argmax(before + after))


def _set_matrix(gp: VectorGP, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Eq. 3 ``D × D`` log-likelihood matrix of the set ``(X, Y)`` (joint over its points)."""
    mu, C = gp._joint_rotated(X, include_noise=True)
    return gp._set_loglik(mu, C, Y, "matrix")


def _check_int(value, name: str, low: int) -> None:
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}.")
