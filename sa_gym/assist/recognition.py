"""Online task recognition over candidate semantic components (Gao, Kohlhaas & Zöllner,
ICINCO 2016, Sec. 3.4, eqs. (2)-(4) and footnote 1).

At a way point the operator's joystick command ``u`` is combined with the target point ``s_j``
of EVERY candidate semantic component ``j = 1..M`` into the task features
``q_j = (s_j, theta_j, u)`` (:func:`sa_gym.features.task_feature`); each ``q_j`` is classified
into the learned motion clusters, and the recogniser "returns both the cluster label and the
associated semantic component with the highest score" (footnote 1).

The score (``score=``; the paper names eq. (4) "the final score" of the SOGP and says nothing
about the SVM, so this is a documented parameter):

* ``"proba"`` (default, for every classifier) — ``score_j = max_c p_c(q_j)``, the largest
  class probability (the SOGP's ``p_c ~ Phi(mu_c / s)``; LIBSVM's probability output for the
  SVM baseline); the cluster is its argmax.
* ``"mean"`` — eq. (4) literally: ``score_j = max_c mu_c(q_j)``, the largest one-vs-all
  posterior mean; needs ``predict_latent`` (``SOGPClassifier``). Caveat: far from the data
  every ``mu_c`` returns to the prior mean 0, which beats the ``mu_c`` of a candidate lying
  near a cluster boundary (where the one-vs-all means are around or below 0), so
  out-of-distribution candidates win. On a development split of the office demonstrations
  (every 4th trajectory held out) the SOGP picked the ground-truth component at 38% of the way
  points with ``"mean"`` against 76% with ``"proba"``; ``"proba"`` is invariant to this since
  far from the data ``p`` is uniform (max ``1/K``).
* ``"decision"`` — ``score_j = max_c f_c(q_j)`` of ``decision_function`` (one column per class).

The chosen component is ``argmax_j score_j`` (ties: the first candidate). Whatever the score,
``probabilities`` are the classifier's ``predict_proba`` rows and ``normalized_entropy`` is
``H(p) / log K`` of the chosen component's row (Grimmett et al. 2013; K clusters): the
introspection measure of the paper's Table 3.

Which candidates count: all M candidates given, optionally only those whose target point is
within ``max_candidate_distance`` of the robot (if none is, all count).

Life-long learning (:meth:`TaskRecognizer.partial_fit`): new demonstrations are assigned to
the existing clusters (most responsible DP-GMM component) and streamed into the classifier
(``partial_fit`` of the SOGP; a classifier without ``partial_fit`` is refitted on all stored
data). What happens to points that fit no existing cluster is ``new_clusters=``:

* ``"assign"`` (default) — nothing special: every point joins its most responsible cluster;
  the cluster set never grows.
* ``"buffer"`` — points whose log density under the fitted mixture is below the
  ``novelty_quantile`` quantile of the training points' log densities are NOT learnt but kept
  in ``pending_features_``; :meth:`TaskRecognizer.refit` re-clusters everything (new clusters
  appear if the DP-GMM evidence supports them) and refits the classifier.
* ``"refit"`` — as ``"buffer"``, and :meth:`refit` runs automatically once
  ``min_new_cluster_size`` novel points are pending.

A refit renumbers the clusters (labels are not stable across refits); ``n_refits_`` counts
them. The SOGP's label set is fixed at its first fit, which is why new clusters need a refit.

Novelty detection (knowing when it does not know; the paper's introspection, Sec. 4.4, and its
sigma^2(mc) "to discover unmodelled data"): :meth:`TaskRecognizer.novelty_scores` gives a
per-way-point score of the chosen component's feature, higher = less like the demonstrations
(:data:`NOVELTY_SCORES`):

* ``"entropy"`` -- ``H(p) / log K`` of the classifier's probabilities (Table 3's measure);
* ``"probit_entropy"`` -- the same of ``p_c ~ Phi(mu_c / sqrt(1 + sigma^2))``, the probit
  likelihood integrated over the latent posterior N(mu_c, sigma^2) (Rasmussen & Williams 2006,
  eq. 3.80), without the label noise that makes the classifier's ``Phi(mu / sqrt(sigma^2 +
  sigma_n^2))`` sharp when the evidence drives sigma_n^2 to its floor (needs ``predict_latent``);
* ``"variance"`` -- the SOGP's latent predictive variance of the winning cluster over its prior
  variance, ``sigma^2(mc) / k(q, q)`` in [0, 1] (needs ``predict_latent``);
* ``"margin"`` -- ``1 - (p_(1) - p_(2))``, one minus the gap between the two largest
  probabilities;
* ``"density"`` -- minus the log density of the fitted DP-GMM mixture (needs a clusterer with
  ``means_``, ``covariances_``, ``weights_``).

:meth:`TaskRecognizer.fit_novelty` chooses the alarm threshold on tuning features of KNOWN
task types (way points the recogniser was not fitted on): the ``1 - false_alarm`` quantile of
their scores (``method="higher"``), so at most ``false_alarm`` of the tuning way points raise
the alarm (:meth:`TaskRecognizer.is_novel`: score above the threshold). ``fit`` forgets the
threshold; ``partial_fit`` / ``refit`` keep it, so choose it again after the model has learnt.
"""

