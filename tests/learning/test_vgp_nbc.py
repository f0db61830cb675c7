"""VGPNBC on the GP-NBC parabola test vector and a 4-output piecewise stream."""

import pickle

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.gaussian_process.kernels import RBF
from sklearn.metrics import r2_score

from sa_gym.learning.vgp_nbc import VGPNBC

TOL = 15  # samples


def parabola(seed):
    """ALGORITHMS.md test vector: 400 points, x ~ U[-1, 1], sigma_n = 0.15.

    t <= 100: x^2 - 1/2; 101..200: x^2 / 2; 201..400: x^2 - 1/2 (t is 1-based, so the
    regime changes at 0-based sample indices 100 and 200)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, 400)
    t = np.arange(1, 401)
    f = np.where((t > 100) & (t <= 200), x**2 / 2, x**2 - 0.5)
    return x[:, None], (f + 0.15 * rng.normal(size=400))[:, None]


def reference_model(**kw):
    # Reference settings: bandwidth 1, sigma_n 0.15, dictionary 10, l = 10, eta = 0.5;
    # unit kernel amplitude (B = 1) and the GP-NBC posterior-predictive log p(S | M_S).
    return VGPNBC(kernel=RBF(1.0), noise=0.15**2, B=np.eye(1), max_dictionary=10,
                  set_size=10, eta=0.5, set_likelihood="predictive", **kw)


def _parabola_ok(model, X, Y):
    labels = model.fit_segment(X, Y)
    cps = model.change_points_
    near = all(np.any(np.abs(cps - c) <= TOL) for c in (100, 200))
    first = labels[50]
    regime2 = np.mean(labels[100 + TOL:200] != first) > 0.9
    reused = np.mean(labels[200 + TOL:] == first) > 0.9
    return near and regime2 and reused


def test_parabola_changes_and_reidentification_across_seeds():
    results = [_parabola_ok(reference_model(), *parabola(seed)) for seed in range(5)]
    assert sum(results) >= 4, results


def piecewise(seed, n=100):
    """D = 4 outputs of 2-D inputs; regimes A, B, C, A (changes at 100, 200, 300)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (4 * n, 2))

    def f(r, Z):
        z0, z1 = Z.T
        base = np.c_[z0**2, z1 - z0, np.sin(2 * z1), 0.5 * z0 * z1]
        if r == 0:
            return base
        if r == 1:
            return base + np.array([0.6, -0.5, 0.4, 0.5])
        return np.c_[-z0, z1**2, np.cos(2 * z1), z0 - 0.3]

    Y = np.vstack([f(r, X[i * n:(i + 1) * n]) for i, r in enumerate((0, 1, 2, 0))])
    return X, Y + 0.1 * rng.normal(size=Y.shape)


def test_vector_piecewise_changes_and_reidentification():
    ok = []
    for seed in range(5):
        X, Y = piecewise(seed)
        m = VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=30)
        labels = m.fit_segment(X, Y)
        cps = m.change_points_
        near = all(np.any(np.abs(cps - c) <= TOL) for c in (100, 200, 300))
        seg = [np.bincount(labels[i * 100 + TOL:(i + 1) * 100]).argmax() for i in range(4)]
        ok.append(near and seg[3] == seg[0] and len(set(seg[:3])) == 3)
    assert sum(ok) >= 4, ok


def test_streaming_chunks_equal_fit_and_determinism():
    X, Y = piecewise(7)
    full = VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=30).fit(X, Y)
    again = VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=30).fit(X, Y)
    np.testing.assert_array_equal(full.labels_, again.labels_)
    part = VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=30)
    for i in range(0, 150):
        part.partial_fit(X[i:i + 1], Y[i:i + 1])
    for chunk in np.array_split(np.arange(150, 400), 7):
        part.partial_fit(X[chunk], Y[chunk])
    np.testing.assert_array_equal(part.labels_, full.labels_)
    np.testing.assert_array_equal(part.online_labels_, full.online_labels_)
    np.testing.assert_array_equal(part.change_points_, full.change_points_)
    np.testing.assert_allclose(part.point_log_likelihood_, full.point_log_likelihood_)
    assert part.n_models_ == full.n_models_
    clone = pickle.loads(pickle.dumps(part))
    clone.partial_fit(X[:50], Y[:50])
    part.partial_fit(X[:50], Y[:50])
    np.testing.assert_array_equal(clone.labels_, part.labels_)
    scores = part.score_models(X[:5], Y[:5])
    assert scores.shape == (5, part.n_models_)
    np.testing.assert_array_equal(part.segment(X[:5], Y[:5]), scores.argmax(1))


