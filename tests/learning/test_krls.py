"""KRLS (Engel, Mannor & Meir 2004) against independent batch solutions."""

import pickle

import numpy as np
import pytest
from sklearn.gaussian_process.kernels import RBF, DotProduct

from sa_gym.learning.krls import KRLS


def _data(n=40, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 2))
    Y = np.c_[np.sin(3 * X[:, 0]), X[:, 1] ** 2 - X[:, 0], np.cos(X.sum(1))]
    return X, Y + 0.05 * rng.normal(size=Y.shape)


def test_nu_zero_interpolates_distinct_points():
    X, Y = _data(25)
    kern = RBF(0.3)
    m = KRLS(kernel=kern, ald_threshold=0.0).fit(X, Y)
    assert m.dictionary_.shape[0] == 25
    K = kern(X)
    np.testing.assert_allclose(m.alpha_, np.linalg.solve(K, Y), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(m.predict(X), Y, atol=1e-8)
    np.testing.assert_allclose(m.kinv_, np.linalg.inv(K), rtol=1e-6, atol=1e-6)


def _batch_ald(X, kern, nu):
    """Independent ALD pass: dictionary and the matrix A of coefficients (Engel et al. §3)."""
    dic, rows = [0], []
    rows.append({0: 1.0})
    for t in range(1, len(X)):
        Kd = kern(X[dic])
        k = kern(X[t : t + 1], X[dic])[0]
        a = np.linalg.solve(Kd, k)
        delta = kern.diag(X[t : t + 1])[0] - k @ a
        if delta > nu:
            dic.append(t)
            rows.append({len(dic) - 1: 1.0})
        else:
            rows.append(dict(enumerate(a)))
    A = np.zeros((len(X), len(dic)))
    for i, r in enumerate(rows):
        for j, v in r.items():
            A[i, j] = v
    return dic, A


@pytest.mark.parametrize("nu", [1e-3, 1e-2, 0.1])
def test_recursion_equals_batch_least_squares_on_dictionary(nu):
    # Engel et al. (2004) Eq. 3.8-3.10: alpha = K~^-1 (A^T A)^-1 A^T Y, i.e. the
    # least-squares solution of min ||Y - A K~ alpha|| on the dictionary; P = (A^T A)^-1.
    X, Y = _data(60, seed=1)
    kern = RBF(0.7)
    m = KRLS(kernel=kern, ald_threshold=nu).fit(X, Y)
    dic, A = _batch_ald(X, kern, nu)
    np.testing.assert_array_equal(m.dictionary_indices_, dic)
    Kd = kern(X[dic])
    alpha_batch = np.linalg.lstsq(A @ Kd, Y, rcond=None)[0]
    np.testing.assert_allclose(m.alpha_, alpha_batch, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(m.P_, np.linalg.inv(A.T @ A), rtol=1e-6, atol=1e-8)
    assert 1 < len(dic) < 60


def test_linear_kernel_equals_ordinary_least_squares():
    # With k(x,x') = x.x' the ALD projection is exact once the dictionary spans R^d, so KRLS
    # equals linear regression through the origin on all samples.
    X, Y = _data(50, seed=2)
    m = KRLS(kernel=DotProduct(sigma_0=0.0), ald_threshold=1e-9).fit(X, Y)
    assert m.dictionary_.shape[0] == 2
    W = np.linalg.lstsq(X, Y, rcond=None)[0]
    np.testing.assert_allclose(m.predict(X), X @ W, atol=1e-9)


def test_multi_output_equals_per_output_runs():
    X, Y = _data(50, seed=3)
    joint = KRLS(kernel=RBF(0.5), ald_threshold=1e-3).fit(X, Y)
    for d in range(Y.shape[1]):
        single = KRLS(kernel=RBF(0.5), ald_threshold=1e-3).fit(X, Y[:, d])
        np.testing.assert_allclose(joint.alpha_[:, d], single.alpha_[:, 0], atol=1e-10)
        np.testing.assert_allclose(joint.predict(X)[:, d], single.predict(X), atol=1e-10)
    assert single.predict(X).ndim == 1


def test_partial_fit_chunks_equal_fit_and_pickle():
    X, Y = _data(45, seed=4)
    full = KRLS(kernel=RBF(0.5)).fit(X, Y)
    part = KRLS(kernel=RBF(0.5))
    for chunk in np.array_split(np.arange(45), [1, 2, 10, 30]):
        part.partial_fit(X[chunk], Y[chunk])
    np.testing.assert_allclose(part.alpha_, full.alpha_, atol=1e-12)
    clone = pickle.loads(pickle.dumps(part))
    np.testing.assert_array_equal(clone.predict(X), part.predict(X))


@pytest.mark.parametrize("policy", ["freeze", "fifo"])
def test_dictionary_cap(policy):
    X, Y = _data(80, seed=5)
    m = KRLS(kernel=RBF(0.2), ald_threshold=1e-3, max_dictionary=8, dictionary_policy=policy)
    m.fit(X, Y)
    assert m.dictionary_.shape[0] == 8
    np.testing.assert_allclose(m.kinv_ @ m.gram_, np.eye(8), atol=1e-6)
    np.testing.assert_allclose(m.gram_, RBF(0.2)(m.dictionary_), atol=1e-12)
    if policy == "freeze":
        np.testing.assert_array_equal(m.dictionary_indices_, np.arange(8))
    else:
        assert m.dictionary_indices_[-1] > 40


def test_bad_input():
    X, Y = _data(10)
    with pytest.raises(ValueError, match="different numbers of samples"):
        KRLS().fit(X, Y[:5])
    Xn = X.copy()
    Xn[3, 1] = np.nan
    with pytest.raises(ValueError, match="X contains NaN"):
        KRLS().fit(Xn, Y)
    m = KRLS().fit(X, Y)
    with pytest.raises(ValueError, match="X has 3 features, but KRLS is expecting 2"):
        m.partial_fit(np.c_[X, X[:, :1]], Y)
    with pytest.raises(ValueError, match="Y has 2 columns but the model was fitted with 3"):
        m.partial_fit(X, Y[:, :2])
    with pytest.raises(ValueError, match="Reshape your data"):
        KRLS().fit(X[:, 0], Y)  # a 1-D X is refused (it was read as one column)
    with pytest.raises(ValueError, match="requires y to be passed"):
        KRLS().fit(X, None)
    with pytest.raises(ValueError, match="Complex data not supported"):
        KRLS().fit(X + 1j, Y)
    with pytest.raises(ValueError, match="0 sample"):
        KRLS().fit(X[:0], Y[:0])
    with pytest.raises(ValueError, match="ald_threshold"):
        KRLS(ald_threshold=-1).fit(X, Y)
    with pytest.raises(ValueError, match="dictionary_policy"):
        KRLS(dictionary_policy="lru").fit(X, Y)
    with pytest.raises(TypeError, match="kernel"):
        KRLS(kernel="rbf").fit(X, Y)
