"""The studies' statistics (sa_gym.evaluation.stats), checked by hand."""

import numpy as np
import pytest

from sa_gym.evaluation import stats as st


def test_cliffs_delta_and_mann_whitney_by_hand():
    # x=[1,3], y=[2,4]: pairs (1,2)<, (1,4)<, (3,2)>, (3,4)<  -> delta = (1 - 3) / 4
    assert st.cliffs_delta([1, 3], [2, 4]) == pytest.approx(-0.5)
    assert st.cliffs_delta([1, 2], [3, 4]) == -1.0
    assert st.cliffs_delta([5, 5], [5, 5]) == 0.0
    mw = st.mann_whitney([1, 3], [2, 4])
    assert mw["u"] == 1.0  # one pair with x > y
    # exact null of U for n = m = 2: U = 0, 1, 2, 3, 4 in 1, 1, 2, 1, 1 of the 6 arrangements
    assert mw["p"] == pytest.approx(2 * 2 / 6)
    assert mw["rank_biserial"] == pytest.approx(st.cliffs_delta([1, 3], [2, 4]))
    # complete separation, n = m = 3: two-sided exact p = 2 / C(6, 3)
    mw = st.mann_whitney([1, 2, 3], [4, 5, 6])
    assert mw["u"] == 0.0 and mw["p"] == pytest.approx(0.1) and mw["rank_biserial"] == -1.0
    # None (a cycle never started) is left out
    assert st.mann_whitney([1, 2, 3, None], [4, 5, 6])["n_x"] == 3
    assert st.mann_whitney([2, 2], [2, 2])["p"] == 1.0


def test_wilcoxon_and_paired_rank_biserial_by_hand():
    # d = [-1, -2, 2, -4]; ranks of |d| = 1, 2.5, 2.5, 4; R+ = 2.5, R- = 7.5
    assert st.rank_biserial_paired([1, 2, 3, 4], [2, 4, 1, 8]) == pytest.approx((2.5 - 7.5) / 10)
    x = np.arange(1.0, 6.0)
    w = st.wilcoxon_paired(x, 2 * x)  # five negative differences of distinct size
    assert w["w"] == 0.0 and w["rank_biserial"] == -1.0 and w["n_pairs"] == 5
    assert w["p"] == pytest.approx(2 / 2 ** 5)  # exact: only the all-negative sign pattern (and its mirror)
    z = st.wilcoxon_paired([1, 2, 3], [1, 2, 3])
    assert z["p"] == 1.0 and z["rank_biserial"] == 0.0
    # a pair with a missing value is dropped
    assert st.wilcoxon_paired([1, 2, None], [2, 3, 4])["n_pairs"] == 2
    with pytest.raises(ValueError, match="same length"):
        st.wilcoxon_paired([1, 2], [1])


def test_cohens_d_summarize_and_compare():
    assert st.cohens_d([1, 2, 3], [3, 4, 5]) == pytest.approx(-2.0)  # means 2 vs 4, both SD 1
    assert np.isnan(st.cohens_d([1], [2, 3]))
    s = st.summarize([1, 2, 3, 4, None])
    assert (s["median"], s["q1"], s["q3"], s["n"]) == (2.5, 1.75, 3.25, 4)
    assert st.summarize([None])["median"] is None
    x = list(range(10))
    c = st.compare(x, [v + 20 for v in x])
    assert c["x_better"] and c["mann_whitney"]["p"] < 1e-3 and c["wilcoxon"]["p"] < 0.01
    assert not st.compare([v + 20 for v in x], x)["x_better"]  # significant, but worse
    with pytest.raises(ValueError, match="alpha=1.5"):
        st.compare(x, x, alpha=1.5)


def test_t_interval_by_hand():
    m, lo, hi = st.t_interval([1.0, 2.0, 3.0])
    half = 4.302652729911275 * 1.0 / np.sqrt(3)  # t(0.975, 2) * sd / sqrt(n)
    assert m == 2.0 and lo == pytest.approx(2.0 - half) and hi == pytest.approx(2.0 + half)
    assert np.isnan(st.t_interval([1.0])[1])
    with pytest.raises(ValueError, match="level=1.5"):
        st.t_interval([1.0, 2.0], level=1.5)
