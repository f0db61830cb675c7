"""``make_operator(env, profile, seed)``: the scripted operator that suits an environment.

=================================  =====================================================
environment (``env.unwrapped``)    operator
=================================  =====================================================
``IndoorTeleopEnv``                :class:`~sa_gym.operators.indoor.IndoorOperator` (every
                                   task; ``task="DC"`` etc. gives the single-task class)
                                   with the env's map knowledge and a
                                   :class:`~sa_gym.operators.profile.HumanProfile`
``ExcavatorTruckLoadingEnv``       ``"expert"`` -> ``ExcavatorExpert``; an excavator novice
                                   preset (``"novice"``, ``"beginner"``, ``"trained"``) or an
                                   ``ExcavatorNoviceProfile`` -> ``ExcavatorNovice``
                                   (``guided=True`` or ``"guided"`` -> ``GuidedExcavatorNovice``);
                                   any other :data:`~sa_gym.operators.profile.PROFILES` name or
                                   a ``HumanProfile`` -> the expert through that profile's
                                   :class:`~sa_gym.operators.profile.HumanChannel`
=================================  =====================================================

The excavator operators (``sa_gym.operators.excavator``) are imported only when an excavator
environment is given.
"""

from __future__ import annotations

from typing import Any

from sa_gym.envs.indoor.env import IndoorTeleopEnv
from sa_gym.envs.indoor.tasks import task_code
from sa_gym.operators.base import HumanizedOperator
from sa_gym.operators.indoor import TASK_OPERATORS, IndoorGains, IndoorOperator
from sa_gym.operators.profile import PROFILES, HumanProfile, resolve_profile


def _excavator_env_class():
    try:
        from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
    except ImportError:  # pragma: no cover - the excavator env is part of the package
        return None
    return ExcavatorTruckLoadingEnv


def make_operator(env, profile: str | HumanProfile = "expert", seed: int | None = None, **kwargs: Any):
    """The scripted operator for ``env`` (any wrapper stack; dispatches on ``env.unwrapped``).

    Args:
        env: an indoor or excavator environment (wrapped or not).
        profile: a preset name or a profile object (see the module table).
        seed: the operator's seed (``operator.reset(seed=...)`` per episode overrides it).
        **kwargs: indoor: ``task`` (restrict to one task type), ``gains`` (an
            :class:`~sa_gym.operators.indoor.IndoorGains` or a dict of its fields);
            excavator: passed to the operator's constructor (``guided=True`` selects the
            guided novice).
    """
    base = getattr(env, "unwrapped", env)
    if isinstance(base, IndoorTeleopEnv):
        return _indoor(env, profile, seed, **kwargs)
    exc_cls = _excavator_env_class()
    if exc_cls is not None and isinstance(base, exc_cls):
        return _excavator(base, profile, seed, **kwargs)
    raise TypeError(
        f"make_operator: no scripted operator for {type(base).__name__}; supported environments: "
        f"IndoorTeleopEnv (sa_gym/IndoorTeleop-v0 and its per-task ids) and ExcavatorTruckLoadingEnv "
        f"(sa_gym/ExcavatorTruckLoading-v0). For another env wrap a policy with PolicyOperator"
    )


def _indoor(env, profile, seed, task: str | None = None, gains: IndoorGains | dict | None = None, **kwargs):
    if kwargs:
        raise TypeError(f"make_operator: unknown keyword(s) {sorted(kwargs)} for an indoor env; use task=, gains=")
    prof = _indoor_profile(profile)
    if isinstance(gains, dict):
        gains = IndoorGains(**gains)
    cls = IndoorOperator if task is None else TASK_OPERATORS[task_code(task)]
    return cls.from_env(env, profile=prof, seed=seed, gains=gains)


def _indoor_profile(profile) -> HumanProfile:
    if isinstance(profile, str) and profile.strip().lower() not in PROFILES:
        raise ValueError(f"profile={profile!r} is not an operator profile for the indoor env; "
                         f"choose one of {sorted(PROFILES)} or pass a HumanProfile")
    return resolve_profile(profile)


def _excavator(env, profile, seed, guided: bool = False, **kwargs):
    from sa_gym.operators import excavator as ex

    dt = float(env.control_dt)
    hyd = env.hydraulics
    novice_cls = ex.GuidedExcavatorNovice if guided else ex.ExcavatorNovice
    if isinstance(profile, ex.ExcavatorNoviceProfile):
        return novice_cls(profile, control_dt=dt, max_speed=hyd.max_speed, seed=seed, **kwargs)
    if isinstance(profile, HumanProfile):
        expert = ex.ExcavatorExpert(control_dt=dt, max_speed=hyd.max_speed, lag=hyd.lag, seed=seed, **kwargs)
        return HumanizedOperator(expert, profile, dim=4, dt=dt, seed=seed)
    if not isinstance(profile, str):
        raise TypeError(f"profile={profile!r} must be a preset name, a HumanProfile or an ExcavatorNoviceProfile")
    name = profile.strip().lower()
    if name == "expert":
        if guided:
            raise ValueError("guided=True selects the guided novice; use a novice profile such as 'novice'")
        return ex.ExcavatorExpert(control_dt=dt, max_speed=hyd.max_speed, lag=hyd.lag, seed=seed, **kwargs)
    if name in ("guided", "guided_novice"):
        return ex.GuidedExcavatorNovice("novice", control_dt=dt, max_speed=hyd.max_speed, seed=seed, **kwargs)
    if name in ex.NOVICE_PROFILES:
        return novice_cls(name, control_dt=dt, max_speed=hyd.max_speed, seed=seed, **kwargs)
    if name in PROFILES:
        expert = ex.ExcavatorExpert(control_dt=dt, max_speed=hyd.max_speed, lag=hyd.lag, seed=seed, **kwargs)
        return HumanizedOperator(expert, PROFILES[name], dim=4, dt=dt, seed=seed)
    choices = sorted({"expert", "guided", *ex.NOVICE_PROFILES, *PROFILES})
    raise ValueError(f"profile={profile!r} is not an operator profile for the excavator env; choose one of {choices}, "
                     f"a HumanProfile or an ExcavatorNoviceProfile")


__all__ = ["make_operator"]
