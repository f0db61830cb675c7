"""SparseOnlineGP: reference checks against the full GP and the invariants under pruning."""

import pickle

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel
from sklearn.utils.estimator_checks import parametrize_with_checks

from sa_gym.learning.sogp import SparseOnlineGP, log_marginal_likelihood, maximize_evidence

KERNELS = {
    "c*rbf-aniso": ConstantKernel(1.5) * RBF([1.0, 0.7]),  # fast row path
    "matern": Matern(0.8, nu=2.5),  # generic sklearn-kernel path
}


def _data(n=80, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-3, 3, (n, 2))
    y = np.sin(X[:, 0]) + 0.1 * rng.standard_normal(n)
    Y = np.c_[y, np.cos(X[:, 1]), X[:, 0] * 0.3]
    Xt = rng.uniform(-4, 4, (40, 2))
    return X, y, Y, Xt


def _reference(kernel, noise, X, y, Xt):
    gpr = GaussianProcessRegressor(kernel=kernel, alpha=noise, optimizer=None).fit(X, y)
    mean, std = gpr.predict(Xt, return_std=True)
    _, cov = gpr.predict(Xt, return_cov=True)
    return mean, std, cov


@pytest.mark.parametrize("kname", list(KERNELS))
@pytest.mark.parametrize("multi", [False, True], ids=["single", "multi"])
def test_equals_full_gp_without_pruning(kname, multi):
    X, y, Y, Xt = _data()
    target = Y if multi else y
    kernel, noise = KERNELS[kname], 0.05
    mean, std, cov = _reference(kernel, noise, X, target, Xt)
    model = SparseOnlineGP(kernel=kernel, noise=noise, capacity=len(X)).fit(X, target)
    assert model.n_basis_ == len(X)  # distinct inputs: every point was a full update
    m2, s2 = model.predict(Xt, return_std=True)
    _, c2 = model.predict(Xt, return_cov=True)
    assert m2.shape == mean.shape and s2.shape == std.shape and c2.shape == cov.shape
    np.testing.assert_allclose(m2, mean, atol=1e-8, rtol=0)
    np.testing.assert_allclose(s2, std, atol=1e-8, rtol=0)
    np.testing.assert_allclose(c2, cov, atol=1e-8, rtol=0)


@pytest.mark.parametrize("multi", [False, True], ids=["single", "multi"])
def test_partial_fit_sequence_equals_full_gp(multi):
    X, y, Y, Xt = _data(seed=3)
    target = Y if multi else y
    kernel, noise = KERNELS["c*rbf-aniso"], 0.1
    mean, std, _ = _reference(kernel, noise, X, target, Xt)
    model = SparseOnlineGP(kernel=kernel, noise=noise, capacity=None)
    for sl in (slice(0, 1), slice(1, 2), slice(2, 17), slice(17, 60), slice(60, None)):
        model.partial_fit(X[sl], target[sl])
    m2, s2 = model.predict(Xt, return_std=True)
    np.testing.assert_allclose(m2, mean, atol=1e-8, rtol=0)
    np.testing.assert_allclose(s2, std, atol=1e-8, rtol=0)
    # the full-GP matrices themselves: alpha = (K + s2 I)^-1 y, C = -(K + s2 I)^-1
    Kn = kernel(X) + noise * np.eye(len(X))
    # basis order equals insertion order when nothing was deleted
    np.testing.assert_array_equal(model.basis_vectors_, X)
    np.testing.assert_allclose(model.C_, -np.linalg.inv(Kn), atol=1e-8)
    np.testing.assert_allclose(model.alpha_, np.linalg.solve(Kn, target), atol=1e-8)


def test_deletion_of_the_new_point_equals_the_projection_update():
    """Csató & Opper (2002), Sec. 4: a full update followed by the KL-optimal removal of the
    new basis vector gives the same posterior as the projected (sparse) update."""
    rng = np.random.default_rng(1)
    X = rng.uniform(-2, 2, (15, 2))
    Y = rng.standard_normal((15, 3))
    kernel = KERNELS["c*rbf-aniso"]
    full = SparseOnlineGP(kernel, noise=0.1, capacity=None, refresh_every=None).fit(X[:14], Y[:14])
    proj = SparseOnlineGP(kernel, noise=0.1, capacity=None, refresh_every=None).fit(X[:14], Y[:14])
    full.partial_fit(X[14:], Y[14:])
    assert full.n_basis_ == 15
    full._delete(full.n_basis_ - 1)  # the newest basis vector sits in the last slot
    proj._eps = 1.0  # force the projection branch for the last point
    proj.partial_fit(X[14:], Y[14:])
    assert proj.n_basis_ == 14
    np.testing.assert_allclose(full.alpha_, proj.alpha_, atol=1e-10)
    np.testing.assert_allclose(full.C_, proj.C_, atol=1e-10)
    np.testing.assert_allclose(full.Q_, proj.Q_, atol=1e-10)


