"""The statistics of every study, in one place: two-sided Mann-Whitney U and paired Wilcoxon
signed-rank tests, Cliff's delta, the matched-pairs rank-biserial correlation, Cohen's d,
sample summaries, :func:`compare` (all of them for one pair of samples) and Student-t
confidence intervals. Missing values (``None``, NaN) are left out of every statistic."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import stats as _st

__all__ = ["cliffs_delta", "cohens_d", "compare", "mann_whitney", "rank_biserial_paired", "summarize",
           "t_interval", "wilcoxon_paired"]


def _clean(x) -> np.ndarray:
    a = np.asarray([np.nan if v is None else v for v in x], dtype=np.float64).reshape(-1)
    return a[np.isfinite(a)]


def _pairs(x, y) -> tuple[np.ndarray, np.ndarray]:
    if len(x) != len(y):
        raise ValueError(f"paired samples must have the same length, got {len(x)} and {len(y)}")
    a = np.asarray([np.nan if v is None else v for v in x], dtype=np.float64)
    b = np.asarray([np.nan if v is None else v for v in y], dtype=np.float64)
    ok = np.isfinite(a) & np.isfinite(b)
    return a[ok], b[ok]


def cliffs_delta(x, y) -> float:
    """Cliff's delta ``(#{x_i > y_j} - #{x_i < y_j}) / (n_x n_y)`` in [-1, 1] (Cliff 1993);
    equals the rank-biserial correlation ``2 U_x / (n_x n_y) - 1`` of the Mann-Whitney U.
    Negative: ``x`` tends to be smaller. ``nan`` for an empty sample."""
    a, b = _clean(x), _clean(y)
    if a.size == 0 or b.size == 0:
        return float("nan")
    d = np.sign(a[:, None] - b[None, :])
    return float(d.sum() / d.size)


def mann_whitney(x, y) -> dict[str, float]:
    """Two-sided Mann-Whitney U test of ``x`` vs ``y`` (``scipy.stats.mannwhitneyu``, ties by
    mid-ranks; exact p for small samples without ties, else the normal approximation with
    continuity and tie correction). ``u`` is ``U_x`` = number of pairs with ``x_i > y_j``
    (+ half the ties); ``rank_biserial = 2 U_x / (n_x n_y) - 1`` (= Cliff's delta)."""
    a, b = _clean(x), _clean(y)
    if a.size == 0 or b.size == 0:
        return {"u": float("nan"), "p": float("nan"), "rank_biserial": float("nan"), "n_x": int(a.size),
                "n_y": int(b.size)}
    if np.all(a == a[0]) and np.all(b == b[0]) and a[0] == b[0]:
        u, p = a.size * b.size / 2.0, 1.0  # identical constants: no evidence of a difference
    else:
        res = _st.mannwhitneyu(a, b, alternative="two-sided")
        u, p = float(res.statistic), float(res.pvalue)
    return {"u": float(u), "p": float(p), "rank_biserial": float(2.0 * u / (a.size * b.size) - 1.0),
            "n_x": int(a.size), "n_y": int(b.size)}


def rank_biserial_paired(x, y) -> float:
    """Matched-pairs rank-biserial correlation (Kerby 2014) of ``d = x - y``:
    ``(R+ - R-) / (R+ + R-)`` with ``R+``/``R-`` the sums of the ranks of ``|d|`` (mid-ranks)
    over the positive / negative non-zero differences. Negative: ``x`` tends to be smaller.
    0 when every difference is zero; ``nan`` without pairs."""
    a, b = _pairs(x, y)
    if a.size == 0:
        return float("nan")
    d = a - b
    d = d[d != 0]
    if d.size == 0:
        return 0.0
    r = _st.rankdata(np.abs(d))
    rp, rm = r[d > 0].sum(), r[d < 0].sum()
    return float((rp - rm) / (rp + rm))


def wilcoxon_paired(x, y) -> dict[str, float]:
    """Two-sided Wilcoxon signed-rank test of the pairs ``(x_i, y_i)`` (``scipy.stats.wilcoxon``,
    zero differences dropped; the exact null distribution for at most 25 non-zero differences
    without ties, else the normal approximation with tie correction). Pairs with a missing
    value are dropped.
    Returns the statistic (the smaller rank sum), ``p`` (1.0 when every difference is zero),
    ``rank_biserial`` (:func:`rank_biserial_paired`) and the number of pairs."""
    a, b = _pairs(x, y)
    n = int(a.size)
    if n == 0:
        return {"w": float("nan"), "p": float("nan"), "rank_biserial": float("nan"), "n_pairs": 0}
    d = a - b
    if np.all(d == 0):
        return {"w": 0.0, "p": 1.0, "rank_biserial": 0.0, "n_pairs": n}
    nz = np.abs(d[d != 0])
    # exact null distribution for small samples without ties; otherwise the normal
    # approximation with tie correction (scipy's exact/permutation path is slow with ties)
    method = "exact" if nz.size <= 25 and np.unique(nz).size == nz.size else "approx"
    res = _st.wilcoxon(a, b, zero_method="wilcox", alternative="two-sided", method=method)
    return {"w": float(res.statistic), "p": float(res.pvalue), "rank_biserial": rank_biserial_paired(a, b),
            "n_pairs": n}


def cohens_d(x, y) -> float:
    """Cohen's d ``(mean_x - mean_y) / s_pooled`` with the pooled SD
    ``sqrt(((n_x - 1) s_x^2 + (n_y - 1) s_y^2) / (n_x + n_y - 2))`` (ddof 1). ``nan`` when
    either sample has fewer than 2 values or the pooled SD is 0 (and the means differ: +-inf
    is not useful); 0 when both samples are the same constant."""
    a, b = _clean(x), _clean(y)
    if a.size < 2 or b.size < 2:
        return float("nan")
    s = math.sqrt(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2))
    diff = float(a.mean() - b.mean())
    if s == 0:
        return 0.0 if diff == 0 else float("nan")
    return diff / s


