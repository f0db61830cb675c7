"""VectorGP against dense Kronecker Gaussians (scipy) and scalar GPs."""

import pickle

import numpy as np
import pytest
from scipy.stats import multivariate_normal as mvn
from sklearn.gaussian_process.kernels import RBF

from sa_gym.learning.krls import KRLS
from sa_gym.learning.vgp import VectorGP

KERN = RBF(0.7)


def _data(m=9, n=6, D=3, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (m, 2))
    Y = rng.normal(size=(m, D))
    Xs = rng.uniform(-1, 1, (n, 2))
    Ys = rng.normal(size=(n, D))
    G = rng.normal(size=(D, D))
    return X, Y, Xs, Ys, G @ G.T + 0.2 * np.eye(D)


def _dense(X, Y, Xs, B, noise_cov, mean):
    """Dense GP on vec(Y) (column stacking: output-major) with kron(B, K) + kron(Sn, I)."""
    m, n = len(X), len(Xs)
    Ktt, Kst, Kss = KERN(X), KERN(Xs, X), KERN(Xs)
    Ctt = np.kron(B, Ktt) + np.kron(noise_cov, np.eye(m))
    Cst = np.kron(B, Kst)
    r = (Y - mean).T.reshape(-1)
    mu = np.repeat(mean, n) + Cst @ np.linalg.solve(Ctt, r)
    C = np.kron(B, Kss) - Cst @ np.linalg.solve(Ctt, Cst.T) + np.kron(noise_cov, np.eye(n))
    return mu, C


@pytest.mark.parametrize("noise_model", ["proportional", "isotropic", "full"])
@pytest.mark.parametrize("mean", ["zero", "constant"])
def test_matches_dense_kronecker_gaussian(noise_model, mean):
    X, Y, Xs, Ys, B = _data()
    if noise_model == "full":
        gp = VectorGP(kernel=KERN, B=B, noise=np.diag([0.05, 0.1, 0.2]) + 0.01, mean=mean)
    else:
        gp = VectorGP(kernel=KERN, B=B, noise=0.05, noise_model=noise_model, mean=mean)
    gp.fit(X, Y)
    Sn = {"proportional": 0.05 * B, "isotropic": 0.05 * np.eye(3)}.get(
        noise_model, np.diag([0.05, 0.1, 0.2]) + 0.01
    )
    np.testing.assert_allclose(gp.noise_cov_, Sn, atol=1e-10)
    mean_vec = Y.mean(0) if mean == "constant" else np.zeros(3)
    mu, C = _dense(X, Y, Xs, B, Sn, mean_vec)
    ref = mvn(mu, C).logpdf(Ys.T.reshape(-1))
    assert gp.log_likelihood(Xs, Ys) == pytest.approx(ref, rel=1e-9)
    assert np.trace(gp.log_likelihood(Xs, Ys, kind="matrix")) == pytest.approx(ref, rel=1e-9)
    mj, Cj = gp.predict_joint(Xs, include_noise=True)
    np.testing.assert_allclose(mj, mu, atol=1e-10)
    np.testing.assert_allclose(Cj, C, atol=1e-10)
    # per-point marginals (Eq. 2 for one x*): D x D blocks of the dense covariance
    mp, cp = gp.predict(Xs, return_cov=True, include_noise=True)
    n = len(Xs)
    for i in range(n):
        idx = np.arange(3) * n + i
        np.testing.assert_allclose(mp[i], mu[idx], atol=1e-10)
        np.testing.assert_allclose(cp[i], C[np.ix_(idx, idx)], atol=1e-10)
    pts = gp.log_likelihood(Xs, Ys, kind="point")
    ref_pts = [mvn(mu[np.arange(3) * n + i], C[np.ix_(np.arange(3) * n + i, np.arange(3) * n + i)]).logpdf(Ys[i]) for i in range(n)]
    np.testing.assert_allclose(pts, ref_pts, rtol=1e-9)


def _scalar_gp_loglik(X, y, Xs, ys, noise):
    Kt = KERN(X) + noise * np.eye(len(X))
    ks = KERN(Xs, X)
    mu = ks @ np.linalg.solve(Kt, y)
    C = KERN(Xs) - ks @ np.linalg.solve(Kt, ks.T) + noise * np.eye(len(Xs))
    return mvn(mu, C).logpdf(ys)