@pytest.mark.parametrize("refresh_every", [None, 500], ids=["recursive-Q", "refreshed-Q"])
def test_invariants_under_pruning_over_10k_updates(refresh_every):
    rng = np.random.default_rng(7)
    X = rng.uniform(-3, 3, (10_000, 3))
    Y = np.c_[np.sin(X[:, 0]) * np.cos(X[:, 1]), X[:, 2] ** 2] + 0.1 * rng.standard_normal(
        (10_000, 2)
    )
    kernel = ConstantKernel(1.0) * RBF([1.0, 1.5, 0.8])
    model = SparseOnlineGP(kernel, noise=0.05, capacity=20, refresh_every=refresh_every)
    for start in range(0, 10_000, 1000):
        model.partial_fit(X[start : start + 1000], Y[start : start + 1000])
        C, Q, A = model.C_, model.Q_, model.alpha_
        B = model.basis_vectors_
        assert model.n_basis_ == 20
        assert np.all(np.isfinite(C)) and np.all(np.isfinite(Q)) and np.all(np.isfinite(A))
        np.testing.assert_array_equal(C, C.T)
        np.testing.assert_array_equal(Q, Q.T)
        assert np.all(np.diag(Q + C) > 0)
        Kinv = np.linalg.inv(kernel(B) + 1e-10 * np.eye(20))
        np.testing.assert_allclose(Q, Kinv, atol=1e-6 * np.abs(Kinv).max(), rtol=0)
        # C is negative definite with pruning too (the latent variance is below the prior)
        assert np.linalg.eigvalsh(C).max() < 0
    assert model.n_deleted_ > 0 and model.n_seen_ == 10_000
    # the sparse model still regresses: compare with the noiseless targets on fresh points
    Xt = rng.uniform(-2.5, 2.5, (500, 3))
    truth = np.c_[np.sin(Xt[:, 0]) * np.cos(Xt[:, 1]), Xt[:, 2] ** 2]
    mean, std = model.predict(Xt, return_std=True)
    assert np.all(std >= 0) and np.all(np.isfinite(mean))
    assert np.corrcoef(mean[:, 0], truth[:, 0])[0, 1] > 0.5


def test_duplicate_inputs_do_not_grow_the_basis():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((1, 4))
    X = np.repeat(x, 50, axis=0)
    y = rng.standard_normal(50)
    model = SparseOnlineGP(noise=0.1, capacity=10).fit(X, y)
    assert model.n_basis_ == 1
    assert np.all(np.isfinite(model.C_)) and np.all(np.isfinite(model.Q_))
    # 50 noisy observations of one input: the posterior at x is the full-GP one
    ref = GaussianProcessRegressor(
        kernel=ConstantKernel(1.0) * RBF(1.0), alpha=0.1, optimizer=None
    ).fit(X + 1e-4 * rng.standard_normal(X.shape), y)
    m_ref, s_ref = ref.predict(x, return_std=True)
    m, s = model.predict(x, return_std=True)
    np.testing.assert_allclose(m, m_ref, atol=1e-3)
    np.testing.assert_allclose(s, s_ref, atol=1e-3)
    # a duplicate of a basis vector later in a stream is projected as well
    X2 = np.r_[rng.standard_normal((5, 4)), X[:3]]
    model2 = SparseOnlineGP(noise=0.1, capacity=10).fit(X2, np.zeros(8))
    assert model2.n_basis_ == 6


def test_fit_resets_and_pickle_round_trip():
    X, y, Y, Xt = _data(n=300, seed=4)
    model = SparseOnlineGP(capacity=25).fit(X, Y)
    first = model.predict(Xt)
    model.fit(X[:10], Y[:10])
    assert model.n_seen_ == 10
    model.fit(X, Y)
    np.testing.assert_array_equal(model.predict(Xt), first)
    clone = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(clone.predict(Xt), first)
    # a restored model keeps streaming exactly like the original
    model.partial_fit(Xt, np.zeros((len(Xt), 3)))
    clone.partial_fit(Xt, np.zeros((len(Xt), 3)))
    np.testing.assert_allclose(clone.predict(X), model.predict(X), atol=1e-12)


