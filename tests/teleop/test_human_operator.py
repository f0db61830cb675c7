"""HumanOperator: the Operator protocol, a scripted device through the recorder into a
DemoDataset equal to a direct rollout of the same commands, operator metadata kept on disk."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sa_gym  # noqa: F401 (registers the ids)
from sa_gym.data import DemoDataset, DemonstrationRecorder
from sa_gym.operators.base import Operator, play_episode
from sa_gym.teleop import HumanOperator, ScriptDevice, record_metadata
from sa_gym.wrappers import CommandLatency

ROWS = np.array([[0.0, 0.6, 0.0, 0.2], [0.7, 0.0, 0.8, -0.4], [1.5, -0.3, 0.0, 0.0]])


def _env():
    return gym.make("sa_gym/IndoorTeleop-v0", task="DC", max_episode_steps=25)


def test_human_operator_is_an_operator_and_keeps_the_episode_clock():
    op = HumanOperator(ScriptDevice(rows=ROWS), participant="P01", dt=0.1)
    assert isinstance(op, Operator)
    op.reset(seed=3)
    us = [op.act(None, {}) for _ in range(9)]
    assert op.t == pytest.approx(0.9)
    np.testing.assert_array_equal(us[6], ROWS[0, 1:].astype(np.float32))
    np.testing.assert_array_equal(us[7], ROWS[1, 1:].astype(np.float32))  # t = 0.7 -> the second row
    assert all(u.dtype == np.float32 for u in us)
    op.reset()
    assert op.t == 0.0
    with pytest.raises(TypeError, match="device=.*must be a Device"):
        HumanOperator(object())
    with pytest.raises(ValueError, match="dt=0 must be"):
        HumanOperator(ScriptDevice(rows=ROWS), dt=0)
    with pytest.raises(TypeError, match="participant=7 must be a string"):
        HumanOperator(ScriptDevice(rows=ROWS), participant=7)


def test_scripted_session_records_what_a_direct_rollout_of_the_commands_gives(tmp_path):
    # through the recorder and a command latency, as the teleop window runs it
    env = DemonstrationRecorder(CommandLatency(_env(), delay_s=0.2))
    op = HumanOperator(ScriptDevice(rows=ROWS, action_dim=3), participant="P07", dt=env.unwrapped.dt)
    obs, info = env.reset(seed=11)
    op.reset(seed=11)
    record_metadata(env, op)
    end = play_episode(env, op, obs, info)
    assert end.truncated and end.steps == 25
    ds = env.dataset(metadata=op.metadata())
    path = tmp_path / "human.npz"
    ds.save(path)
    loaded = DemoDataset.load(path)
    assert loaded == ds
    ep = loaded[0]
    assert ep.operator_profile == "human"
    assert ep.metadata["participant"] == "P07" and ep.metadata["device"] == "script"
    assert loaded.metadata["participant"] == "P07" and loaded.metadata["operator"] == "human"

    # the same commands, sent directly (no operator, no recorder)
    direct = CommandLatency(_env(), delay_s=0.2)
    dobs, _ = direct.reset(seed=11)
    dev = ScriptDevice(rows=ROWS)
    poses = [dobs["pose"]]
    for k in range(25):
        u = dev.command(k * direct.unwrapped.dt)
        np.testing.assert_array_equal(ep.actions[k], u)
        dobs, *_ = direct.step(u)
        poses.append(dobs["pose"])
    np.testing.assert_array_equal(ep.observations["pose"], np.asarray(poses))
    assert np.linalg.norm(ep.observations["pose"][-1, :2] - ep.observations["pose"][0, :2]) > 0.1  # it moved
