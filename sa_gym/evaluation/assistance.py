"""Does task-aware assistance help? Operators x command latency x arbitration policy.

Protocol (:func:`evaluate_assistance`):

1. **Training data = demonstrations.** Expert demonstrations of the paper's collection
   (:func:`~sa_gym.data.collect.collect_paper_dataset`: DC/OI/WF/OB in ``office``,
   WI/RD/GC in ``cluttered``), recorded with the :class:`~sa_gym.wrappers.DemonstrationRecorder`
   at the training seed; task features from the ground-truth targets, as the paper trains
   (Sec. 4.1: "features computed from the groundtruth semantic components"), unlabelled
   otherwise. A :class:`~sa_gym.assist.TaskRecognizer` (DP-GMM + SOGP) is fitted on them; the
   command model is its clusters' GMR. No test episode, and no ground truth of a test
   episode, is used for fitting.
2. **Test episodes** on other seeds: replicate ``i`` of task ``T`` uses the env and operator
   seeds :func:`~sa_gym.data.collect.episode_seeds` ``(test_seed, T, i)`` (``test_seed !=
   train_seed``), the same in every condition (paired comparisons). One replicate ("seed")
   is one episode of every task; per-seed values are the mean over its tasks.
3. **Conditions**: operator profile (scripted :func:`~sa_gym.operators.make_operator`) x
   command latency (:class:`~sa_gym.wrappers.CommandLatency`, seconds) x assistance policy.
   The stack is ``CommandLatency(AssistanceWrapper(env))``: the assistance runs on the robot,
   the delayed operator command meets fresh sensor data. Policies (``POLICY_SPECS``):
   ``none`` (no wrapper), ``safety`` (laser safety layer alone), ``fixed`` (alpha 0.5),
   ``confidence`` (:class:`~sa_gym.assist.arbitration.ConfidenceAlpha` defaults),
   ``entropy_gated`` (alpha 0.5 unless the entropy exceeds 0.5), and ``<policy>+safety``.
4. **Metrics per episode**: success (task completed within the 60 s limit), time (s; the
   episode length, i.e. a failed episode counts 60 s -- right-censored), collisions (contact
   events: steps where a contact starts) and contact time (s), path length (m, from the
   pose), operator effort ``sum_t |u_human,t|_1`` (stick units x steps, the operator's own
   command), mean alpha. Per cell: mean over seeds with a 95% Student-t confidence interval
   over the per-seed means (NaN with one seed); the claims table gives the PAIRED differences
   to no assistance (same seeds) with their 95% t-intervals.

Outputs (``out_dir``): ``assist_eval.json`` (configuration, per-episode records, cells,
claims, benchmark), ``assist_eval.md`` (Markdown tables), ``assist_eval.png`` (success rate
and collisions against latency per operator, Agg backend) -- written atomically.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from sa_gym._io import atomic_write as _atomic_write
from sa_gym._io import atomic_write_stream as _atomic_write_stream
from sa_gym._io import dumps_json
from sa_gym.evaluation.presets import StudyConfig
from sa_gym.evaluation.stats import t_interval

__all__ = [
    "AssistEvalConfig",
    "POLICY_SPECS",
    "evaluate_assistance",
    "fit_assistance_models",
    "format_assistance",
]

#: policy name -> (arbitration name or None for no wrapper, safety layer on)
POLICY_SPECS: dict[str, tuple[str | None, bool]] = {
    "none": (None, False),
    "safety": ("none", True),
    "fixed": ("fixed", False),
    "confidence": ("confidence", False),
    "entropy_gated": ("entropy_gated", False),
    "fixed+safety": ("fixed", True),
    "confidence+safety": ("confidence", True),
    "entropy_gated+safety": ("entropy_gated", True),
}

_TASKS = {"office": ("DC", "OI", "WF", "OB"), "cluttered": ("WI", "RD", "GC")}
_METRICS = ("success", "time_s", "collisions", "contact_s", "path_m", "effort", "alpha")
#: the range of each metric: a t-interval is clipped to it (a success rate cannot exceed 1,
#: a count cannot be negative); differences between conditions are not clipped
_METRIC_RANGE = {"success": (0.0, 1.0), "time_s": (0.0, np.inf), "collisions": (0.0, np.inf),
                 "contact_s": (0.0, np.inf), "path_m": (0.0, np.inf), "effort": (0.0, np.inf),
                 "alpha": (0.0, 1.0)}


@dataclass(frozen=True)
class AssistEvalConfig(StudyConfig):
    """Sizes and conditions of :func:`evaluate_assistance` (sizes: ``AssistEvalConfig.preset(size,
    **changes)``, :class:`~sa_gym.evaluation.presets.StudyConfig`).

    Attributes:
        operators: operator profiles.
        latencies: command latencies (s).
        policies: keys of :data:`POLICY_SPECS`.
        tasks: scenario -> task codes (default the paper's collection).
        n_seeds: replicates (each one episode per task) per cell.
        train_episodes_per_task: expert demonstrations per task for the models.
        train_seed, test_seed: seeds of the demonstrations and of the test episodes (must differ).
        recognize_every, max_candidates: :class:`~sa_gym.wrappers.AssistanceWrapper` options.
        n_jobs: worker processes over the cells (joblib; results do not depend on it).
        bench_steps: steps of :func:`~sa_gym.bench.bench_assistance` in the same run (0: skip).
    """

    operators: tuple[str, ...] = ("expert", "novice", "laggy", "noisy")
    latencies: tuple[float, ...] = (0.0, 0.3, 0.6)
    policies: tuple[str, ...] = ("none", "safety", "fixed", "confidence", "entropy_gated",
                                 "confidence+safety")
    tasks: dict[str, tuple[str, ...]] = field(default_factory=lambda: dict(_TASKS))
    n_seeds: int = 5
    train_episodes_per_task: int = 6
    train_seed: int = 0
    test_seed: int = 1000
    recognize_every: int = 1
    max_candidates: int | None = None
    n_jobs: int = 2
    bench_steps: int = 1000

    #: ``"full"`` (defaults: 6 policies x 12 cells x 5 seeds x 7 tasks, ~11 min on 2 cores);
    #: ``"quick"`` (the expert and the novice at latency 0 and 0.3 s, no assistance against
    #: confidence+safety, 2 seeds, 3 demonstrations per task: about 2 min on 2 cores);
    #: ``"tiny"`` (smoke test: 1 operator, 1 latency, 2 tasks)
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "full": {},
        "quick": {"operators": ("expert", "novice"), "latencies": (0.0, 0.3),
                  "policies": ("none", "confidence+safety"), "n_seeds": 2, "train_episodes_per_task": 3,
                  "bench_steps": 500},
        "tiny": {"operators": ("novice",), "latencies": (0.3,), "policies": ("none", "confidence+safety"),
                 "tasks": {"office": ("DC",), "cluttered": ("GC",)}, "n_seeds": 1, "train_episodes_per_task": 2,
                 "n_jobs": 1, "bench_steps": 0},
    }
    UNRECORDED: ClassVar[tuple[str, ...]] = ("n_jobs",)

    def validate(self) -> None:
        for name in ("n_seeds", "train_episodes_per_task", "recognize_every", "n_jobs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r} must be a positive integer.")
        if self.train_seed == self.test_seed:
            raise ValueError(f"test_seed={self.test_seed!r} equals train_seed: test episodes must use other seeds "
                             "than the demonstrations the models are fitted on.")
        bad = [p for p in self.policies if p not in POLICY_SPECS]
        if bad:
            raise ValueError(f"policies {bad} are unknown; choose from {sorted(POLICY_SPECS)}.")
        if not self.policies or not self.operators or not self.latencies:
            raise ValueError("operators, latencies and policies must not be empty.")
        for lat in self.latencies:
            if not (isinstance(lat, (int, float)) and lat >= 0 and math.isfinite(lat)):
                raise ValueError(f"latency {lat!r} must be a finite number of seconds >= 0.")
        if not self.tasks or any(not t for t in self.tasks.values()):
            raise ValueError(f"tasks={self.tasks!r} must map scenarios to non-empty task tuples.")


# --------------------------------------------------------------------------------------------
# models
def fit_assistance_models(config: AssistEvalConfig, progress: bool = False):
    """Record expert demonstrations (recorder) and fit the :class:`~sa_gym.assist.TaskRecognizer`
    on their ground-truth-target task features. Returns ``(recognizer, dataset, seconds)``."""
    from sa_gym.assist import TaskRecognizer
    from sa_gym.data.collect import collect_expert_demonstrations

    t0 = time.perf_counter()
    ds = collect_expert_demonstrations(config.tasks, config.train_episodes_per_task, config.train_seed,
                                       progress=progress)
    rec = TaskRecognizer.from_demonstrations(ds, random_state=config.train_seed)
    return rec, ds, time.perf_counter() - t0


# --------------------------------------------------------------------------------------------
# episodes
def _make_env(scenario: str, recognizer, policy: str, latency: float, config: AssistEvalConfig,
              arbitration_override=None):
    import gymnasium as gym

    import sa_gym  # noqa: F401
    from sa_gym.wrappers import AssistanceWrapper, CommandLatency

    env = gym.make("sa_gym/IndoorTeleop-v0", scenario=scenario)
    arbitration, safety = POLICY_SPECS[policy]
    if arbitration is not None and arbitration_override is not None:
        arbitration = arbitration_override
    if arbitration is not None:
        env = AssistanceWrapper(env, recognizer, arbitration, safety=True if safety else None,
                                recognize_every=config.recognize_every, max_candidates=config.max_candidates)
    return CommandLatency(env, delay_s=float(latency))


def _run_episode(env, operator, task: str, env_seed: int, op_seed: int) -> dict[str, Any]:
    from sa_gym.operators.base import play_episode

    obs, info = env.reset(seed=env_seed, options={"task": task})
    operator.reset(op_seed)
    dt = float(env.unwrapped.dt)
    collisions = contact = 0
    effort = path = alpha = 0.0
    prev_contact = False
    p = np.asarray(obs["pose"][:2], dtype=np.float64)
    success = perr = False

    def measure(action, obs, reward, terminated, truncated, info):
        nonlocal collisions, contact, effort, path, alpha, prev_contact, p, success, perr
        a = np.asarray(action, dtype=np.float64)
        effort += float(np.abs(np.clip(a, -1.0, 1.0)).sum())
        q = np.asarray(obs["pose"][:2], dtype=np.float64)
        path += float(np.hypot(*(q - p)))
        p = q
        c = bool(info.get("collision", False))
        contact += int(c)
        collisions += int(c and not prev_contact)
        prev_contact = c
        alpha += float(info.get("alpha", 0.0))
        success = success or bool(info.get("success", False))
        perr = perr or bool(info.get("physics_error"))

    steps = play_episode(env, operator, obs, info, on_step=measure).steps
    return {"success": float(success), "time_s": steps * dt, "collisions": float(collisions),
            "contact_s": contact * dt, "path_m": path, "effort": effort, "alpha": alpha / steps,
            "steps": steps, "physics_error": perr}


def _run_cell(recognizer, operator_name: str, latency: float, policy: str, config: AssistEvalConfig,
              arbitration_override=None) -> list[dict[str, Any]]:
    from sa_gym.data.collect import episode_seeds
    from sa_gym.operators import make_operator

    rows = []
    for scenario, tasks in config.tasks.items():
        env = _make_env(scenario, recognizer, policy, latency, config, arbitration_override)
        operator = make_operator(env, profile=operator_name, seed=config.test_seed)
        try:
            for task in tasks:
                for i in range(config.n_seeds):
                    env_seed, op_seed = episode_seeds(config.test_seed, task, i)
                    r = _run_episode(env, operator, task, env_seed, op_seed)
                    r.update(operator=operator_name, latency=float(latency), policy=policy, scenario=scenario,
                             task=task, seed_index=i, env_seed=env_seed)
                    rows.append(r)
        finally:
            env.close()
    return rows


#: The candidates of :func:`tune_confidence` (``ConfidenceAlpha`` keyword arguments).
CONFIDENCE_GRID: tuple[dict[str, Any], ...] = tuple(
    {"measure": m, "low": lo, "high": round(lo + w, 2)}
    for m in ("probability", "entropy") for lo in (0.1, 0.2, 0.3, 0.5) for w in (0.3, 0.45))


def _confidence_candidate(kwargs: Mapping[str, Any] | None, recognizer, config: AssistEvalConfig,
                          operators: Sequence[str], latency: float) -> dict[str, dict[str, float]]:
    """One candidate of :func:`tune_confidence`: the ``"confidence"`` policy with the ramp
    ``ConfidenceAlpha(**kwargs)`` (``None``: the no-assistance reference), per operator the mean
    success, collisions, time and alpha over the tuning episodes."""
    from sa_gym.assist.arbitration import ConfidenceAlpha

    policy, override = ("none", None) if kwargs is None else ("confidence", ConfidenceAlpha(**kwargs))
    out = {}
    for op in (*operators, "expert"):
        rows = _run_cell(recognizer, op, latency, policy, config, override)
        out[op] = {k: float(np.mean([r[k] for r in rows])) for k in ("success", "collisions", "time_s", "alpha")}
    return out


def tune_confidence(recognizer, config: AssistEvalConfig | None = None, *, grid=CONFIDENCE_GRID,
                    operators: tuple[str, ...] = ("novice", "laggy"), latency: float = 0.3,
                    tuning_seed: int = 2000, n_seeds: int = 3, expert_margin_s: float = 1.0,
                    progress: bool = True, backend: str = "local") -> dict[str, Any]:
    """Choose the ramp of :class:`~sa_gym.assist.arbitration.ConfidenceAlpha` on *tuning* seeds.

    Each candidate of ``grid`` drives the ``"confidence"`` policy for ``operators`` at
    ``latency`` (the issue's setting) and for the expert, on ``n_seeds`` episodes per task with
    the seeds of ``tuning_seed`` (never the evaluation's ``test_seed`` nor the demonstrations'
    ``train_seed``). Objective: the mean success rate of ``operators``, then fewer collisions;
    a candidate that costs the expert success or more than ``expert_margin_s`` of mean
    completion time over no assistance is not eligible. Returns the rows (one per candidate,
    plus the no-assistance reference) and the ``best`` keyword arguments.

    ``backend``: ``"local"`` (the candidates one after the other here) or ``"ray"`` (one Ray
    Tune experiment, a grid over the candidates: :func:`sa_gym.executors.tune_grid`); the
    same rows and the same choice either way.
    """
    from sa_gym.executors import tune_grid

    base = AssistEvalConfig() if config is None else config
    if tuning_seed in (base.train_seed, base.test_seed):
        raise ValueError(f"tuning_seed={tuning_seed!r} must differ from train_seed and test_seed")
    cfg = replace(base, test_seed=int(tuning_seed), n_seeds=int(n_seeds))
    grid = [dict(kw) for kw in grid]
    # the no-assistance reference is candidate None, run with the ramps
    results = tune_grid(_confidence_candidate, [None, *grid], backend=backend, progress=progress,
                        desc="confidence ramps", name="tune_confidence", shared={
                            "recognizer": recognizer, "config": cfg, "operators": tuple(operators),
                            "latency": float(latency)})
    ref = results[0]
    rows = []
    for kw, res in zip(grid, results[1:]):
        helped = float(np.mean([res[o]["success"] for o in operators]))
        coll = float(np.mean([res[o]["collisions"] for o in operators]))
        ok = (res["expert"]["success"] >= ref["expert"]["success"]
              and res["expert"]["time_s"] - ref["expert"]["time_s"] <= expert_margin_s)
        rows.append({"kwargs": dict(kw), "success": helped, "collisions": coll, "eligible": bool(ok), "per_operator": res})
    eligible = [r for r in rows if r["eligible"]] or rows
    best = max(eligible, key=lambda r: (round(r["success"], 6), -r["collisions"]))
    return {"reference": ref, "rows": rows, "best": best["kwargs"], "tuning_seed": int(tuning_seed),
            "n_seeds": int(n_seeds), "latency": float(latency), "operators": list(operators)}


# --------------------------------------------------------------------------------------------
# statistics
def _t_ci(values: np.ndarray) -> tuple[float, float, float]:
    """Mean and 95% Student-t interval, as (mean, low, high) (:func:`sa_gym.evaluation.stats.t_interval`)."""
    return t_interval(values, 0.95)


def _per_seed(rows: list[dict], metric: str, n_seeds: int) -> np.ndarray:
    """Per-seed mean over the tasks, ordered by seed index."""
    acc = [[] for _ in range(n_seeds)]
    for r in rows:
        acc[r["seed_index"]].append(r[metric])
    return np.array([np.mean(a) for a in acc])


def _summarise(records: list[dict], config: AssistEvalConfig) -> tuple[list[dict], list[dict]]:
    cells, claims = [], []
    by_cell: dict[tuple, list[dict]] = {}
    for r in records:
        by_cell.setdefault((r["operator"], r["latency"], r["policy"]), []).append(r)
    for op in config.operators:
        for lat in config.latencies:
            base = by_cell.get((op, float(lat), "none"))
            for pol in config.policies:
                rows = by_cell[(op, float(lat), pol)]
                cell = {"operator": op, "latency": float(lat), "policy": pol, "episodes": len(rows),
                        "physics_errors": int(sum(r["physics_error"] for r in rows))}
                for m in _METRICS:
                    mean, lo, hi = _t_ci(_per_seed(rows, m, config.n_seeds))
                    lo_m, hi_m = _METRIC_RANGE[m]
                    lo, hi = (lo, hi) if np.isnan(lo) else (max(lo, lo_m), min(hi, hi_m))
                    cell[m] = {"mean": mean, "ci95": [lo, hi]}
                cells.append(cell)
                if base is not None and pol != "none":
                    claim = {"operator": op, "latency": float(lat), "policy": pol}
                    for m in ("success", "collisions", "time_s", "effort"):
                        d = _per_seed(rows, m, config.n_seeds) - _per_seed(base, m, config.n_seeds)
                        mean, lo, hi = _t_ci(d)
                        claim[f"delta_{m}"] = {"mean": mean, "ci95": [lo, hi]}
                    claims.append(claim)
    return cells, claims


# --------------------------------------------------------------------------------------------
# the protocol
def _cell_unit(cell: tuple[str, float, str], recognizer, config: AssistEvalConfig, arbitration_override=None):
    """One executor unit: a cell ``(operator, latency, policy)`` (:func:`_run_cell`)."""
    return _run_cell(recognizer, *cell, config, arbitration_override)


def evaluate_assistance(config: AssistEvalConfig | str | None = None, out_dir: str | Path | None = None, *,
                        recognizer=None, progress: bool = True, executor=None) -> dict[str, Any]:
    """Run the assistance evaluation (module docstring) and return a JSON-able dict with
    ``config``, ``models``, ``records`` (one per episode), ``cells`` (per operator x latency x
    policy: mean and 95% CI over seeds of every metric), ``claims`` (paired differences to no
    assistance) and ``bench`` (assisted vs bare steps/s, if ``config.bench_steps``).

    Args:
        config: sizes and conditions: an :class:`AssistEvalConfig`, a size name (``"full"``,
            ``"quick"``, ``"tiny"``) or ``None`` (``"full"``).
        out_dir: where to write ``assist_eval.json``/``.md``/``.png`` (None: nothing written).
        recognizer: a fitted recogniser to use instead of fitting one on fresh demonstrations
            (it must have been fitted on demonstrations, not on test episodes).
        progress: progress bar over the cells.
        executor: where the cells run (:mod:`sa_gym.executors`; default the current one, else
            ``config.n_jobs`` joblib processes here); the recogniser goes to the workers once.
    """
    from sa_gym.executors import default_executor

    config = AssistEvalConfig.coerce(config)
    config.validate()
    executor = executor or default_executor(config.n_jobs)
    t_start = time.perf_counter()
    if recognizer is None:
        recognizer, ds, fit_s = fit_assistance_models(config)
        models = {"demonstrations": len(ds), "way_points": int(ds.total_steps), "fit_seconds": fit_s,
                  "source": f"expert demonstrations, seed {config.train_seed}"}
    else:
        models = {"source": "given recogniser"}
    models.update(n_clusters=int(recognizer.n_clusters_), classifier=type(recognizer.classifier_).__name__)
    jobs = [(op, float(lat), pol) for op in config.operators for lat in config.latencies for pol in config.policies]
    out = executor.map(_cell_unit, jobs, shared={"recognizer": recognizer, "config": config},
                       progress=progress, desc="assist-eval cells")
    records = [r for rows in out for r in rows]
    cells, claims = _summarise(records, config)
    bench = None
    if config.bench_steps:
        from sa_gym.bench import bench_assistance

        b = bench_assistance(recognizer, steps=config.bench_steps, repeats=2)
        bench = {"bare_steps_per_s": b.bare_steps_per_s, "assisted_steps_per_s": b.wrapped_steps_per_s,
                 "ratio": b.ratio, "steps": config.bench_steps}
    cfg = asdict(config)
    cfg["tasks"] = {k: list(v) for k, v in config.tasks.items()}
    result = {"config": cfg, "models": models, "records": records, "cells": cells, "claims": claims,
              "bench": bench, "seconds": time.perf_counter() - t_start}
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _atomic_write(out / "assist_eval.json", dumps_json(result, indent=1))
        _atomic_write(out / "assist_eval.md", format_assistance(result) + "\n")
        plot_assistance(result, out / "assist_eval.png")
    return result


# --------------------------------------------------------------------------------------------
# report
def _fmt(stat: dict, digits: int = 2, pct: bool = False) -> str:
    m, (lo, hi) = stat["mean"], stat["ci95"]
    k = 100.0 if pct else 1.0
    if not math.isfinite(lo):
        return f"{k * m:.{digits}f}"
    return f"{k * m:.{digits}f} [{k * lo:.{digits}f}, {k * hi:.{digits}f}]"


def format_assistance(result: dict[str, Any]) -> str:
    """The Markdown report: the claims (paired differences), then every cell."""
    cfg = result["config"]
    tasks = ", ".join(f"{t} ({s})" for s, ts in cfg["tasks"].items() for t in ts)
    lines = [
        "# Task-aware assistance: operators x command latency x arbitration",
        "",
        f"Models: {result['models']}. Test: {cfg['n_seeds']} seed(s) per cell, each one episode of every task "
        f"({tasks}); test seed {cfg['test_seed']}, training seed {cfg['train_seed']}. Values: mean over seeds "
        "[95% t-interval]; time counts a failed episode as 60 s; collisions are contact events; effort is "
        "sum_t |u_human|_1.",
        "",
        "## Paired differences to no assistance (same seeds)",
        "",
        "| operator | latency (s) | policy | d success (pp) | d collisions | d time (s) | d effort |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in result["claims"]:
        lines.append(f"| {c['operator']} | {c['latency']:.1f} | {c['policy']} | {_fmt(c['delta_success'], 1, True)} | "
                     f"{_fmt(c['delta_collisions'])} | {_fmt(c['delta_time_s'], 1)} | {_fmt(c['delta_effort'], 0)} |")
    lines += ["", "## All cells", "",
              "| operator | latency (s) | policy | success (%) | time (s) | collisions | contact (s) | path (m) | "
              "effort | mean alpha |", "|---|---|---|---|---|---|---|---|---|---|"]
    for c in result["cells"]:
        lines.append(f"| {c['operator']} | {c['latency']:.1f} | {c['policy']} | {_fmt(c['success'], 0, True)} | "
                     f"{_fmt(c['time_s'], 1)} | {_fmt(c['collisions'])} | {_fmt(c['contact_s'])} | "
                     f"{_fmt(c['path_m'], 1)} | {_fmt(c['effort'], 0)} | {c['alpha']['mean']:.2f} |")
    b = result.get("bench")
    if b:
        lines += ["", f"Benchmark (same run, random actions, office): bare {b['bare_steps_per_s']:.0f} steps/s, "
                  f"assisted {b['assisted_steps_per_s']:.0f} steps/s, ratio {b['ratio']:.2f} (target >= 0.3)."]
    errors = sum(c["physics_errors"] for c in result["cells"])
    lines += ["", f"Physics errors: {errors}. Wall time {result['seconds']:.0f} s."]
    return "\n".join(lines)


def plot_assistance(result: dict[str, Any], path: str | Path) -> Path:
    """Success rate and collisions against latency, one column per operator, one line per
    policy with 95% intervals (PNG, Agg)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cfg = result["config"]
    ops, pols = cfg["operators"], cfg["policies"]
    fig, axes = plt.subplots(2, len(ops), figsize=(3.2 * len(ops), 5.6), squeeze=False, sharex=True)
    cells = {(c["operator"], c["latency"], c["policy"]): c for c in result["cells"]}
    for j, op in enumerate(ops):
        for i, (metric, label, k) in enumerate((("success", "success rate (%)", 100.0),
                                                ("collisions", "collisions / episode", 1.0))):
            ax = axes[i, j]
            for pol in pols:
                lat = [float(x) for x in cfg["latencies"]]
                st = [cells[(op, x, pol)][metric] for x in lat]
                m = np.array([s["mean"] for s in st]) * k
                lo = np.array([s["ci95"][0] for s in st]) * k
                hi = np.array([s["ci95"][1] for s in st]) * k
                ax.plot(lat, m, marker="o", label=pol)
                if np.all(np.isfinite(lo)):
                    ax.fill_between(lat, lo, hi, alpha=0.15)
            ax.set_title(op if i == 0 else "")
            ax.set_ylabel(label if j == 0 else "")
            if i == 1:
                ax.set_xlabel("command latency (s)")
            ax.grid(alpha=0.3)
    axes[0, -1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    try:
        return _atomic_write_stream(path, lambda f: fig.savefig(f, format="png", dpi=110))
    finally:
        plt.close(fig)
