"""The env's docstring and its signature agree on every default (docs drift otherwise)."""

from __future__ import annotations

import inspect
import math
import re

from sa_gym.envs.indoor import IndoorTeleopEnv


def test_documented_defaults_match_signature():
    doc = IndoorTeleopEnv.__doc__
    section = doc.split("## Arguments", 1)[1].split("## Version history", 1)[0]
    documented = dict(re.findall(r"``(\w+)=([^`]+)``", section))
    params = inspect.signature(IndoorTeleopEnv.__init__).parameters
    assert documented, "no `name=default` entries found in the Arguments section"
    for name, text in documented.items():
        assert name in params, f"documented argument {name!r} is not in the signature"
        default = params[name].default
        if text == "TaskParams()":
            assert default is None  # None means TaskParams()
            continue
        value = eval(text, {"pi": math.pi})  # noqa: S307 - our own docstring
        assert value == default, f"{name}: docstring says {text}, signature has {default!r}"
    undocumented = [p for p in params if p not in ("self", "scenario", "task", "render_mode", "camera")
                    and p not in documented]
    assert not undocumented, f"arguments missing from the docstring: {undocumented}"
