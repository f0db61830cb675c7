"""The autonomous command from the learnt motion clusters (Gao, Kohlhaas & Zöllner, ICINCO
2016, Sec. 4.3: "the robot is supposed to utilize the motion clusters to generate autonomous
motion commands, which assists the teleoperation by fusing them with the user inputs based
on the probability/confidence of the task recognition").

Every DP-GMM motion cluster ``c`` is a Gaussian ``N(q | mu_c, Sigma_c)`` over the task
feature ``q = (x_eta, y_eta, theta, v_x, v_y, v_omega)`` (Sec. 3.3). Gaussian mixture
regression (Calinon et al. 2007, Eqs. 2-4; :class:`~sa_gym.learning.GaussianMixtureRegressor`)
turns them into the command the demonstrators gave at a target point:

    E[u | s, c] = mu_c^u + Sigma_c^{us} inv(Sigma_c^{ss}) (s - mu_c^s)          (per cluster)
    u_auto(s)   = sum_c h_c E[u | s, c]                                        (mixture)

with ``s = (x_eta, y_eta)`` the recognised component's target point in the robot frame and
``u = (v_x, v_y, v_omega)``.

Which dimensions are conditioned on (``input_dims``, ``output_dims``): by default the input is
``s = (x_eta, y_eta)`` (dims 0, 1) and the output the command (dims 3, 4, 5). ``theta`` (dim 2)
is the angle between ``u_xy`` and ``s`` -- a function of the output and the input, not an
independent input: conditioning on the operator's theta would copy the operator's direction
into the autonomous command, and conditioning on a theta we do not know is impossible. Leaving
it out of both sets marginalises it (for a Gaussian: drop its rows and columns), which is exact.

The weights ``h_c`` (``weighting``, given the classifier's cluster probabilities ``p_c`` of
the recognised component):

* ``"proba"`` (default) -- ``h_c = p_c``: the mixture weighted by the classifier (the issue's
  "mixture weighted by the classifier's cluster probabilities"); a confident recognition is
  one cluster's regression, an uncertain one averages the candidate clusters' commands.
* ``"argmax"`` -- ``h = onehot(argmax_c p_c)``: the recognised cluster only.
* ``"proba_x_gmr"`` -- ``h_c ∝ p_c w_c N(s | mu_c^s, Sigma_c^{ss})``: the classifier's belief
  times how plausible the target point is under the cluster (GMR's own responsibility, Eq. 4);
  favours clusters whose demonstrations happened at such a target point.

Without probabilities (``cluster_proba=None``, ``cluster=None``) the plain GMR
responsibilities ``h_c(s)`` are used. The command is clipped to the joystick range: the
translation is scaled to ``|(v_x, v_y)| <= max_command`` (keeping its direction; the scripted
operators' convention) and ``v_omega`` clipped to ``[-max_command, max_command]``.

Gaussians: :meth:`ClusterCommandModel.from_recognizer` takes the recogniser's DP-GMM Gaussians
(``clusterer_.means_``/``covariances_``/``weights_``, original units; the classifier's labels
``classes_`` index them); a recogniser fitted with given cluster labels (no clusterer), or
``source="data"``, gets per-cluster Gaussians estimated from the learnt features ``X_, y_``
(which include the ``partial_fit`` data: the life-long loop refreshes the commands too).
:meth:`ClusterCommandModel.fit` does the same estimation from any ``(X, labels)``.

:func:`predict_trajectory` rolls the command forward on the planar holonomic kinematics of the
indoor robot (the env's own integration: the robot-frame command rotated by the current heading
every physics substep) to draw the intended trajectory.
"""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from sa_gym.features import TASK_FEATURE_NAMES
from sa_gym.learning.gmr import GaussianMixtureRegressor

__all__ = ["ClusterCommandModel", "IntendedTrajectory", "predict_trajectory"]

_N_FEATURES = len(TASK_FEATURE_NAMES)
_WEIGHTINGS = ("proba", "argmax", "proba_x_gmr")
_SOURCES = ("auto", "clusterer", "data")
_NOT_FITTED = ("This ClusterCommandModel is not fitted yet; call fit(X, labels) or build it with "
               "ClusterCommandModel.from_recognizer(recognizer).")


