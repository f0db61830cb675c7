"""The live loop headless: posted key events move the robot as mapped, Ctrl-C and window close
keep the recording, the fixed-step clock counts missed deadlines, replay re-simulates."""

from __future__ import annotations

import numpy as np
import pytest

from sa_gym.data import DemoDataset
from sa_gym.teleop import HumanOperator, KeyboardDevice, ScriptDevice, make_device
from sa_gym.teleop.session import (
    FixedStepClock,
    build_teleop_env,
    parse_assist,
    run_session,
)

INDOOR = "sa_gym/IndoorTeleop-v0"
EXCAVATOR = "sa_gym/ExcavatorTruckLoading-v0"


def _session(env_id, device, steps, **kwargs):
    env = build_teleop_env(env_id, max_episode_steps=steps, width=96, height=96, **kwargs)
    return env, HumanOperator(device, participant="T1", dt=float(env.unwrapped.dt))


def _post_key(pygame, name):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.key.key_code(name), mod=0))


def _robot_frame_displacement(ep):
    pose = ep.observations["pose"]
    d = pose[-1, :2] - pose[0, :2]
    c, s = np.cos(pose[0, 2]), np.sin(pose[0, 2])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]), pose[-1, 2] - pose[0, 2]


@pytest.mark.parametrize("key, moves", [("w", "forward"), ("a", "left"), ("q", "turn")])
def test_posted_key_events_move_the_indoor_robot_as_mapped(headless, tmp_path, key, moves):
    from sa_gym.teleop.window import TeleopWindow

    env, op = _session(INDOOR, KeyboardDevice(ramp_time=0.2), 12, env_kwargs={"task": "DC"})
    window = TeleopWindow(env, size=(320, 200), view=False)  # the key map under test, not OpenGL
    _post_key(headless, key)  # held from the first frame on
    res = run_session(env, op, window=window, seed=5, realtime=False, render_every=10,
                      record=tmp_path / "k.npz")
    window.close()
    ep = DemoDataset.load(tmp_path / "k.npz")[0]
    assert res.episodes[0]["steps"] == 12
    (fwd, left), turn = _robot_frame_displacement(ep)
    if moves == "forward":
        assert fwd > 0.2 and abs(left) < 0.3 * fwd and ep.actions[-1, 0] == pytest.approx(1.0)
    elif moves == "left":
        assert left > 0.2 and abs(fwd) < 0.3 * left
    else:
        assert turn > 0.4 and np.hypot(fwd, left) < 0.1


def test_posted_key_events_drive_the_excavator_levers_by_layout(headless):
    from sa_gym.teleop.window import TeleopWindow

    # "w" is the left stick forward: stick out under iso, boom down under sae
    for layout, lever in (("iso", 2), ("sae", 1)):
        env, op = _session(EXCAVATOR, KeyboardDevice(layout=layout, ramp_time=0.2), 6)
        window = TeleopWindow(env, size=(320, 200), view=False)
        _post_key(headless, "w")
        seen: list[np.ndarray] = []
        run_session(env, op, window=window, realtime=False, render_every=10,
                    on_step=lambda a, *rest, seen=seen: seen.append(np.array(a)))
        window.close()
        u = seen[-1]
        expect = np.zeros(4)
        expect[lever] = 1.0 if layout == "iso" else -1.0
        np.testing.assert_allclose(u, expect)


class _Interrupting:
    """A script that raises KeyboardInterrupt (Ctrl-C) at ``t_stop`` of episode ``episode``."""

    action_dim = 3

    def __init__(self, episode, t_stop):
        self.inner = ScriptDevice(rows=[[0.0, 0.5, 0.0, 0.2]])
        self.episode, self.t_stop, self.resets = episode, t_stop, 0

    def reset(self):
        self.resets += 1

    def command(self, t, events=None):
        if self.resets == self.episode + 1 and t >= self.t_stop - 1e-9:
            raise KeyboardInterrupt
        return self.inner.command(t)

    def describe(self):
        return {"device": "script", "layout": None}