def summarize(x) -> dict[str, Any]:
    """Median, quartiles (IQR), mean, n of a sample (``None`` values left out)."""
    a = _clean(x)
    if a.size == 0:
        return {"median": None, "q1": None, "q3": None, "iqr": None, "mean": None, "n": 0}
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3), "iqr": float(q3 - q1),
            "mean": float(a.mean()), "n": int(a.size)}


def compare(x, y, *, alpha: float = 0.05) -> dict[str, Any]:
    """Everything the report states about ``x`` (e.g. guided) vs ``y`` (unguided), novices
    matched by position: both summaries, :func:`mann_whitney`, :func:`wilcoxon_paired`,
    :func:`cliffs_delta`, :func:`cohens_d`, and ``x_better`` = the median of ``x`` is lower
    and both two-sided p-values are below ``alpha``."""
    if not (0 < alpha < 1):
        raise ValueError(f"alpha={alpha!r} must be in (0, 1), e.g. 0.05")
    mw, wx = mann_whitney(x, y), wilcoxon_paired(x, y)
    sx, sy = summarize(x), summarize(y)
    lower = sx["median"] is not None and sy["median"] is not None and sx["median"] < sy["median"]
    return {
        "x": sx, "y": sy, "mann_whitney": mw, "wilcoxon": wx, "cliffs_delta": cliffs_delta(x, y),
        "cohens_d": cohens_d(x, y),
        "x_better": bool(lower and mw["p"] < alpha and wx["p"] < alpha),
    }


def t_interval(values, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided Student-t confidence interval of ``values``: ``(mean, low, high)``
    (``low``/``high`` NaN with fewer than 2 values)."""
    if not (0 < level < 1):
        raise ValueError(f"level={level!r} must be in (0, 1), e.g. 0.95")
    v = np.asarray(values, dtype=np.float64)
    m = float(v.mean())
    if v.size < 2:
        return m, float("nan"), float("nan")
    half = float(_st.t.ppf(0.5 + level / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return m, m - half, m + half
