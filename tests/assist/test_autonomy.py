"""ClusterCommandModel (GMR of the command on the target point per motion cluster) and the
intended-trajectory rollout, against closed-form Gaussian conditionals and kinematics."""

from __future__ import annotations

import math
import pickle
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from sklearn.base import BaseEstimator

from sa_gym.assist.autonomy import ClusterCommandModel, predict_trajectory


def _random_spd(rng, d=6, scale=0.3):
    A = rng.normal(size=(d, d)) * scale
    return A @ A.T + 0.05 * np.eye(d)


@pytest.fixture(scope="module")
def mixture():
    rng = np.random.default_rng(0)
    K = 3
    return SimpleNamespace(weights_=np.array([0.5, 0.3, 0.2]),
                           means_=rng.normal(size=(K, 6)) * 0.5,
                           covariances_=np.stack([_random_spd(rng) for _ in range(K)]))


def _conditional_mean(mu, S, s):
    """E[u | s] of one Gaussian over q with s = dims (0, 1), u = dims (3, 4, 5), theta (2)
    marginalised: mu_u + S_us inv(S_ss) (s - mu_s)."""
    i, o = [0, 1], [3, 4, 5]
    return mu[o] + S[np.ix_(o, i)] @ np.linalg.solve(S[np.ix_(i, i)], s - mu[i])


def test_cluster_conditional_equals_closed_form(mixture):
    m = ClusterCommandModel.from_mixture(mixture, reg_covar=0.0, max_command=100.0)
    s = np.array([0.3, -0.2])
    for k in range(3):
        want = _conditional_mean(mixture.means_[k], mixture.covariances_[k], s)
        np.testing.assert_allclose(m.predict(s, cluster=k), want, rtol=1e-10, atol=1e-12)


def test_proba_weighting_is_the_weighted_sum_and_argmax_the_top_cluster(mixture):
    m = ClusterCommandModel.from_mixture(mixture, reg_covar=0.0, max_command=100.0)
    s = np.array([[0.1, 0.4], [-0.5, 0.2]])
    p = np.array([0.2, 0.5, 0.3])
    per = np.stack([[_conditional_mean(mixture.means_[k], mixture.covariances_[k], x) for k in range(3)] for x in s])
    np.testing.assert_allclose(m.predict(s, cluster_proba=p), np.einsum("k,nky->ny", p, per), rtol=1e-10)
    arg = ClusterCommandModel.from_mixture(mixture, weighting="argmax", reg_covar=0.0, max_command=100.0)
    np.testing.assert_allclose(arg.predict(s, cluster_proba=p), per[:, 1], rtol=1e-10)


def test_proba_x_gmr_weights_by_target_point_density(mixture):
    m = ClusterCommandModel.from_mixture(mixture, weighting="proba_x_gmr", reg_covar=0.0)
    s = np.array([0.2, -0.1])
    p = np.array([0.6, 0.1, 0.3])
    dens = np.array([mixture.weights_[k] * multivariate_normal(mixture.means_[k][:2],
                                                               mixture.covariances_[k][:2, :2]).pdf(s)
                     for k in range(3)])
    want = p * dens / np.sum(p * dens)
    np.testing.assert_allclose(m.cluster_weights(s[None], cluster_proba=p)[0], want, rtol=1e-9)
    # no probabilities: plain GMR responsibilities
    np.testing.assert_allclose(m.cluster_weights(s[None])[0], dens / dens.sum(), rtol=1e-9)


def test_fit_recovers_a_linear_command_law():
    rng = np.random.default_rng(1)
    n = 4000
    X, y = [], []
    laws = {0: (np.array([[0.5, 0.0], [0.0, 0.3], [0.0, 0.8]]), np.array([0.2, 0.0, -0.1])),
            1: (np.array([[-0.2, 0.1], [0.4, 0.0], [0.0, -0.5]]), np.array([0.0, 0.3, 0.2]))}
    for c, (A, b) in laws.items():
        s = rng.normal(size=(n, 2)) * 0.5 + (1.5 if c else -1.0)
        u = s @ A.T + b + rng.normal(size=(n, 3)) * 0.02
        theta = rng.normal(size=n)
        X.append(np.column_stack([s, theta, u]))
        y.append(np.full(n, c))
    m = ClusterCommandModel(max_command=100.0).fit(np.concatenate(X), np.concatenate(y))
    np.testing.assert_array_equal(m.classes_, [0, 1])
    for c, (A, b) in laws.items():
        s = np.array([0.2, -0.3]) + (1.5 if c else -1.0)
        np.testing.assert_allclose(m.predict(s, cluster=c), A @ s + b, atol=0.01)


def test_command_is_clipped_to_the_joystick():
    mix = SimpleNamespace(weights_=np.array([1.0]), means_=np.array([[0, 0, 0, 3.0, 4.0, -2.0]]),
                          covariances_=np.eye(6)[None])
    u = ClusterCommandModel.from_mixture(mix).predict(np.zeros(2), cluster=0)
    np.testing.assert_allclose(u, [0.6, 0.8, -1.0], atol=1e-12)


