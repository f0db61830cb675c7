"""Evaluation metrics of Gao, Kohlhaas & Zöllner (ICINCO 2016), Sec. 4, and helpers.

- CR / ACR: correspondence rate of a test trajectory (fraction of its way points whose most
  probable semantic component is the ground-truth target) and its average over trajectories.
- ICAD / MICAD: intra-cluster average dissimilarity, the mean L2 distance of the most probable
  query feature to all points of its assigned cluster, and its mean over all way points.
- Normalised entropy H(p) / log M of a distribution over M clusters (Grimmett et al. 2013).
- Clustering agreement with ground truth (ARI, NMI) and a paired t-test.

Plain numpy / scipy / scikit-learn.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial.distance import cdist
from scipy.special import entr
from scipy.stats import ttest_rel
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

__all__ = [
    "correspondence_rate",
    "average_correspondence_rate",
    "icad",
    "micad",
    "normalized_entropy",
    "cluster_agreement",
    "paired_t_test",
    "TTestResult",
]


def _as_1d(a, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}.")
    return a


def correspondence_rate(pred_components, true_component) -> float:
    """CR of one trajectory: fraction of way points whose predicted component is the truth.

    ``pred_components``: (n_waypoints,) most probable semantic component per way point;
    ``true_component``: the trajectory's ground-truth target (a scalar) or one per way point.
    """
    pred = _as_1d(pred_components, "pred_components")
    if pred.size == 0:
        raise ValueError("pred_components is empty: a trajectory needs at least one way point.")
    truth = np.asarray(true_component)
    if truth.ndim > 0:
        truth = _as_1d(truth, "true_component")
        if truth.shape != pred.shape:
            raise ValueError(
                f"true_component has {truth.shape[0]} entries but pred_components has "
                f"{pred.shape[0]}; pass a scalar or one target per way point."
            )
    return float(np.mean(pred == truth))


def average_correspondence_rate(pred_components, true_components, trajectory_ids=None,
                                return_per_trajectory: bool = False):
    """ACR: mean over test trajectories of the per-trajectory CR (each trajectory counts once).

    Either flat arrays (one entry per way point) with ``trajectory_ids``, or, with
    ``trajectory_ids=None``, sequences of per-trajectory arrays (``true_components`` may hold
    one scalar per trajectory). With ``return_per_trajectory`` also returns
    ``(trajectory ids, CR per trajectory)``.
    """
    if trajectory_ids is None:
        if len(pred_components) != len(true_components):
            raise ValueError(
                f"{len(pred_components)} predicted trajectories but {len(true_components)} "
                "ground-truth ones; pass one entry per trajectory."
            )
        if len(pred_components) == 0:
            raise ValueError("no trajectories given.")
        ids = np.arange(len(pred_components))
        rates = np.array(
            [correspondence_rate(p, t) for p, t in zip(pred_components, true_components)]
        )
    else:
        pred = _as_1d(pred_components, "pred_components")
        truth = _as_1d(true_components, "true_components")
        tid = _as_1d(trajectory_ids, "trajectory_ids")
        if not (pred.shape == truth.shape == tid.shape):
            raise ValueError(
                f"pred_components {pred.shape}, true_components {truth.shape} and "
                f"trajectory_ids {tid.shape} must have the same length (one per way point)."
            )
        if pred.size == 0:
            raise ValueError("no way points given.")
        ids, inverse = np.unique(tid, return_inverse=True)
        hits = np.bincount(inverse, weights=(pred == truth).astype(float))
        rates = hits / np.bincount(inverse)
    acr = float(np.mean(rates))
    return (acr, ids, rates) if return_per_trajectory else acr


def icad(query_features, cluster_points, chunk_size: int = 2048):
    """ICAD: mean L2 distance of each query feature to all points of its cluster.

    ``query_features``: (d,) or (n, d); ``cluster_points``: (m, d) the points of the assigned
    cluster. Returns a float for one query, else (n,). Exact (chunked ``cdist``; the mean of
    L2 distances does not decompose into per-cluster sums, so no shortcut is exact).
    """
    q = np.asarray(query_features, dtype=np.float64)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    P = np.asarray(cluster_points, dtype=np.float64)
    if P.ndim != 2 or P.shape[0] == 0:
        raise ValueError(f"cluster_points must be a non-empty (m, d) array, got shape {P.shape}.")
    if q.shape[1] != P.shape[1]:
        raise ValueError(
            f"query_features have {q.shape[1]} features but cluster_points {P.shape[1]}."
        )
    out = np.empty(q.shape[0])
    for start in range(0, q.shape[0], chunk_size):
        sl = slice(start, start + chunk_size)
        out[sl] = cdist(q[sl], P).mean(axis=1)
    return float(out[0]) if single else out


def micad(query_features, assigned_clusters, cluster_features, cluster_labels,
          chunk_size: int = 2048, return_per_point: bool = False):
    """MICAD: mean ICAD over all way points.

    ``query_features`` (n, d): the most probable query feature per way point;
    ``assigned_clusters`` (n,): its assigned cluster; ``cluster_features`` (N, d) and
    ``cluster_labels`` (N,): the clustered training points. Queries are grouped by cluster
    and each group is compared with its cluster in chunks of ``chunk_size`` rows: exact,
    O(sum_c n_c N_c d) time and O(chunk_size * max N_c) memory. Distances are in the units
    of the arrays given (standardise them first for a unit-free measure).
    """
    q = np.asarray(query_features, dtype=np.float64)
    a = _as_1d(assigned_clusters, "assigned_clusters")
    F = np.asarray(cluster_features, dtype=np.float64)
    lab = _as_1d(cluster_labels, "cluster_labels")
    if q.ndim != 2 or q.shape[0] != a.shape[0]:
        raise ValueError(
            f"query_features must be (n, d) with n = len(assigned_clusters) = {a.shape[0]}, "
            f"got shape {q.shape}."
        )
    if F.ndim != 2 or F.shape[0] != lab.shape[0]:
        raise ValueError(
            f"cluster_features must be (N, d) with N = len(cluster_labels) = {lab.shape[0]}, "
            f"got shape {F.shape}."
        )
    if q.shape[0] == 0:
        raise ValueError("no way points given.")
    per_point = np.empty(q.shape[0])
    for c in np.unique(a):
        members = F[lab == c]
        if members.shape[0] == 0:
            raise ValueError(f"assigned cluster {c!r} has no points in cluster_labels.")
        idx = np.flatnonzero(a == c)
        per_point[idx] = icad(q[idx], members, chunk_size=chunk_size)
    value = float(per_point.mean())
    return (value, per_point) if return_per_point else value


def normalized_entropy(p, axis: int = -1, normalize: bool = False, atol: float = 1e-6):
    """H(p) / log M along ``axis`` (Grimmett et al. 2013), in [0, 1].

    0 log 0 = 0 (``scipy.special.entr``); M = 1 gives 0. Rows must be probability vectors
    (non-negative, summing to 1 within ``atol``) unless ``normalize=True`` rescales them.
    """
    p = np.asarray(p, dtype=np.float64)
    if p.ndim == 0:
        raise ValueError("p must have at least one dimension (the M outcomes).")
    if np.any(~np.isfinite(p)) or np.any(p < 0):
        raise ValueError("p must be finite and non-negative.")
    s = p.sum(axis=axis, keepdims=True)
    if normalize:
        if np.any(s <= 0):
            raise ValueError("a row of p sums to 0 and cannot be normalised.")
        p = p / s
    elif np.any(np.abs(s - 1.0) > atol):
        raise ValueError(
            f"rows of p must sum to 1 (max deviation {np.abs(s - 1.0).max():.3g}); pass "
            "normalize=True to rescale them."
        )
    M = p.shape[axis]
    H = entr(p).sum(axis=axis)
    if M == 1:
        return np.zeros_like(H)
    return H / np.log(M)


def cluster_agreement(labels_pred, labels_true) -> dict:
    """Agreement of a clustering with ground-truth labels: {"ari": ..., "nmi": ...}."""
    pred = _as_1d(labels_pred, "labels_pred")
    truth = _as_1d(labels_true, "labels_true")
    if pred.shape != truth.shape:
        raise ValueError(
            f"labels_pred has {pred.shape[0]} entries but labels_true has {truth.shape[0]}."
        )
    return {
        "ari": float(adjusted_rand_score(truth, pred)),
        "nmi": float(normalized_mutual_info_score(truth, pred)),
    }


class TTestResult(NamedTuple):
    statistic: float
    pvalue: float
    df: int


def paired_t_test(a, b, alternative: str = "two-sided") -> TTestResult:
    """Paired t-test of a against b (``scipy.stats.ttest_rel``): statistic, p-value, df."""
    a = _as_1d(np.asarray(a, dtype=np.float64), "a")
    b = _as_1d(np.asarray(b, dtype=np.float64), "b")
    if a.shape != b.shape:
        raise ValueError(
            f"paired samples must have equal lengths, got len(a)={a.shape[0]} and "
            f"len(b)={b.shape[0]}."
        )
    if a.shape[0] < 2:
        raise ValueError(f"a paired t-test needs at least 2 pairs, got {a.shape[0]}.")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("a and b must be finite (drop NaN pairs first).")
    res = ttest_rel(a, b, alternative=alternative)
    return TTestResult(float(res.statistic), float(res.pvalue), int(a.shape[0] - 1))
