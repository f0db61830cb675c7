"""sa_gym: MuJoCo-based Gymnasium environments and wrappers for shared-autonomy research.

Importing the package registers every environment id (``sa_gym/...``) with Gymnasium; it
imports nothing heavy (MuJoCo models are built when an environment is made).
"""

import os as _os
import sys as _sys

# Headless offscreen rendering: MuJoCo picks its OpenGL platform when it is first imported.
# Default to EGL when nothing chose one and there is no display (set MUJOCO_GL yourself to
# override, e.g. MUJOCO_GL=osmesa after `apt-get install libosmesa6`).
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY") and "mujoco" not in _sys.modules:
    _os.environ["MUJOCO_GL"] = "egl"

from sa_gym._registration import ENV_IDS, register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "__version__", "register_envs"]
