"""Simulated human operators: the operator protocol, human profiles, scripted and learned operators.

* :class:`Operator` -- ``reset(seed=None)`` and ``act(obs, info) -> np.ndarray``; operators
  read their hidden intent from ``info["intent"]`` and never touch the simulator.
* :class:`HumanProfile`, :data:`PROFILES`, :class:`HumanChannel`, :func:`apply_profile` --
  reaction delay, white / coloured / tremor noise, deadzone, quantisation, overshoot, bursty
  lapses and speed preference, applied to an ideal command (reusable by any operator;
  :class:`HumanizedOperator` wraps one).
* Scripted indoor operators for the seven task types (:class:`IndoorOperator` drives all).
* :class:`PolicyOperator` (a stable-baselines3 model) and :class:`BehaviourCloningOperator`.
* :func:`make_operator` -- the scripted operator that suits an environment.
* The excavator operators (``ExcavatorExpert``, ``ExcavatorNovice``, ``GuidedExcavatorNovice``)
  are re-exported when their module imports.
"""

from sa_gym.operators.base import HumanizedOperator, Operator, ScriptedOperator, rollout
from sa_gym.operators.factory import make_operator
from sa_gym.operators.indoor import (
    TASK_OPERATORS,
    DockingOperator,
    DoorwayCrossingOperator,
    GapCrossingOperator,
    IndoorGains,
    IndoorMapKnowledge,
    IndoorOperator,
    ObjectBypassOperator,
    ObjectInspectionOperator,
    WallFollowingOperator,
    WallInspectionOperator,
)
from sa_gym.operators.learned import BehaviourCloningOperator, PolicyOperator, indoor_features, laser_summary
from sa_gym.operators.profile import PROFILES, HumanChannel, HumanProfile, apply_profile, resolve_profile

__all__ = [
    "BehaviourCloningOperator",
    "DockingOperator",
    "DoorwayCrossingOperator",
    "GapCrossingOperator",
    "HumanChannel",
    "HumanProfile",
    "HumanizedOperator",
    "IndoorGains",
    "IndoorMapKnowledge",
    "IndoorOperator",
    "ObjectBypassOperator",
    "ObjectInspectionOperator",
    "Operator",
    "PROFILES",
    "PolicyOperator",
    "ScriptedOperator",
    "TASK_OPERATORS",
    "WallFollowingOperator",
    "WallInspectionOperator",
    "apply_profile",
    "indoor_features",
    "laser_summary",
    "make_operator",
    "resolve_profile",
    "rollout",
]

# the excavator operators (sa_gym.operators.excavator), re-exported
from sa_gym.operators.excavator import (  # noqa: E402
    FIG7_VARIANTS,
    NOVICE_PROFILES,
    ExcavatorExpert,
    ExcavatorNovice,
    ExcavatorNoviceProfile,
    GuidedExcavatorNovice,
)

__all__ += [
    "ExcavatorExpert",
    "ExcavatorNovice",
    "ExcavatorNoviceProfile",
    "FIG7_VARIANTS",
    "GuidedExcavatorNovice",
    "NOVICE_PROFILES",
]
