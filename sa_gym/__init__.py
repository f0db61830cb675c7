"""sa_gym: MuJoCo-based Gymnasium environments and wrappers for shared-autonomy research.

Importing the package registers every environment id (``sa_gym/...``) with Gymnasium; it
imports nothing heavy (MuJoCo models are built when an environment is made).
"""

from sa_gym._registration import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "__version__", "register_envs"]
