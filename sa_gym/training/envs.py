"""Environments for training: ``gym.make`` + intent + guidance + assistance + ``Monitor``.

Wrapper order (innermost first)::

    gym.make(env_id, max_episode_steps, **env_kwargs)
      -> reward shaping               (recipe.reward_shaping; potential-based, training aid)
      -> IntentObservation            (recipe.intent_observation; indoor agents playing the human)
      -> guidance wrapper             (GUIDANCE_WRAPPERS[guidance](env, **wrapper_kwargs))
      -> assistance wrapper           (ASSISTANCE_WRAPPERS[assistance](env, **assistance_kwargs))
      -> Monitor                      (episode return, length, info["success"])

Guidance and assistance wrappers come from two small registries of factories, so that the
wrappers of other modules plug in without this module knowing them: a factory is a
:class:`WrapperFactory` (``factory(env, **kwargs) -> env``) and ``None`` means no wrapper.
Factories import their wrapper lazily. ``WrapperFactory.retention_kwargs`` are the keyword
arguments that switch the wrapper's help off while keeping its observation space (the
retention test: an agent trained with the help, evaluated without it). For the hint that is
``{"mode": "none"}``: the ``hint`` key stays in the observation, filled with zeros.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym


@dataclasses.dataclass(frozen=True)
class WrapperFactory:
    """A named wrapper constructor for the registries.

    Attributes:
        name: registry key.
        build: ``build(env, **kwargs) -> gym.Env``.
        retention_kwargs: kwargs that switch the help off with the same observation space
            (``None``: the wrapper has no such mode, no retention evaluation).
        description: one line for error messages and ``--help``.
    """

    name: str
    build: Callable[..., gym.Env]
    retention_kwargs: Mapping[str, Any] | None = None
    description: str = ""

    def __call__(self, env: gym.Env, **kwargs) -> gym.Env:
        return self.build(env, **kwargs)


# ---------------------------------------------------------------------------- factories
@functools.lru_cache(maxsize=8)
def default_task_structure(seed: int = 0, n_demos: int = 3, variant: str = "two_cycles_30s"):
    """The task structure the ``"hint"`` factory uses when none is passed.

    Learned without ground truth, as in the excavator paper: ``n_demos`` expert
    demonstrations of the Fig. 7 ``variant`` (seeded by ``seed``), segmented online by
    VGP-NBC with the joint-velocity-direction feature map
    (:data:`~sa_gym.assist.segmentation.DEFAULT_SEGMENTERS` ``["velocity"]``), turned into
    a :class:`~sa_gym.assist.TaskStructure` (cluster order, end poses, flash cards). About 3 s;
    cached per process. The same structure serves every training seed: it is the teacher's
    knowledge, not the novice's.
    """
    from sa_gym.assist import TaskStructure
    from sa_gym.assist.segmentation import DEFAULT_SEGMENTERS
    from sa_gym.data.collect import collect_excavator_demos

    demos = collect_excavator_demos(variant, n_demos, seed=seed)
    return TaskStructure.from_demonstrations(demos, DEFAULT_SEGMENTERS["velocity"])


@functools.lru_cache(maxsize=8)
def default_recognizer(seed: int = 0, n_episodes: int = 6, scenario: str = "office", tasks: tuple[str, ...] = ("DC",)):
    """The task recogniser the ``"blend"`` factory uses when none is passed: a
    :class:`~sa_gym.assist.TaskRecognizer` fitted on ``n_episodes`` expert demonstrations per
    task of ``tasks`` in ``scenario`` (demonstration seed ``seed``; the bundled indoor recipe
    trains on doorway crossing in the office). About 10-30 s; cached per process. As for the
    hint's structure, it is the robot's knowledge, the same for every training seed."""
    from sa_gym.assist import TaskRecognizer
    from sa_gym.data.collect import collect_expert_demonstrations

    demos = collect_expert_demonstrations({str(scenario): tuple(tasks)}, int(n_episodes), int(seed))
    return TaskRecognizer.from_demonstrations(demos, random_state=int(seed))


def _build_hint(env: gym.Env, structure=None, **kwargs) -> gym.Env:
    from sa_gym.wrappers.hint import SubgoalHintWrapper

    if structure is None:
        structure = default_task_structure()
    return SubgoalHintWrapper(env, structure, **kwargs)


def _build_assistance(env: gym.Env, **kwargs) -> gym.Env:
    try:
        from sa_gym.wrappers.assistance import AssistanceWrapper
    except ImportError:
        raise ValueError("assistance='blend' needs sa_gym.wrappers.assistance.AssistanceWrapper, which this "
                         "installation does not have; use assistance='none'") from None
    if kwargs.get("recognizer") is None:
        kwargs["recognizer"] = default_recognizer()
    return AssistanceWrapper(env, **kwargs)


#: guidance name -> factory (``None``: no wrapper). ``"hint"``: :class:`SubgoalHintWrapper`
#: (kwargs: ``structure`` -- default :func:`default_task_structure` --, ``mode``, ``window``, ...).
GUIDANCE_WRAPPERS: dict[str, WrapperFactory | None] = {
    "none": None,
    "hint": WrapperFactory("hint", _build_hint, retention_kwargs={"mode": "none"},
                           description="SubgoalHintWrapper flash cards in obs['hint'] (excavator)"),
}

#: assistance name -> factory (``None``: no wrapper). ``"blend"``: ``AssistanceWrapper``
#: (kwargs passed through; ``recognizer`` -- default :func:`default_recognizer` --,
#: ``arbitration``, ...). Its retention mode is
#: ``arbitration="none"`` (alpha = 0: the agent's command goes through unchanged; the
#: ``assist`` observation -- recognition output -- is still there, with the same space).
ASSISTANCE_WRAPPERS: dict[str, WrapperFactory | None] = {
    "none": None,
    "blend": WrapperFactory("blend", _build_assistance, retention_kwargs={"arbitration": "none"},
                            description="AssistanceWrapper action blending (indoor)"),
}


#: the factories whose vector versions the native backend uses (a name registered anew, with
#: ``replace=True``, has none: it trains on single envs)
_VECTOR_GUIDANCE = {"none": None, "hint": GUIDANCE_WRAPPERS["hint"]}
_VECTOR_ASSISTANCE = {"none": None, "blend": ASSISTANCE_WRAPPERS["blend"]}


def _has_vector_version(registry: dict, built_in: dict, name: str) -> bool:
    return name in built_in and name in registry and registry[name] is built_in[name]


def register_guidance(name: str, factory: WrapperFactory | Callable[..., gym.Env] | None,
                      retention_kwargs: Mapping[str, Any] | None = None, replace: bool = False) -> None:
    """Add a guidance factory (a :class:`WrapperFactory` or a plain callable)."""
    _register(GUIDANCE_WRAPPERS, "guidance", name, factory, retention_kwargs, replace)


def register_assistance(name: str, factory: WrapperFactory | Callable[..., gym.Env] | None,
                        retention_kwargs: Mapping[str, Any] | None = None, replace: bool = False) -> None:
    """Add an assistance factory (a :class:`WrapperFactory` or a plain callable)."""
    _register(ASSISTANCE_WRAPPERS, "assistance", name, factory, retention_kwargs, replace)


def _register(registry, kind, name, factory, retention_kwargs, replace):
    if not isinstance(name, str) or not name:
        raise ValueError(f"{kind} name={name!r} must be a non-empty string")
    if name in registry and not replace:
        raise ValueError(f"{kind} {name!r} is already registered; pass replace=True to override it")
    if factory is not None and not isinstance(factory, WrapperFactory):
        if not callable(factory):
            raise TypeError(f"{kind} factory for {name!r} must be callable (env, **kwargs) -> env")
        factory = WrapperFactory(name, factory, retention_kwargs)
    registry[name] = factory


def lookup(registry: Mapping[str, WrapperFactory | None], kind: str, name: str) -> WrapperFactory | None:
    """The factory of ``name`` or a ``ValueError`` naming the registered choices."""
    if not isinstance(name, str) or name not in registry:
        raise ValueError(f"{kind}={name!r} is not registered; use one of {sorted(registry)} "
                         f"(or add one with sa_gym.training.register_{kind})")
    return registry[name]


# ---------------------------------------------------------------------------- builders
def make_env(env_id: str, *, guidance: str = "none", assistance: str = "none",
             env_kwargs: Mapping[str, Any] | None = None, wrapper_kwargs: Mapping[str, Any] | None = None,
             assistance_kwargs: Mapping[str, Any] | None = None, intent_observation: bool = False,
             max_episode_steps: int | None = None, reward_shaping: str | None = None,
             shaping_kwargs: Mapping[str, Any] | None = None, monitor: bool = True,
             monitor_keywords: Sequence[str] = ("success",)) -> gym.Env:
    """One wrapped environment (see the module docstring for the order).

    Args:
        env_id: a registered id (``import sa_gym`` registers them).
        guidance: key of :data:`GUIDANCE_WRAPPERS`; ``wrapper_kwargs`` go to its factory.
        assistance: key of :data:`ASSISTANCE_WRAPPERS`; ``assistance_kwargs`` go to its factory.
        env_kwargs: ``gym.make`` keyword arguments.
        intent_observation: wrap with :class:`~sa_gym.wrappers.IntentObservation`.
        max_episode_steps: TimeLimit override (``None``: the registration's).
        reward_shaping: ``None`` or a :data:`~sa_gym.training.shaping.REWARD_SHAPINGS` key;
            ``shaping_kwargs`` (e.g. ``gamma``) go to its wrapper.
        monitor: wrap with SB3's ``Monitor`` (episode statistics; imports stable-baselines3).
        monitor_keywords: ``info`` keys the ``Monitor`` copies into the episode record.
    """
    import sa_gym  # noqa: F401  (registers the ids)

    g_factory = lookup(GUIDANCE_WRAPPERS, "guidance", guidance)
    a_factory = lookup(ASSISTANCE_WRAPPERS, "assistance", assistance)
    if wrapper_kwargs and g_factory is None:
        raise ValueError(f"wrapper_kwargs={dict(wrapper_kwargs)!r} were given but guidance='none' builds "
                         "no wrapper; drop them or choose a guidance")
    if assistance_kwargs and a_factory is None:
        raise ValueError(f"assistance_kwargs={dict(assistance_kwargs)!r} were given but assistance='none' "
                         "builds no wrapper; drop them or choose an assistance")
    if env_id not in gym.registry:
        sa_ids = sorted(k for k in gym.registry if k.startswith("sa_gym/"))
        raise ValueError(f"env_id={env_id!r} is not registered; sa_gym ids are {sa_ids}")
    make_kwargs = dict(env_kwargs or {})
    if max_episode_steps is not None:
        make_kwargs["max_episode_steps"] = int(max_episode_steps)
    env = gym.make(env_id, **make_kwargs)
    if reward_shaping is not None:
        from sa_gym.training.shaping import REWARD_SHAPINGS

        if reward_shaping not in REWARD_SHAPINGS:
            raise ValueError(f"reward_shaping={reward_shaping!r} is not known; use None or one of "
                             f"{sorted(REWARD_SHAPINGS)}")
        env = REWARD_SHAPINGS[reward_shaping](env, **dict(shaping_kwargs or {}))
    if intent_observation:
        from sa_gym.wrappers import IntentObservation

        env = IntentObservation(env)
    if g_factory is not None:
        env = g_factory(env, **dict(wrapper_kwargs or {}))
    if a_factory is not None:
        env = a_factory(env, **dict(assistance_kwargs or {}))
    if monitor:
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(env, info_keywords=tuple(monitor_keywords))
    return env


#: the training env backends of :func:`make_vec_env` (``vec_env=``)
VEC_ENVS = ("auto", "native", "dummy", "subproc")


def make_vec_env(env_id: str, n_envs: int = 4, seed: int = 0, guidance: str = "none", assistance: str = "none",
                 env_kwargs: Mapping[str, Any] | None = None, wrapper_kwargs: Mapping[str, Any] | None = None,
                 *, assistance_kwargs: Mapping[str, Any] | None = None, intent_observation: bool = False,
                 max_episode_steps: int | None = None, reward_shaping: str | None = None,
                 shaping_kwargs: Mapping[str, Any] | None = None, vec_env: str = "auto"):
    """An SB3 VecEnv of ``n_envs`` :func:`make_env` environments; env ``i`` is seeded
    ``seed + i`` at its first reset (SB3's ``VecEnv.seed``), later resets continue its stream.

    Args:
        vec_env: ``"auto"`` (the default: ``"native"`` where :func:`native_supported`, else
            ``"dummy"``), ``"dummy"`` (``DummyVecEnv``, one process),
            ``"subproc"`` (``SubprocVecEnv``; every wrapper and its kwargs must pickle) or
            ``"native"`` (:class:`~sa_gym.training.vec.NativeVecEnv` over the id's native
            vector env under a :class:`~sa_gym.training.vec.NativeVecMonitor`: the same
            observations, rewards, dones and episode records as ``"dummy"`` with the same
            seeds, faster; one physics thread unless ``env_kwargs`` set ``num_threads``; with
            ``guidance="hint"`` through
            :class:`~sa_gym.wrappers.vector_hint.VectorSubgoalHint`, with
            ``assistance="blend"`` through
            :class:`~sa_gym.wrappers.vector_assistance.VectorAssistance` (recognition batched:
            floats within 1e-9 of ``"dummy"``: the same in the checks here, not guaranteed
            bit for bit), with the intent observation through
            :class:`~sa_gym.wrappers.VectorIntentObservation` and a reward shaping through
            :data:`~sa_gym.training.shaping.VECTOR_REWARD_SHAPINGS`; not with guidance or
            assistance names registered without a vector version, nor with ``"hint"`` or
            ``"blend"`` replaced through ``register_*(..., replace=True)``).

    The other arguments are those of :func:`make_env`; all envs share ``wrapper_kwargs`` (one
    task structure).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs={n_envs!r} must be a positive integer")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative integer")
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env={vec_env!r} must be 'dummy', 'subproc', 'native' or 'auto'")
    if reward_shaping is not None:
        from sa_gym.training.shaping import REWARD_SHAPINGS

        if reward_shaping not in REWARD_SHAPINGS:
            raise ValueError(f"reward_shaping={reward_shaping!r} is not known; use None or one of "
                             f"{sorted(REWARD_SHAPINGS)}")
    if vec_env == "auto":
        vec_env = "native" if native_supported(env_id, guidance=guidance, assistance=assistance,
                                               intent_observation=intent_observation,
                                               reward_shaping=reward_shaping) else "dummy"
    if vec_env == "native":
        return _native_vec_env(env_id, n_envs, seed, guidance=guidance, assistance=assistance,
                               env_kwargs=env_kwargs, wrapper_kwargs=wrapper_kwargs,
                               assistance_kwargs=assistance_kwargs, intent_observation=intent_observation,
                               max_episode_steps=max_episode_steps, reward_shaping=reward_shaping,
                               shaping_kwargs=shaping_kwargs)
    if env_kwargs and "num_threads" in env_kwargs:
        raise ValueError(f"env_kwargs num_threads={env_kwargs['num_threads']!r} is a setting of the native vector "
                         f"env, but vec_env={vec_env!r} builds single envs; drop it or use vec_env='native'")
    kwargs = dict(guidance=guidance, assistance=assistance, env_kwargs=env_kwargs, wrapper_kwargs=wrapper_kwargs,
                  assistance_kwargs=assistance_kwargs, intent_observation=intent_observation,
                  max_episode_steps=max_episode_steps, reward_shaping=reward_shaping, shaping_kwargs=shaping_kwargs)
    # build one env now: bad ids / names / kwargs fail here with their own message, not in a worker
    first = make_env(env_id, **kwargs)
    if vec_env == "dummy":
        fns = [lambda e=first: e] + [functools.partial(make_env, env_id, **kwargs) for _ in range(n_envs - 1)]
        venv = DummyVecEnv(fns)
    else:
        first.close()
        venv = SubprocVecEnv([functools.partial(make_env, env_id, **kwargs) for _ in range(n_envs)])
    venv.seed(seed)
    return venv


def native_supported(env_id: str, *, guidance: str = "none", assistance: str = "none",
                     intent_observation: bool = False, reward_shaping: str | None = None) -> bool:
    """Whether ``make_vec_env(..., vec_env="native")`` can build this configuration: the id
    has one of sa_gym's native vector envs, and the wrappers asked for have vector versions (guidance
    ``"none"`` or the built-in ``"hint"``, assistance ``"none"`` or the built-in ``"blend"``, the
    intent observation, the reward shapings of :data:`~sa_gym.training.shaping.VECTOR_REWARD_SHAPINGS`)."""
    import sa_gym  # noqa: F401  (registers the ids)
    from sa_gym.training.shaping import VECTOR_REWARD_SHAPINGS

    spec = gym.registry.get(env_id)
    native = spec is not None and str(spec.vector_entry_point or "").startswith("sa_gym.")  # reset_mask support
    return (native and _has_vector_version(GUIDANCE_WRAPPERS, _VECTOR_GUIDANCE, guidance)
            and _has_vector_version(ASSISTANCE_WRAPPERS, _VECTOR_ASSISTANCE, assistance)
            and (reward_shaping is None or reward_shaping in VECTOR_REWARD_SHAPINGS))


def _native_vec_env(env_id: str, n_envs: int, seed: int, *, guidance, assistance, env_kwargs, wrapper_kwargs,
                    assistance_kwargs, intent_observation, max_episode_steps, reward_shaping, shaping_kwargs):
    """``make_vec_env(..., vec_env="native")``: the id's native vector env, SB3's interface."""
    import sa_gym  # noqa: F401  (registers the ids)
    from sa_gym.training.shaping import VECTOR_REWARD_SHAPINGS
    from sa_gym.training.vec import NativeVecEnv, NativeVecMonitor

    lookup(GUIDANCE_WRAPPERS, "guidance", guidance)
    lookup(ASSISTANCE_WRAPPERS, "assistance", assistance)
    wrapped = {f"guidance={guidance!r}": not _has_vector_version(GUIDANCE_WRAPPERS, _VECTOR_GUIDANCE, guidance),
               f"assistance={assistance!r}": not _has_vector_version(ASSISTANCE_WRAPPERS, _VECTOR_ASSISTANCE,
                                                                     assistance),
               f"reward_shaping={reward_shaping!r}": (reward_shaping is not None
                                                      and reward_shaping not in VECTOR_REWARD_SHAPINGS)}
    if any(wrapped.values()):
        names = [k for k, v in wrapped.items() if v]
        raise ValueError(f"vec_env='native' has vector versions of the built-in guidance='hint' and "
                         f"assistance='blend', the intent observation and reward_shaping in "
                         f"{sorted(VECTOR_REWARD_SHAPINGS)} only, but {names} ask for single-env wrappers (or "
                         "replaced built-in ones); use vec_env='dummy' with them")
    if assistance_kwargs and assistance == "none":
        raise ValueError(f"assistance_kwargs={dict(assistance_kwargs)!r} were given but assistance='none' "
                         "builds no wrapper; drop them or choose an assistance")
    if wrapper_kwargs and guidance == "none":
        raise ValueError(f"wrapper_kwargs={dict(wrapper_kwargs)!r} were given but guidance='none' builds "
                         "no wrapper; drop them or choose a guidance")
    if env_id not in gym.registry or not str(gym.registry[env_id].vector_entry_point or "").startswith("sa_gym."):
        raise ValueError(f"env_id={env_id!r} has no sa_gym native vector env (vector_entry_point); use "
                         "vec_env='dummy'")
    make_kwargs = dict(env_kwargs or {})
    # one thread unless asked: training batches are small (n_envs 4-8), where a thread pool's
    # hand-offs cost more than they save, and parallel training units each own one core
    make_kwargs.setdefault("num_threads", 1)
    if max_episode_steps is not None:
        make_kwargs["max_episode_steps"] = int(max_episode_steps)
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **make_kwargs)
    # the order of make_env: shaping, the intent observation, guidance, assistance
    if reward_shaping is not None:
        venv = VECTOR_REWARD_SHAPINGS[reward_shaping](venv, **dict(shaping_kwargs or {}))
    if intent_observation:
        from sa_gym.wrappers import VectorIntentObservation

        venv = VectorIntentObservation(venv)
    if guidance == "hint":  # SubgoalHintWrapper per env, the same trackers (sa_gym.wrappers.vector_hint)
        from sa_gym.wrappers.vector_hint import VectorSubgoalHint

        kwargs = dict(wrapper_kwargs or {})
        structure = kwargs.pop("structure", None)
        venv = VectorSubgoalHint(venv, default_task_structure() if structure is None else structure, **kwargs)
    if assistance == "blend":  # AssistanceWrapper per env, recognition batched (sa_gym.wrappers.vector_assistance)
        from sa_gym.wrappers.vector_assistance import VectorAssistance

        kwargs = dict(assistance_kwargs or {})
        recognizer = kwargs.pop("recognizer", None)
        venv = VectorAssistance(venv, default_recognizer() if recognizer is None else recognizer, **kwargs)
    out = NativeVecMonitor(NativeVecEnv(venv), info_keywords=("success",))
    out.seed(seed)
    return out
