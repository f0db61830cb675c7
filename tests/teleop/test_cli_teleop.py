"""``sa-gym teleop`` and ``sa-gym replay`` headless: a scripted session recorded, replayed to
a GIF; bad options named."""

from __future__ import annotations

import numpy as np

from sa_gym.cli import main
from sa_gym.data import DemoDataset


def test_teleop_records_a_scripted_session_and_replay_writes_a_video(headless, tmp_path, capsys):
    script = tmp_path / "drive.csv"
    script.write_text("t,u0,u1,u2\n0,0.6,0,0\n0.5,0.3,0.4,-0.2\n")
    rec, shot, gif = tmp_path / "me.npz", tmp_path / "last.png", tmp_path / "me.gif"
    assert main(["teleop", "sa_gym/IndoorTeleop-v0", "--device", f"script:{script}", "--task", "DC",
                 "--seconds", "1", "--no-realtime", "--participant", "P9", "--latency", "0.2",
                 "--record", str(rec), "--screenshot", str(shot)]) == 0
    out = capsys.readouterr().out
    assert "ms per frame: sim" in out and "missed deadlines" in out and f"recording written to {rec}" in out
    ds = DemoDataset.load(rec)
    assert len(ds) == 1 and ds[0].n_steps == 10 and ds.metadata["participant"] == "P9"
    assert ds.metadata["env_kwargs"] == {"task": "DC"} and ds.metadata["latency"] == 0.2
    np.testing.assert_array_equal(ds[0].actions[0], np.float32([0.6, 0, 0]))
    assert shot.read_bytes()[:4] == b"\x89PNG"
    assert main(["replay", str(rec), "--video", str(gif), "--no-realtime"]) == 0
    assert "replayed 10 steps" in capsys.readouterr().out and gif.stat().st_size > 1000


def test_teleop_bad_options_are_named(headless, tmp_path, capsys):
    assert main(["teleop", "sa_gym/IndoorTeleop-v0", "--device", "mouse", "--seconds", "1"]) == 2
    assert "--device 'mouse' is not a device" in capsys.readouterr().err
    assert main(["teleop", "sa_gym/IndoorTeleop-v0", "--record", str(tmp_path / "x.csv")]) == 2
    assert "must end in .npz" in capsys.readouterr().err
    assert main(["teleop", "nope/Nothing-v0"]) == 2
    assert "not a registered id" in capsys.readouterr().err
    script = tmp_path / "s.csv"
    script.write_text("t,u0,u1\n0,1,1\n")
    assert main(["teleop", "sa_gym/ExcavatorTruckLoading-v0", "--device", f"script:{script}"]) == 2
    assert "2 command columns but the env's action space has 4" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.npz")]) == 2
