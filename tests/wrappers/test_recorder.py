"""DemonstrationRecorder: observes and never modifies; records what the brief lists."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sa_gym  # noqa: F401
from sa_gym.data import DemoDataset
from sa_gym.bench import bench_recording
from sa_gym.wrappers import CommandLatency, DemonstrationRecorder

ENV_ID = "sa_gym/ObjectBypass-v0"


class _Toward:
    """A tiny scripted operator: head for the ground-truth target point, with seeded noise."""

    def reset(self, seed):
        self.rng = np.random.default_rng(seed)

    def act(self, obs, info):
        p = np.asarray(info["intent"]["target_point"])
        d = p / max(np.linalg.norm(p), 1e-9)
        u = np.array([d[0], d[1], 0.3 * np.arctan2(p[1], p[0])]) + self.rng.normal(0, 0.05, 3)
        return np.clip(u, -1, 1)


class _Spy(gym.Wrapper):
    """Keeps the objects the env below returned, to compare with what comes out on top."""

    def reset(self, **kw):
        self.last = self.env.reset(**kw)
        return self.last

    def step(self, action):
        self.last = self.env.step(action)
        return self.last


class _FakeAssist(gym.Wrapper):
    """Puts assistance telemetry in info like an assistance wrapper would (never on step 2)."""

    def reset(self, **kw):
        self.t = 0
        return self.env.reset(**kw)

    def step(self, action):
        obs, r, te, tr, info = self.env.step(action)
        info["alpha"] = 0.1 * self.t
        info["u_auto"] = np.array([0.0, 0.0, 1.0])
        info["cluster"] = self.t % 3
        info["component"] = "desk" if self.t % 2 else "crate"
        if self.t != 2:
            info["entropy"] = float(self.t)
        info["assist"] = {"confidence": 0.5 * self.t}  # not a recorded key: ignored
        self.t += 1
        return obs, r, te, tr, info


def _rollout(env, steps, seed, op_seed=1):
    op = _Toward()
    obs, info = env.reset(seed=seed)
    op.reset(op_seed)
    out = [(obs, info)]
    for _ in range(steps):
        a = op.act(obs, info)
        obs, r, te, tr, info = env.step(a)
        out.append((a, obs, r, te, tr, info))
        if te or tr:
            break
    return out


def _same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


def test_passes_everything_through_unchanged():
    bare = _rollout(CommandLatency(gym.make(ENV_ID), delay=2), 80, seed=4)
    spy = _Spy(CommandLatency(gym.make(ENV_ID), delay=2))
    rec = DemonstrationRecorder(spy)
    op = _Toward()
    obs, info = rec.reset(seed=4)
    assert obs is spy.last[0] and info is spy.last[1]  # the very same objects
    op.reset(1)
    assert _same((obs, info), bare[0])
    for t in range(1, len(bare)):
        a = op.act(obs, info)
        out = rec.step(a)
        assert all(x is y for x, y in zip(out, spy.last))
        assert _same(tuple(out), bare[t][1:]), f"step {t} differs from the unwrapped rollout"
        obs, info = out[0], out[4]


def test_records_steps_executed_commands_candidates_and_ground_truth():
    rec = DemonstrationRecorder(CommandLatency(gym.make(ENV_ID, max_episode_steps=30), delay=2),
                                operator_profile="scripted")
    roll = _rollout(rec, 100, seed=5)
    (ep,) = rec.episodes
    n = len(roll) - 1
    assert ep.n_steps == n == 30  # truncated by the time limit
    assert len(ep.observations["laser"]) == n + 1  # N+1 observations for N actions
    np.testing.assert_array_equal(ep.observations["pose"][0], roll[0][0]["pose"])
    np.testing.assert_array_equal(ep.observations["pose"][-1], roll[-1][1]["pose"])
    np.testing.assert_array_equal(ep.actions, np.array([r[0] for r in roll[1:]]))
    # executed: the delayed command the channel below reported
    np.testing.assert_array_equal(ep.executed[2:], ep.actions[:-2].astype(np.float32))
    np.testing.assert_array_equal(ep.executed[:2], 0)
    np.testing.assert_array_equal(ep.rewards, [r[2] for r in roll[1:]])
    assert not ep.terminations.any() and ep.truncations[-1] and not ep.truncations[:-1].any()
    infos = [roll[0][1]] + [r[5] for r in roll[1:]]
    np.testing.assert_array_equal(ep.candidates["points"][7], infos[7]["candidates"]["points"])
    assert ep.candidate_ids == infos[0]["candidates"]["ids"]
    assert ep.candidate_types == infos[0]["candidates"]["types"]
    np.testing.assert_array_equal(ep.ground_truth["target_point"][9], infos[9]["intent"]["target_point"])
    assert set(ep.ground_truth["task"]) == {"OB"} and ep.task == "OB"
    assert ep.ground_truth["target"][0] == infos[0]["intent"]["target"]
    assert ep.seed == 5 and ep.scenario == "office" and ep.env_id == ENV_ID
    assert ep.operator_profile == "scripted" and ep.metadata["dt"] == pytest.approx(0.1)
    np.testing.assert_array_equal(ep.infos["u_human"], ep.actions.astype(np.float32))
    np.testing.assert_array_equal(ep.infos["task_progress"], [r[5]["task_progress"] for r in roll[1:]])
    assert "ground_truth" not in ep.infos and "intent" not in ep.infos


def test_without_a_channel_the_executed_command_is_the_action():
    rec = DemonstrationRecorder(gym.make(ENV_ID, max_episode_steps=10))
    _rollout(rec, 10, seed=1)
    ep = rec.episodes[0]
    np.testing.assert_array_equal(ep.executed, ep.actions)  # in range: applied as given
    np.testing.assert_array_equal(ep.infos["u_exec"], ep.executed)  # the env's own report


class _Applied(gym.Wrapper):
    """Right above the bare env: keeps what the env itself says it applied, read from its
    state (indoor: ``obs["last_command"]``; excavator: the MuJoCo controls it wrote), and
    its ``info["u_exec"]`` before any wrapper above can touch ``info``."""

    def reset(self, **kw):
        self.applied, self.reported = [], []
        return self.env.reset(**kw)

    def step(self, action):
        out = self.env.step(action)
        obs, info = out[0], out[4]
        base = self.env.unwrapped
        state = obs["last_command"] if "last_command" in obs else base.data.ctrl
        self.applied.append(np.array(state, copy=True))
        self.reported.append(np.array(info["u_exec"], copy=True))
        return out


EXEC_ENVS = ["sa_gym/DoorwayCrossing-v0", "sa_gym/ExcavatorTruckLoading-v0"]
CHANNELS = [None, {"delay": 3}, {"delay": 1, "jitter": 3}, {"drop_prob": 0.6},
            {"delay": 2, "jitter": 2, "drop_prob": 0.5}]


@pytest.mark.parametrize("channel", CHANNELS, ids=lambda c: "bare" if c is None else ",".join(map(str, c.items())))
@pytest.mark.parametrize("env_id", EXEC_ENVS)
def test_executed_is_what_the_env_applied(env_id, channel):
    """Out-of-range operator commands (|u| up to 3): ``executed`` is what the env applied,
    step by step (after clipping, delay, jitter and drops), never the operator's command."""
    spy = _Applied(gym.make(env_id, max_episode_steps=40).env)  # below the TimeLimit: the bare env
    inner = spy if channel is None else CommandLatency(spy, **channel)
    rec = DemonstrationRecorder(inner, extra_info_keys=("command_age",))
    dim = rec.action_space.shape[0]
    sent = np.random.default_rng(0).uniform(-3, 3, size=(40, dim))
    rec.reset(seed=2)
    for u in sent:
        *_, te, tr, _ = rec.step(u)
        if te or tr:
            break
    rec.close()
    (ep,) = rec.episodes
    n = ep.n_steps
    assert n == len(spy.applied) >= 10
    applied, reported = np.array(spy.applied), np.array(spy.reported)
    # the env's report is its state (indoor obs["last_command"] is the float32 of it)
    np.testing.assert_array_equal(reported.astype(applied.dtype), applied)
    np.testing.assert_array_equal(ep.executed, reported)
    assert np.all(np.abs(ep.executed) <= 1.0)
    # the operator's command column is what was sent: unclipped, undelayed
    np.testing.assert_array_equal(ep.actions, sent[:n])
    if channel is not None:
        np.testing.assert_array_equal(ep.infos["u_human"], sent[:n].astype(np.float32))
        ages = ep.infos["command_age"]
        for t in range(n):  # the executed command is the clipped command sent command_age steps before
            want = np.zeros(dim) if ages[t] < 0 else np.clip(sent[t - ages[t]].astype(np.float32), -1, 1)
            np.testing.assert_array_equal(ep.executed[t], want)
    else:
        np.testing.assert_array_equal(ep.executed, np.clip(sent[:n], -1, 1))


