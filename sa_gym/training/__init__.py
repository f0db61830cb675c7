"""Train simulated novices with stable-baselines3, with and without guidance or assistance.

* :mod:`~sa_gym.training.recipes`: hyperparameter files (``agents/*.json``) as
  :class:`Recipe` data; :func:`load_recipe` by name or path.
* :mod:`~sa_gym.training.envs`: :func:`make_env` / :func:`make_vec_env` with the guidance
  and assistance wrappers taken from the registries :data:`GUIDANCE_WRAPPERS` /
  :data:`ASSISTANCE_WRAPPERS` (factories import their wrapper lazily).
* :mod:`~sa_gym.training.run`: :func:`train` (N seeds, curves, models, resumable; its steps
  :func:`plan_training`, :func:`train_seed` and :func:`summarize_training`),
  :func:`evaluate` (success rate, Fig. 8 metrics, retention without guidance) and
  :func:`compare_learning_speed` (steps-to-threshold ratio of two conditions, censored).
* :mod:`~sa_gym.training.pretrain`: a recipe's ``pretrain`` -- behaviour cloning from a
  scripted teacher's demonstrations (DART noise) before PPO.

Importing this package does not import stable-baselines3 or torch; the functions do.
"""

from sa_gym.training.envs import (
    ASSISTANCE_WRAPPERS,
    GUIDANCE_WRAPPERS,
    WrapperFactory,
    default_recognizer,
    default_task_structure,
    make_env,
    make_vec_env,
    register_assistance,
    register_guidance,
)
from sa_gym.training.recipes import ALGORITHMS, Recipe, available_recipes, load_recipe, recipe_dirs
from sa_gym.training.run import (
    EVAL_SEED_BASE,
    TrainingPlan,
    compare_learning_speed,
    evaluate,
    fig8_metrics,
    format_summary,
    plan_training,
    run_episodes,
    steps_to_threshold,
    summarize_episodes,
    summarize_training,
    train,
    train_runs,
    train_seed,
)

__all__ = [
    "ALGORITHMS",
    "ASSISTANCE_WRAPPERS",
    "EVAL_SEED_BASE",
    "GUIDANCE_WRAPPERS",
    "Recipe",
    "TrainingPlan",
    "WrapperFactory",
    "available_recipes",
    "compare_learning_speed",
    "default_recognizer",
    "default_task_structure",
    "evaluate",
    "fig8_metrics",
    "format_summary",
    "load_recipe",
    "make_env",
    "make_vec_env",
    "plan_training",
    "recipe_dirs",
    "register_assistance",
    "register_guidance",
    "run_episodes",
    "steps_to_threshold",
    "summarize_episodes",
    "summarize_training",
    "train",
    "train_runs",
    "train_seed",
]