def test_bad_input_raises_clear_errors():
    X, y, Y, Xt = _data(n=20)
    with pytest.raises(ValueError, match="noise must be finite and > 0"):
        SparseOnlineGP(noise=0.0).fit(X, y)
    with pytest.raises(ValueError, match="capacity must be a positive integer"):
        SparseOnlineGP(capacity=0).fit(X, y)
    with pytest.raises(ValueError, match="novelty_threshold must be finite and > 0"):
        SparseOnlineGP(novelty_threshold=0).fit(X, y)
    with pytest.raises(TypeError, match="kernel must be a sklearn"):
        SparseOnlineGP(kernel="rbf").fit(X, y)
    model = SparseOnlineGP().fit(X, Y)
    with pytest.raises(ValueError, match="X has 3 features"):
        model.predict(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="y has 1 outputs"):
        model.partial_fit(X, y)
    with pytest.raises(ValueError, match="NaN"):
        SparseOnlineGP().fit(np.r_[X[:-1], [[np.nan, 0.0]]], y)


def test_evidence_matches_sklearn_and_its_optimum():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((60, 3))
    Y = np.sign(rng.standard_normal((60, 4)))
    for kernel in (
        ConstantKernel(1.0) * RBF(np.ones(3)) + WhiteKernel(0.1),  # fast gradient
        RBF(0.5) + WhiteKernel(0.2),  # fast gradient, isotropic, no constant
        Matern(1.0) + WhiteKernel(0.1),  # generic gradient
    ):
        gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None).fit(X, Y)
        theta = kernel.theta + 0.3
        ref, ref_grad = gpr.log_marginal_likelihood(theta, eval_gradient=True)
        ours, grad = log_marginal_likelihood(theta, kernel, X, Y)
        np.testing.assert_allclose(ours, ref, rtol=1e-10)
        np.testing.assert_allclose(grad, ref_grad, rtol=1e-8, atol=1e-9)
    kernel = ConstantKernel(1.0) * RBF(np.ones(3)) + WhiteKernel(0.1)
    fitted, lml = maximize_evidence(kernel, X, Y)
    gpr = GaussianProcessRegressor(kernel, alpha=1e-10, random_state=0).fit(X, Y)
    np.testing.assert_allclose(lml, gpr.log_marginal_likelihood_value_, rtol=1e-6)


def test_lookahead_deletion_equals_the_literal_full_update_then_delete():
    """The O(m k) pre-update KL scores pick the same victim as scoring after the update,
    and projecting instead of adding-then-deleting the new point changes nothing."""
    rng = np.random.default_rng(11)
    X = rng.uniform(-3, 3, (3000, 3))
    Y = np.sign(rng.standard_normal((3000, 4)))
    kernel = ConstantKernel(1.0) * RBF([1.0, 1.5, 0.8])
    fast = SparseOnlineGP(kernel, noise=0.05, capacity=30).fit(X, Y)
    literal = SparseOnlineGP(kernel, noise=0.05, capacity=30)
    literal._lookahead = False
    literal.fit(X, Y)
    assert fast.n_deleted_ == literal.n_deleted_ > 0
    np.testing.assert_allclose(np.sort(fast.basis_vectors_, axis=0),
                               np.sort(literal.basis_vectors_, axis=0), atol=0)
    Xt = rng.uniform(-3, 3, (200, 3))
    m1, s1 = fast.predict(Xt, return_std=True)
    m2, s2 = literal.predict(Xt, return_std=True)
    np.testing.assert_allclose(m1, m2, atol=1e-8)
    np.testing.assert_allclose(s1, s2, atol=1e-8)


@parametrize_with_checks([SparseOnlineGP(capacity=30)])
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def _line_trajectories(n_traj=40, length=40, seed=2):
    """Teleoperation-like way points: each trajectory drives a straight line at constant
    joystick input (6-D q-like features), 40 way points each."""
    rng = np.random.default_rng(seed)
    trajs = []
    for _ in range(n_traj):
        start, end = rng.uniform(-2, 2, (2, 3))
        pos = start + (end - start) * np.linspace(0, 1, length)[:, None]
        u = np.repeat(rng.choice([-1.0, 0.0, 1.0], (1, 3)), length, axis=0)
        trajs.append(np.c_[pos, u])
    return np.concatenate(trajs)


