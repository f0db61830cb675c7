"""AssistanceWrapper: blending, telemetry, safety, the alpha = 0 identity, check_env, bad
input, pickling and the life-long loop (unknown pattern -> demonstrations -> partial_fit)."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from sklearn.base import BaseEstimator
from sklearn.linear_model import LogisticRegression

import sa_gym  # noqa: F401
from sa_gym.assist import TaskRecognizer
from sa_gym.assist.arbitration import FixedAlpha, LaserSafety
from sa_gym.assist.autonomy import ClusterCommandModel
from sa_gym.data.collect import collect_demonstrations
from sa_gym.features import task_features
from sa_gym.learning import MotionClusterer, SOGPClassifier
from sa_gym.operators import make_operator
from sa_gym.wrappers import AssistanceWrapper, CommandLatency, DemonstrationRecorder

ENV_ID = "sa_gym/IndoorTeleop-v0"


def _tiny_recognizer(X):
    return TaskRecognizer(
        clusterer=MotionClusterer(truncations=(5, 10), n_restarts=1, max_iter=100, random_state=0),
        classifier=SOGPClassifier(capacity=150, n_hyperparameter_samples=150, refresh_every=50, shuffle=True,
                                  random_state=0),
        random_state=0).fit(X)


@pytest.fixture(scope="module")
def recognizer():
    """Fitted on 2 expert demonstrations each of doorway crossing and object bypass."""
    ds = collect_demonstrations("office", ("DC", "OB"), 2, "expert", seed=3, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # small truncation grid
        return _tiny_recognizer(task_features(ds).X)


def _drive(env, operator, seed, task="DC", steps=60):
    obs, info = env.reset(seed=seed, options={"task": task})
    operator.reset(seed)
    out = [(obs, None, info)]
    for _ in range(steps):
        a = operator.act(obs, info)
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


def test_alpha_zero_rollout_equals_the_unwrapped_one(recognizer):
    bare = gym.make(ENV_ID)
    wrapped = AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration="none")
    a = _drive(bare, make_operator(bare, "novice", seed=0), seed=5, steps=120)
    b = _drive(wrapped, make_operator(wrapped, "novice", seed=0), seed=5, steps=120)
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b):
        assert set(ob) == set(oa) | {"assist"}
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        assert ra == rb
        np.testing.assert_array_equal(ia["candidates"]["points"], ib["candidates"]["points"])
        if ra is not None:
            assert ib["alpha"] == 0.0
            np.testing.assert_array_equal(ib["u_exec"], ib["u_human"])


def test_check_env_passes(recognizer):
    env = AssistanceWrapper(gym.make(ENV_ID).unwrapped, recognizer, arbitration="confidence", safety=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the one accepted warning: the checker notes that it is checking a wrapper
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        check_env(env, skip_render_check=True)


def test_observation_and_telemetry(recognizer):
    K = recognizer.n_clusters_
    env = AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration=FixedAlpha(0.5))
    space = env.observation_space["assist"]
    assert isinstance(space, spaces.Box) and space.shape == (K + 7,)
    obs, info = env.reset(seed=2, options={"task": "DC"})
    parts = env.unpack(obs["assist"])
    np.testing.assert_allclose(parts["proba"], 1.0 / K, rtol=1e-6)
    assert parts["entropy"][0] == 1.0
    cand = info["candidates"]["points"].copy()
    u = np.array([0.4, -0.1, 0.3])
    obs, _, _, _, info = env.step(u)
    assert env.observation_space.contains(obs)
    # the recogniser's own answer on the previous step's candidates and the command given
    rec = recognizer.recognize(cand, u)
    u_auto = env.autonomy.predict(cand[rec.component_index], cluster_proba=rec.cluster_probabilities)
    parts = env.unpack(obs["assist"])
    np.testing.assert_allclose(parts["proba"], rec.cluster_probabilities, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(parts["target"], cand[rec.component_index], rtol=1e-6)
    np.testing.assert_allclose(parts["u_auto"], u_auto, rtol=1e-6, atol=1e-7)
    assert info["component"] == info["candidates"]["ids"][rec.component_index]
    assert info["cluster"] == rec.cluster and info["entropy"] == pytest.approx(rec.normalized_entropy)
    np.testing.assert_allclose(info["u_exec"], 0.5 * u + 0.5 * u_auto, rtol=1e-12)
    np.testing.assert_array_equal(info["u_human"], u)
    # the robot executed the blend (the env records its last command)
    np.testing.assert_allclose(obs["last_command"], np.clip(info["u_exec"], -1, 1), atol=1e-6)


def test_recorder_stores_the_telemetry(recognizer):
    env = DemonstrationRecorder(CommandLatency(AssistanceWrapper(gym.make(ENV_ID), recognizer), delay=2))
    _drive(env, make_operator(env, "expert", seed=1), seed=4, steps=30)
    env.reset(seed=9)  # closes the episode
    ep = env.episodes[-1]
    for key in ("u_human", "u_auto", "u_exec", "alpha", "cluster", "component", "entropy"):
        assert key in ep.infos, key
    # the recorder's action is the operator's; u_human is what reached the robot (2 steps late)
    np.testing.assert_array_equal(ep.infos["u_human"][2:], ep.actions[:-2])
    np.testing.assert_array_equal(ep.executed, ep.infos["u_exec"])
    assert np.all((ep.infos["alpha"] >= 0) & (ep.infos["alpha"] <= 0.6 + 1e-12))


def test_safety_layer_acts_on_the_previous_laser(recognizer):
    env = AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration="none", safety=True)
    obs, _ = env.reset(seed=0)
    layer = LaserSafety()
    for u in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.2], [-1.0, -0.5, 0.0]) * 10:
        want = layer(np.array(u), obs["laser"], env.unwrapped.beam_angles)
        obs, _, term, trunc, info = env.step(np.array(u))
        np.testing.assert_allclose(info["u_exec"], want, rtol=1e-12)
        if term or trunc:
            break


def test_recognize_every_and_max_candidates(recognizer):
    calls = []

    class Spy(TaskRecognizer):
        def recognize(self, target_points, u):
            calls.append(np.asarray(target_points).shape[0])
            return super().recognize(target_points, u)

    spy = pickle.loads(pickle.dumps(recognizer))
    spy.__class__ = Spy
    env = AssistanceWrapper(gym.make(ENV_ID), spy, recognize_every=3, max_candidates=1)
    obs, info = env.reset(seed=1)
    for t in range(7):
        nearest = info["candidates"]["ids"][int(np.argmin(info["candidates"]["distances"]))]
        obs, _, _, _, info = env.step(np.array([0.3, 0.0, 0.1]))
        if t % 3 == 0:  # a recognition step: the only candidate offered is the nearest
            assert info["component"] == nearest
    assert calls == [1, 1, 1]  # steps 0, 3, 6 over the single nearest candidate


def test_pickles_and_continues_identically(recognizer):
    env = AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration="confidence", safety=True)
    env.reset(seed=3)
    twin = pickle.loads(pickle.dumps(env))
    for e in (env, twin):
        e.reset(seed=8)
    for _ in range(20):
        a = np.array([0.5, 0.2, -0.3])
        oa, ra, *_ = env.step(a)
        ob, rb, *_ = twin.step(a)
        assert ra == rb
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])


class _OtherWidth(BaseEstimator):
    """A 'recogniser' whose classifier was fitted on 4 features."""

    def fit(self):
        X = np.random.default_rng(0).normal(size=(20, 4))
        self.classifier_ = LogisticRegression().fit(X, np.arange(20) % 2)
        self.n_features_in_ = 4
        return self

    def recognize(self, target_points, u):  # pragma: no cover - never reached
        raise AssertionError


class _NoCandidatesEnv(gym.Env):
    observation_space = spaces.Dict({"laser": spaces.Box(0, 10, (4,), np.float32)})
    action_space = spaces.Box(-1, 1, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {"laser": np.ones(4, np.float32)}, {}

    def step(self, action):
        return {"laser": np.ones(4, np.float32)}, 0.0, False, False, {}


def test_bad_input(recognizer):
    with pytest.raises(ValueError, match="fitted on features of width 4"):
        AssistanceWrapper(gym.make(ENV_ID), _OtherWidth().fit())
    with pytest.raises(ValueError, match=r"info\['candidates'\].*_NoCandidatesEnv"):
        AssistanceWrapper(_NoCandidatesEnv(), recognizer)
    with pytest.raises(ValueError, match="observation key 'laser' already exists"):
        AssistanceWrapper(gym.make(ENV_ID), recognizer, obs_key="laser")
    with pytest.raises(ValueError, match="not fitted|fitted TaskRecognizer"):
        AssistanceWrapper(gym.make(ENV_ID), TaskRecognizer())
    with pytest.raises(ValueError, match="arbitration='bold'"):
        AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration="bold")
    with pytest.raises(ValueError, match="differs from the env's max_linear_speed"):
        AssistanceWrapper(gym.make(ENV_ID), recognizer, safety=LaserSafety(max_linear_speed=2.0))
    other = ClusterCommandModel().fit(np.random.default_rng(0).normal(size=(10, 6)), np.zeros(10, int))
    with pytest.raises(ValueError, match="autonomy's clusters"):
        AssistanceWrapper(gym.make(ENV_ID), recognizer, autonomy=other)
    env = AssistanceWrapper(gym.make(ENV_ID), recognizer)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"Expected \(3,\), found \(2,\)"):
        env.step(np.zeros(2))


@pytest.mark.parametrize("arbitration", ["none", "confidence"])
def test_bad_actions_raise_at_the_receiving_step_and_leave_no_trace(recognizer, refusal_check, arbitration):
    """NaN/inf, bool, complex, strings, wrong shapes: refused before anything is recognised or
    counted (every other step is a recognition step, so a counted refusal would shift them)."""
    cmds = np.array([0.4, 0.05, 0.1]) + np.random.default_rng(0).uniform(-0.1, 0.1, size=(30, 3))
    refusal_check(lambda: AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration=arbitration, safety=True,
                                            recognize_every=2),
                  cmds, "AssistanceWrapper", seed=3, reset_options={"task": "DC"})


def _oi_episode(rec, seed=11):
    env = AssistanceWrapper(gym.make(ENV_ID), rec, arbitration="confidence", demo_steps=10)
    operator = make_operator(env, "expert", seed=0)
    steps = _drive(env, operator, seed=seed, task="OI", steps=600)[1:]
    return np.mean([i["entropy"] for _, _, i in steps]), sum(i["needs_demonstration"] for _, _, i in steps)


def test_life_long_loop_unknown_pattern_demonstrations_partial_fit():
    # a recogniser of DC/OB only meets object inspection (strafing around an object while facing it)
    ds = collect_demonstrations("office", ("DC", "OB"), 2, "expert", seed=3, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        rec = _tiny_recognizer(task_features(ds).X)
    entropy_before, asks_before = _oi_episode(rec)
    assert asks_before > 0  # needs_demonstration was raised
    # the operator demonstrates the pattern (recorded), the recogniser learns it
    demo = DemonstrationRecorder(gym.make(ENV_ID), operator_profile="expert")
    operator = make_operator(demo, "expert", seed=1)
    for s in (21, 22):
        _drive(demo, operator, seed=s, task="OI", steps=600)
    rec.partial_fit(task_features(demo.dataset()).X)
    entropy_after, asks_after = _oi_episode(rec)
    assert entropy_after < entropy_before - 0.05
    assert asks_after < asks_before
