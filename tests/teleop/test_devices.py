"""Devices: keyboard ramp and key maps, gamepad deadzone / calibration / layouts (a fake
joystick at the device boundary), the scripted CSV device and its errors."""

from __future__ import annotations

import numpy as np
import pytest

from sa_gym.teleop import (
    Calibration,
    GamepadDevice,
    KeyboardDevice,
    ScriptDevice,
    save_script,
    sticks_to_indoor,
    sticks_to_levers,
)
from sa_gym.teleop.devices import apply_deadzone


class FakeJoystick:
    """``get_axis(i)`` returns whatever the test set in ``values``."""

    def __init__(self, n: int = 6):
        self.values = [0.0] * n

    def get_axis(self, i: int) -> float:
        return self.values[i]


# -- keyboard ---------------------------------------------------------------------------
def test_keyboard_ramp_reaches_full_deflection_after_ramp_time_and_returns():
    kb = KeyboardDevice(ramp_time=0.3, return_time=0.15)
    assert kb.action_dim == 3
    kb.reset()
    np.testing.assert_array_equal(kb.command(0.0), [0, 0, 0])
    kb.press("w")
    u1 = kb.command(0.1)
    u2 = kb.command(0.2)
    u3 = kb.command(0.4)
    assert 0.2 < u1[0] < 0.45 and u1[0] < u2[0] < 1.0  # a stick being pushed, not a step
    assert u3[0] == pytest.approx(1.0)
    assert u3[1] == 0 and u3[2] == 0
    kb.release("w")
    assert 0.0 < kb.command(0.5)[0] < 0.6
    assert kb.command(0.7)[0] == 0.0


def test_keyboard_indoor_map_and_opposite_keys_cancel():
    kb = KeyboardDevice(ramp_time=0.1)
    kb.command(0.0)
    for key, expect in (("s", [-1, 0, 0]), ("a", [0, 1, 0]), ("d", [0, -1, 0]), ("q", [0, 0, 1]),
                        ("right", [0, 0, -1])):
        kb.reset()
        kb.command(0.0)
        kb.press(key)
        np.testing.assert_allclose(kb.command(0.5), expect)
    kb.reset()
    kb.command(0.0)
    kb.press("w")
    kb.press("s")
    np.testing.assert_array_equal(kb.command(1.0), [0, 0, 0])


def test_keyboard_custom_map_and_excavator_layouts():
    kb = KeyboardDevice({"x": (2, -1)}, ramp_time=0.1)
    kb.command(0.0)
    kb.press("x")
    kb.press("w")  # not in the custom map
    np.testing.assert_allclose(kb.command(1.0), [0, 0, -1])
    # excavator: w = left stick forward = stick out (iso) / boom down (sae)
    for layout, lever, sign in (("iso", 2, 1.0), ("sae", 1, -1.0)):
        kb = KeyboardDevice(layout=layout, ramp_time=0.1)
        assert kb.action_dim == 4
        kb.command(0.0)
        kb.press("w")
        u = kb.command(1.0)
        expect = np.zeros(4)
        expect[lever] = sign
        np.testing.assert_allclose(u, expect)


def test_keyboard_bad_settings_are_named():
    with pytest.raises(ValueError, match="ramp_time=0.*positive"):
        KeyboardDevice(ramp_time=0)
    with pytest.raises(ValueError, match="key_map entry 'w'.*axis in 0..2"):
        KeyboardDevice({"w": (3, 1)})
    with pytest.raises(ValueError, match="layout='din'.*iso"):
        KeyboardDevice(layout="din")


# -- gamepad ----------------------------------------------------------------------------
def test_sticks_to_levers_iso_and_sae_patterns():
    # iso: left x swing (left = +swing), left y stick out; right x bucket dump, right y boom down
    np.testing.assert_array_equal(sticks_to_levers((-1, 0), (0, 0), "iso"), [1, 0, 0, 0])
    np.testing.assert_array_equal(sticks_to_levers((0, 1), (0, 0), "iso"), [0, 0, 1, 0])
    np.testing.assert_array_equal(sticks_to_levers((0, 0), (1, 0), "iso"), [0, 0, 0, 1])
    np.testing.assert_array_equal(sticks_to_levers((0, 0), (0, -1), "iso"), [0, 1, 0, 0])
    # sae: left y boom, right y stick; swing and bucket as iso
    np.testing.assert_array_equal(sticks_to_levers((0, -1), (0, 0), "sae"), [0, 1, 0, 0])
    np.testing.assert_array_equal(sticks_to_levers((0, 0), (0, 1), "sae"), [0, 0, 1, 0])
    np.testing.assert_array_equal(sticks_to_levers((-1, 0), (1, 0), "sae"), [1, 0, 0, 1])
    np.testing.assert_array_equal(sticks_to_indoor((0.5, 1), (-1, 0)), [1, -0.5, 1])


def test_gamepad_deadzone_rescales_continuously():
    np.testing.assert_allclose(apply_deadzone([0.05, -0.1, 0.55, -1.0], 0.1), [0, 0, 0.5, -1.0])
    js = FakeJoystick()
    pad = GamepadDevice(js, layout="iso", deadzone=0.2)
    js.values[0] = 0.15  # left x inside the deadzone
    js.values[1] = -0.6  # left y pushed forward (pygame: negative) beyond it
    u = pad.command(0.0)
    assert u[0] == 0.0
    assert u[2] == pytest.approx(0.5)  # (0.6 - 0.2) / 0.8, stick out under iso