@pytest.mark.parametrize("noise_model", ["proportional", "isotropic"])
def test_identity_B_is_sum_of_scalar_gps(noise_model):
    X, Y, Xs, Ys, _ = _data(D=4, seed=1)
    gp = VectorGP(kernel=KERN, B=np.eye(4), noise=0.05, noise_model=noise_model, mean="zero")
    gp.fit(X, Y)
    scal = [_scalar_gp_loglik(X, Y[:, d], Xs, Ys[:, d], 0.05) for d in range(4)]
    assert gp.log_likelihood(Xs, Ys) == pytest.approx(sum(scal), rel=1e-10)
    L = gp.log_likelihood(Xs, Ys, kind="matrix")
    np.testing.assert_allclose(np.diag(L), scal, rtol=1e-9)
    np.testing.assert_allclose(L, L.T, atol=1e-10)


def test_evidence_matches_dense_prior():
    X, Y, _, _, B = _data(seed=2)
    gp = VectorGP(kernel=KERN, B=B, noise=0.05, noise_model="isotropic").fit(X, Y)
    m = len(X)
    C = np.kron(B, KERN(X)) + np.kron(0.05 * np.eye(3), np.eye(m))
    ref = mvn(np.repeat(Y.mean(0), m), C).logpdf(Y.T.reshape(-1))
    assert gp.log_evidence(X, Y) == pytest.approx(ref, rel=1e-10)
    assert np.trace(gp.log_evidence(X, Y, kind="matrix")) == pytest.approx(ref, rel=1e-10)


def test_estimated_B_is_documented_shrinkage_and_dictionary_fit():
    X, Y, _, _, _ = _data(seed=3)
    gp = VectorGP(kernel=KERN, B="estimate", B_prior=2.0, B_prior_weight=3.0).fit(X, Y)
    Yc = Y - Y.mean(0)
    np.testing.assert_allclose(gp.B_, (Yc.T @ Yc + 3.0 * 2.0 * np.eye(3)) / (len(Y) + 3.0))
    k = KRLS(kernel=KERN, ald_threshold=1e-2).fit(X, Y)
    a = VectorGP(kernel=KERN).fit_dictionary(k, targets="fitted")
    b = VectorGP(kernel=KERN).fit(k.dictionary_, k.predict(k.dictionary_))
    np.testing.assert_allclose(a.predict(X), b.predict(X), atol=1e-10)
    c = VectorGP(kernel=KERN).fit_dictionary(k, targets="observed")
    np.testing.assert_allclose(c.y_train_, Y[k.dictionary_indices_])
    clone = pickle.loads(pickle.dumps(a))
    np.testing.assert_array_equal(clone.predict(X), a.predict(X))


def test_bad_input():
    X, Y, Xs, Ys, B = _data()
    with pytest.raises(ValueError, match="different numbers of samples"):
        VectorGP().fit(X, Y[:3])
    with pytest.raises(ValueError, match=r"B must be a finite \(3, 3\)"):
        VectorGP(B=np.eye(2)).fit(X, Y)
    with pytest.raises(ValueError, match="positive semi-definite"):
        VectorGP(B=-np.eye(3)).fit(X, Y)
    with pytest.raises(ValueError, match="noise must be"):
        VectorGP(noise=-1.0).fit(X, Y)
    gp = VectorGP().fit(X, Y)
    with pytest.raises(ValueError, match="Y has 2 columns"):
        gp.log_likelihood(Xs, Ys[:, :2])
    with pytest.raises(ValueError, match="kind must be"):
        gp.log_likelihood(Xs, Ys, kind="frobenius")
    Yn = Ys.copy()
    Yn[0, 0] = np.inf
    with pytest.raises(ValueError, match="Y contains NaN or inf"):
        gp.log_likelihood(Xs, Yn)


def test_one_output_1d_targets_and_r2_score():
    """A 1-D Y is one output: predict returns 1-D (as scikit-learn regressors do) and equals
    the (m, 1) fit; score is the R^2 of the mean."""
    X, _, Xs, _, _ = _data(m=30, D=1, seed=4)
    y = np.sin(3 * X[:, 0]) + X[:, 1]
    flat = VectorGP(kernel=KERN, noise=1e-3).fit(X, y)
    column = VectorGP(kernel=KERN, noise=1e-3).fit(X, y[:, None])
    assert flat.predict(Xs).shape == (6,) and column.predict(Xs).shape == (6, 1)
    np.testing.assert_allclose(flat.predict(Xs), column.predict(Xs)[:, 0], rtol=0, atol=1e-12)
    from sklearn.metrics import r2_score
    assert flat.score(X, y) == pytest.approx(r2_score(y, flat.predict(X)), rel=1e-12)
    with pytest.raises(ValueError, match="Reshape your data"):
        flat.predict(Xs[0])
    with pytest.raises(ValueError, match="X has 3 features, but VectorGP is expecting 2"):
        flat.predict(np.c_[Xs, Xs[:, :1]])
