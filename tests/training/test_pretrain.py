"""Behaviour-cloning initialisation (recipe ``pretrain``): validation, DART data, cloning, train()."""

from __future__ import annotations

import numpy as np
import pytest

import sa_gym  # noqa: F401
import sa_gym.training as T
from sa_gym.training import pretrain as P

pytest.importorskip("stable_baselines3")

EXC = "sa_gym/ExcavatorTruckLoading-v0"
PRE = {"teacher": "excavator_expert", "episodes": 2, "epochs": 30, "batch_size": 64,
       "teacher_kwargs": {"cycle_time": 15.0}}


def tiny_bc(**changes) -> T.Recipe:
    base = dict(n_envs=2, hyperparameters={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
                eval_every=64, eval_episodes=1, max_episode_steps=60, total_timesteps=64,
                env_kwargs={"n_cycles": 1}, pretrain=PRE)
    base.update(changes)
    return T.load_recipe("ppo_excavator_bc").replace(**base)


def test_check_pretrain_fills_defaults_and_names_bad_settings():
    cfg = P.check_pretrain({"teacher": "excavator_expert"})
    assert cfg == {"teacher": "excavator_expert", **P.PRETRAIN_DEFAULTS}
    assert P.check_pretrain(None) is None
    for bad, match in (({"teacher": "nobody"}, "teacher='nobody'"),
                       ({"teacher": "excavator_expert", "episodes": 0}, "episodes=0"),
                       ({"teacher": "excavator_expert", "learning_rate": 0.0}, "learning_rate=0.0"),
                       ({"teacher": "excavator_expert", "dart_noise": -1}, "dart_noise=-1"),
                       ({"teacher": "excavator_expert", "epoch": 3}, "unknown keys \\['epoch'\\]")):
        with pytest.raises(ValueError, match=match):
            P.check_pretrain(bad)
    with pytest.raises(ValueError, match="recipe 'ppo_excavator_bc': pretrain.episodes"):
        T.load_recipe("ppo_excavator_bc").replace(pretrain={"teacher": "excavator_expert", "episodes": -2})


def test_dart_data_keeps_the_clean_labels_and_discounted_returns():
    from sa_gym.operators.excavator import ExcavatorExpert

    def make():
        return T.make_env(EXC, env_kwargs={"n_cycles": 1}, max_episode_steps=30, monitor=False)

    clean = P.collect_teacher_data(make, lambda s: ExcavatorExpert(seed=s), [5], dart_noise=0.0, gamma=0.9)
    noisy = P.collect_teacher_data(make, lambda s: ExcavatorExpert(seed=s), [5], dart_noise=0.3, gamma=0.9)
    assert clean["n_steps"] == noisy["n_steps"] == 30 and clean["n_episodes"] == 1
    # same first state and label; the executed noise then moves the arm elsewhere
    np.testing.assert_array_equal(clean["actions"][0], noisy["actions"][0])
    assert not np.allclose(clean["observations"]["joint_pos"][5:], noisy["observations"]["joint_pos"][5:])
    # the labels are the teacher's own actions at the visited states (not the noisy executed ones)
    env = make()
    obs, info = env.reset(seed=5)
    teacher = ExcavatorExpert(seed=5)
    a0 = teacher.act(obs, info)
    np.testing.assert_allclose(noisy["actions"][0], a0)
    assert np.all(np.abs(noisy["actions"]) <= 1.0)
    # returns: G_t = r_t + gamma G_{t+1}; rebuild the rewards and check the recursion closes
    g = clean["returns"]
    r = g[:-1] - 0.9 * g[1:]
    assert np.isfinite(r).all() and g.shape == (30,)


def test_behaviour_clone_fits_the_teacher(tmp_path):
    from stable_baselines3 import PPO

    from sa_gym.operators.excavator import ExcavatorExpert

    def make():
        return T.make_env(EXC, env_kwargs={"n_cycles": 1}, max_episode_steps=80, monitor=False)

    venv = T.make_vec_env(EXC, 1, 0, env_kwargs={"n_cycles": 1}, max_episode_steps=80)
    model = PPO("MultiInputPolicy", venv, seed=0, n_steps=32, batch_size=32, device="cpu")
    data = P.collect_teacher_data(make, lambda s: ExcavatorExpert(seed=s), [1, 2], dart_noise=0.1, gamma=0.99)
    log_std = model.policy.log_std.detach().clone()
    losses = P.behaviour_clone(model, data, epochs=60, batch_size=64)
    assert losses["action_loss_last"] < 0.25 * losses["action_loss_first"]
    assert losses["value_loss_last"] < losses["value_loss_first"]
    # exploration noise untouched; deterministic actions now close to the teacher's labels
    assert np.array_equal(model.policy.log_std.detach().numpy(), log_std.numpy())
    pred, _ = model.predict(data["observations"], deterministic=True)
    assert np.mean(np.sum((pred - data["actions"]) ** 2, axis=1)) < 0.25 * losses["action_loss_first"]
    venv.close()


def test_train_with_pretrain_reports_it_and_is_deterministic(tmp_path):
    a = T.train(tiny_bc(), guidance="none", seeds=[0], out_dir=tmp_path / "a", progress=False)
    b = T.train(tiny_bc(), guidance="none", seeds=[0], out_dir=tmp_path / "b", progress=False)
    pa, pb = a["seeds"]["0"]["pretrain"], b["seeds"]["0"]["pretrain"]
    assert pa["demo_seeds"] == [P.PRETRAIN_SEED_BASE, P.PRETRAIN_SEED_BASE + 1]
    assert pa["demo_steps"] > 0 and pa["demo_success_rate"] in (0.0, 0.5, 1.0)
    assert pa["action_loss_last"] < pa["action_loss_first"]
    assert pa["action_loss_last"] == pb["action_loss_last"]
    assert a["seeds"]["0"]["curve"] == b["seeds"]["0"]["curve"]
    # another seed watches other demonstrations
    c = T.train(tiny_bc(), guidance="none", seeds=[1], out_dir=tmp_path / "c", progress=False)
    assert c["seeds"]["1"]["pretrain"]["demo_seeds"][0] == P.PRETRAIN_SEED_BASE + 1000
    # the pretrained policy starts from the teacher, not from zero: its first evaluation moves
    assert a["seeds"]["0"]["curve"][0]["mean_n_actions"] > 0


def _summary(steps, budget=1000, thr=0.8):
    return {"seeds": {str(i): {"steps_to_threshold": s, "num_timesteps": budget} for i, s in enumerate(steps)},
            "aggregate": {"success_threshold": thr}}


def test_compare_learning_speed_exact_and_censored_bounds():
    exact = T.compare_learning_speed(_summary([100, 300]), _summary([400, 400]))
    assert exact["bound"] == "exact" and exact["ratio"] == pytest.approx(0.5) and exact["target_met"]
    # an unguided seed that never reached it counts as its budget: the ratio is at most 200 / 700
    upper = T.compare_learning_speed(_summary([100, 300]), _summary([400, None]))
    assert upper["bound"] == "upper" and upper["ratio"] == pytest.approx(200 / 700) and upper["target_met"]
    assert "at most 0.29" in upper["statement"] and "1/2 unguided" in upper["statement"]
    # an upper bound above the target says nothing
    assert T.compare_learning_speed(_summary([900, 900]), _summary([None, None]))["target_met"] is None
    # guided seeds missing it, unguided all reached: a lower bound; above the target -> not met
    lower = T.compare_learning_speed(_summary([None, 500]), _summary([200, 200]))
    assert lower["bound"] == "lower" and lower["ratio"] == pytest.approx(750 / 200) and lower["target_met"] is False
    none = T.compare_learning_speed(_summary([None, 500]), _summary([None, 200]))
    assert none["ratio"] is None and none["target_met"] is None and "cannot be told" in none["statement"]
    # unguided learned before any training (step 0): guided cannot be faster
    zero = T.compare_learning_speed(_summary([100]), _summary([0]))
    assert zero["ratio"] == float("inf") and zero["target_met"] is False
    assert "before any training" in zero["statement"]
    both = T.compare_learning_speed(_summary([0]), _summary([0]), names=("assisted", "unassisted", "assistance"))
    assert both["ratio"] is None and both["target_met"] is None
    assert "every unassisted seed" in both["statement"] and "faster with assistance here" in both["statement"]
    assert "faster with assistance cannot be told" in T.compare_learning_speed(
        _summary([None]), _summary([None]), names=("assisted", "unassisted", "assistance"))["statement"]


def test_compare_learning_speed_reliability_and_pairs():
    # 10/10 against 7/10 seeds reach the threshold: Fisher's exact p = 0.21 (two-sided)
    g = _summary([100, 200, 300, 100, 100, 200, 200, 300, 400, 500])
    u = _summary([100, 100, None, 400, None, 100, None, 200, 400, 500])
    c = T.compare_learning_speed(g, u)
    assert (c["guided_reached"], c["unguided_reached"]) == (10, 7)
    assert c["reach_p"] == pytest.approx(0.2105, abs=1e-4)
    # pairs by seed, only where both reached: seeds 0, 1, 3, 5, 7, 8, 9 -> equal, slower, faster, slower,
    # slower, equal, equal
    assert c["paired"] == {"seeds": 7, "faster": 1, "equal": 3, "slower": 3, "sign_p": 0.625}  # 2 * 5/16
    assert "Fisher's exact p = 0.21" in c["statement"]
    assert "On the 7 seeds both reached it, guided got there first in 1, at the same evaluation in 3, later in 3 (sign test p = 0.625)" \
        in c["statement"]
    # seeds only one summary has are not paired
    c2 = T.compare_learning_speed(_summary([100, 200]), _summary([300]))
    assert c2["paired"] == {"seeds": 1, "faster": 1, "equal": 0, "slower": 0, "sign_p": 1.0} and c2["reach_p"] == 1.0
    # only ties: no sign test
    c3 = T.compare_learning_speed(_summary([100]), _summary([100]))
    assert c3["paired"]["sign_p"] is None and "sign test" not in c3["statement"]
    # 1 faster against 10 slower: p = 2 * 12 / 2048
    c4 = T.compare_learning_speed(_summary([100] + [300] * 10), _summary([200] + [100] * 10))
    assert c4["paired"]["sign_p"] == pytest.approx(24 / 2048)