class _StubRecognizer(BaseEstimator):
    """What from_recognizer reads of a fitted TaskRecognizer."""

    def __init__(self, mixture=None, width=6):
        self.mixture = mixture
        self.width = width

    def fit(self):
        self.classifier_, self.classes_, self.clusterer_ = object(), np.array([0, 1, 2]), self.mixture
        self.n_features_in_ = self.width
        self.X_ = np.random.default_rng(2).normal(size=(30, 6))
        self.y_ = np.arange(30) % 3
        return self


def _stub_recognizer(mixture, width=6):
    return _StubRecognizer(mixture, width).fit()


def test_from_recognizer_uses_the_dpgmm_gaussians_or_the_data(mixture):
    rec = _stub_recognizer(mixture)
    m = ClusterCommandModel.from_recognizer(rec)
    assert m.source_ == "clusterer"
    np.testing.assert_array_equal(m.means_, mixture.means_)
    d = ClusterCommandModel.from_recognizer(rec, source="data")
    assert d.source_ == "data"
    np.testing.assert_allclose(d.means_[1], rec.X_[rec.y_ == 1].mean(axis=0))
    rec_nolabels = _stub_recognizer(None)
    assert ClusterCommandModel.from_recognizer(rec_nolabels).source_ == "data"
    with pytest.raises(ValueError, match="source='clusterer' needs"):
        ClusterCommandModel.from_recognizer(rec_nolabels, source="clusterer")
    with pytest.raises(ValueError, match="fitted on 4 features"):
        ClusterCommandModel.from_recognizer(_stub_recognizer(mixture, width=4))


def test_bad_input(mixture):
    m = ClusterCommandModel.from_mixture(mixture)
    with pytest.raises(ValueError, match=r"cluster_proba must have shape \(1, 3\)"):
        m.predict(np.zeros(2), cluster_proba=np.ones(4))
    with pytest.raises(ValueError, match="target_points must be"):
        m.predict(np.zeros(3))
    with pytest.raises(ValueError, match="not one of the model's clusters"):
        m.predict(np.zeros(2), cluster=7)
    with pytest.raises(ValueError, match="weighting='soft'"):
        ClusterCommandModel.from_mixture(mixture, weighting="soft")
    with pytest.raises(ValueError, match=r"means of shape \(1, 4\)"):
        ClusterCommandModel.from_mixture(SimpleNamespace(weights_=np.ones(1), means_=np.zeros((1, 4)),
                                                         covariances_=np.eye(4)[None]))
    with pytest.raises(ValueError, match="not fitted"):
        ClusterCommandModel().predict(np.zeros(2))


def test_pickles(mixture):
    m = ClusterCommandModel.from_mixture(mixture)
    m2 = pickle.loads(pickle.dumps(m))
    s, p = np.array([0.3, 0.1]), np.array([0.2, 0.2, 0.6])
    np.testing.assert_array_equal(m.predict(s, cluster_proba=p), m2.predict(s, cluster_proba=p))


def _constant_model(u):
    # command independent of the target point: zero cross-covariance between u and s
    return ClusterCommandModel.from_mixture(SimpleNamespace(
        weights_=np.ones(1), means_=np.array([[0, 0, 0, *u]]), covariances_=np.eye(6)[None]))


def test_trajectory_straight_and_circular_motion():
    tr = predict_trajectory(_constant_model([1.0, 0.0, 0.0]), np.array([3.0, 0.0]), cluster=0, horizon=10)
    np.testing.assert_allclose(tr.poses[:, 0], 0.05 * np.arange(11), atol=1e-12)  # 0.5 m/s for 0.1 s
    np.testing.assert_allclose(tr.poses[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.target_points[-1], [2.5, 0.0], atol=1e-12)
    # v_x and omega: an arc of radius v / w = 0.25 / 0.5 m (Euler substeps: approximate)
    tr = predict_trajectory(_constant_model([0.5, 0.0, 0.5]), np.array([1.0, 1.0]), cluster=0, horizon=40,
                            n_substeps=50)
    T = 4.0
    R, w = 0.5, 0.5
    np.testing.assert_allclose(tr.poses[-1, :2], [R * math.sin(w * T), R * (1 - math.cos(w * T))], atol=2e-3)
    assert tr.poses[-1, 2] == pytest.approx(w * T, abs=1e-9)
    # the target point seen from the final pose is the fixed target expressed in that frame
    x, y, yaw = tr.poses[-1]
    c, s = math.cos(yaw), math.sin(yaw)
    np.testing.assert_allclose(tr.target_points[-1], [c * (1 - x) + s * (1 - y), -s * (1 - x) + c * (1 - y)],
                               atol=1e-12)
    with pytest.raises(ValueError, match="horizon=0"):
        predict_trajectory(_constant_model([1, 0, 0]), np.zeros(2), horizon=0)


def test_trajectory_heads_for_the_target_with_a_proportional_law():
    # u = 0.5 * s (drive towards the target point): the robot converges to the target
    rng = np.random.default_rng(3)
    s = rng.uniform(-2, 2, size=(3000, 2))
    u = np.column_stack([0.5 * s, np.zeros(len(s))]) + rng.normal(size=(len(s), 3)) * 0.01
    X = np.column_stack([s, np.zeros(len(s)), u])
    m = ClusterCommandModel().fit(X, np.zeros(len(s), int))
    tr = predict_trajectory(m, np.array([1.0, -0.5]), cluster=0, horizon=200)
    np.testing.assert_allclose(tr.poses[-1, :2], [1.0, -0.5], atol=0.02)