def test_ctrl_c_mid_episode_keeps_the_recording(tmp_path):
    env, op = _session(INDOOR, _Interrupting(episode=1, t_stop=0.5), 8, env_kwargs={"task": "DC"})
    path = tmp_path / "rec.npz"
    with pytest.raises(KeyboardInterrupt):
        run_session(env, op, episodes=3, seed=2, record=path, realtime=False)
    ds = DemoDataset.load(path)
    assert [ep.n_steps for ep in ds] == [8, 5]
    assert not ds[0].metadata.get("interrupted") and ds[1].metadata["interrupted"] is True
    assert ds[1].metadata["participant"] == "T1" and ds.metadata["participant"] == "T1"
    assert [ep.seed for ep in ds] == [2, 3]


def test_window_close_mid_episode_keeps_the_recording(headless, tmp_path):
    from sa_gym.teleop.window import TeleopWindow

    env, op = _session(EXCAVATOR, make_device("keyboard", action_dim=4, layout="sae"), 50, hints="oracle")
    window = TeleopWindow(env, size=(320, 200), view=False)
    path = tmp_path / "rec.npz"
    steps = []

    def close_at_4(action, obs, reward, terminated, truncated, info):
        steps.append(info)
        if len(steps) == 4:
            headless.event.post(headless.event.Event(headless.QUIT))

    res = run_session(env, op, window=window, episodes=2, record=path, realtime=False, render_every=10,
                      on_step=close_at_4, screenshot=tmp_path / "last.png")
    window.close()
    assert res.quit and res.reason == "quit"
    ds = DemoDataset.load(path)
    assert len(ds) == 1 and ds[0].n_steps == 4 and ds[0].metadata["interrupted"] is True
    assert ds[0].metadata["layout"] == "sae" and ds[0].metadata["device"] == "keyboard"
    assert "hint_levers" in ds[0].infos  # the card shown is recorded with the episode
    assert (tmp_path / "last.png").stat().st_size > 1000


def test_seconds_stop_the_session_after_that_much_env_time(tmp_path):
    env, op = _session(INDOOR, ScriptDevice(rows=[[0.0, 0.3, 0.0, 0.0]]), 100, env_kwargs={"task": "DC"})
    res = run_session(env, op, episodes=2, seconds=0.7, record=tmp_path / "s.npz", realtime=False)
    assert res.reason == "seconds" and res.episodes[0]["steps"] == 7
    assert DemoDataset.load(tmp_path / "s.npz")[0].n_steps == 7


def test_fixed_step_clock_sleeps_to_the_deadline_and_counts_missed_ones():
    now = [0.0]
    slept = []

    def sleep(s):
        slept.append(s)
        now[0] += s

    clock = FixedStepClock(0.1, time_fn=lambda: now[0], sleep_fn=sleep)
    clock.start()
    for work in (0.03, 0.05, 0.25, 0.02, 0.099):
        now[0] += work
        clock.tick()
    assert clock.frames == 5 and clock.missed == 1
    np.testing.assert_allclose(slept, [0.07, 0.05, 0.08, 0.001], atol=1e-12)  # re-anchored after the miss
    assert clock.missed_per_minute == pytest.approx(60.0 / now[0])
    with pytest.raises(ValueError, match="dt=0 must be a positive period"):
        FixedStepClock(0)


def test_bad_session_arguments_are_named(tmp_path):
    with pytest.raises(ValueError, match="fixed:A needs A in"):
        parse_assist("fixed:2")
    with pytest.raises(ValueError, match="--assist 'always' is not a policy"):
        parse_assist("always")
    with pytest.raises(ValueError, match="--device 'mouse' is not a device"):
        make_device("mouse", action_dim=3)
    with pytest.raises(ValueError, match="the excavator takes --hints"):
        build_teleop_env(EXCAVATOR, assist="confidence")
    with pytest.raises(ValueError, match="--hints learned needs a TaskStructure"):
        build_teleop_env(EXCAVATOR, hints="learned")
    env, op = _session(INDOOR, ScriptDevice(rows=[[0.0, 0.0, 0.0, 0.0]]), 5, env_kwargs={"task": "DC"})
    with pytest.raises(ValueError, match="record='x.csv' must end in .npz"):
        run_session(env, op, record="x.csv")
    with pytest.raises(ValueError, match="episodes=0 must be a positive integer"):
        run_session(env, op, episodes=0)


