"""SVMBaseline: grid search, refit, CV splitting and errors."""

import pickle
import warnings

import joblib
import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from sa_gym.learning.svm import SVMBaseline, make_svm_pipeline


def _data(n_per=60, seed=0):
    rng = np.random.default_rng(seed)
    centers = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 30.0], [0.0, 3.0, -30.0]])
    y = np.repeat(np.arange(3), n_per)
    X = centers[y] + rng.standard_normal((len(y), 3)) * [1.0, 1.0, 10.0]
    return X, y


def test_single_grid_point_equals_plain_libsvm_pipeline():
    X, y = _data()
    model = SVMBaseline(C_grid=[3.0], gamma_grid=[0.2], random_state=0).fit(X, y)
    assert model.best_params_ == {"C": 3.0, "gamma": 0.2}
    seed = np.random.RandomState(0)
    seed.randint(2**31 - 1)  # the CV shuffling draw
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        ref = make_pipeline(
            StandardScaler(),
            SVC(kernel="rbf", C=3.0, gamma=0.2, probability=True,
                random_state=seed.randint(2**31 - 1)),
        ).fit(X, y)
    np.testing.assert_array_equal(model.predict(X), ref.predict(X))
    np.testing.assert_allclose(model.predict_proba(X), ref.predict_proba(X), atol=1e-12)
    assert model.n_support_ == ref[-1].n_support_.sum()
    np.testing.assert_array_equal(model.n_support_per_class_, ref[-1].n_support_)


def test_grid_search_rejects_a_useless_candidate():
    X, y = _data()
    # gamma = 1e4 memorises: k(x, x_i) ~ 0 off the training points, poor CV accuracy
    model = SVMBaseline(C_grid=[10.0], gamma_grid=[1e4, 0.3], random_state=0).fit(X, y)
    assert model.best_params_["gamma"] == 0.3
    assert model.best_score_ > 0.9
    scores = model.cv_results_["mean_test_score"]
    assert scores.shape == (2,) and scores.min() < scores.max() - 0.2
    P = model.predict_proba(X)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-12)
    assert np.mean(model.predict(X) == y) > 0.9


def test_groups_use_group_kfold_and_subsample_is_stratified():
    X, y = _data(n_per=100)
    groups = np.arange(len(y)) // 20  # 15 "trajectories" of 20 way points
    model = SVMBaseline(C_grid=[1.0], gamma_grid=[0.1], cv=3, n_grid_samples=90,
                        random_state=1)
    idx = model._subsample(y, groups, np.random.RandomState(0))
    assert np.bincount(y[idx]).tolist() == [30, 30, 30]
    model.fit(X, y, groups=groups)
    assert "split2_test_score" in model.cv_results_
    with pytest.raises(ValueError, match="fewer than cv=3"):
        SVMBaseline(C_grid=[1.0], gamma_grid=[0.1]).fit(X, y, groups=np.arange(len(y)) % 2)


def test_sigmoid_probabilities_and_pickle():
    X, y = _data()
    model = SVMBaseline(C_grid=[1.0], gamma_grid=[0.3], probability_method="sigmoid",
                        random_state=0).fit(X, y)
    P = model.predict_proba(X)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-12)
    assert model.n_support_ > 0
    restored = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(restored.predict_proba(X), P)
    assert model.decision_function(X).shape == (len(X), 3)


def test_bad_input_raises_clear_errors():
    X, y = _data(n_per=10)
    with pytest.raises(ValueError, match="at least 2 classes; got 1 class"):
        SVMBaseline().fit(X, np.zeros(len(X)))
    with pytest.raises(ValueError, match="C_grid must be a non-empty sequence"):
        SVMBaseline(C_grid=[]).fit(X, y)
    with pytest.raises(ValueError, match="probability_method must be one of"):
        SVMBaseline(probability_method="platt").fit(X, y)
    with pytest.raises(ValueError, match="probability_method must be one of"):
        make_svm_pipeline(probability_method="platt")
    with pytest.raises(ValueError, match="groups must have one entry per sample"):
        SVMBaseline().fit(X, y, groups=[1, 2])
    model = SVMBaseline(C_grid=[1.0], gamma_grid=[0.3]).fit(X, y)
    with pytest.raises(ValueError, match="X has 2 features"):
        model.predict(X[:, :2])
    with pytest.raises(ValueError, match="NaN"):
        model.predict_proba(np.full((1, 3), np.nan))


def test_unfitted_and_read_only_memory_mapped_models(tmp_path):
    X, y = _data(n_per=20)
    with pytest.raises(NotFittedError, match="not fitted yet"):
        SVMBaseline().predict(X)
    model = SVMBaseline(C_grid=[1.0], gamma_grid=[0.3], random_state=0).fit(X, y)
    joblib.dump(model, tmp_path / "svm.joblib")
    # a read-only memory-mapped load: LIBSVM's predict_proba used to refuse its arrays
    # ("buffer source array is read-only")
    loaded = joblib.load(tmp_path / "svm.joblib", mmap_mode="r")
    np.testing.assert_array_equal(loaded.predict_proba(X), model.predict_proba(X))
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
