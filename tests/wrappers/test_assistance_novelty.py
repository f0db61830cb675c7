"""AssistanceWrapper with the recogniser's novelty alarm: alpha held at 0 on novel steps,
needs_demonstration from the novel streak, the info keys, the optional obs entry, and the
default space and info unchanged."""

from __future__ import annotations

import copy
import warnings

import gymnasium as gym
import numpy as np
import pytest

import sa_gym  # noqa: F401
from sa_gym.assist import TaskRecognizer
from sa_gym.assist.arbitration import FixedAlpha
from sa_gym.data.collect import collect_demonstrations
from sa_gym.features import task_features
from sa_gym.learning import MotionClusterer, SOGPClassifier
from sa_gym.operators import make_operator
from sa_gym.wrappers import AssistanceWrapper

ENV_ID = "sa_gym/IndoorTeleop-v0"


@pytest.fixture(scope="module")
def recognizer():
    """Fitted on 2 expert doorway crossings and object bypasses; the alarm on a third of each."""
    ds = collect_demonstrations("office", ("DC", "OB"), 3, "expert", seed=3, progress=False,
                                max_episode_steps=150)
    fs = task_features(ds)
    train = np.isin(fs.episode, [0, 1, 3, 4])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # small truncation grid
        rec = TaskRecognizer(
            clusterer=MotionClusterer(truncations=(5, 10), n_restarts=1, max_iter=100, random_state=0),
            classifier=SOGPClassifier(capacity=150, n_hyperparameter_samples=150, shuffle=True, random_state=0),
            random_state=0).fit(fs.X[train])
    return rec.fit_novelty(fs.X[~train], false_alarm=0.2, score="density")


def _episode(env, task, seed, steps):
    op = make_operator(env, "expert", seed=seed)
    obs, info = env.reset(seed=seed, options={"task": task})
    op.reset(seed)
    out = []
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(op.act(obs, info))
        out.append((obs, info))
        if term or trunc:
            break
    return out


def test_alpha_is_held_at_zero_on_novel_steps(recognizer):
    env = AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration=FixedAlpha(0.5), novelty=True,
                            demo_steps=5)
    steps = _episode(env, "WF", 11, 120) + _episode(env, "DC", 12, 60)  # unknown, then known
    novel = np.array([info["novel"] for _, info in steps])
    assert novel.any() and (~novel).any()
    for _, info in steps:
        assert info["novelty_threshold"] == recognizer.novelty_alarm_threshold_
        assert info["novel"] == (info["novelty"] > info["novelty_threshold"])
        assert info["alpha_policy"] == 0.5
        if info["novel"]:
            assert info["alpha"] == 0.0
            np.testing.assert_array_equal(info["u_exec"], np.clip(info["u_human"], -1, 1))
        else:
            assert info["alpha"] == 0.5


def test_needs_demonstration_counts_the_novel_streak(recognizer):
    env = AssistanceWrapper(gym.make(ENV_ID), recognizer, arbitration="none", novelty=True, demo_steps=4)
    streak = 0
    for _, info in _episode(env, "WF", 11, 120):
        if np.max(np.abs(np.clip(info["u_human"], -1, 1))) >= env.min_command:
            streak = streak + 1 if info["novel"] else 0
        assert info["uncertain_steps"] == streak
        assert info["needs_demonstration"] == (streak >= 4)
    assert env.needs_demonstration == (streak >= 4)


def test_the_default_keeps_todays_space_and_info(recognizer):
    plain = AssistanceWrapper(gym.make(ENV_ID), recognizer)
    nov = AssistanceWrapper(gym.make(ENV_ID), recognizer, novelty=True)
    assert plain.observation_space == nov.observation_space
    _, info = _episode(plain, "DC", 1, 3)[-1]
    assert not {"novelty", "novel", "novelty_threshold", "alpha_policy"} & set(info)
    flagged = AssistanceWrapper(gym.make(ENV_ID), recognizer, novelty=True, novelty_obs=True)
    K = recognizer.n_clusters_
    assert flagged.observation_space["assist"].shape == (K + 8,)
    assert plain.observation_space["assist"].shape == (K + 7,)
    for obs, info in _episode(flagged, "WF", 11, 40):
        assert flagged.unpack(obs["assist"])["novel"][0] == float(info["novel"])
        assert flagged.observation_space.contains(obs)


def test_bad_settings_raise_clear_errors(recognizer):
    bare = copy.deepcopy(recognizer)
    for attr in ("novelty_alarm_threshold_", "novelty_score_"):
        delattr(bare, attr)
    with pytest.raises(ValueError, match=r"novelty=True needs a novelty alarm: call recognizer.fit_novelty"):
        AssistanceWrapper(gym.make(ENV_ID), bare, novelty=True)
    with pytest.raises(ValueError, match="novelty_obs=True needs novelty=True"):
        AssistanceWrapper(gym.make(ENV_ID), recognizer, novelty_obs=True)
    with pytest.raises(TypeError, match="novelty='yes' must be True or False"):
        AssistanceWrapper(gym.make(ENV_ID), recognizer, novelty="yes")