def test_gamepad_calibration_centre_and_range():
    js = FakeJoystick()
    pad = GamepadDevice(js, deadzone=0.0, invert=(False, False, False, False))
    rest = [[0.1, -0.05, 0.0, 0.0]] * 3  # a stick that rests off-centre
    sweep = [[-0.7, -0.9, -1.0, -1.0], [0.9, 0.8, 1.0, 1.0]]  # and does not reach +-1
    cal = pad.calibrate(rest, sweep)
    assert cal.centre[0] == pytest.approx(0.1)
    js.values[:2] = [0.1, -0.05]
    np.testing.assert_allclose(pad.sticks()[:2], [0, 0], atol=1e-12)
    js.values[:2] = [0.9, -0.9]
    np.testing.assert_allclose(pad.sticks()[:2], [1, -1])
    js.values[:2] = [-0.3, 0.375]
    np.testing.assert_allclose(pad.sticks()[:2], [-0.5, 0.5])
    with pytest.raises(ValueError, match="axis 0: need low < centre < high"):
        Calibration((0.0,), (0.5,), (1.0,))


def test_gamepad_layouts_and_indoor_mapping_from_the_fake_joystick():
    js = FakeJoystick()
    js.values[4] = -1.0  # right stick forward
    assert GamepadDevice(js, layout="iso", deadzone=0).command(0)[1] == -1.0  # boom down
    assert GamepadDevice(js, layout="sae", deadzone=0).command(0)[2] == 1.0  # stick out
    js.values[4] = 0.0
    js.values[1] = -1.0  # left stick forward: indoor drives forward
    np.testing.assert_array_equal(GamepadDevice(js, deadzone=0).command(0), [1, 0, 0])
    js.values[1] = float("nan")  # a broken reading never escapes
    assert np.all(np.isfinite(GamepadDevice(js).command(0)))
    with pytest.raises(ValueError, match="deadzone=1.0 must be a number in"):
        GamepadDevice(js, deadzone=1.0)
    with pytest.raises(ValueError, match="axes=.*four joystick axis indices"):
        GamepadDevice(js, axes=(0, 1))


# -- script -----------------------------------------------------------------------------
def test_script_rows_are_held_until_the_next(tmp_path):
    path = tmp_path / "s.csv"
    save_script(path, [0.0, 0.3, 1.0], [[0.5, 0, 0], [1, 2, -3], [0, 0, 0.25]])
    dev = ScriptDevice(path, action_dim=3)
    np.testing.assert_array_equal(dev.command(0.0), [0.5, 0, 0])
    np.testing.assert_array_equal(dev.command(0.2), [0.5, 0, 0])
    np.testing.assert_array_equal(dev.command(0.1 * 3), [1, 1, -1])  # 0.30000000000000004; clipped
    np.testing.assert_array_equal(dev.command(0.99), [1, 1, -1])
    np.testing.assert_array_equal(dev.command(0.1 * 10 - 1e-12), [0, 0, 0.25])  # within the tolerance
    np.testing.assert_array_equal(dev.command(5.0), [0, 0, 0.25])
    assert ScriptDevice(rows=[[0.5, 1.0]]).command(0.2)[0] == 0.0  # zero before the first row
    assert dev.duration == 1.0


@pytest.mark.parametrize("text, match", [
    ("", "empty"),
    ("time,u0\n0,1\n", "header 'time,u0' must be t,u0,u1"),
    ("t,u1\n0,1\n", "must be t,u0"),
    ("t,u0\n", "no rows"),
    ("t,u0\n0,1\n0.5,1,2\n", "line 3 has 3 values"),
    ("t,u0\n0,1\n0.5,x\n", "line 3 holds a value that is not a number"),
    ("t,u0\n0,1\n0.5,1\n0.5,0\n", "increase strictly.*row 3 has t=0.5"),
    ("t,u0\n-1,1\n", "negative"),
    ("t,u0\n0,nan\n", "NaN or inf"),
])
def test_script_bad_files_are_named(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        ScriptDevice(path)


def test_script_wrong_width_names_the_action_space(tmp_path):
    path = tmp_path / "w.csv"
    path.write_text("t,u0,u1\n0,1,1\n")
    with pytest.raises(ValueError, match="2 command columns but the env's action space has 4"):
        ScriptDevice(path, action_dim=4)
    with pytest.raises(ValueError, match="exactly one of path"):
        ScriptDevice()


def test_keyboard_reads_pygame_key_events_and_lets_go_when_the_focus_is_lost():
    pygame = pytest.importorskip("pygame")
    kb = KeyboardDevice(ramp_time=0.1)
    kb.command(0.0)
    down = pygame.event.Event(pygame.KEYDOWN, key=pygame.K_w, mod=0)
    kb.command(0.5, [down])
    assert kb.held == {"w"} and kb.command(1.0)[0] == pytest.approx(1.0)
    kb.command(1.1, [pygame.event.Event(pygame.KEYUP, key=pygame.K_w, mod=0)])
    assert kb.held == set()
    kb.command(2.0, [down, pygame.event.Event(pygame.KEYDOWN, key=pygame.K_q, mod=0)])
    assert kb.held == {"w", "q"}
    kb.command(2.1, [pygame.event.Event(pygame.WINDOWFOCUSLOST)])
    assert kb.held == set() and np.all(kb.command(5.0) == 0)
