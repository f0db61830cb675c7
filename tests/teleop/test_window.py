"""The window draws its overlays: pixels differ where an overlay is, and only with the
telemetry that feeds it; screenshots are PNGs written atomically; the CLI under a real X server."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import sa_gym  # noqa: F401
from sa_gym.teleop.session import OracleCard

SIZE = (480, 300)


def _draw(window, obs, info):
    frame = np.full((96, 96, 3), 128, np.uint8)  # a fixed MuJoCo frame: the panel is under test
    window.draw(obs, info, {"time": 1.0, "episode": "1/1", "task": "DC"}, frame=frame)
    return window.pixels().astype(int)


def _changed(a, b, box):
    x0, y0, x1, y1 = box
    return int(np.any(a[y0:y1, x0:x1] != b[y0:y1, x0:x1], axis=-1).sum())


def test_indoor_overlays_are_drawn_where_they_belong(headless, tmp_path):
    from sa_gym.teleop.window import TeleopWindow

    env = gym.make("sa_gym/IndoorTeleop-v0", task="DC", render_mode="rgb_array", width=96, height=96)
    obs, info = env.reset(seed=4)
    plain = TeleopWindow(env, size=SIZE, overlays=False, display=False)
    over = TeleopWindow(env, size=SIZE, display=False)
    assist = {**info, "alpha": 0.6, "entropy": 0.3, "confidence": 0.7, "component": info["candidates"]["ids"][0],
              "component_index": 0, "cluster": 2, "u_human": np.array([1.0, 0.0, 0.0]),
              "u_auto": np.array([0.0, 1.0, 0.0]), "u_exec": np.array([0.4, 0.6, 0.0])}
    a, b = _draw(plain, obs, assist), _draw(over, obs, assist)
    panel = (over.view, over.hud_h, SIZE[0], SIZE[1])
    view = (0, over.hud_h, over.view, SIZE[1])
    assert _changed(a, b, panel) > 200  # arrows, target ring, bars
    assert _changed(a, b, view) == 0  # the MuJoCo view is not drawn over
    bars = (over.view, SIZE[1] - 104, SIZE[0], SIZE[1])
    assert _changed(a, b, bars) > 100
    # without assistance telemetry there is nothing to overlay beyond the "no assistance" note
    c, d = _draw(plain, obs, info), _draw(over, obs, info)
    assert _changed(c, d, panel) < _changed(a, b, panel) / 4
    # the orange arrow (u_auto, robot-frame +y) is drawn: orange pixels appear only with it
    orange = np.all(np.abs(b - np.array([240, 140, 20])) < 10, axis=-1).sum()
    assert orange > 20 and np.all(np.abs(a - np.array([240, 140, 20])) < 10, axis=-1).sum() == 0
    path = over.screenshot(tmp_path / "indoor.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="must end in .png"):
        over.screenshot(tmp_path / "x.jpg")
    env.close()


def test_excavator_flash_card_is_drawn_from_the_hint_telemetry(headless):
    from sa_gym.teleop.window import TeleopWindow

    env = OracleCard(gym.make("sa_gym/ExcavatorTruckLoading-v0", render_mode="rgb_array", width=96, height=96))
    obs, info = env.reset(seed=1)
    assert info["hint_n_steps"] == 12 and info["hint_step"] == 5 and np.any(info["hint_levers"] != 0)
    plain = TeleopWindow(env, size=SIZE, overlays=False, display=False)
    over = TeleopWindow(env, size=SIZE, display=False)
    a, b = _draw(plain, obs, info), _draw(over, obs, info)
    card = (over.view, over.hud_h, SIZE[0], SIZE[1])
    assert _changed(a, b, card) > 200  # target pose, lever rows, progress, "step k of n"
    assert _changed(a, b, (0, over.hud_h, over.view, SIZE[1])) == 0
    env.close()


def test_window_refuses_an_env_without_rgb_frames(headless):
    from sa_gym.teleop.window import TeleopWindow

    env = gym.make("sa_gym/IndoorTeleop-v0")
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        TeleopWindow(env, display=False)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs Xvfb: apt-get install xvfb")
def test_cli_screenshot_under_a_real_x_server_shows_the_overlays(tmp_path):
    """``sa-gym teleop`` in a real X window (Xvfb), a scripted device, --screenshot."""
    pytest.importorskip("pygame")
    script = tmp_path / "s.csv"
    script.write_text("t,u0,u1,u2,u3\n0,0.5,0.5,-0.3,0.2\n")
    shot = tmp_path / "shot.png"
    env = {k: v for k, v in os.environ.items() if k != "SDL_VIDEODRIVER"}
    env["MUJOCO_GL"] = "egl"  # the headless default; the view renders on its own thread, beside SDL's X11 window
    proc = subprocess.run(
        ["xvfb-run", "-a", sys.executable, "-m", "sa_gym", "teleop", "sa_gym/ExcavatorTruckLoading-v0",
         "--device", f"script:{script}", "--hints", "oracle", "--seconds", "1", "--no-realtime",
         "--screenshot", str(shot), "--record", str(tmp_path / "r.npz")],
        capture_output=True, text=True, timeout=240, env=env, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    from PIL import Image

    px = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert px.shape == (540, 960, 3)
    card = px[56:, 480:]
    orange = np.all(np.abs(card - np.array([240, 140, 20])) < 12, axis=-1).sum()
    assert orange > 50  # the target pose and the lever arrows of the flash card


def test_background_renderer_shows_the_state_it_was_handed(headless):
    import time

    from sa_gym.teleop.window import BackgroundRenderer

    env = gym.make("sa_gym/IndoorTeleop-v0", task="DC", render_mode="rgb_array", width=96, height=96,
                   camera="chase")
    env.reset(seed=4)
    bg = BackgroundRenderer(env.unwrapped, 96, 96)

    def differ(a, b):  # fraction of pixels that differ clearly
        return float(np.mean(np.any(np.abs(a.astype(int) - b.astype(int)) > 30, axis=-1)))

    try:
        bg.submit()
        first = bg.latest(wait=20.0)
        assert first is not None and first.shape == (96, 96, 3) and first.dtype == np.uint8
        assert differ(first, env.render()) < 0.01  # the env's own view of the same state
        for _ in range(15):
            env.step(np.array([1.0, 0.0, 0.5]))
        bg.submit()
        for _ in range(2000):  # until the thread has rendered the new state
            if bg.renders >= 2:
                break
            time.sleep(0.01)
        moved = bg.latest()
        assert bg.renders >= 2
        assert differ(moved, env.render()) < 0.01 and differ(moved, first) > 0.05
    finally:
        bg.close()
        env.close()