def test_the_recorded_command_is_the_operator_s_before_the_env_sees_it():
    """``DemonstrationRecorder(gym.make("sa_gym/DoorwayCrossing-v0")).step([5, -3, 0])``."""
    class _Scribbles(gym.Wrapper):  # a wrapper below that writes into the action it is given
        def step(self, action):
            out = self.env.step(action)
            action[:] = 0.0
            return out

    for inner in (gym.make("sa_gym/DoorwayCrossing-v0"), CommandLatency(gym.make("sa_gym/DoorwayCrossing-v0"))):
        rec = DemonstrationRecorder(_Scribbles(inner))
        rec.reset(seed=0)
        obs, *_ = rec.step(np.array([5.0, -3.0, 0.0]))
        rec.close()
        (ep,) = rec.episodes
        np.testing.assert_array_equal(ep.actions, [[5.0, -3.0, 0.0]])
        np.testing.assert_array_equal(ep.executed, [[1.0, -1.0, 0.0]])
        np.testing.assert_array_equal(obs["last_command"], ep.executed[0].astype(np.float32))


def test_records_assistance_telemetry_and_callback_fields():
    def callback(env, obs, info, action, reward, terminated, truncated):
        return {"speed": float(np.linalg.norm(obs["velocity"][:2])), "nested": {"a": 1}}

    rec = DemonstrationRecorder(_FakeAssist(gym.make(ENV_ID, max_episode_steps=6)), step_callback=callback)
    roll = _rollout(rec, 6, seed=2)
    ep = rec.episodes[0]
    np.testing.assert_allclose(ep.infos["alpha"], 0.1 * np.arange(6))
    np.testing.assert_array_equal(ep.infos["cluster"], np.arange(6) % 3)
    assert list(ep.infos["component"]) == ["crate", "desk"] * 3
    assert ep.infos["u_auto"].shape == (6, 3)
    ent = ep.infos["entropy"]
    assert np.isnan(ent[2]) and list(ep.infos["entropy#present"]) == [True, True, False, True, True, True]
    np.testing.assert_array_equal(np.delete(ent, 2), [0, 1, 3, 4, 5])
    assert "assist/confidence" not in ep.infos
    speeds = [np.linalg.norm(r[1]["velocity"][:2]) for r in roll[1:]]
    np.testing.assert_allclose(ep.infos["speed"], speeds)
    np.testing.assert_array_equal(ep.infos["nested/a"], 1)

    def clashing(*args):
        return {"alpha": 0.0}

    rec = DemonstrationRecorder(_FakeAssist(gym.make(ENV_ID)), step_callback=clashing)
    rec.reset(seed=0)
    with pytest.raises(ValueError, match=r"step_callback field\(s\) \['alpha'\] clash"):
        rec.step(np.zeros(3))