class ClusterCommandModel(BaseEstimator):
    """Autonomous command ``E[u | x_eta, y_eta, cluster]`` by GMR over per-cluster Gaussians
    (module docstring).

    Parameters
    ----------
    input_dims : tuple of int, default=(0, 1)
        Task-feature dimensions conditioned on (``(x_eta, y_eta)``).
    output_dims : tuple of int, default=(3, 4, 5)
        Dimensions predicted (the command ``(v_x, v_y, v_omega)``); the command is what the
        model returns, so exactly three (in that order) are expected by the wrappers.
    weighting : {"proba", "argmax", "proba_x_gmr"}, default="proba"
        How the classifier's cluster probabilities weight the clusters (module docstring).
    reg_covar : float, default=1e-6
        Ridge added to the diagonal of every covariance (estimated or taken from a mixture) so
        that a degenerate cluster (e.g. a command held constant) stays positive definite.
    max_command : float, default=1.0
        Joystick range the command is clipped to (per axis and translational norm).

    Attributes
    ----------
    classes_ : (K,) cluster labels, in the order of the ``cluster_proba`` columns (the
        recogniser's ``classes_``).
    weights_, means_, covariances_ : (K,), (K, 6), (K, 6, 6) the clusters' Gaussians.
    gmr_ : GaussianMixtureRegressor
    source_ : str, "clusterer" or "data".
    n_features_in_ : int (6)
    """

    def __init__(self, input_dims=(0, 1), output_dims=(3, 4, 5), weighting="proba",
                 reg_covar=1e-6, max_command=1.0):
        self.input_dims = input_dims
        self.output_dims = output_dims
        self.weighting = weighting
        self.reg_covar = reg_covar
        self.max_command = max_command

    # ------------------------------------------------------------------ construction
    def _check_params(self):
        if self.weighting not in _WEIGHTINGS:
            raise ValueError(f"weighting={self.weighting!r} is not supported; use one of {_WEIGHTINGS}.")
        r = self.reg_covar
        if not isinstance(r, numbers.Real) or not r >= 0:
            raise ValueError(f"reg_covar={r!r} must be a float >= 0.")
        m = self.max_command
        if not isinstance(m, numbers.Real) or not m > 0:
            raise ValueError(f"max_command={m!r} must be a positive float (joystick units).")
        if len(tuple(self.output_dims)) != 3:
            raise ValueError(f"output_dims={self.output_dims!r} must name the 3 command dimensions "
                             f"(v_x, v_y, v_omega) = (3, 4, 5) of {TASK_FEATURE_NAMES}.")

    def _set_gaussians(self, classes, weights, means, covariances, source):
        self._check_params()
        means = np.asarray(means, dtype=np.float64)
        if means.ndim != 2 or means.shape[1] != _N_FEATURES:
            raise ValueError(f"the cluster Gaussians must be over the {_N_FEATURES} task features "
                             f"{TASK_FEATURE_NAMES}; got means of shape {means.shape}. Fit the "
                             "recogniser on sa_gym.features.task_features(...).X.")
        K = means.shape[0]
        cov = np.array(covariances, dtype=np.float64)
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2)) + self.reg_covar * np.eye(_N_FEATURES)[None]
        self.classes_ = np.asarray(classes)
        if self.classes_.shape != (K,):
            raise ValueError(f"classes must have one label per Gaussian ({K}), got shape "
                             f"{self.classes_.shape}.")
        self.weights_ = np.asarray(weights, dtype=np.float64)
        self.means_ = means
        self.covariances_ = cov
        self.gmr_ = GaussianMixtureRegressor(self.weights_, means, cov, self.input_dims, self.output_dims).fit()
        self.source_ = source
        self.n_features_in_ = _N_FEATURES
        self._index = {c.item() if hasattr(c, "item") else c: i for i, c in enumerate(self.classes_)}
        return self

    def fit(self, X, y):
        """Estimate one Gaussian per cluster label from task features: ``X`` ``(n, 6)``,
        ``y`` ``(n,)`` cluster labels. Weights are the label frequencies; a cluster with a
        single point gets the pooled covariance. Returns self."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != _N_FEATURES:
            raise ValueError(f"X must be (n_samples, {_N_FEATURES}) task features {TASK_FEATURE_NAMES}, "
                             f"got shape {X.shape}.")
        if not np.all(np.isfinite(X)):
            raise ValueError("X contains NaN or inf; drop those way points first.")
        y = np.asarray(y)
        if y.shape != (X.shape[0],):
            raise ValueError(f"y must have one cluster label per row of X, shape ({X.shape[0]},), "
                             f"got {y.shape}.")
        classes = np.unique(y)
        if classes.size < 1:
            raise ValueError("fit needs at least one labelled task feature.")
        pooled = np.cov(X, rowvar=False) if X.shape[0] > 1 else np.eye(_N_FEATURES)
        w, m, S = [], [], []
        for c in classes:
            Xc = X[y == c]
            w.append(Xc.shape[0])
            m.append(Xc.mean(axis=0))
            S.append(np.cov(Xc, rowvar=False, bias=True) if Xc.shape[0] > 1 else pooled)
        return self._set_gaussians(classes, np.asarray(w, float), np.stack(m), np.stack(S), "data")

    @classmethod
    def from_mixture(cls, mixture, classes=None, **params):
        """Build from a fitted mixture with ``weights_``, ``means_``, ``covariances_`` (full),
        e.g. :class:`~sa_gym.learning.MotionClusterer`. ``classes`` (default ``0..K-1``) are
        the labels of the mixture components to keep, in ``cluster_proba`` column order."""
        for attr in ("weights_", "means_", "covariances_"):
            if not hasattr(mixture, attr):
                raise TypeError(f"from_mixture needs a fitted mixture with weights_, means_, covariances_; "
                                f"{type(mixture).__name__} has no {attr} (fit it first).")
        K = len(mixture.weights_)
        classes = np.arange(K) if classes is None else np.asarray(classes)
        if classes.dtype.kind not in "iu" or np.any(classes < 0) or np.any(classes >= K):
            raise ValueError(f"classes {classes.tolist()} must be integer labels of the mixture's "
                             f"components 0..{K - 1}.")
        comp = classes.astype(int)
        model = cls(**params)
        return model._set_gaussians(classes, np.asarray(mixture.weights_)[comp],
                                    np.asarray(mixture.means_)[comp],
                                    np.asarray(mixture.covariances_)[comp], "clusterer")

    @classmethod
    def from_recognizer(cls, recognizer, source="auto", **params):
        """The command model of a fitted :class:`~sa_gym.assist.TaskRecognizer`, with one
        Gaussian per class of its classifier (same order as its ``probabilities`` columns).

        ``source``: ``"clusterer"`` -- the DP-GMM's Gaussians (``clusterer_``); ``"data"`` --
        Gaussians estimated from the recogniser's learnt features ``X_``/``y_`` (includes
        ``partial_fit`` data); ``"auto"`` -- the clusterer's if it has Gaussians, else data.
        """
        if source not in _SOURCES:
            raise ValueError(f"source={source!r} is not supported; use one of {_SOURCES}.")
        check_is_fitted(recognizer, "classifier_",
                        msg="from_recognizer needs a fitted TaskRecognizer; call recognizer.fit(X) first.")
        width = getattr(recognizer, "n_features_in_", None)
        if width != _N_FEATURES:
            raise ValueError(f"the recogniser was fitted on {width} features; the command model needs the "
                             f"{_N_FEATURES} task features {TASK_FEATURE_NAMES}.")
        classes = np.asarray(recognizer.classes_)
        clu = getattr(recognizer, "clusterer_", None)
        has_gauss = clu is not None and all(hasattr(clu, a) for a in ("weights_", "means_", "covariances_"))
        if source == "clusterer" and not has_gauss:
            raise ValueError("source='clusterer' needs a recogniser whose clusterer_ has Gaussians "
                             "(weights_, means_, covariances_); it was fitted with cluster_labels or a "
                             "clusterer without them: use source='data'.")
        if has_gauss and source != "data":
            return cls.from_mixture(clu, classes=classes, **params)
        model = cls(**params).fit(recognizer.X_, recognizer.y_)
        if not np.array_equal(model.classes_, classes):
            # a class without stored points (cannot happen with TaskRecognizer): refuse clearly
            raise ValueError(f"the recogniser's data has clusters {model.classes_.tolist()} but its classifier "
                             f"knows {classes.tolist()}; refit the recogniser.")
        return model

    # ------------------------------------------------------------------ prediction
    @property
    def n_clusters(self) -> int:
        check_is_fitted(self, "gmr_", msg=_NOT_FITTED)
        return int(self.classes_.shape[0])

    def cluster_weights(self, target_points, cluster_proba=None, cluster=None) -> np.ndarray:
        """The weights ``h`` ``(n, K)`` used at ``target_points`` ``(n, 2)`` (module docstring)."""
        check_is_fitted(self, "gmr_", msg=_NOT_FITTED)
        S = self._check_points(target_points)[0]
        n, K = S.shape[0], self.n_clusters
        if cluster is not None and cluster_proba is not None:
            raise ValueError("give at most one of cluster and cluster_proba.")
        if cluster is not None:
            labels = np.broadcast_to(np.asarray(cluster, dtype=object), (n,))
            try:
                idx = np.array([self._index[c.item() if hasattr(c, "item") else c] for c in labels])
            except KeyError as exc:
                raise ValueError(f"cluster {exc.args[0]!r} is not one of the model's clusters "
                                 f"{self.classes_.tolist()}.") from None
            H = np.zeros((n, K))
            H[np.arange(n), idx] = 1.0
            return H
        if cluster_proba is None:
            return self.gmr_.responsibilities(S)
        P = np.asarray(cluster_proba, dtype=np.float64)
        if P.ndim == 1:
            P = np.broadcast_to(P, (n, P.shape[0]))
        if P.shape != (n, K):
            raise ValueError(f"cluster_proba must have shape ({n}, {K}) or ({K},) (one column per cluster "
                             f"of classes_), got {np.shape(cluster_proba)}; was the model built from "
                             "the same recogniser?")
        if not np.all(np.isfinite(P)) or np.any(P < 0):
            raise ValueError("cluster_proba must be finite and non-negative.")
        if self.weighting == "argmax":
            H = np.zeros((n, K))
            H[np.arange(n), np.argmax(P, axis=1)] = 1.0
            return H
        if self.weighting == "proba_x_gmr":
            lp = self.gmr_.log_marginal_components(S)
            with np.errstate(divide="ignore"):
                lp = lp + np.log(P)
            mx = np.max(lp, axis=1, keepdims=True)
            bad = ~np.isfinite(mx[:, 0])
            H = np.exp(lp - np.where(np.isfinite(mx), mx, 0.0))
            H[bad] = P[bad]  # every supported cluster has p = 0: fall back to the probabilities
        else:
            H = P.copy()
        s = H.sum(axis=1, keepdims=True)
        if np.any(s <= 0):
            raise ValueError("every row of cluster_proba must have a positive sum.")
        return H / s

    def predict(self, target_points, cluster_proba=None, cluster=None, return_cov=False):
        """Autonomous command(s) ``u_auto`` at target point(s) ``(2,)`` or ``(n, 2)``.

        Args:
            target_points: the recognised component's target point ``s`` in the robot frame.
            cluster_proba: ``(K,)`` or ``(n, K)`` cluster probabilities (columns as
                ``classes_``), e.g. ``Recognition.cluster_probabilities``.
            cluster: a cluster label (or ``(n,)`` labels) instead of probabilities.
            return_cov: also return the GMR covariance ``(n, 3, 3)`` (before clipping).

        Returns:
            ``(3,)`` or ``(n, 3)`` commands ``(v_x, v_y, v_omega)`` clipped to the joystick
            range (and the covariance if ``return_cov``).
        """
        S, single = self._check_points(target_points)
        H = self.cluster_weights(S, cluster_proba=cluster_proba, cluster=cluster)
        if return_cov:
            mean, cov = self.gmr_.predict(S, return_cov=True, cluster_proba=H)
        else:  # Eq. 2-3 directly (the per-step hot path of the assistance wrapper)
            g = self.gmr_
            mu = np.einsum("kyx,nx->nky", g.gain_, S) + g.offset_[None]
            mean, cov = np.einsum("nk,nky->ny", H, mu), None
        u = self._clip(mean)
        if single:
            u = u[0]
            cov = None if cov is None else cov[0]
        return (u, cov) if return_cov else u

    def _clip(self, u: np.ndarray) -> np.ndarray:
        m = float(self.max_command)
        u = np.array(u, dtype=np.float64)
        lin = np.hypot(u[:, 0], u[:, 1])
        scale = np.where(lin > m, m / np.maximum(lin, 1e-12), 1.0)
        u[:, :2] *= scale[:, None]  # keeps the direction of the translation
        u[:, 2] = np.clip(u[:, 2], -m, m)
        return u

    @staticmethod
    def _check_points(target_points) -> tuple[np.ndarray, bool]:
        S = np.asarray(target_points, dtype=np.float64)
        single = S.ndim == 1
        if single:
            S = S[None]
        if S.ndim != 2 or S.shape[1] != 2:
            raise ValueError(f"target_points must be (2,) or (n, 2) target points (x_eta, y_eta) in the "
                             f"robot frame, got shape {np.shape(target_points)}.")
        if not np.all(np.isfinite(S)):
            raise ValueError("target_points contain NaN or inf.")
        return S, single


class IntendedTrajectory(NamedTuple):
    """What :func:`predict_trajectory` returns (everything in the robot frame at the start).

    Attributes:
        poses: ``(horizon + 1, 3)`` ``(x, y, yaw)``, starting at ``(0, 0, 0)``.
        commands: ``(horizon, 3)`` autonomous joystick commands applied.
        target_points: ``(horizon + 1, 2)`` the target point seen from each pose (robot frame
            of that pose), the input of each command.
    """

    poses: np.ndarray
    commands: np.ndarray
    target_points: np.ndarray


def predict_trajectory(model: ClusterCommandModel, target_point, cluster_proba=None, cluster=None, *,
                       horizon: int = 30, dt: float = 0.1, max_linear_speed: float = 0.5,
                       max_angular_speed: float = 1.0, n_substeps: int = 5) -> IntendedTrajectory:
    """Roll the autonomous command forward: the intended trajectory for plots.

    The target point is held fixed in the start frame (a doorway centre or a docking point
    is fixed; the nearest surface point of an object or wall moves a little as the robot
    moves, which this ignores) and the cluster weights are held at the given ones (the
    recognition at the start). Each control step: ``u = model.predict(s_t, ...)`` with ``s_t``
    the target point in the current robot frame, then ``n_substeps`` Euler substeps of the
    holonomic kinematics ``p' = R(yaw) (v_x, v_y) v_max``, ``yaw' = v_omega w_max`` (the indoor
    env rotates the robot-frame command by the current heading every physics substep).

    Args:
        model: a fitted :class:`ClusterCommandModel`.
        target_point: ``(2,)`` target point in the robot frame at the start.
        cluster_proba, cluster: the cluster weights (see :meth:`ClusterCommandModel.predict`).
        horizon: control steps to roll out.
        dt: control period (s); ``max_linear_speed`` (m/s) and ``max_angular_speed``
            (rad/s) scale the joystick (the indoor env's defaults).
    """
    if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral) or horizon < 1:
        raise ValueError(f"horizon={horizon!r} must be a positive integer (control steps).")
    if isinstance(n_substeps, bool) or not isinstance(n_substeps, numbers.Integral) or n_substeps < 1:
        raise ValueError(f"n_substeps={n_substeps!r} must be a positive integer.")
    for name, v in (("dt", dt), ("max_linear_speed", max_linear_speed), ("max_angular_speed", max_angular_speed)):
        if not isinstance(v, numbers.Real) or not v > 0:
            raise ValueError(f"{name}={v!r} must be a positive number.")
    target = np.asarray(target_point, dtype=np.float64)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target_point must be a finite (2,) point in the robot frame, got {np.shape(target_point)}.")
    poses = np.zeros((horizon + 1, 3))
    cmds = np.zeros((horizon, 3))
    pts = np.zeros((horizon + 1, 2))
    x = y = yaw = 0.0
    h = dt / n_substeps
    for t in range(horizon + 1):
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = target[0] - x, target[1] - y
        pts[t] = (c * dx + s * dy, -s * dx + c * dy)
        if t == horizon:
            break
        u = model.predict(pts[t], cluster_proba=cluster_proba, cluster=cluster)
        cmds[t] = u
        vx, vy, w = u[0] * max_linear_speed, u[1] * max_linear_speed, u[2] * max_angular_speed
        for _ in range(n_substeps):
            c, s = math.cos(yaw), math.sin(yaw)
            x += h * (c * vx - s * vy)
            y += h * (s * vx + c * vy)
            yaw += h * w
        poses[t + 1] = (x, y, (yaw + math.pi) % (2 * math.pi) - math.pi)
    return IntendedTrajectory(poses, cmds, pts)