@pytest.mark.parametrize(
    "options",
    [
        dict(order="test_then_update", absorb_unlikely=False),
        dict(prefer_current=False, reidentify_by="loglik_frobenius", signed=False),
        dict(statistic="scalar", domain="linear", eta=2.0, threshold_offset="running_mean"),
        dict(on_no_change="slide", rollback="set_size", locate_change="set_start",
             seed_new_model="set", noise_model="proportional", dictionary_policy="fifo",
             dictionary_targets="observed", min_segment=5, max_models=3),
    ],
)
def test_options_run_and_stay_consistent(options):
    X, Y = piecewise(1)
    m = VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=20, **options).fit(X, Y)
    lab = m.labels_
    assert lab.shape == (400,) and lab.min() >= 0 and lab.max() < m.n_models_
    np.testing.assert_array_equal(m.change_points_, np.flatnonzero(np.diff(lab)) + 1)
    if "max_models" in options:
        assert m.n_models_ <= 3
    assert len(m.models_) == m.n_models_


def test_predict_is_the_current_model_mean_and_segment_the_labelling():
    """predict(X) is the regression of the primitive the stream ends in (scikit-learn's
    meaning: score is its R^2); segment(X, Y) labels pairs with the most likely model."""
    X, Y = piecewise(3)  # regimes A, B, C, A
    m = VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=30).fit(X, Y)
    current = m.models_[m.current_model_]
    np.testing.assert_allclose(m.predict(X[:20]), current.predict(X[:20]), rtol=0, atol=1e-12)
    assert m.predict(X).shape == (400, 4)
    # the stream ends in regime A (re-identified): its model explains A, not B (measured
    # R^2 0.89 and -1.8)
    assert r2_score(Y[315:], m.predict(X[315:])) > 0.7
    assert r2_score(Y[115:200], m.predict(X[115:200])) < 0.0
    np.testing.assert_array_equal(m.segment(X[:5], Y[:5]), m.score_models(X[:5], Y[:5]).argmax(1))
    # the former two-argument forms still work, with a FutureWarning naming the new methods
    with pytest.warns(FutureWarning, match=r"segment\(X, Y\)"):
        np.testing.assert_array_equal(m.predict(X[:5], Y[:5]), m.segment(X[:5], Y[:5]))
    with pytest.warns(FutureWarning, match=r"use fit_segment\(X, Y\)"):
        labels = VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=30).fit_predict(X, Y)
    np.testing.assert_array_equal(labels, m.labels_)
    one = VGPNBC(kernel=RBF(1.0), noise=0.01).fit(X[:60], Y[:60, 0])  # a 1-D Y
    assert one.predict(X[:7]).shape == (7,)
    seen = m.n_samples_seen_
    m.partial_fit(np.zeros((0, 2)), np.zeros((0, 4)))  # an empty chunk of a running stream
    assert m.n_samples_seen_ == seen


def test_bad_input():
    X, Y = piecewise(0)
    with pytest.raises(ValueError, match="different numbers of samples"):
        VGPNBC().fit(X, Y[:-1])
    Xn = X.copy()
    Xn[5, 0] = np.nan
    with pytest.raises(ValueError, match="X contains NaN"):
        VGPNBC().fit(Xn, Y)
    m = VGPNBC().fit(X[:20], Y[:20])
    with pytest.raises(ValueError, match="Y has 3 columns but the model was fitted with 4"):
        m.partial_fit(X[20:30], Y[20:30, :3])
    with pytest.raises(ValueError, match="X has 3 features, but VGPNBC is expecting 2"):
        m.partial_fit(np.c_[X[20:30], X[20:30, :1]], Y[20:30])
    with pytest.raises(ValueError, match="domain must be one of"):
        VGPNBC(domain="ratio").fit(X, Y)
    with pytest.raises(ValueError, match="absorb_unlikely=False needs"):
        VGPNBC(absorb_unlikely=False).fit(X, Y)
    with pytest.raises(ValueError, match="set_size must be an int >= 1"):
        VGPNBC(set_size=0).fit(X, Y)
    with pytest.raises(ValueError, match="eta must be > 0 with domain='linear'"):
        VGPNBC(domain="linear", eta=-1.0).fit(X, Y)
    with pytest.raises(ValueError, match="likelihood_tolerance"):
        VGPNBC(likelihood_tolerance="low").fit(X, Y)
    with pytest.raises(NotFittedError, match="not fitted yet"):
        VGPNBC().predict(X)
    with pytest.raises(ValueError, match="Reshape your data"):
        VGPNBC().fit(X[:, 0], Y)  # a 1-D X is refused (it was read as one column)
    with pytest.raises(ValueError, match="0 sample"):
        VGPNBC().fit(X[:0], Y[:0])
    with pytest.raises(ValueError, match="requires y to be passed"):
        VGPNBC().fit(X, None)
    with pytest.raises(ValueError, match="Input X contains NaN"):
        m.predict(Xn[:10])
    with pytest.raises(ValueError, match="X has 3 features"):
        m.predict(np.c_[X[:5], X[:5, :1]])
