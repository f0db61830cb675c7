"""Learned operators: an SB3 policy as an operator, behaviour cloning from recorded demonstrations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.utils.estimator_checks import parametrize_with_checks

import sa_gym  # noqa: F401
from sa_gym.operators import (
    BehaviourCloningOperator,
    HumanProfile,
    PolicyOperator,
    indoor_features,
    laser_summary,
    make_operator,
    rollout,
)
from sa_gym.operators.learned import infer_algorithm

torch = pytest.importorskip("torch")
sb3 = pytest.importorskip("stable_baselines3")


# -- PolicyOperator ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def indoor_env():
    env = gym.make("sa_gym/ObjectInspection-v0")
    yield env
    env.close()


@pytest.fixture(scope="module")
def saved_ppo(indoor_env, tmp_path_factory):
    model = sb3.PPO("MultiInputPolicy", indoor_env, n_steps=64, batch_size=64, seed=0, device="cpu")
    path = tmp_path_factory.mktemp("models") / "ppo_indoor.zip"
    model.save(path)
    return model, path


def test_policy_operator_loads_and_matches_predict(indoor_env, saved_ppo):
    model, path = saved_ppo
    assert infer_algorithm(path) == "PPO"
    for op in (PolicyOperator(path), PolicyOperator(str(path), algorithm="PPO"), PolicyOperator(path, algorithm=sb3.PPO),
               PolicyOperator(model)):
        obs, info = indoor_env.reset(seed=0)
        op.reset(seed=0)
        for _ in range(5):
            u = op.act(obs, info)
            want, _ = model.predict(obs, deterministic=True)
            np.testing.assert_allclose(u, want, atol=1e-6)
            assert u.shape == (3,) and np.all(np.abs(u) <= 1.0)
            obs, *_, info = indoor_env.step(u)


def test_policy_operator_sampling_is_seeded_and_leaves_global_rng(indoor_env, saved_ppo):
    _, path = saved_ppo
    op = PolicyOperator(path, deterministic=False)
    obs, info = indoor_env.reset(seed=1)

    def actions(seed):
        op.reset(seed=seed)
        return np.array([op.act(obs, info) for _ in range(6)])

    state = torch.get_rng_state()
    a, b, c = actions(3), actions(3), actions(4)
    assert torch.equal(state, torch.get_rng_state())
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert not np.allclose(a[0], a[1])  # it really samples


@pytest.mark.parametrize("algo", ["SAC", "A2C", "TD3"])
def test_infer_algorithm_of_other_saved_models(tmp_path, algo):
    cls = getattr(sb3, algo)
    kwargs = {"buffer_size": 100, "learning_starts": 10} if algo in ("SAC", "TD3") else {"n_steps": 8}
    model = cls("MlpPolicy", "Pendulum-v1", device="cpu", seed=0, **kwargs)
    model.save(tmp_path / "m.zip")
    assert infer_algorithm(tmp_path / "m.zip") == algo
    op = PolicyOperator(tmp_path / "m.zip")
    assert op.algorithm == algo
    obs = np.zeros(3, dtype=np.float32)
    np.testing.assert_allclose(op.act(obs, {}), model.predict(obs, deterministic=True)[0], atol=1e-6)
    # observation_fn builds the policy's input from (obs, info)
    seen = []
    op = PolicyOperator(model, observation_fn=lambda o, i: seen.append(i) or np.asarray(i["x"], np.float32))
    x = np.array([1.0, 0.0, 0.5], np.float32)
    np.testing.assert_allclose(op.act(obs, {"x": x}), model.predict(x, deterministic=True)[0], atol=1e-6)
    assert seen == [{"x": x}]


def test_policy_operator_errors(tmp_path):
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"is not a stable-baselines3 model archive"):
        PolicyOperator(tmp_path / "junk.zip")
    with pytest.raises(FileNotFoundError, match=r"no saved model"):
        PolicyOperator(tmp_path / "missing.zip")
    with pytest.raises(ValueError, match=r"algorithm='PPQ' is not a stable-baselines3 algorithm"):
        PolicyOperator(tmp_path / "junk.zip", algorithm="PPQ")
    with pytest.raises(TypeError, match=r"must be a saved model path or an object with\s+predict"):
        PolicyOperator(42)


# -- behaviour cloning --------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
@parametrize_with_checks([BehaviourCloningOperator(), BehaviourCloningOperator(regressor="mlp", max_iter=50,
                                                                                 random_state=0)])
def test_sklearn_contract(estimator, check):
    check(estimator)


def test_laser_summary_and_features_by_hand():
    laser = np.arange(16, dtype=float)[None] / 2.0  # 0, 0.5, ..., 7.5
    np.testing.assert_array_equal(laser_summary(laser, sectors=4, clip=3.0), [[0.0, 2.0, 3.0, 3.0]])
    f = indoor_features(np.full((1, 16), 5.0), [[0.1, 0.2, 0.3]], [[3.0, 4.0]], ["OB"], laser_sectors=2)
    np.testing.assert_allclose(f[0, :5], [3.0, 4.0, 5.0, 0.6, 0.8])
    np.testing.assert_allclose(f[0, 5:7], [3.0, 3.0])
    np.testing.assert_allclose(f[0, 7:10], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(f[0, 10:], [0, 0, 0, 1, 0, 0, 0])  # DC OI WF OB WI RD GC
    with pytest.raises(ValueError, match=r"task codes \['XX'\] are unknown"):
        indoor_features(np.ones((1, 16)), np.ones((1, 3)), np.ones((1, 2)), ["XX"])
    with pytest.raises(ValueError, match=r"laser_sectors=40 must be between 1 and the number of beams \(16\)"):
        laser_summary(laser, sectors=40)


def _demos(env, seeds, profile="expert"):
    op = make_operator(env, profile)
    data = {"laser": [], "velocity": [], "target_point": [], "task": []}
    cmds = []
    for s in seeds:
        obs, info = env.reset(seed=s)
        op.reset(seed=s)
        done = False
        while not done:
            u = op.act(obs, info)
            data["laser"].append(obs["laser"])
            data["velocity"].append(obs["velocity"])
            data["target_point"].append(info["intent"]["target_point"])
            data["task"].append(info["intent"]["task"])
            cmds.append(u)
            obs, _, term, trunc, info = env.step(u)
            done = term or trunc
    return {k: np.asarray(v) for k, v in data.items()}, np.asarray(cmds)


def test_one_nearest_neighbour_reproduces_its_demonstrations(indoor_env):
    obs, cmds = _demos(indoor_env, [0])
    bc = BehaviourCloningOperator(n_neighbors=1).fit(obs, cmds)
    np.testing.assert_allclose(bc.predict(obs), np.clip(cmds, -1, 1), atol=1e-6)
    assert bc.uses_task_ and bc.n_features_in_ == 2 + 3 + 8 + 3 + 7


def test_cloned_expert_does_the_task(indoor_env):
    """KNN behaviour cloning of 12 expert inspections circles unseen objects / starts."""
    obs, cmds = _demos(indoor_env, range(12))
    bc = BehaviourCloningOperator(n_neighbors=5).fit(obs, cmds)
    idle = rollout(indoor_env, _Zero(), seed=100)
    res = [rollout(indoor_env, bc, seed=100 + s) for s in range(3)]
    assert not idle["success"]
    assert sum(r["success"] for r in res) >= 2, res


class _Zero:
    def reset(self, seed=None):
        pass

    def act(self, obs, info):
        return np.zeros(3, dtype=np.float32)


def test_fit_dataset_from_the_recorder(indoor_env):
    from sa_gym.wrappers.recorder import DemonstrationRecorder

    env = DemonstrationRecorder(gym.make("sa_gym/WallFollowing-v0"))
    op = make_operator(env, "expert")
    for s in range(2):
        rollout(env, op, seed=s)
    dataset = env.dataset()
    bc = BehaviourCloningOperator(n_neighbors=1).fit_dataset(dataset)
    ep = dataset[0]
    n = len(ep.actions)
    pred = bc.predict({"laser": ep.observations["laser"][:n], "velocity": ep.observations["velocity"][:n],
                       "target_point": ep.ground_truth["target_point"][:n]}, tasks=ep.ground_truth["task"][:n])
    np.testing.assert_allclose(pred, ep.actions, atol=1e-6)
    env.close()


def test_behaviour_cloning_errors_and_profile(indoor_env):
    obs, info = indoor_env.reset(seed=0)
    with pytest.raises(NotFittedError):
        BehaviourCloningOperator().act(obs, info)
    X = {"laser": np.ones((4, 180)), "velocity": np.zeros((4, 3))}
    with pytest.raises(ValueError, match=r"observations is missing \['target_point \(or target_points=...\)'\]"):
        BehaviourCloningOperator().fit(X, np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"regressor='svm' is unknown; use one of \['knn', 'mlp'\]"):
        BehaviourCloningOperator(regressor="svm").fit(X, np.zeros((4, 3)), target_points=np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"inconsistent numbers of samples|must share N rows"):
        BehaviourCloningOperator().fit(X, np.zeros((3, 3)), target_points=np.zeros((4, 2)))
    bc = BehaviourCloningOperator(profile=HumanProfile(name="late", reaction_delay=0.4)).fit(
        {**X, "task": np.array(["OI"] * 4)}, np.full((4, 3), 0.5), target_points=np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"fitted with task codes; pass tasks="):
        bc.predict(X, target_points=np.zeros((4, 2)))
    bc.reset(seed=0)
    first = [bc.act(obs, info) for _ in range(6)]
    np.testing.assert_array_equal(first[:4], 0.0)  # 0.4 s of reaction delay, then the clone's command
    np.testing.assert_allclose(first[4:], 0.5)