from __future__ import annotations

import inspect
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, clone
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted

from sa_gym.features import TASK_FEATURE_NAMES, task_feature
from sa_gym.learning.metrics import normalized_entropy

__all__ = ["NOVELTY_SCORES", "BatchRecognition", "Recognition", "TaskRecognizer"]

_N_FEATURES = len(TASK_FEATURE_NAMES)
_SCORES = ("proba", "mean", "decision")
_NEW_CLUSTERS = ("assign", "buffer", "refit")
#: the per-way-point novelty scores of :meth:`TaskRecognizer.novelty_scores` (module docstring)
NOVELTY_SCORES = ("entropy", "probit_entropy", "variance", "margin", "density")
_NOT_FITTED = ("This TaskRecognizer is not fitted yet; call fit(features) with (n, 6) task "
               "features of demonstrations before recognize / partial_fit.")


@dataclass(frozen=True)
class Recognition:
    """What :meth:`TaskRecognizer.recognize` returns for one way point.

    Attributes:
        component_index: index of the most probable candidate component (into the M
            candidates given).
        cluster: its motion cluster (a label of ``TaskRecognizer.classes_``).
        score: the winning score (see the module docstring, ``score=``).
        probabilities: ``(M, K)`` cluster probabilities of every candidate.
        normalized_entropy: ``H(p) / log K`` of the chosen component's probabilities.
        features: ``(M, 6)`` task features of the candidates.
        scores: ``(M,)`` score of every candidate (``-inf`` for excluded candidates).
    """

    component_index: int
    cluster: object
    score: float
    probabilities: np.ndarray
    normalized_entropy: float
    features: np.ndarray
    scores: np.ndarray

    @property
    def cluster_probabilities(self) -> np.ndarray:
        """``(K,)`` cluster probabilities of the chosen component."""
        return self.probabilities[self.component_index]


@dataclass(frozen=True)
class BatchRecognition:
    """What :meth:`TaskRecognizer.recognize_batch` returns for N way points (arrays with a
    leading N axis; fields as in :class:`Recognition`). ``batch[i]`` is way point i's
    :class:`Recognition`."""

    component_index: np.ndarray  # (N,)
    cluster: np.ndarray  # (N,)
    score: np.ndarray  # (N,)
    probabilities: np.ndarray  # (N, M, K)
    normalized_entropy: np.ndarray  # (N,)
    features: np.ndarray  # (N, M, 6)
    scores: np.ndarray  # (N, M)

    def __len__(self) -> int:
        return int(self.component_index.shape[0])

    @property
    def cluster_probabilities(self) -> np.ndarray:
        """``(N, K)`` probabilities of the chosen component at each way point."""
        return self.probabilities[np.arange(len(self)), self.component_index]

    @property
    def chosen_features(self) -> np.ndarray:
        """``(N, 6)`` task feature of the chosen component (the MICAD query, Sec. 4.1)."""
        return self.features[np.arange(len(self)), self.component_index]

    def __getitem__(self, i: int) -> Recognition:
        return Recognition(
            component_index=int(self.component_index[i]),
            cluster=self.cluster[i],
            score=float(self.score[i]),
            probabilities=self.probabilities[i],
            normalized_entropy=float(self.normalized_entropy[i]),
            features=self.features[i],
            scores=self.scores[i],
        )