def test_dense_trajectory_points_stay_close_to_the_full_gp(seed=4):
    """Nearly dependent way points make cond(K_BB) > 1e15, where the recursive Q loses its
    accuracy (how fast depends on the BLAS kernel's rounding). With the adaptive exact refresh
    (the default) the model stays finite and close to the full GP whatever the rounding: the
    remaining error is the sparse approximation's (measured 0.002-0.009 in the mean across
    OpenBLAS kernels, against the bound 0.03 asserted here)."""
    X = _line_trajectories(seed=seed)
    X = X[np.random.default_rng(seed).permutation(len(X))]
    Y = np.sign(np.sin(X[:, :3].sum(axis=1)))[:, None] * np.array([1.0, -1.0])
    kernel = ConstantKernel(0.5) * RBF([1.7, 1.8, 2.1, 0.4, 3.2, 2.0])  # evidence-fit-like
    model = SparseOnlineGP(kernel, noise=1e-3, capacity=None).fit(X, Y)
    assert model.n_deleted_ == 0
    assert np.all(np.diag(model.Q_ + model.C_) > 0)
    Xt = _line_trajectories(seed=seed) + 0.02 * np.random.default_rng(5).standard_normal(X.shape)
    ref = GaussianProcessRegressor(kernel, alpha=1e-3, optimizer=None).fit(X, Y)
    m_ref, s_ref = ref.predict(Xt, return_std=True)
    mean, std = model.predict(Xt, return_std=True)
    np.testing.assert_allclose(mean, m_ref, atol=0.03)  # sparse approximation of +-1 labels
    np.testing.assert_allclose(std, s_ref, atol=1e-3)


def _with_q_error(model, x):
    """Add to the model's recursive Q an error that raises k(x)^T Q k(x) by 2 k(x, x): the
    computed novelty of ``x`` is then about -2 k(x, x) whatever the rounding, far below the
    refresh trigger (-refresh_tolerance * novelty_threshold * k(x, x)). A stand-in, of a known
    size, for the error the recursion accumulates on an ill-conditioned basis."""
    k = np.zeros(model._Q.slots)
    k[: model.n_basis_] = model.kernel_(x, model.basis_vectors_)[0]
    model._Q.add(np.sqrt(2.0 * float(model.kernel_.diag(x)[0])) * k / (k @ k), 1.0)
    model._q_dirty = True  # the recursion changed Q since the last exact refresh


@pytest.mark.parametrize("refresh_tolerance", [1e-2, None], ids=["adaptive", "pure-recursion"])
def test_adaptive_refresh_repairs_an_inaccurate_q(refresh_tolerance):
    """By construction, not by rounding: with an error of known size in Q, the adaptive refresh
    detects the impossible negative novelty, recomputes Q and takes the point in exactly as the
    full GP does; the pure recursion mis-decides the novelty test (the point is projected with a
    wrong e_hat) and its predictions are off by O(1)."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-3, 3, (30, 2))
    y = np.sin(X[:, 0]) + np.cos(X[:, 1])
    x_new = np.array([[0.25, -0.4]])  # true novelty 0.025 k(x, x): a full update in exact terms
    y_new = np.sin(x_new[:, 0]) + np.cos(x_new[:, 1])
    kernel, noise = ConstantKernel(1.0) * RBF([1.0, 1.0]), 0.01
    Xt = rng.uniform(-3, 3, (50, 2))
    ref = GaussianProcessRegressor(kernel, alpha=noise, optimizer=None)
    m_ref, s_ref = ref.fit(np.r_[X, x_new], np.r_[y, y_new]).predict(Xt, return_std=True)
    model = SparseOnlineGP(kernel, noise=noise, capacity=None, refresh_every=None,
                           refresh_tolerance=refresh_tolerance).fit(X, y)
    _with_q_error(model, x_new)
    refreshes = model.n_refreshes_
    model.partial_fit(x_new, y_new)
    mean, std = model.predict(Xt, return_std=True)
    if refresh_tolerance is None:
        assert model.n_refreshes_ == refreshes and model.n_basis_ == len(X)  # projected
        assert np.abs(mean - m_ref).max() > 0.1  # measured 0.85
    else:
        assert model.n_refreshes_ == refreshes + 1 and model.n_basis_ == len(X) + 1
        np.testing.assert_allclose(mean, m_ref, atol=1e-8, rtol=0)
        np.testing.assert_allclose(std, s_ref, atol=1e-8, rtol=0)


def test_bad_refresh_tolerance_raises():
    X, y, _, _ = _data(n=20)
    with pytest.raises(ValueError, match="refresh_tolerance must be finite and > 0"):
        SparseOnlineGP(refresh_tolerance=-1.0).fit(X, y)
