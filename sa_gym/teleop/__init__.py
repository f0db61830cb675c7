"""A person in the loop: input devices, :class:`HumanOperator`, the live window, replay.

* :mod:`sa_gym.teleop.devices` -- :class:`KeyboardDevice`, :class:`GamepadDevice` (two sticks,
  ``iso`` / ``sae`` excavator patterns), :class:`ScriptDevice` (CSV ``t,u0,u1,...``);
* :mod:`sa_gym.teleop.operator` -- :class:`HumanOperator` (the Operator protocol);
* :mod:`sa_gym.teleop.window` -- the live pygame window with its overlays and the real-time
  session loop (``sa-gym teleop``), and replay (``sa-gym replay``).

pygame (``pip install "sa_gym[teleop]"``) is imported only when a window opens or a keyboard
event is read; the devices, the operator and the headless loop import without it.
"""

from sa_gym.teleop.devices import (
    EXCAVATOR_KEYS,
    INDOOR_KEYS,
    LAYOUTS,
    Calibration,
    Device,
    GamepadDevice,
    KeyboardDevice,
    ScriptDevice,
    make_device,
    save_script,
    sticks_to_indoor,
    sticks_to_levers,
)
from sa_gym.teleop.operator import HumanOperator, record_metadata

__all__ = [
    "EXCAVATOR_KEYS", "INDOOR_KEYS", "LAYOUTS", "Calibration", "Device", "GamepadDevice", "HumanOperator",
    "KeyboardDevice", "ScriptDevice", "make_device", "record_metadata", "save_script", "sticks_to_indoor", "sticks_to_levers",
]