class TaskRecognizer(BaseEstimator):
    """Which motion cluster and which semantic component the operator is working on.

    ``fit`` clusters unlabelled demonstration features with the DP-GMM
    (:class:`~sa_gym.learning.MotionClusterer`, Gao et al. 2016 Sec. 3.3) unless cluster
    labels are given, then fits the classifier on (features, cluster labels) (Sec. 3.4).
    ``recognize`` classifies the features of every candidate component at one way point;
    ``recognize_batch`` does whole trajectories in one ``predict_proba`` call. Score, candidate
    rule and the life-long ``partial_fit`` are described in the module docstring.

    Parameters
    ----------
    clusterer : estimator or None, default=None
        Unfitted clusterer with ``fit``/``predict`` (cloned); None means
        ``MotionClusterer(random_state=random_state)``. Its ``means_``, ``covariances_``,
        ``weights_`` (if present) give the mixture density used by ``new_clusters="buffer"``.
    classifier : {"sogp", "svm"} or estimator, default="sogp"
        ``"sogp"``: ``SOGPClassifier(shuffle=True, random_state=random_state)`` (capacity
        500, hyperparameters by full-GP evidence maximisation; its adaptive exact Q refresh
        keeps the recursive updates stable on trajectory data); ``"svm"``:
        ``SVMBaseline(random_state=random_state)`` (grid search with CV on the training data);
        or any unfitted classifier with ``fit`` and ``predict_proba`` (cloned).
    score : {"proba", "mean", "decision"}, default="proba"
        How a candidate's score is formed (module docstring).
    feature_eps : float, default=1e-6
        Zero-input threshold of the angle theta (:func:`sa_gym.features.input_angle`).
    max_candidate_distance : float or None, default=None
        Only candidates whose target point is within this distance (m) of the robot count;
        None: all candidates.
    new_clusters : {"assign", "buffer", "refit"}, default="assign"
        What ``partial_fit`` does with points that fit no existing cluster (module docstring).
    novelty_quantile : float, default=0.01
        Quantile of the training points' mixture log densities below which a new point is
        novel (``new_clusters`` "buffer"/"refit").
    min_new_cluster_size : int, default=200
        Pending novel points that trigger the automatic refit (``new_clusters="refit"``;
        200 way points = 20 s of demonstration at 10 Hz).
    random_state : int, RandomState or None, default=None
        Seeds the default clusterer and classifier.

    Attributes
    ----------
    classifier_ : the fitted classifier.
    clusterer_ : the fitted clusterer, or None when ``fit`` got cluster labels.
    classes_ : ndarray, the cluster labels known to the classifier.
    n_clusters_ : int
    X_ : (n, 6) features learnt so far; y_ : (n,) their cluster labels (the clusters' points,
        e.g. for ICAD).
    score_ : str, the resolved score rule.
    novelty_threshold_ : float or None, log-density threshold of novel points (None without a
        mixture density).
    pending_features_ : (p, 6) novel points waiting for a refit.
    n_refits_ : int
    novelty_score_ : str, the score of the novelty alarm (after :meth:`fit_novelty`).
    novelty_alarm_threshold_ : float, the alarm threshold of that score (after
        :meth:`fit_novelty`).
    novelty_false_alarm_ : float, the false-alarm rate asked of :meth:`fit_novelty`;
        novelty_tuning_false_alarm_ : float, the rate reached on its tuning features.
    n_features_in_ : int (6)
    """

    def __init__(self, clusterer=None, classifier="sogp", score="proba", feature_eps=1e-6,
                 max_candidate_distance=None, new_clusters="assign", novelty_quantile=0.01,
                 min_new_cluster_size=200, random_state=None):
        self.clusterer = clusterer
        self.classifier = classifier
        self.score = score
        self.feature_eps = feature_eps
        self.max_candidate_distance = max_candidate_distance
        self.new_clusters = new_clusters
        self.novelty_quantile = novelty_quantile
        self.min_new_cluster_size = min_new_cluster_size
        self.random_state = random_state

    # ------------------------------------------------------------------ construction
    def _make_classifier(self, seed):
        clf = self.classifier
        if isinstance(clf, str):
            if clf == "sogp":
                from sa_gym.learning.sogp import SOGPClassifier

                return SOGPClassifier(shuffle=True, random_state=seed)
            if clf == "svm":
                from sa_gym.learning.svm import SVMBaseline

                return SVMBaseline(random_state=seed)
            raise ValueError(f"classifier={clf!r} is not supported; use 'sogp', 'svm' or an "
                             "estimator with fit and predict_proba.")
        if not (hasattr(clf, "fit") and hasattr(clf, "predict_proba")):
            raise TypeError(f"classifier must be 'sogp', 'svm' or an estimator with fit and "
                            f"predict_proba, got {type(clf).__name__}.")
        return clone(clf)

    def _make_clusterer(self, seed):
        if self.clusterer is None:
            from sa_gym.learning.dpgmm import MotionClusterer

            return MotionClusterer(random_state=seed)
        if not (hasattr(self.clusterer, "fit") and hasattr(self.clusterer, "predict")):
            raise TypeError(f"clusterer must be None or an estimator with fit and predict, got "
                            f"{type(self.clusterer).__name__}.")
        return clone(self.clusterer)

    def _check_params(self):
        if self.score not in _SCORES:
            raise ValueError(f"score={self.score!r} is not supported; use one of {_SCORES}.")
        if self.new_clusters not in _NEW_CLUSTERS:
            raise ValueError(f"new_clusters={self.new_clusters!r} is not supported; use one of "
                             f"{_NEW_CLUSTERS}.")
        d = self.max_candidate_distance
        if d is not None and (not isinstance(d, numbers.Real) or not d > 0):
            raise ValueError(f"max_candidate_distance={d!r} must be None or a positive distance "
                             "in metres.")
        q = self.novelty_quantile
        if not isinstance(q, numbers.Real) or not 0.0 <= q < 1.0:
            raise ValueError(f"novelty_quantile={q!r} must be a float in [0, 1).")
        m = self.min_new_cluster_size
        if isinstance(m, bool) or not isinstance(m, numbers.Integral) or m < 1:
            raise ValueError(f"min_new_cluster_size={m!r} must be a positive integer.")

    @staticmethod
    def _check_features(X, name="X") -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != _N_FEATURES:
            raise ValueError(
                f"{name} must be (n_samples, {_N_FEATURES}) task features "
                f"{TASK_FEATURE_NAMES}, got shape {X.shape}; compute them with "
                "sa_gym.features.task_features(dataset).")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{name} contains NaN or inf; drop those way points first.")
        return X

    # ------------------------------------------------------------------ fitting
    @classmethod
    def from_demonstrations(cls, dataset, *, target: str = "ground_truth", **params) -> TaskRecognizer:
        """A recogniser fitted on recorded demonstrations (a :class:`~sa_gym.data.DemoDataset`
        of the indoor envs): the task features of every way point towards the ``target``
        component (``"ground_truth"``: the component the operator worked on, as in the paper's
        training), grouped by trajectory. ``params`` are constructor arguments (e.g.
        ``random_state``)."""
        from sa_gym.features import task_features

        feats = task_features(dataset, target)
        return cls(**params).fit(feats.X, groups=feats.episode)

    def fit(self, X, cluster_labels=None, groups=None):
        """Cluster ``X`` (unless ``cluster_labels`` are given) and fit the classifier.

        Args:
            X: ``(n, 6)`` task features of the demonstrations (the paper: computed from the
                ground-truth target components, otherwise unlabelled).
            cluster_labels: ``(n,)`` cluster labels to use instead of clustering (e.g. one
                clustering shared by several recognisers).
            groups: ``(n,)`` trajectory ids, passed to the classifier's ``fit`` if it accepts
                ``groups`` (the SVM's grouped CV).
        """
        self._check_params()
        for attr in [a for a in vars(self) if a.endswith("_") and not a.startswith("__")]:
            delattr(self, attr)
        X = self._check_features(X)
        if isinstance(self.random_state, numbers.Integral):
            self._seed_clu = self._seed_clf = int(self.random_state)
        else:
            rng = check_random_state(self.random_state)
            self._seed_clu, self._seed_clf = (int(v) for v in rng.randint(0, 2**31 - 1, size=2))
        if cluster_labels is None:
            self.clusterer_ = self._make_clusterer(self._seed_clu).fit(X)
            y = self._cluster_labels(X)
        else:
            self.clusterer_ = None
            y = np.asarray(cluster_labels)
            if y.shape != (X.shape[0],):
                raise ValueError(f"cluster_labels must have one label per row of X, shape "
                                 f"({X.shape[0]},), got {y.shape}.")
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (X.shape[0],):
                raise ValueError(f"groups must have one trajectory id per row of X, shape "
                                 f"({X.shape[0]},), got {groups.shape}.")
        if np.unique(y).size < 2:
            raise ValueError(f"the clustering found {np.unique(y).size} cluster(s); a recogniser "
                             "needs at least 2 (give more varied demonstrations or "
                             "cluster_labels).")
        self._fit_classifier(X, y, groups)
        self.X_, self.y_ = X, y
        self.pending_features_ = np.zeros((0, _N_FEATURES))
        self.n_refits_ = 0
        self.novelty_threshold_ = None
        if self.clusterer_ is not None:
            logd = self._log_density(X)
            if logd is not None:
                self.novelty_threshold_ = float(np.quantile(logd, self.novelty_quantile))
        return self

    def _cluster_labels(self, X):
        labels = getattr(self.clusterer_, "labels_", None)
        return np.asarray(self.clusterer_.predict(X) if labels is None else labels)

    def _fit_classifier(self, X, y, groups=None):
        clf = self._make_classifier(self._seed_clf)
        kwargs = {}
        if groups is not None and "groups" in inspect.signature(clf.fit).parameters:
            kwargs["groups"] = groups
        self.classifier_ = clf.fit(X, y, **kwargs)
        self.classes_ = np.asarray(self.classifier_.classes_)
        self.n_clusters_ = int(self.classes_.shape[0])
        self.n_features_in_ = _N_FEATURES
        score = self.score
        if score == "mean" and not hasattr(self.classifier_, "predict_latent"):
            raise ValueError(f"score='mean' needs a classifier with predict_latent (the SOGP); "
                             f"{type(self.classifier_).__name__} has none: use score='proba'.")
        if score == "decision" and not hasattr(self.classifier_, "decision_function"):
            raise ValueError(f"score='decision' needs a classifier with decision_function; "
                             f"{type(self.classifier_).__name__} has none: use score='proba'.")
        self.score_ = score

    def _log_density(self, X):
        """Log density of the fitted mixture sum_k w_k N(x | m_k, S_k), or None."""
        c = self.clusterer_
        if c is None or not all(hasattr(c, a) for a in ("means_", "covariances_", "weights_")):
            return None
        lp = np.empty((X.shape[0], len(c.weights_)))
        for k, (w, m, S) in enumerate(zip(c.weights_, c.means_, c.covariances_)):
            L = np.linalg.cholesky(S)
            z = np.linalg.solve(L, (X - m).T)
            lp[:, k] = (np.log(w) - 0.5 * np.sum(z * z, axis=0) - np.log(np.diag(L)).sum()
                        - 0.5 * X.shape[1] * np.log(2 * np.pi))
        return logsumexp(lp, axis=1)

    def partial_fit(self, X, groups=None):
        """Learn from new demonstration features (the life-long loop, module docstring).

        Points are assigned to the existing clusters (``clusterer_.predict``, or the
        classifier's ``predict`` when ``fit`` got labels) and streamed into the classifier
        (``partial_fit``; refit on all stored data if it has none). With ``new_clusters``
        "buffer"/"refit", novel points (mixture log density below ``novelty_threshold_``)
        wait in ``pending_features_`` instead. Returns self.
        """
        check_is_fitted(self, "classifier_", msg=_NOT_FITTED)
        X = self._check_features(X)
        if X.shape[0] == 0:
            return self
        if self.clusterer_ is not None:
            labels = np.asarray(self.clusterer_.predict(X))
        else:
            labels = np.asarray(self.classifier_.predict(X))
        novel = np.zeros(X.shape[0], dtype=bool)
        if self.new_clusters != "assign" and self.novelty_threshold_ is not None:
            novel = self._log_density(X) < self.novelty_threshold_
        Xa, ya = X[~novel], labels[~novel]
        known = np.isin(ya, self.classes_)  # a clusterer label the classifier never saw
        if not np.all(known):
            novel[np.flatnonzero(~novel)[~known]] = True
            Xa, ya = Xa[known], ya[known]
        if Xa.shape[0]:
            if hasattr(self.classifier_, "partial_fit"):
                self.classifier_.partial_fit(Xa, ya, classes=self.classes_)
                self.X_ = np.concatenate([self.X_, Xa])
                self.y_ = np.concatenate([self.y_, ya])
            else:
                self.X_ = np.concatenate([self.X_, Xa])
                self.y_ = np.concatenate([self.y_, ya])
                self._fit_classifier(self.X_, self.y_)
        if np.any(novel):
            self.pending_features_ = np.concatenate([self.pending_features_, X[novel]])
        if self.new_clusters == "refit" and len(self.pending_features_) >= self.min_new_cluster_size:
            self.refit()
        return self

    def refit(self):
        """Re-cluster all learnt and pending features and refit the classifier (clusters are
        renumbered). Without a clusterer (``fit`` got labels) pending points are assigned by
        the classifier instead. Returns self."""
        check_is_fitted(self, "classifier_", msg=_NOT_FITTED)
        X = np.concatenate([self.X_, self.pending_features_])
        if self.clusterer_ is not None:
            self.clusterer_ = self._make_clusterer(self._seed_clu).fit(X)
            y = self._cluster_labels(X)
        else:
            y = np.concatenate([self.y_, np.asarray(self.classifier_.predict(
                self.pending_features_)) if len(self.pending_features_) else self.y_[:0]])
        self._fit_classifier(X, y)
        self.X_, self.y_ = X, y
        self.pending_features_ = np.zeros((0, _N_FEATURES))
        logd = self._log_density(X)
        if logd is not None:
            self.novelty_threshold_ = float(np.quantile(logd, self.novelty_quantile))
        self.n_refits_ += 1
        return self

    # ------------------------------------------------------------------ novelty
    def novelty_scores(self, features, score: str | None = None) -> np.ndarray:
        """Per-way-point novelty of ``(N, 6)`` task features (e.g. the chosen component's,
        :attr:`BatchRecognition.chosen_features`): higher = less like the demonstrations.

        Args:
            features: ``(N, 6)`` task features.
            score: one of :data:`NOVELTY_SCORES` (module docstring); None: the score of
                :meth:`fit_novelty` (``"entropy"`` before it).

        Returns:
            ``(N,)`` float scores.
        """
        check_is_fitted(self, "classifier_", msg=_NOT_FITTED)
        if score is None:
            score = getattr(self, "novelty_score_", "entropy")
        if score not in NOVELTY_SCORES:
            raise ValueError(f"score={score!r} is not a novelty score; use one of {NOVELTY_SCORES}.")
        X = self._check_features(features, "features")
        if X.shape[0] == 0:
            return np.zeros(0)
        clf = self.classifier_
        if score == "density":
            logd = self._log_density(X)
            if logd is None:
                raise ValueError("score='density' needs the recogniser's own DP-GMM clusterer (means_, "
                                 "covariances_, weights_); this one was fitted with cluster_labels or a "
                                 "clusterer without them: use score='entropy'.")
            return -logd
        if score in ("entropy", "margin"):
            P = np.asarray(clf.predict_proba(X), dtype=np.float64)
            if score == "entropy":
                return normalized_entropy(P, normalize=True)
            top = np.sort(P, axis=1)[:, ::-1]
            second = top[:, 1] if top.shape[1] > 1 else np.zeros(top.shape[0])
            return 1.0 - (top[:, 0] - second)
        if not hasattr(clf, "predict_latent"):
            raise ValueError(f"score={score!r} needs a classifier with predict_latent (the SOGP); "
                             f"{type(clf).__name__} has none: use 'entropy', 'margin' or 'density'.")
        mu, var = clf.predict_latent(X)
        mu, var = np.asarray(mu, np.float64), np.asarray(var, np.float64)
        if score == "probit_entropy":
            from scipy.special import log_ndtr

            logp = log_ndtr(mu / np.sqrt(1.0 + var))
            logp -= logsumexp(logp, axis=1, keepdims=True)
            return normalized_entropy(np.exp(logp), normalize=True)
        win = np.argmax(mu, axis=1)
        s2 = var[np.arange(X.shape[0]), win]
        kernel = getattr(clf, "kernel_", None)
        prior = (float(np.ravel(kernel.diag(np.zeros((1, X.shape[1]))))[0]) if kernel is not None
                 else float(np.max(var)) or 1.0)
        return s2 / prior

    def fit_novelty(self, X, *, false_alarm: float = 0.05, score: str = "density"):
        """Choose the novelty alarm on tuning features ``X`` (``(n, 6)``, way points of KNOWN
        task types the recogniser was not fitted on): the threshold is the ``1 - false_alarm``
        quantile of their ``score`` (``method="higher"``), so at most ``false_alarm`` of them
        are above it. Sets ``novelty_score_``, ``novelty_alarm_threshold_``,
        ``novelty_false_alarm_`` and ``novelty_tuning_false_alarm_``. Returns self."""
        check_is_fitted(self, "classifier_", msg=_NOT_FITTED)
        if (isinstance(false_alarm, bool) or not isinstance(false_alarm, numbers.Real)
                or not 0.0 < false_alarm < 1.0):
            raise ValueError(f"false_alarm={false_alarm!r} must be a rate in (0, 1), e.g. 0.05.")
        X = self._check_features(X)
        if X.shape[0] < 2:
            raise ValueError(f"fit_novelty needs at least 2 tuning way points, got {X.shape[0]}; pass "
                             "task features of held-out demonstrations of the known task types.")
        s = self.novelty_scores(X, score=score)
        thr = float(np.quantile(s, 1.0 - float(false_alarm), method="higher"))
        self.novelty_score_ = score
        self.novelty_alarm_threshold_ = thr
        self.novelty_false_alarm_ = float(false_alarm)
        self.novelty_tuning_false_alarm_ = float(np.mean(s > thr))
        return self

    def is_novel(self, features) -> np.ndarray:
        """``(N,)`` bool: the novelty score of ``(N, 6)`` features is above the threshold of
        :meth:`fit_novelty`."""
        check_is_fitted(self, "novelty_alarm_threshold_",
                        msg="call fit_novelty(tuning features, false_alarm=...) before is_novel.")
        return self.novelty_scores(features, self.novelty_score_) > self.novelty_alarm_threshold_

    # ------------------------------------------------------------------ recognition
    def _scores_and_proba(self, F: np.ndarray):
        """Flat ``(n, 6)`` features -> per-row score (n,), cluster index (n,), proba (n, K)."""
        clf = self.classifier_
        P = np.asarray(clf.predict_proba(F))
        if not np.all(np.isfinite(P)):
            raise ValueError(
                f"{type(clf).__name__}.predict_proba returned NaN/inf: the fitted classifier is "
                "numerically broken (for the SOGP: diverged recursive updates; refit with a "
                "smaller refresh_tolerance or refresh_every, or a larger novelty_threshold).")
        if self.score_ == "mean":
            S, _ = clf.predict_latent(F)
        elif self.score_ == "decision":
            S = np.asarray(clf.decision_function(F))
            if S.ndim == 1:  # binary: one column for classes_[1]
                S = np.stack([-S, S], axis=1)
        else:
            S = P
        idx = np.argmax(S, axis=1)
        return S[np.arange(S.shape[0]), idx], idx, P

    def _candidate_mask(self, F: np.ndarray) -> np.ndarray | None:
        d = self.max_candidate_distance
        if d is None:
            return None
        ok = np.hypot(F[..., 0], F[..., 1]) <= d
        return ok | ~ok.any(axis=-1, keepdims=True)  # none within reach: all count

    def recognize_features(self, features) -> BatchRecognition:
        """Recognition from precomputed candidate features ``(N, M, 6)`` (or ``(N, 6)`` = one
        candidate per way point, e.g. the ground-truth target's): one ``predict_proba`` call
        over all N x M rows."""
        check_is_fitted(self, "classifier_", msg=_NOT_FITTED)
        F = np.asarray(features, dtype=np.float64)
        if F.ndim == 2:
            F = F[:, None, :]
        if F.ndim != 3 or F.shape[2] != _N_FEATURES or F.shape[1] < 1:
            raise ValueError(f"features must be (N, M, {_N_FEATURES}) or (N, {_N_FEATURES}) task "
                             f"features {TASK_FEATURE_NAMES}, got shape {np.shape(features)}.")
        if not np.all(np.isfinite(F)):
            raise ValueError("features contain NaN or inf.")
        N, M, _ = F.shape
        if N == 0:
            K = self.n_clusters_
            return BatchRecognition(np.zeros(0, int), self.classes_[:0], np.zeros(0),
                                    np.zeros((0, M, K)), np.zeros(0), F, np.zeros((0, M)))
        s, idx, P = self._scores_and_proba(F.reshape(N * M, _N_FEATURES))
        s, idx, P = s.reshape(N, M), idx.reshape(N, M), P.reshape(N, M, -1)
        mask = self._candidate_mask(F)
        if mask is not None:
            s = np.where(mask, s, -np.inf)
        comp = np.argmax(s, axis=1)
        rows = np.arange(N)
        chosen = P[rows, comp]
        return BatchRecognition(
            component_index=comp,
            cluster=self.classes_[idx[rows, comp]],
            score=s[rows, comp],
            probabilities=P,
            normalized_entropy=normalized_entropy(chosen, normalize=True),
            features=F,
            scores=s,
        )

    def recognize_batch(self, target_points, u) -> BatchRecognition:
        """Vectorised :meth:`recognize` over N way points: ``target_points (N, M, 2)`` (robot
        frame, e.g. ``task_features(..., "candidates")`` inputs) and commands ``u (N, 3)``."""
        check_is_fitted(self, "classifier_", msg=_NOT_FITTED)
        pts = np.asarray(target_points, dtype=np.float64)
        cmd = np.asarray(u, dtype=np.float64)
        if pts.ndim != 3 or pts.shape[2] != 2:
            raise ValueError(f"target_points must be (N, M, 2) candidate target points per way "
                             f"point, got shape {pts.shape}.")
        if cmd.shape != (pts.shape[0], 3):
            raise ValueError(f"u must be (N, 3) = ({pts.shape[0]}, 3) joystick commands "
                             f"(v_x, v_y, v_omega), got shape {cmd.shape}.")
        return self.recognize_features(task_feature(pts, cmd[:, None, :], eps=self.feature_eps))

    def recognize(self, target_points, u) -> Recognition:
        """Recognise one way point: ``target_points (M, 2)`` of the candidate components in
        the robot frame and the joystick command ``u (3,)``; returns the most probable
        (cluster, component), its score, all probabilities and the normalised entropy."""
        check_is_fitted(self, "classifier_", msg=_NOT_FITTED)
        pts = np.asarray(target_points, dtype=np.float64)
        cmd = np.asarray(u, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise ValueError(f"target_points must be (M, 2) candidate target points (x, y in the "
                             f"robot frame), got shape {pts.shape}.")
        if cmd.shape != (3,):
            raise ValueError(f"u must be a (3,) joystick command (v_x, v_y, v_omega), got shape "
                             f"{cmd.shape}.")
        return self.recognize_features(
            task_feature(pts, cmd, eps=self.feature_eps)[None])[0]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.non_deterministic = False
        return tags