def test_replay_resimulates_the_recording_with_its_overlays(headless, tmp_path):
    from sa_gym.teleop.replay import replay_episode

    env, op = _session(EXCAVATOR, ScriptDevice(rows=[[0.0, 0.5, 0.3, -0.4, 0.2], [0.4, -0.2, 0, 0.5, 0]]), 8,
                       hints="oracle")
    path = tmp_path / "e.npz"
    run_session(env, op, record=path, realtime=False)
    out = replay_episode(path, 0, video=tmp_path / "e.gif", size=(320, 200))
    assert out["steps"] == 8 and out["drift"] < 1e-9
    from PIL import Image

    with Image.open(tmp_path / "e.gif") as im:
        assert im.n_frames == 8 and im.size == (320, 200)
    with pytest.raises(ValueError, match="--episode 3 is out of range: the file holds 1"):
        replay_episode(path, 3)
    with pytest.raises(ValueError, match="must end in .gif or .mp4"):
        replay_episode(path, 0, video=tmp_path / "e.avi")


def test_same_seed_same_recording_whatever_the_wall_clock(tmp_path):
    """The episode is a function of the seed and the commands at env time: a real-time run and
    an as-fast-as-possible run of the same script record the same dataset."""
    rows = [[0.0, 0.4, 0.1, 0.3], [0.3, 0.6, -0.2, 0.0]]
    paths = []
    for realtime, name in ((True, "a.npz"), (False, "b.npz")):
        env, op = _session(INDOOR, ScriptDevice(rows=rows), 6, env_kwargs={"task": "DC"})
        run_session(env, op, seed=9, record=tmp_path / name, realtime=realtime)
        paths.append(tmp_path / name)
    a, b = (DemoDataset.load(p) for p in paths)
    assert a == b and a[0].seed == 9
    env, op = _session(INDOOR, ScriptDevice(rows=rows), 6, env_kwargs={"task": "DC"})
    run_session(env, op, seed=10, record=tmp_path / "c.npz", realtime=False)
    assert DemoDataset.load(tmp_path / "c.npz")[0] != a[0]  # another seed, another episode


def test_reset_options_reach_every_episode(tmp_path):
    # the constructor's task=OI keeps the build cheap (one task's targets); the options are what is tested
    env, op = _session(INDOOR, ScriptDevice(rows=[[0.0, 0.2, 0.0, 0.0]]), 3, env_kwargs={"task": "OI"})
    run_session(env, op, episodes=2, options={"task": "OI", "start_pose": (1.0, 1.0, 0.0)}, record=tmp_path / "o.npz", realtime=False)
    ds = DemoDataset.load(tmp_path / "o.npz")
    assert [ep.options for ep in ds] == [{"task": "OI", "start_pose": [1.0, 1.0, 0.0]}] * 2
    assert all(np.allclose(ep.observations["pose"][0], (1.0, 1.0, 0.0)) for ep in ds)


def test_an_mp4_without_imageio_ffmpeg_names_the_fix(tmp_path):
    import importlib.util

    from sa_gym.teleop.replay import write_video

    frames = [np.zeros((8, 8, 3), np.uint8)] * 2
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(ImportError, match="pip install imageio-ffmpeg"):
            write_video(frames, tmp_path / "v.mp4", fps=10)
        assert not (tmp_path / "v.mp4").exists()
    else:  # pragma: no cover - depends on the install
        assert write_video(frames, tmp_path / "v.mp4", fps=10).stat().st_size > 0
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "v.gif", fps=10)