def test_interrupted_and_empty_episodes():
    rec = DemonstrationRecorder(gym.make(ENV_ID))
    rec.reset(seed=1)
    rec.reset()  # no step yet: nothing recorded
    assert rec.episodes == ()
    for _ in range(3):
        rec.step(np.zeros(3))
    rec.reset(seed=None)
    (ep,) = rec.episodes
    assert ep.n_steps == 3 and ep.metadata["interrupted"] is True and ep.seed is None
    rec.step(np.zeros(3))
    ds = rec.dataset({"note": "x"})
    assert isinstance(ds, DemoDataset) and len(ds) == 1 and ds.metadata == {"note": "x"}
    rec.close()
    assert len(rec.episodes) == 2
    rec.clear()
    assert rec.episodes == ()


def test_episodes_are_frozen():
    rec = DemonstrationRecorder(gym.make(ENV_ID, max_episode_steps=3))
    _rollout(rec, 3, seed=0)
    ep = rec.episodes[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        ep.seed = 3
    with pytest.raises(ValueError, match="read-only"):
        ep.actions[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        ep.observations["laser"][0, 0] = 1.0


def test_annotate_and_validation():
    rec = DemonstrationRecorder(gym.make(ENV_ID, max_episode_steps=2))
    with pytest.raises(RuntimeError, match="call reset"):
        rec.annotate(x=1)
    rec.reset(seed=0, options={"task": "OB", "start_pose": (3.0, 3.0, 0.0)})
    rec.annotate(operator_seed=7)
    rec.step(np.zeros(3))
    rec.step(np.zeros(3))
    ep = rec.episodes[0]
    assert ep.metadata["operator_seed"] == 7
    assert ep.options == {"task": "OB", "start_pose": [3.0, 3.0, 0.0]}
    with pytest.raises(TypeError, match="extra_info_keys='alpha' must be a tuple"):
        DemonstrationRecorder(gym.make(ENV_ID), extra_info_keys="alpha")
    with pytest.raises(TypeError, match="step_callback=3 must be callable"):
        DemonstrationRecorder(gym.make(ENV_ID), step_callback=3)


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
def test_check_env_passes():
    check_env(DemonstrationRecorder(gym.make(ENV_ID).unwrapped), skip_render_check=True)


def test_bench_recording_reports_two_rates():
    res = bench_recording(ENV_ID, steps=100, repeats=1)
    bare, recorded = res
    assert bare > 0 and recorded > 0 and res.ratio == pytest.approx(recorded / bare)
    with pytest.raises(ValueError, match="steps=0 must be a positive integer"):
        bench_recording(ENV_ID, steps=0)
