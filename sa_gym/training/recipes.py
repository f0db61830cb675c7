"""Training recipes: stable-baselines3 hyperparameter files (``agents/*.json``) as data.

A recipe is a JSON object whose keys are the fields of :class:`Recipe` (documented in its
docstring, once for every file; keys starting with ``_`` are comments and are ignored).
:func:`load_recipe` takes a bundled name (``"ppo_excavator"``) or a path.

Bundled recipes are looked up first in the installed package (``sa_gym/agents``, where the
wheel ships the repository's top-level ``agents/`` folder) and then in the source checkout's
``agents/``. The library never imports a module named ``agents``.

No stable-baselines3 import here: a recipe is validated against the algorithm's constructor
only when a model is built (:func:`algorithm_kwargs`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

_PACKAGE_DIR = Path(__file__).resolve().parent.parent  # sa_gym/

#: algorithms a recipe may name (on-policy: the library's curve callback and seeding assume
#: a VecEnv of n_envs environments stepped in lock-step).
ALGORITHMS = ("PPO",)

#: constructor arguments the library sets itself; a recipe may not.
_RESERVED = ("env", "policy", "seed", "tensorboard_log", "verbose", "device", "policy_kwargs", "_init_setup_model")

_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")

#: short task names (``sa-gym train excavator``) -> bundled recipes
TASK_RECIPES = {
    "excavator": "ppo_excavator_bc",
    "excavator-scratch": "ppo_excavator",
    "excavator-1cycle": "ppo_excavator_1cycle",
    "excavator-shaped": "ppo_excavator_1cycle_shaped",
    "indoor": "ppo_indoor",
}


@dataclasses.dataclass(frozen=True)
class Recipe:
    """One training recipe: the fields of an ``agents/*.json`` file, documented here once.

    In JSON, ``None`` is ``null``. Keys starting with ``_`` are comments and are ignored when
    loading (they are not part of the recipe and not part of a run's settings).

    Attributes:
        name: recipe name (the file stem; ``load_recipe(name)`` finds a bundled one).
        description: what the recipe is for and why its values were chosen (prose: rewording
            it does not stop ``train`` from resuming a run).
        algorithm: stable-baselines3 algorithm class name, one of :data:`ALGORITHMS` (only
            on-policy PPO).
        policy: SB3 policy name; ``"MultiInputPolicy"`` for the Dict observations of sa_gym.
        env_id: default environment id (``train(..., env_id=...)`` overrides it).
        env_kwargs: ``gym.make`` keyword arguments (e.g. the 1-cycle curriculum:
            ``{"n_cycles": 1}``).
        max_episode_steps: TimeLimit override in steps (``None``: the registration's limit).
        intent_observation: wrap with :class:`~sa_gym.wrappers.IntentObservation` (the agent
            plays the human and must know its intent); ``False`` for the excavator guidance
            study, whose hint is the guidance.
        n_envs: parallel environments of the training VecEnv (env ``i`` of training seed ``s``
            is seeded ``1000 * s + i``).
        total_timesteps: default training budget in env steps, summed over the ``n_envs``
            environments.
        hyperparameters: keyword arguments of the algorithm's constructor (PPO: ``n_steps`` per
            env, ``batch_size``, ``n_epochs``, ``learning_rate``, ``gamma``, ``gae_lambda``,
            ``clip_range``, ``ent_coef``, ``vf_coef``, ``max_grad_norm``, ...); checked against
            its signature when a model is built (:func:`algorithm_kwargs`).
        policy_kwargs: policy network: ``net_arch`` (a list or ``{"pi": ..., "vf": ...}``),
            ``activation_fn`` (by name: ``"tanh"``, ``"relu"``, ``"elu"`` or
            ``"leaky_relu"``), ``log_std_init``, ``ortho_init``.
        eval_every: env steps between learning-curve evaluations (also at step 0 and at the end).
        eval_episodes: evaluation episodes per curve point, on fixed seeds ``1000000 + k``
            (never training seeds).
        eval_deterministic: evaluate the policy's mean action (``True``, the default) or sample
            actions (torch's seeded generator, still reproducible).
        success_threshold: success rate in (0, 1] that counts as learned (``steps_to_threshold``
            in the summary).
        torch_threads: torch CPU threads while training (1 is fastest for these small MLPs on a
            shared machine; restored afterwards).
        reward_shaping: ``None`` (the env's own reward) or a potential-based shaping, a key of
            :data:`~sa_gym.training.shaping.REWARD_SHAPINGS` (``"phase_progress"``: excavator
            phases), with the recipe's ``gamma``; changes the return, never the success
            criterion.
        pretrain: ``None``, or behaviour cloning before PPO (:mod:`~sa_gym.training.pretrain`):
            ``teacher`` (a ``TEACHERS`` name), ``episodes`` (demonstrations in the learner's own
            wrapped env, seeds ``2000000 + 1000 * seed + k``), ``dart_noise`` (std of the noise
            added to the executed levers; the labels stay clean), ``epochs``, ``batch_size``,
            ``learning_rate``, ``value_weight`` (critic regression on the demonstrations'
            discounted returns), ``teacher_kwargs``; missing keys are filled in from
            ``PRETRAIN_DEFAULTS``.
        source: where the recipe was loaded from (set by :func:`load_recipe`; not a JSON key,
            not compared).
    """

    name: str
    description: str = ""
    algorithm: str = "PPO"
    policy: str = "MultiInputPolicy"
    env_id: str = "sa_gym/ExcavatorTruckLoading-v0"
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    max_episode_steps: int | None = None
    intent_observation: bool = False
    n_envs: int = 4
    total_timesteps: int = 100_000
    hyperparameters: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    policy_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    eval_every: int = 10_000
    eval_episodes: int = 10
    eval_deterministic: bool = True
    success_threshold: float = 0.5
    torch_threads: int = 1
    reward_shaping: str | None = None
    pretrain: Mapping[str, Any] | None = None
    source: str | None = dataclasses.field(default=None, compare=False)

    def __post_init__(self) -> None:
        def positive_int(field, value):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"recipe {self.name!r}: {field}={value!r} must be a positive integer")

        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"recipe name={self.name!r} must be a non-empty string")
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"recipe {self.name!r}: algorithm={self.algorithm!r} is not supported; "
                             f"use one of {list(ALGORITHMS)}")
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ValueError(f"recipe {self.name!r}: env_id={self.env_id!r} must be a registered id string")
        for field in ("env_kwargs", "hyperparameters", "policy_kwargs"):
            if not isinstance(getattr(self, field), Mapping):
                raise ValueError(f"recipe {self.name!r}: {field} must be a JSON object, got "
                                 f"{type(getattr(self, field)).__name__}")
        if self.max_episode_steps is not None:
            positive_int("max_episode_steps", self.max_episode_steps)
        for field in ("n_envs", "total_timesteps", "eval_every", "eval_episodes", "torch_threads"):
            positive_int(field, getattr(self, field))
        if not isinstance(self.eval_deterministic, bool):
            raise ValueError(f"recipe {self.name!r}: eval_deterministic={self.eval_deterministic!r} must be true or false")
        if not isinstance(self.intent_observation, bool):
            raise ValueError(f"recipe {self.name!r}: intent_observation={self.intent_observation!r} must be true or false")
        thr = self.success_threshold
        if isinstance(thr, bool) or not isinstance(thr, (int, float)) or not (math.isfinite(thr) and 0 < thr <= 1):
            raise ValueError(f"recipe {self.name!r}: success_threshold={thr!r} must be in (0, 1]")
        if self.reward_shaping is not None:
            from sa_gym.training.shaping import REWARD_SHAPINGS

            if self.reward_shaping not in REWARD_SHAPINGS:
                raise ValueError(f"recipe {self.name!r}: reward_shaping={self.reward_shaping!r} is not known; "
                                 f"use null or one of {sorted(REWARD_SHAPINGS)}")
        bad = sorted(set(self.hyperparameters) & set(_RESERVED))
        if bad:
            raise ValueError(f"recipe {self.name!r}: hyperparameters {bad} are set by sa_gym.training "
                             f"(policy_kwargs is its own field; seed comes from train(seeds=...)); remove them")
        act = self.policy_kwargs.get("activation_fn")
        if act is not None and act not in _ACTIVATIONS:
            raise ValueError(f"recipe {self.name!r}: policy_kwargs.activation_fn={act!r} must be one of "
                             f"{list(_ACTIVATIONS)}")
        if self.pretrain is not None:
            from sa_gym.training.pretrain import check_pretrain

            object.__setattr__(self, "pretrain", json.loads(json.dumps(
                check_pretrain(self.pretrain, where=f"recipe {self.name!r}: pretrain"))))
        # deep copies as plain dicts (the dataclass is frozen; the mappings stay private)
        for field in ("env_kwargs", "hyperparameters", "policy_kwargs"):
            object.__setattr__(self, field, json.loads(json.dumps(dict(getattr(self, field)))))

    # ------------------------------------------------------------------ conversion
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> Recipe:
        """Build from a parsed recipe file; keys starting with ``_`` are comments."""
        if not isinstance(data, Mapping):
            raise ValueError(f"recipe {source or ''} must be a JSON object, got {type(data).__name__}")
        fields = {f.name for f in dataclasses.fields(cls) if f.name != "source"}
        entries = {k: v for k, v in data.items() if not str(k).startswith("_")}
        unknown = sorted(set(entries) - fields)
        if unknown:
            raise ValueError(f"recipe {source or entries.get('name')!r}: unknown fields {unknown}; "
                             f"the fields are {sorted(fields)}")
        if "name" not in entries:
            raise ValueError(f"recipe {source!r} has no 'name' field")
        return cls(**entries, source=source)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-able fields (without ``source``)."""
        out = dataclasses.asdict(self)
        out.pop("source")
        return out

    def replace(self, **changes) -> Recipe:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def recipe_dirs() -> list[Path]:
    """Where bundled recipes are looked up, in order: ``sa_gym/agents`` (wheel), then the
    checkout's top-level ``agents/``."""
    return [d for d in (_PACKAGE_DIR / "agents", _PACKAGE_DIR.parent / "agents") if d.is_dir()]


def available_recipes() -> list[str]:
    """Names of the bundled recipes (first directory of :func:`recipe_dirs` wins)."""
    names: set[str] = set()
    for d in recipe_dirs():
        names.update(p.stem for p in d.glob("*.json"))
    return sorted(names)


def load_recipe(name_or_path: str | Path | Recipe | Mapping[str, Any]) -> Recipe:
    """Load a recipe by bundled name (``"ppo_excavator"``), by path to a ``.json`` file, or
    pass a :class:`Recipe` / a dict through.

    Raises:
        ValueError: an unknown name (the message lists :func:`available_recipes`), or a file
            that is not a valid recipe (the message names the field).
    """
    if isinstance(name_or_path, Recipe):
        return name_or_path
    if isinstance(name_or_path, Mapping):
        return Recipe.from_dict(name_or_path, source="<dict>")
    if not isinstance(name_or_path, (str, Path)):
        raise TypeError(f"recipe={name_or_path!r} must be a recipe name, a path, a Recipe or a dict")
    path = Path(name_or_path)
    if not path.is_file():
        if path.suffix == ".json" or len(path.parts) > 1:
            raise ValueError(f"recipe file {str(path)!r} does not exist; bundled recipes are "
                             f"{available_recipes()}")
        for d in recipe_dirs():
            if (d / f"{path.name}.json").is_file():
                path = d / f"{path.name}.json"
                break
        else:
            raise ValueError(f"unknown recipe {str(name_or_path)!r}; use one of {available_recipes()} "
                             "or the path of a recipe .json file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"recipe file {str(path)!r} is not valid JSON: {exc}") from None
    return Recipe.from_dict(data, source=str(path))


def algorithm_class(name: str):
    """The stable-baselines3 class of ``name`` (imports stable-baselines3)."""
    if name not in ALGORITHMS:
        raise ValueError(f"algorithm={name!r} is not supported; use one of {list(ALGORITHMS)}")
    import stable_baselines3

    return getattr(stable_baselines3, name)


def algorithm_kwargs(recipe: Recipe) -> dict[str, Any]:
    """Constructor keyword arguments for ``recipe.algorithm`` (hyperparameters and
    ``policy_kwargs`` with the activation resolved), checked against its signature."""
    import inspect

    import torch

    cls = algorithm_class(recipe.algorithm)
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", *_RESERVED}
    unknown = sorted(set(recipe.hyperparameters) - accepted)
    if unknown:
        raise ValueError(f"recipe {recipe.name!r}: hyperparameters {unknown} are not {recipe.algorithm} "
                         f"arguments; {recipe.algorithm} accepts {sorted(accepted)}")
    policy_kwargs = dict(recipe.policy_kwargs)
    act = policy_kwargs.get("activation_fn")
    if act is not None:
        policy_kwargs["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU,
                                          "leaky_relu": torch.nn.LeakyReLU}[act]
    if isinstance(policy_kwargs.get("net_arch"), Mapping):
        policy_kwargs["net_arch"] = dict(policy_kwargs["net_arch"])
    kwargs = dict(recipe.hyperparameters)
    kwargs["policy_kwargs"] = policy_kwargs
    return kwargs
