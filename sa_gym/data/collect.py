"""Collect demonstrations with simulated operators (the paper's data collection, Gao et al.
2016 Sec. 4: 12 trajectories per task type; DC/OI/WF/OB in the office, WI/RD/GC in the
cluttered scenario)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sa_gym.data.dataset import DemoDataset

#: the paper's collection: scenario -> task types
PAPER_COLLECTION: dict[str, tuple[str, ...]] = {
    "office": ("DC", "OI", "WF", "OB"),
    "cluttered": ("WI", "RD", "GC"),
}
_INDOOR_ID = "sa_gym/IndoorTeleop-v0"
_EXCAVATOR_ID = "sa_gym/ExcavatorTruckLoading-v0"
#: ground truth recorded with every excavator demonstration (hidden from the learner)
EXCAVATOR_GROUND_TRUTH_KEYS: tuple[str, ...] = ("phase_index", "cycle", "target_pose")

OperatorFactory = Callable[..., Any]
EnvWrapper = Callable[[gym.Env], gym.Env]


def episode_seeds(seed: int, task: str | None, index: int) -> tuple[int, int]:
    """The (env reset seed, operator seed) of episode ``index`` of ``task``.

    Both are drawn from ``SeedSequence([seed, task id, index])``, so an episode does not
    depend on which other tasks or how many episodes are collected with it, and the
    operator's stream is independent of the env's.
    """
    task_id = 0 if task is None else int.from_bytes(str(task).encode("utf-8"), "little")
    env_seed, op_seed = np.random.SeedSequence([int(seed), task_id, int(index)]).generate_state(2)
    return int(env_seed), int(op_seed)


def collect_demonstrations(
    env_id_or_scenario: Any = "office",
    tasks: Sequence[str] | None = ("DC", "OI", "WF", "OB"),
    episodes_per_task: int = 12,
    profile: str = "expert",
    seed: int = 0,
    progress: bool = True,
    operator_factory: OperatorFactory | None = None,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    wrappers: Sequence[EnvWrapper] = (),
    max_episode_steps: int | None = None,
    recorder_kwargs: Mapping[str, Any] | None = None,
) -> DemoDataset:
    """Drive ``episodes_per_task`` episodes per task with a simulated operator and record them.

    Args:
        env_id_or_scenario: a registered env id (``"sa_gym/IndoorTeleop-v0"``), or an indoor
            scenario (bundled name such as ``"office"``, JSON path, or ``Scenario``) made as
            ``gym.make("sa_gym/IndoorTeleop-v0", scenario=...)``.
        tasks: task codes, each passed as ``reset(options={"task": ...})``; ``None`` keeps
            the env's own choice (``episodes_per_task`` episodes in total).
        episodes_per_task: episodes per task.
        profile: operator profile name (``sa_gym.operators`` presets: ``"expert"``,
            ``"novice"``, ...), stored per episode.
        seed: master seed; episode seeds come from :func:`episode_seeds`, so the same seed
            gives the same dataset, byte for byte once saved.
        progress: show a tqdm progress bar.
        operator_factory: ``f(env, profile=..., seed=...)`` returning an operator with
            ``reset(seed)`` and ``act(obs, info)``; default
            :func:`sa_gym.operators.make_operator`.
        env_kwargs: extra keyword arguments of ``gym.make``.
        wrappers: callables ``env -> env`` applied in order between the env and the
            recorder (channel models, assistance, ...).
        max_episode_steps: episode step limit (default: the registration's, 600).
        recorder_kwargs: extra keyword arguments of
            :class:`~sa_gym.wrappers.DemonstrationRecorder`.

    Returns:
        The recorded :class:`DemoDataset`; ``dataset.summary()`` gives per task episodes,
        successes, way points and mean duration, ``format_summary`` prints it.
    """
    from tqdm.auto import tqdm

    from sa_gym.data.recorder import DemonstrationRecorder
    from sa_gym.operators.base import play_episode

    if isinstance(episodes_per_task, bool) or int(episodes_per_task) != episodes_per_task or episodes_per_task < 1:
        raise ValueError(f"episodes_per_task={episodes_per_task!r} must be a positive integer")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative integer")
    task_list: list[str | None]
    if tasks is None:
        task_list = [None]
    else:
        if isinstance(tasks, str):
            tasks = [t for t in tasks.split(",") if t]
        task_list = [str(t).strip() for t in tasks]
        if not task_list:
            raise ValueError("tasks=() is empty; pass task codes such as ('DC', 'OI') or None")
    if operator_factory is None:
        from sa_gym.operators import make_operator as operator_factory  # lazy: optional at import

    env = _make_env(env_id_or_scenario, env_kwargs, max_episode_steps)
    for wrap in wrappers:
        env = wrap(env)
    env = DemonstrationRecorder(env, operator_profile=profile, **dict(recorder_kwargs or {}))
    if tasks is not None:
        available = getattr(env.unwrapped, "available_tasks", None)
        missing = [t for t in task_list if available is not None and t not in available]
        if missing:
            raise ValueError(f"tasks {missing} are not available in scenario {env.scenario!r}; "
                             f"available: {list(available)}")
    operator = operator_factory(env, profile=profile, seed=int(seed))
    total = len(task_list) * int(episodes_per_task)
    successes = 0
    bar = tqdm(total=total, disable=not progress, unit="ep", desc=f"collect {env.scenario or 'env'}")
    try:
        for task in task_list:
            for k in range(int(episodes_per_task)):
                env_seed, op_seed = episode_seeds(int(seed), task, k)
                obs, info = env.reset(seed=env_seed, options=None if task is None else {"task": task})
                operator.reset(op_seed)
                env.annotate(operator_seed=op_seed, collection_index=k)
                play_episode(env, operator, obs, info)
                successes += int(env.episodes[-1].success)
                bar.update(1)
                bar.set_postfix(task=task, successes=f"{successes}/{bar.n}")
    finally:
        bar.close()
        env.close()
    metadata = {"collection": {
        "env": env_id_or_scenario if isinstance(env_id_or_scenario, str) else str(env.scenario),
        "tasks": None if tasks is None else task_list,
        "episodes_per_task": int(episodes_per_task),
        "profile": profile,
        "seed": int(seed),
    }}
    return env.dataset(metadata)


def collect_paper_dataset(
    seed: int = 0,
    episodes_per_task: int = 12,
    profile: str = "expert",
    progress: bool = True,
    operator_factory: OperatorFactory | None = None,
    **kwargs: Any,
) -> DemoDataset:
    """The paper's collection: ``episodes_per_task`` trajectories per task type, DC/OI/WF/OB on
    ``office`` and WI/RD/GC on ``cluttered`` (:data:`PAPER_COLLECTION`), in one dataset whose
    episodes carry their ``scenario`` (``dataset.split_by_scenario()`` separates them). The
    office part equals ``collect_demonstrations("office", ("DC", "OI", "WF", "OB"), ...)``
    with the same seed. Further keyword arguments go to :func:`collect_demonstrations`.
    """
    parts = [
        collect_demonstrations(scenario, tasks, episodes_per_task, profile, seed, progress, operator_factory,
                               **kwargs)
        for scenario, tasks in PAPER_COLLECTION.items()
    ]
    out = DemoDataset([ep for part in parts for ep in part], {
        "collection": {
            "name": "gao2016",
            "parts": [p.metadata["collection"] for p in parts],
            "episodes_per_task": int(episodes_per_task),
            "profile": profile,
            "seed": int(seed),
        }
    })
    return out


def _make_env(env_id_or_scenario: Any, env_kwargs: Mapping[str, Any] | None, max_episode_steps: int | None):
    kwargs = dict(env_kwargs or {})
    if max_episode_steps is not None:
        if int(max_episode_steps) != max_episode_steps or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps={max_episode_steps!r} must be a positive integer or None")
        kwargs["max_episode_steps"] = int(max_episode_steps)
    import sa_gym  # noqa: F401  (registers the ids)

    if isinstance(env_id_or_scenario, str) and env_id_or_scenario in gym.registry:
        return gym.make(env_id_or_scenario, **kwargs)
    if isinstance(env_id_or_scenario, str) and "/" in env_id_or_scenario and env_id_or_scenario.endswith(
            tuple(f"-v{i}" for i in range(10))):
        raise ValueError(f"env id {env_id_or_scenario!r} is not registered; registered sa_gym ids: "
                         f"{list(sa_gym.ENV_IDS)}")
    return gym.make(_INDOOR_ID, scenario=env_id_or_scenario, **kwargs)


def collect_excavator_demos(variant: str, n_episodes: int, seed: int, *, lever_noise: float = 0.0,
                            progress: bool = False) -> DemoDataset:
    """Expert excavator demonstrations of one Fig. 7 variant (``FIG7_VARIANTS``: pace and
    number of cycles), with the phases as hidden ground truth (:data:`EXCAVATOR_GROUND_TRUTH_KEYS`)."""
    from sa_gym.operators.excavator import FIG7_VARIANTS, ExcavatorExpert

    if variant not in FIG7_VARIANTS:
        raise ValueError(f"variant={variant!r} is not a Fig. 7 variant; choose one of {sorted(FIG7_VARIANTS)}")
    v = FIG7_VARIANTS[variant]

    def factory(env, profile, seed):
        return ExcavatorExpert(cycle_time=v["cycle_time"], lever_noise=lever_noise, seed=seed)

    return collect_demonstrations(
        _EXCAVATOR_ID, tasks=None, episodes_per_task=int(n_episodes), profile="expert", seed=int(seed),
        progress=progress, operator_factory=factory, env_kwargs=dict(v["env_kwargs"]),
        recorder_kwargs={"ground_truth_keys": EXCAVATOR_GROUND_TRUTH_KEYS, "extra_info_keys": ("success",)},
    )



def collect_expert_demonstrations(tasks: Mapping[str, Sequence[str]] | None = None, episodes_per_task: int = 12,
                                  seed: int = 0, *, progress: bool = False) -> DemoDataset:
    """Expert indoor demonstrations of several scenarios in one dataset: ``tasks`` maps a
    scenario to its task types (default :data:`PAPER_COLLECTION`); each scenario is collected
    by :func:`collect_demonstrations` with the same seed, in the order given."""
    tasks = PAPER_COLLECTION if tasks is None else tasks
    parts = [collect_demonstrations(scenario, tuple(t), episodes_per_task, "expert", seed, progress=progress)
             for scenario, t in tasks.items()]
    return DemoDataset([ep for p in parts for ep in p])

__all__ = ["EXCAVATOR_GROUND_TRUTH_KEYS", "PAPER_COLLECTION", "collect_demonstrations", "collect_excavator_demos",
           "collect_expert_demonstrations", "collect_paper_dataset", "episode_seeds"]
