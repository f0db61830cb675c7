"""Guidance study with scripted novices: guided vs unguided truck loading (excavator paper
Sec. 4.2, Fig. 8).

The paper's claim: novices guided by flash cards (the learned cluster sequence and its end
poses) finish the two-cycle truck-loading task faster, with fewer actions and fewer erroneous
actions than unguided novices (Fig. 8a, 8b); the "unguided operator seems to improve their
performance over the next cycle, but only manage to match the first cycle performance of
guided operators" (Fig. 8c). The paper gives box plots only, no numbers.

Protocol (:func:`guidance_study`, settings :class:`GuidanceConfig`; one function per step:
:func:`learn_guidance_structure`, :func:`run_conditions`, :func:`compare_conditions`,
:func:`write_guidance`)
-------------------------------------------------------------------------------------------
1. **Expert demonstrations** (``n_demos`` runs of :class:`~sa_gym.operators.excavator.ExcavatorExpert`,
   Fig. 7 variant ``demo_variant``; :func:`~sa_gym.evaluation.segmentation.collect_expert_demos`
   with master seed ``seed``: episode seeds ``SeedSequence([seed, 0, k])``).
2. **Learned task structure** (no ground truth): each candidate VGP-NBC configuration
   (:func:`~sa_gym.evaluation.segmentation.make_segmenter` on the ``feature_map`` features)
   segments the demonstrations online, one after the other
   (:func:`~sa_gym.evaluation.segmentation.segment_demos`); the labels and poses give a
   :class:`~sa_gym.assist.TaskStructure` (segment sequence with end poses and fills, flash cards).
   *Pilot selection* (``select=True``): the candidates are
   :data:`~sa_gym.evaluation.segmentation.DEFAULT_SEGMENTERS` of the map and the grid
   :data:`PILOT_GRID` applied to it (:func:`candidate_segmenter_configs`); each candidate structure
   guides ``n_tuning`` *pilot* novices (seeds ``SeedSequence([seed, "guidance-tuning", i])``,
   disjoint from the study's), and the structure with the best :func:`pilot_objective`
   (paired win rate over the three Fig. 8 metrics) is kept. The study's novices are never
   used to choose anything. ``select=False`` (the ``quick`` and ``tiny`` sizes) uses ``segmenter_config`` or the
   module defaults as they are.
3. **Novices**: ``n_novices`` seeded novices of one profile (novice ``i`` = env reset seed and
   operator seed from ``SeedSequence([seed, "guidance-novice", i])``). Each novice does the
   two-cycle task (``n_cycles=2``) in three conditions, same profile, same operator seed,
   same env seed:

   - ``guided``: :class:`~sa_gym.operators.excavator.GuidedExcavatorNovice`
     (``oracle_hint=False``) reading ``obs["hint"][0:4]`` of a
     :class:`~sa_gym.wrappers.SubgoalHintWrapper` over the learned structure -- the main
     result;
   - ``unguided``: :class:`~sa_gym.operators.excavator.ExcavatorNovice`;
   - ``oracle``: the guided novice fed the environment's ground-truth target pose
     (``info["target_pose"]``, a perfect flash card), no wrapper -- an **upper bound**, not a
     result of the learned guidance.

   With ``select=True`` the guided novices of the unselected default structure are also run
   and reported (``guided_default``), so the effect of the pilot selection is visible. With
   ``phase_diagnostic=True``, ``guided_phases`` uses a structure built from the
   demonstrations' hidden phases (a perfect segmentation): a diagnostic that tells
   segmentation errors from errors of the rest of the pipeline.
4. **Measures** (from ``info["counters"]`` of the last step, see
   :mod:`sa_gym.envs.excavator.counters`): whole task -- completion time (s), total actions
   (lever onsets), erroneous actions (wrong-direction onsets + collision onsets + spills);
   per cycle (cycle 1 and cycle 2) the same three.
   **Time-outs**: an episode that does not reach the load target within the time limit
   (registration ``TimeLimit``, 3000 steps = 300 s) is a *failure*; its completion time is
   set to the time limit (a lower bound of the true time; rank statistics treat it as "at
   least as slow as every finisher") and its actions and errors are those counted until the
   limit. Success rates are reported. A cycle that was still running at the limit gets the
   time, actions and errors spent in it so far (a lower bound, flagged in
   ``per_cycle_completed``); a cycle never started is ``None`` and is left out of that
   cycle's statistics (the number left out is reported). The task's load target may need
   more than two dumps when the bucket is under-filled; the per-cycle figures are those of
   the first two cycles, the whole-task figures include everything.
5. **Statistics** (:func:`compare`), per metric, guided vs unguided (and oracle vs
   unguided): two-sided Mann-Whitney U (:func:`mann_whitney`) with Cliff's delta
   (:func:`cliffs_delta`, equal to the rank-biserial correlation of U) and the two-sided
   paired Wilcoxon signed-rank test (:func:`wilcoxon_paired`; novices are matched by seed)
   with the matched-pairs rank-biserial correlation (:func:`rank_biserial_paired`), plus
   Cohen's d (:func:`cohens_d`, pooled SD). Negative effects mean the first group is lower
   (better). The per-cycle claim (:func:`cycle_claim`): unguided cycle 2 vs guided cycle 1
   per metric; "unguided cycle 2 reaches guided cycle 1" on a metric when its median is at
   most the guided cycle-1 median or the two-sided Mann-Whitney test finds no difference
   (p >= ``alpha``); the improvement of the unguided novices from cycle 1 to cycle 2 is the
   paired Wilcoxon test.
6. **Outputs** (``out_dir``): ``guidance.json`` (the results dict), ``guidance.md`` (tables),
   ``fig8a_completion_time.png``, ``fig8b_actions_errors.png``, ``fig8c_cycles.png``; atomic
   writes (temporary file + ``os.replace``).
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from sa_gym._io import atomic_write as _atomic_write
from sa_gym._io import dumps_json
from sa_gym._io import save_figure
from sa_gym.evaluation.presets import StudyConfig
from sa_gym.evaluation.stats import (  # noqa: F401 (part of this module's API since the study began)
    _clean,
    cliffs_delta,
    cohens_d,
    compare,
    mann_whitney,
    rank_biserial_paired,
    summarize,
    wilcoxon_paired,
)

__all__ = [
    "METRICS",
    "CONDITIONS",
    "GuidanceConfig",
    "GuidanceStructures",
    "PILOT_GRID",
    "candidate_segmenter_configs",
    "cliffs_delta",
    "cohens_d",
    "compare",
    "cycle_claim",
    "episode_measures",
    "compare_conditions",
    "format_markdown",
    "guidance_study",
    "learn_guidance_structure",
    "learn_structure",
    "mann_whitney",
    "novice_seeds",
    "pilot_objective",
    "rank_biserial_paired",
    "run_conditions",
    "run_novice",
    "select_structure",
    "summarize",
    "wilcoxon_paired",
    "write_guidance",
]

EXCAVATOR_ID = "sa_gym/ExcavatorTruckLoading-v0"
#: the Fig. 8 measures, as named in ``results.json``, and their counter keys
METRICS: tuple[str, ...] = ("completion_time", "n_actions", "n_errors")
_COUNTER_KEYS = {"completion_time": "cycle_times", "n_actions": "cycle_actions", "n_errors": "cycle_erroneous"}
_RUNNING_KEYS = {"completion_time": "current_cycle_time", "n_actions": "current_cycle_actions",
                 "n_errors": "current_cycle_erroneous"}
_LABELS = {"completion_time": "completion time (s)", "n_actions": "total actions",
           "n_errors": "erroneous actions"}
#: conditions in the order they are reported
CONDITIONS: tuple[str, ...] = ("guided", "unguided", "oracle", "guided_default", "guided_phases")
_COND_LABELS = {"guided": "guided (learned flash cards)", "unguided": "unguided",
                "oracle": "oracle flash cards (upper bound)",
                "guided_default": "guided, default segmenter (no pilot selection)",
                "guided_phases": "guided, structure from the hidden phases (diagnostic: perfect segmentation)"}
#: Pilot-selection grid over the VGP-NBC settings of the ``levers`` map (applied on top of
#: ``DEFAULT_SEGMENTERS["levers"]``): the main axes of the segmentation module's search
#: (kernel length scale, noise, NBC threshold eta, minimum segment), fixed here so that the
#: study does not move when that module's own grid changes. Chosen before looking at any
#: study novice; the choice among these is made by pilot novices only.
PILOT_GRID: dict[str, tuple] = {"length_scale": (8.0, 16.0, 32.0), "noise": (0.02, 0.05), "eta": (1.0, 1.5),
                                "min_segment": (5, 10)}
_NOVICE_TAG = "guidance-novice"
_TUNING_TAG = "guidance-tuning"


# ------------------------------------------------------------------------------------ seeds
def novice_seeds(seed: int, n: int, tag: str = _NOVICE_TAG) -> list[tuple[int, int]]:
    """``(env reset seed, operator seed)`` of novices ``0..n-1``: ``SeedSequence([seed, tag, i])``
    (the same scheme as :func:`~sa_gym.data.collect.episode_seeds`, with the tag as task)."""
    from sa_gym.data.collect import episode_seeds

    return [episode_seeds(int(seed), tag, i) for i in range(int(n))]


def cycle_claim(guided_per_cycle: Mapping[str, Sequence], unguided_per_cycle: Mapping[str, Sequence], *,
                alpha: float = 0.05) -> dict[str, Any]:
    """Fig. 8c: does unguided cycle 2 reach guided cycle 1?

    Per metric: ``compare(unguided cycle 2, guided cycle 1)``; ``reaches`` when the unguided
    cycle-2 median is at most the guided cycle-1 median, or the two-sided Mann-Whitney test
    finds no difference (p >= ``alpha``). Also the unguided improvement (``compare(unguided
    cycle 2, unguided cycle 1)``, paired) and the guided one. ``per_cycle`` values are lists
    over novices of per-cycle lists ``[cycle 1, cycle 2]``.
    """
    out: dict[str, Any] = {"definition": (
        "unguided cycle 2 reaches guided cycle 1 on a metric when its median is <= the guided cycle-1 median "
        f"or the two-sided Mann-Whitney U test finds no difference (p >= {alpha})"), "metrics": {}}
    for m in METRICS:
        g1 = [c[0] for c in guided_per_cycle[m]]
        u1 = [c[0] for c in unguided_per_cycle[m]]
        u2 = [c[1] for c in unguided_per_cycle[m]]
        g2 = [c[1] for c in guided_per_cycle[m]]
        vs = compare(u2, g1, alpha=alpha)
        med_ok = vs["x"]["median"] is not None and vs["y"]["median"] is not None \
            and vs["x"]["median"] <= vs["y"]["median"]
        p = vs["mann_whitney"]["p"]
        out["metrics"][m] = {
            "unguided_c2_vs_guided_c1": vs,
            "reaches": bool(med_ok or (np.isfinite(p) and p >= alpha)),
            "unguided_c2_vs_c1": compare(u2, u1, alpha=alpha),
            "guided_c2_vs_c1": compare(g2, g1, alpha=alpha),
        }
    out["reaches_all"] = bool(all(v["reaches"] for v in out["metrics"].values()))
    return out


# ------------------------------------------------------------------------------------ episodes
def episode_measures(counters: Mapping[str, Any], success: bool, time_limit: float | None,
                     n_cycles: int | None = 2) -> dict[str, Any]:
    """The Fig. 8 measures of one episode from its final ``info["counters"]``: the one
    implementation (the RL summaries' :func:`sa_gym.training.run.fig8_metrics` call it too).

    Whole task: ``completion_time`` (the counters' completion time on success), ``n_actions``,
    ``n_errors`` (erroneous actions: wrong-direction onsets + collision onsets + spills, see
    :mod:`sa_gym.envs.excavator.counters`) and their parts.

    Args:
        counters: the episode's final ``info["counters"]``.
        success: whether the episode succeeded (a success also needs the counters' completion
            time).
        time_limit: the time-out rule. A positive number of seconds: an episode that did not
            succeed counts as a failure with ``completion_time = time_limit`` (the guidance
            study). ``None``: its ``completion_time`` is ``None`` (the RL summaries, which
            average over the completed episodes only).
        n_cycles: the per-cycle figures of cycles ``k < n_cycles``: the completed cycle's
            figures; for the cycle running at the end of an unsuccessful episode, the time,
            actions and errors spent in it so far (``per_cycle_completed[k] = False``);
            ``None`` for a cycle never started. ``None``: exactly the completed cycles.
    """
    if time_limit is not None and not (isinstance(time_limit, (int, float)) and not isinstance(time_limit, bool)
                                       and math.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit={time_limit!r} must be a positive number of seconds, or None for a "
                         "time-out's completion time of None")
    if n_cycles is not None and not (isinstance(n_cycles, (int, np.integer)) and not isinstance(n_cycles, bool)
                                     and n_cycles >= 0):
        raise ValueError(f"n_cycles={n_cycles!r} must be a non-negative integer, or None for the completed "
                         "cycles")
    ok = bool(success) and counters.get("completion_time") is not None
    done = len(counters["cycle_times"])
    if n_cycles is None:
        n_cycles = done
    per: dict[str, list] = {m: [] for m in METRICS}
    completed = []
    for k in range(int(n_cycles)):
        for m in METRICS:
            if k < done:
                v = counters[_COUNTER_KEYS[m]][k]
            elif k == done and not ok:
                v = counters[_RUNNING_KEYS[m]]
            else:
                v = None
            per[m].append(None if v is None else (float(v) if m == "completion_time" else int(v)))
        completed.append(k < done)
    return {
        "success": ok,
        "completion_time": float(counters["completion_time"]) if ok else (
            None if time_limit is None else float(time_limit)),
        "n_actions": int(counters["actions"]),
        "n_errors": int(counters["erroneous_actions"]),
        "wrong_direction": int(counters["wrong_direction"]),
        "collisions": int(counters["collisions"]),
        "spills": int(counters["spills"]),
        "cycles_completed": int(done),
        "per_cycle": per,
        "per_cycle_completed": completed,
    }


def run_novice(env_seed: int, op_seed: int, condition: str, *, profile="novice", structure=None,
               hint_mode: str = "pose+levers", hint_kwargs: Mapping[str, Any] | None = None,
               max_episode_steps: int | None = None, n_cycles: int = 2) -> dict[str, Any]:
    """One episode of one novice in ``condition`` (``"guided"``, ``"unguided"``, ``"oracle"``).

    ``guided`` needs ``structure`` (the hint wrapper over it, ``oracle_hint=False``). Returns
    :func:`episode_measures` plus ``hint_pose_error`` (guided only: median over steps of the
    scaled distance between the card's target pose and the env's ground-truth target pose, in
    :data:`~sa_gym.features.EXCAVATOR_INPUT_SCALE` units -- a diagnostic, the novice never
    sees the ground truth) and ``steps``.
    """
    import gymnasium as gym

    import sa_gym  # noqa: F401  (registers the env ids)
    from sa_gym.features import EXCAVATOR_INPUT_SCALE
    from sa_gym.operators.base import play_episode
    from sa_gym.operators.excavator import ExcavatorNovice, GuidedExcavatorNovice
    from sa_gym.wrappers import SubgoalHintWrapper

    if condition not in ("guided", "unguided", "oracle"):
        raise ValueError(f"condition={condition!r} must be 'guided', 'unguided' or 'oracle'")
    make_kw: dict[str, Any] = {"n_cycles": int(n_cycles)}
    if max_episode_steps is not None:
        make_kw["max_episode_steps"] = int(max_episode_steps)
    env = gym.make(EXCAVATOR_ID, **make_kw)
    base = env.unwrapped
    dt, speed = float(base.control_dt), base.hydraulics.max_speed
    if condition == "guided":
        if structure is None:
            raise ValueError("condition='guided' needs a fitted TaskStructure (structure=...)")
        env = SubgoalHintWrapper(env, structure, mode=hint_mode, **dict(hint_kwargs or {}))
        op = GuidedExcavatorNovice(profile, control_dt=dt, max_speed=speed, seed=int(op_seed), oracle_hint=False)
    elif condition == "oracle":
        op = GuidedExcavatorNovice(profile, control_dt=dt, max_speed=speed, seed=int(op_seed), oracle_hint=True)
    else:
        op = ExcavatorNovice(profile, control_dt=dt, max_speed=speed, seed=int(op_seed))
    limit_steps = env.spec.max_episode_steps if env.spec is not None else None
    if limit_steps is None:
        raise ValueError("the excavator env has no TimeLimit; pass max_episode_steps")
    scale = np.asarray(EXCAVATOR_INPUT_SCALE)
    errs = []

    def hint_error(action, obs, reward, terminated, truncated, info):
        if condition == "guided":
            errs.append(float(np.linalg.norm((np.asarray(obs["hint"][0:4], dtype=np.float64)
                                              - np.asarray(info["target_pose"])) / scale)))

    obs, info = env.reset(seed=int(env_seed))
    op.reset(seed=int(op_seed))
    try:
        end = play_episode(env, op, obs, info, on_step=hint_error)
    finally:
        env.close()
    info = end.info
    out = episode_measures(info["counters"], bool(info.get("success", False)), limit_steps * dt, int(n_cycles))
    out["steps"] = int(end.steps)
    out["time_limit_s"] = float(limit_steps * dt)
    out["physics_error"] = info.get("physics_error")
    if condition == "guided":
        out["hint_pose_error"] = float(np.median(errs)) if errs else None
    return out


# ------------------------------------------------------------------------------------ structure
def _config_key(cfg: Mapping[str, Any]) -> str:
    return json.dumps(cfg, sort_keys=True, default=repr)


def candidate_segmenter_configs(feature_map: str = "levers", base: Mapping[str, Any] | None = None,
                                grid: Mapping[str, Sequence[Any]] | None = None) -> list[dict[str, Any]]:
    """The pilot-selection candidates: ``base`` (default
    :data:`~sa_gym.evaluation.segmentation.DEFAULT_SEGMENTERS` ``[feature_map]``, read at call
    time) first, then every combination of ``grid`` (default :data:`PILOT_GRID` for the
    ``levers`` map, the segmentation module's
    :data:`~sa_gym.evaluation.segmentation.TUNING_GRIDS` for another map) applied to its
    ``vgpnbc`` settings (a ``"features.<name>"`` key sets a feature argument); duplicates removed."""
    from sa_gym.evaluation import segmentation as seg

    if feature_map not in seg.DEFAULT_SEGMENTERS:
        raise ValueError(f"feature_map={feature_map!r}; choose one of {sorted(seg.DEFAULT_SEGMENTERS)}")
    base = copy.deepcopy(dict(base if base is not None else seg.DEFAULT_SEGMENTERS[feature_map]))
    if grid is None:
        grid = PILOT_GRID if feature_map == "levers" else seg.TUNING_GRIDS.get(feature_map, {})
    grid = dict(grid)
    out, seen = [base], {_config_key(base)}
    names = sorted(grid)
    for values in itertools.product(*(grid[k] for k in names)):
        cfg = seg.with_settings(base, dict(zip(names, values)))
        key = _config_key(cfg)
        if key not in seen:
            seen.add(key)
            out.append(cfg)
    return out


def learn_structure(demos, config: Mapping[str, Any], **structure_kwargs):
    """:meth:`TaskStructure.from_demonstrations <sa_gym.assist.TaskStructure.from_demonstrations>`
    with the segmenter settings ``config``; returns ``(structure, segmenter)``."""
    from sa_gym.assist import TaskStructure

    st = TaskStructure.from_demonstrations(demos, config, **structure_kwargs)
    return st, st.segmenter


def pilot_objective(guided: Sequence[Mapping[str, Any]], unguided: Sequence[Mapping[str, Any]]) -> float:
    """Pilot-selection score of a structure: the paired win rate of the guided over the
    unguided pilot novices, averaged over the three Fig. 8 metrics (a win is a strictly lower
    value, a tie counts half), in [0, 1]."""
    if len(guided) != len(unguided) or not guided:
        raise ValueError(f"need the same non-zero number of guided and unguided pilots, got {len(guided)} "
                         f"and {len(unguided)}")
    rates = []
    for m in METRICS:
        g = np.array([r[m] for r in guided], dtype=float)
        u = np.array([r[m] for r in unguided], dtype=float)
        rates.append(float(np.mean((g < u) + 0.5 * (g == u))))
    return float(np.mean(rates))


# ------------------------------------------------------------------------------------ study
def _condition_lists(records: Sequence[Mapping[str, Any]], n_cycles: int) -> dict[str, Any]:
    out: dict[str, Any] = {m: [r[m] for r in records] for m in METRICS}
    out["per_cycle"] = {m: [list(r["per_cycle"][m]) for r in records] for m in METRICS}
    out["per_cycle_completed"] = [list(r["per_cycle_completed"]) for r in records]
    out["success"] = [bool(r["success"]) for r in records]
    out["success_rate"] = float(np.mean(out["success"])) if records else float("nan")
    for k in ("wrong_direction", "collisions", "spills", "cycles_completed"):
        out[k] = [r[k] for r in records]
    if records and "hint_pose_error" in records[0]:
        out["hint_pose_error"] = [r["hint_pose_error"] for r in records]
    return out


def _summaries(cond: Mapping[str, Any], n_cycles: int) -> dict[str, Any]:
    s = {m: summarize(cond[m]) for m in METRICS}
    s["per_cycle"] = {f"cycle{k + 1}": {m: summarize([c[k] for c in cond["per_cycle"][m]]) for m in METRICS}
                      for k in range(n_cycles)}
    s["success_rate"] = cond["success_rate"]
    return s


def _check_positive_int(name: str, v, minimum: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise ValueError(f"{name}={v!r} must be an integer >= {minimum}")
    return int(v)


@dataclass(frozen=True)
class GuidanceConfig(StudyConfig):
    """Sizes and settings of :func:`guidance_study` (sizes: ``GuidanceConfig.preset(size,
    **changes)``, :class:`~sa_gym.evaluation.presets.StudyConfig`).

    Attributes:
        n_novices: number of seeded novices (>= 2; >= 20 for the study's check).
        profile: novice profile (a preset name of
            :data:`~sa_gym.operators.excavator.NOVICE_PROFILES` or an
            :class:`~sa_gym.operators.excavator.ExcavatorNoviceProfile`), the same in every
            condition.
        seed: master seed of the expert demonstrations, pilot novices and study novices.
        hint_mode: ``SubgoalHintWrapper`` mode, ``"pose+levers"`` or ``"pose"`` (the scripted
            guided novice reads only the target pose, so both give the same runs; ``"none"``
            hides the pose and is refused).
        select: pilot selection among :func:`candidate_segmenter_configs` (ignored when a
            ``structure`` is given to the study or ``segmenter_config`` is set).
        n_tuning: pilot novices per candidate (their seeds are disjoint from the study's).
        demo_variant, n_demos: the expert demonstrations (a Fig. 7 variant; count).
        feature_map: VGP-NBC feature map (``"velocity"``, the map that segments best in the
            segmentation evaluation, ``"levers"`` or ``"paper"``).
        segmenter_config: one VGP-NBC config to use without selection.
        candidate_configs: the pilot candidates (default :func:`candidate_segmenter_configs`).
        structure_kwargs: ``TaskStructure`` constructor arguments (e.g. ``reach_tolerance``).
        hint_kwargs: further ``SubgoalHintWrapper`` arguments (``window``, ``margin``,
            ``reidentify``); the wrapper's defaults otherwise.
        oracle: also run the oracle (perfect flash card) upper bound.
        phase_diagnostic: also run ``guided_phases``: the same wrapper and novice over a
            TaskStructure built from the demonstrations' hidden ground-truth phases instead
            of the VGP-NBC labels (a perfect segmentation; a diagnostic that separates
            segmentation errors from the rest of the pipeline, not a result).
        max_episode_steps: episode limit (``None``: the registration's 3000 steps = 300 s).
        alpha: significance level of the checks.
        n_jobs: worker processes over the novices when no executor is given (joblib; 1: one
            after the other here; the results do not depend on it).
    """

    n_novices: int = 20
    profile: Any = "novice"
    seed: int = 0
    hint_mode: str = "pose+levers"
    select: bool = True
    n_tuning: int = 10
    demo_variant: str = "two_cycles_30s"
    n_demos: int = 3
    feature_map: str = "velocity"
    segmenter_config: Mapping[str, Any] | None = None
    candidate_configs: Sequence[Mapping[str, Any]] | None = None
    structure_kwargs: Mapping[str, Any] | None = None
    hint_kwargs: Mapping[str, Any] | None = None
    oracle: bool = True
    phase_diagnostic: bool = False
    max_episode_steps: int | None = None
    alpha: float = 0.05
    n_jobs: int = 1

    #: ``"full"``: 20 novices, 3 demonstrations, pilot selection, the oracle bound (~2 min on
    #: 2 cores); ``"quick"``: 2 demonstrations, the default segmenter, no oracle;
    #: ``"tiny"``: the same with 2 novices (tests)
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "full": {},
        "quick": {"n_demos": 2, "select": False, "oracle": False},
        "tiny": {"n_novices": 2, "n_demos": 2, "select": False, "oracle": False},
    }
    UNRECORDED: ClassVar[tuple[str, ...]] = ("n_jobs",)

    def validate(self) -> None:
        """``ValueError`` / ``TypeError`` naming the first bad setting."""
        from sa_gym.operators.excavator import ExcavatorNoviceProfile, novice_profile

        _check_positive_int("n_novices", self.n_novices, 2)
        _check_positive_int("n_tuning", self.n_tuning, 1)
        _check_positive_int("n_demos", self.n_demos, 1)
        _check_positive_int("n_jobs", self.n_jobs, 1)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed={self.seed!r} must be a non-negative integer")
        if self.hint_mode not in ("pose+levers", "pose"):
            raise ValueError(f"hint_mode={self.hint_mode!r}: the guided novice follows the hint's target pose, so "
                             "use 'pose+levers' or 'pose' ('none' hides the pose)")
        if isinstance(self.profile, str):
            novice_profile(self.profile)  # validates the name
        elif not isinstance(self.profile, ExcavatorNoviceProfile):
            raise TypeError(f"profile={self.profile!r} must be a novice preset name or an ExcavatorNoviceProfile")
        if self.max_episode_steps is not None:
            _check_positive_int("max_episode_steps", self.max_episode_steps, 10)

    @property
    def profile_name(self) -> str:
        return self.profile if isinstance(self.profile, str) else repr(self.profile)

    def run_kwargs(self) -> dict[str, Any]:
        """The :func:`run_novice` arguments shared by every episode of the study."""
        return {"profile": self.profile, "hint_mode": self.hint_mode, "hint_kwargs": dict(self.hint_kwargs or {}),
                "max_episode_steps": None if self.max_episode_steps is None else int(self.max_episode_steps),
                "n_cycles": N_CYCLES}


#: the study's task: two truck-loading cycles
N_CYCLES = 2


@dataclass
class GuidanceStructures:
    """What step 1-2 of the study (:func:`learn_guidance_structure`) gives the conditions."""

    #: the flash cards of the ``guided`` condition
    structure: Any
    #: the JSON record of how it was made (``pipeline`` in the results)
    pipeline: dict[str, Any]
    #: the unselected default structure (``guided_default``), when the pilots chose another
    default_structure: Any = None
    #: the structure from the hidden phases (``guided_phases``), with ``phase_diagnostic``
    phase_structure: Any = None
    #: the pilot novices' ``(env seed, operator seed)``
    pilot_seeds: list[tuple[int, int]] = field(default_factory=list)

    def conditions(self, oracle: bool) -> list[str]:
        """The conditions to run, in reporting order."""
        conds = ["guided", "unguided"] + (["oracle"] if oracle else [])
        if self.default_structure is not None:
            conds.append("guided_default")
        if self.phase_structure is not None:
            conds.append("guided_phases")
        return conds

    def structure_of(self, condition: str):
        return {"guided": self.structure, "guided_default": self.default_structure,
                "guided_phases": self.phase_structure}.get(condition)


def _novice_unit(unit: tuple[int, int, str], run_kw: Mapping[str, Any], structures: Mapping[Any, Any]):
    """One executor unit of the study: ``unit = (env seed, operator seed, condition)``; a
    condition's flash cards are ``structures[condition]`` (shared by every unit)."""
    e, o, cond = unit
    guided = cond in ("guided", "guided_default", "guided_phases") or not isinstance(cond, str)
    return run_novice(e, o, "guided" if guided else cond, structure=structures.get(cond), **run_kw)


def select_structure(demos, candidates: Sequence[Mapping[str, Any]], pilot_seeds: Sequence[tuple[int, int]],
                     run_kw: Mapping[str, Any], structure_kwargs: Mapping[str, Any] | None = None, *,
                     progress: bool = True, executor=None) -> tuple[Any, dict[str, Any], dict[str, Any], Any]:
    """Pilot selection (module docstring, step 2): each candidate segmenter config segments
    ``demos`` into a structure that guides the pilot novices; the best :func:`pilot_objective`
    wins (ties: lower pilot median time, then the earlier candidate).

    ``executor`` (:mod:`sa_gym.executors`; default the current one, else this process): where
    the pilot novices run (the candidates' structures are learned here first).

    Returns ``(structure, config, pilot record, the first candidate's structure)``.
    """
    from sa_gym.executors import default_executor

    executor = executor or default_executor()
    n_tuning = len(pilot_seeds)
    cands = [copy.deepcopy(dict(c)) for c in candidates]
    learned: dict[int, Any] = {}  # every candidate's cards first, then all pilots as units
    for i, cfg in enumerate(cands):
        try:
            learned[i] = learn_structure(demos, cfg, **dict(structure_kwargs or {}))
        except (ValueError, np.linalg.LinAlgError) as exc:  # a degenerate segmentation
            learned[i] = exc
    units = [(e, o, "unguided") for e, o in pilot_seeds] + [
        (e, o, i) for i in range(len(cands)) if not isinstance(learned[i], Exception) for e, o in pilot_seeds]
    out = executor.map(_novice_unit, units, shared={"run_kw": dict(run_kw), "structures": {
        i: v[0] for i, v in learned.items() if not isinstance(v, Exception)}}, progress=progress,
        desc="pilot novices")
    pilots_u = out[:n_tuning]
    pilot_runs: dict[int, list] = {}
    for (_, _, c), r in zip(units[n_tuning:], out[n_tuning:]):
        pilot_runs.setdefault(c, []).append(r)
    table, default_structure = [], None
    for i, cfg in enumerate(cands):
        if isinstance(learned[i], Exception):
            table.append({"index": i, "config": cfg, "objective": float("-inf"), "error": str(learned[i])})
            continue
        st, sg = learned[i]
        pg = pilot_runs[i]
        table.append({"index": i, "config": cfg, "objective": pilot_objective(pg, pilots_u),
                      "median_time": float(np.median([r["completion_time"] for r in pg])),
                      "pilot_success_rate": float(np.mean([r["success"] for r in pg])),
                      "n_models": int(sg.n_models_), "n_clusters": int(st.n_clusters), "order": list(st.order_),
                      "sequence": st.sequence_clusters_.tolist(), "structure": st})
        if i == 0:
            default_structure = st
    ranked = sorted(table, key=lambda r: (-r["objective"], r.get("median_time", np.inf), r["index"]))
    best = ranked[0]
    if not np.isfinite(best["objective"]):
        raise RuntimeError("no candidate segmenter config produced a task structure")
    pilot = {
        "n_tuning": n_tuning, "n_candidates": len(cands), "objective": "pilot_objective (paired win rate)",
        "pilot_unguided_median_time": float(np.median([r["completion_time"] for r in pilots_u])),
        "table": [{k: v for k, v in r.items() if k != "structure"} for r in ranked],
        "chosen_index": int(best["index"]), "default_index": 0,
    }
    return best["structure"], best["config"], pilot, default_structure


def learn_guidance_structure(config: GuidanceConfig | str | None = None, *, structure=None,
                             progress: bool = True) -> GuidanceStructures:
    """Steps 1-2 of the study (module docstring): the expert demonstrations and the learned
    (optionally pilot-selected) flash cards, or ``structure`` as it is."""
    cfg = GuidanceConfig.coerce(config)
    cfg.validate()
    if structure is not None and not hasattr(structure, "clusters_"):
        raise ValueError("structure must be a fitted TaskStructure (TaskStructure.from_segmentation(...)) or None")
    select = bool(cfg.select) and structure is None and cfg.segmenter_config is None
    seed, n_demos = int(cfg.seed), int(cfg.n_demos)
    run_kw = cfg.run_kwargs()
    pilot_seeds = novice_seeds(seed, cfg.n_tuning, _TUNING_TAG) if select else []
    out = GuidanceStructures(structure=structure, pipeline={"given_structure": structure is not None,
                                                            "selected": select}, pilot_seeds=pilot_seeds)
    if structure is None:
        from sa_gym.data.collect import episode_seeds
        from sa_gym.evaluation import segmentation as segmod

        demo_env_seeds = {episode_seeds(seed, None, k)[0] for k in range(n_demos)}
        used = {s for s, _ in novice_seeds(seed, cfg.n_novices, _NOVICE_TAG)} | {s for s, _ in pilot_seeds}
        if demo_env_seeds & used:  # pragma: no cover - SeedSequence collisions are astronomically rare
            raise RuntimeError("expert-demo and novice env seeds collide; change seed")
        demos = segmod.collect_expert_demos(cfg.demo_variant, n_demos, seed, progress=False)
        skw = dict(cfg.structure_kwargs or {})
        if select:
            cands = (cfg.candidate_configs if cfg.candidate_configs is not None
                     else candidate_segmenter_configs(cfg.feature_map))
            from sa_gym.executors import default_executor

            out.structure, chosen, pilot, default_structure = select_structure(
                demos, cands, pilot_seeds, run_kw, skw, progress=progress, executor=default_executor(cfg.n_jobs))
            out.pipeline["pilot"] = pilot
            if pilot["chosen_index"] != 0:
                out.default_structure = default_structure
        else:
            chosen = copy.deepcopy(dict(cfg.segmenter_config if cfg.segmenter_config is not None
                                        else segmod.DEFAULT_SEGMENTERS[cfg.feature_map]))
            out.structure, _ = learn_structure(demos, chosen, **skw)
        out.pipeline.update({
            "demo_variant": cfg.demo_variant, "n_demos": n_demos, "demo_master_seed": seed,
            "demo_durations_s": [float(ep.n_steps * 0.1) for ep in demos], "feature_map": cfg.feature_map,
            "segmenter_config": json.loads(json.dumps(chosen, default=repr)), "structure_kwargs": skw,
        })
    if cfg.phase_diagnostic:
        if structure is not None:
            raise ValueError("phase_diagnostic=True needs the demonstrations; do not pass structure=")
        from sa_gym.assist import TaskStructure
        from sa_gym.assist.task_structure import bucket_fills

        out.phase_structure = TaskStructure.from_segmentation(
            [np.asarray(ep.ground_truth["phase_index"][:ep.n_steps], dtype=np.int64) for ep in demos],
            [np.c_[ep.observations["end_effector"][:ep.n_steps], ep.observations["bucket_angle"][:ep.n_steps]]
             for ep in demos],
            fills=bucket_fills(demos), **dict(cfg.structure_kwargs or {}))
        out.pipeline["phase_structure"] = out.phase_structure.summary()
    out.pipeline["structure"] = out.structure.summary()
    out.pipeline["hint"] = {"mode": cfg.hint_mode, **dict(cfg.hint_kwargs or {})}
    return out


def run_conditions(config: GuidanceConfig | str | None, structures: GuidanceStructures, *,
                   progress: bool = True, executor=None) -> dict[str, list[dict[str, Any]]]:
    """Step 3 of the study: every study novice in every condition (same profile, operator seed
    and env seed); condition -> one :func:`run_novice` record per novice.

    ``executor`` (:mod:`sa_gym.executors`; default the current one, else ``config.n_jobs``
    joblib processes here): where the units (novice x condition) run; the flash cards go to
    the workers once."""
    from sa_gym.executors import default_executor

    cfg = GuidanceConfig.coerce(config)
    cfg.validate()
    run_kw = cfg.run_kwargs()
    conds = structures.conditions(cfg.oracle)
    records: dict[str, list] = {c: [] for c in conds}
    executor = executor or default_executor(cfg.n_jobs)
    units = [(e, o, c) for e, o in novice_seeds(cfg.seed, cfg.n_novices, _NOVICE_TAG) for c in conds]
    out = executor.map(_novice_unit, units, shared={"run_kw": run_kw, "structures": {
        c: structures.structure_of(c) for c in conds}}, progress=progress, desc="guidance study")
    for (_, _, c), r in zip(units, out):
        records[c].append(r)
    return records


def compare_conditions(records: Mapping[str, Sequence[Mapping[str, Any]]], alpha: float = 0.05,
                       n_cycles: int = N_CYCLES) -> dict[str, Any]:
    """Steps 4-5 of the study: the conditions' lists (``guided``, ``unguided``, ...), their
    ``summary``, the ``stats`` of every condition against the unguided novices, the Fig. 8c
    ``cycle_claim`` and the ``checks``."""
    conds = list(records)
    if "guided" not in records or "unguided" not in records:
        raise ValueError(f"records has conditions {conds}; it needs 'guided' and 'unguided'")
    out: dict[str, Any] = {c: _condition_lists(records[c], n_cycles) for c in conds}
    out["summary"] = {c: _summaries(out[c], n_cycles) for c in conds}
    st_out: dict[str, Any] = {}
    for a in ["guided"] + [c for c in conds if c in ("oracle", "guided_default", "guided_phases")]:
        key = f"{a}_vs_unguided"
        st_out[key] = {m: compare(out[a][m], out["unguided"][m], alpha=alpha) for m in METRICS}
        st_out[key]["per_cycle"] = {
            f"cycle{k + 1}": {m: compare([v[k] for v in out[a]["per_cycle"][m]],
                                         [v[k] for v in out["unguided"]["per_cycle"][m]], alpha=alpha)
                              for m in METRICS} for k in range(n_cycles)}
        st_out[key]["success_rate"] = {a: out[a]["success_rate"], "unguided": out["unguided"]["success_rate"]}
    out["stats"] = st_out
    out["cycle_claim"] = cycle_claim(out["guided"]["per_cycle"], out["unguided"]["per_cycle"], alpha=alpha)
    gvu = st_out["guided_vs_unguided"]
    n = len(records["guided"])
    out["checks"] = {
        "n_novices_ge_20": bool(n >= 20),
        **{f"guided_beats_unguided_{m}": bool(gvu[m]["x_better"]) for m in METRICS},
        "unguided_cycle2_reaches_guided_cycle1": out["cycle_claim"]["reaches_all"],
    }
    out["checks"]["must_be_true"] = bool(out["checks"]["n_novices_ge_20"] and all(gvu[m]["x_better"] for m in METRICS))
    return out


def write_guidance(results: dict[str, Any], out_dir: str | os.PathLike, *, figures: bool = True) -> dict[str, Any]:
    """Step 6 of the study: ``guidance.json``, ``guidance.md`` and (``figures``) the Fig. 8
    PNGs into ``out_dir`` (atomic writes); ``results["figures"]`` names the PNGs."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if figures:
        results["figures"] = _figures(out, results, list(results["settings"]["conditions"]))
    _atomic_write(out / "guidance.json", dumps_json(results))
    _atomic_write(out / "guidance.md", format_markdown(results))
    return results


def guidance_study(out_dir: str | os.PathLike | None = None, config: GuidanceConfig | str | None = None, *,
                   structure=None, progress: bool = True, figures: bool = True, executor=None,
                   **changes: Any) -> dict[str, Any]:
    """Run the guidance study (module docstring) and return the ``guidance`` results dict:
    :func:`learn_guidance_structure` -> :func:`run_conditions` -> :func:`compare_conditions`
    -> :func:`write_guidance`.

    Args:
        out_dir: where ``guidance.json``, ``guidance.md`` and the Fig. 8 PNGs go (``None``:
            nothing written).
        config: the settings: a :class:`GuidanceConfig`, a size name (``"full"``,
            ``"quick"``, ``"tiny"``) or ``None`` (``"full"``).
        structure: a fitted :class:`~sa_gym.assist.TaskStructure` to use as it is (no
            demonstrations, no selection); ``None``: learned (module docstring, steps 1-2).
        progress: tqdm progress bars.
        figures: write the PNGs (with ``out_dir``).
        executor: where the pilot and study novices run (:mod:`sa_gym.executors`; default the
            current one, else ``n_jobs`` joblib processes here); the results do not depend on it.
        **changes: settings of :class:`GuidanceConfig` changed from ``config``'s.

    Returns:
        ``{"settings", "pipeline", "guided", "unguided", ["oracle", "guided_default"],
        "summary", "stats", "cycle_claim", "checks", "elapsed_s"}``; each condition has
        ``completion_time``, ``n_actions``, ``n_errors`` (lists over novices, whole task),
        ``per_cycle`` (the same keys, per novice ``[cycle 1, cycle 2]``), ``success`` and
        ``success_rate``, and the counters' parts.
    """
    cfg = GuidanceConfig.coerce(config, **changes)
    cfg.validate()
    t0 = time.perf_counter()
    from sa_gym.executors import use_executor

    with use_executor(executor) if executor is not None else contextlib.nullcontext():
        structures = learn_guidance_structure(cfg, structure=structure, progress=progress)
        records = run_conditions(cfg, structures, progress=progress)
    conds = list(records)
    results: dict[str, Any] = {
        "settings": {"n_novices": int(cfg.n_novices), "profile": cfg.profile_name, "seed": int(cfg.seed),
                     "n_cycles": N_CYCLES, "time_limit_s": records["unguided"][0]["time_limit_s"],
                     "alpha": float(cfg.alpha),
                     "novice_seeds": [[int(e), int(o)] for e, o in novice_seeds(cfg.seed, cfg.n_novices)],
                     "pilot_seeds": [[int(e), int(o)] for e, o in structures.pilot_seeds],
                     "conditions": {c: _COND_LABELS[c] for c in conds}},
        "pipeline": structures.pipeline,
        **compare_conditions(records, alpha=float(cfg.alpha)),
    }
    results["elapsed_s"] = float(time.perf_counter() - t0)
    if out_dir is not None:
        write_guidance(results, out_dir, figures=figures)
    return results


# ------------------------------------------------------------------------------------ output


def _fmt(s: Mapping[str, Any], digits: int = 1) -> str:
    if s["median"] is None:
        return "-"
    return f"{s['median']:.{digits}f} [{s['q1']:.{digits}f}, {s['q3']:.{digits}f}]"


def _p(p: float) -> str:
    return "nan" if not np.isfinite(p) else (f"{p:.2g}" if p >= 1e-4 else f"{p:.1e}")


def format_markdown(results: Mapping[str, Any]) -> str:
    """The Markdown report of :func:`guidance_study` results."""
    s, pl = results["settings"], results["pipeline"]
    conds = list(s["conditions"])
    lines = ["# Guidance study with scripted novices (excavator paper Sec. 4.2, Fig. 8)", ""]
    lines.append(f"{s['n_novices']} seeded `{s['profile']}` novices (master seed {s['seed']}), each doing the "
                 f"two-cycle truck-loading task in every condition with the same operator and env seeds; time limit "
                 f"{s['time_limit_s']:.0f} s (a time-out counts as a failure with completion time = the limit).")
    lines.append("")
    if pl.get("given_structure"):
        lines.append("Flash cards from a given TaskStructure.")
    else:
        sel = pl.get("pilot")
        lines.append(
            f"Flash cards learned without ground truth: {pl['n_demos']} expert demonstrations (`{pl['demo_variant']}`, "
            f"master seed {pl['demo_master_seed']}) segmented online by VGP-NBC (`{pl['feature_map']}` map) -> "
            f"TaskStructure (segment sequence {pl['structure']['sequence']}, "
            f"{len(pl['structure']['sequence'])} steps) -> SubgoalHintWrapper (mode `{pl['hint']['mode']}`).")
        if sel:
            lines.append(
                f"The segmenter setting was chosen among {sel['n_candidates']} candidates (DEFAULT_SEGMENTERS and the "
                f"map's grid: PILOT_GRID for levers, TUNING_GRIDS otherwise) by {sel['n_tuning']} pilot novices on seeds disjoint from the study's "
                f"(paired win rate over the three metrics); chosen candidate #{sel['chosen_index']} "
                f"(`{json.dumps(pl['segmenter_config']['vgpnbc'])}`).")
        else:
            lines.append(f"Segmenter setting used as given: `{json.dumps(pl['segmenter_config']['vgpnbc'])}`.")
    lines += ["", "The paper reports box plots only (no numbers): guided novices are faster, with fewer actions and "
              "fewer erroneous actions; unguided novices improve in cycle 2 but only match guided cycle 1.", ""]
    lines += ["## Whole task: median [Q1, Q3]", "",
              "| condition | success | " + " | ".join(_LABELS[m] for m in METRICS) + " |",
              "|---|---|" + "---|" * len(METRICS)]
    for c in conds:
        sm = results["summary"][c]
        lines.append(f"| {s['conditions'][c]} | {sm['success_rate']:.0%} | "
                     + " | ".join(_fmt(sm[m], 1 if m == "completion_time" else 0) for m in METRICS) + " |")
    lines += ["", "## Per cycle: median [Q1, Q3]", "",
              "| condition | cycle | " + " | ".join(_LABELS[m] for m in METRICS) + " |",
              "|---|---|" + "---|" * len(METRICS)]
    for c in conds:
        for k, cyc in results["summary"][c]["per_cycle"].items():
            lines.append(f"| {s['conditions'][c]} | {k[-1]} | "
                         + " | ".join(_fmt(cyc[m], 1 if m == "completion_time" else 0) for m in METRICS) + " |")
    done = {c: [int(np.sum([x[k] for x in results[c]["per_cycle_completed"]])) for k in range(s["n_cycles"])]
            for c in conds}
    lines += ["", "Cycles completed (of " + str(s["n_novices"]) + "): "
              + "; ".join(f"{c}: {done[c]}" for c in conds)
              + " (a cycle still running at the time limit enters with the time spent in it).", ""]
    lines += ["## Statistics", "",
              "Two-sided Mann-Whitney U (unpaired) and Wilcoxon signed-rank (paired by novice seed). Effects: "
              "Cliff's delta (= rank-biserial of U), matched-pairs rank-biserial r, Cohen's d; negative = the first "
              "condition is lower (better).", "",
              "| comparison | metric | scope | MW U | MW p | Wilcoxon p | Cliff's delta | paired r | Cohen's d | "
              "better (p < alpha both) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for key, per in results["stats"].items():
        scopes = [("task", {m: per[m] for m in METRICS})] + list(per["per_cycle"].items())
        for scope, d in scopes:
            for m in METRICS:
                r = d[m]
                lines.append(f"| {key} | {m} | {scope} | {r['mann_whitney']['u']:.1f} | {_p(r['mann_whitney']['p'])} "
                             f"| {_p(r['wilcoxon']['p'])} | {r['cliffs_delta']:+.2f} | "
                             f"{r['wilcoxon']['rank_biserial']:+.2f} | {r['cohens_d']:+.2f} | "
                             f"{'yes' if r['x_better'] else 'no'} |")
    cc = results["cycle_claim"]
    lines += ["", "## Does unguided cycle 2 reach guided cycle 1? (Fig. 8c)", "", cc["definition"] + ".", "",
              "| metric | unguided c2 median | guided c1 median | MW p | Wilcoxon p | reaches | unguided c1 -> c2 "
              "(Wilcoxon p) | guided c1 -> c2 (Wilcoxon p) |", "|---|---|---|---|---|---|---|---|"]
    for m, r in cc["metrics"].items():
        v = r["unguided_c2_vs_guided_c1"]
        iu, ig = r["unguided_c2_vs_c1"], r["guided_c2_vs_c1"]
        med = (lambda x: "-" if x is None else f"{x:.1f}")
        lines.append(f"| {m} | {med(v['x']['median'])} | {med(v['y']['median'])} | {_p(v['mann_whitney']['p'])} | "
                     f"{_p(v['wilcoxon']['p'])} | {'yes' if r['reaches'] else 'no'} | "
                     f"{med(iu['y']['median'])} -> {med(iu['x']['median'])} ({_p(iu['wilcoxon']['p'])}) | "
                     f"{med(ig['y']['median'])} -> {med(ig['x']['median'])} ({_p(ig['wilcoxon']['p'])}) |")
    lines += ["", f"Unguided cycle 2 reaches guided cycle 1 on every metric: **{'yes' if cc['reaches_all'] else 'no'}**.",
              ""]
    ch = results["checks"]
    lines += ["## Checks", ""] + [f"- {k}: {'yes' if v else 'NO'}" for k, v in ch.items()]
    if "hint_pose_error" in results.get("guided", {}):
        e = summarize(results["guided"]["hint_pose_error"])
        lines += ["", f"Hint diagnostic: median distance of the learned card's target pose from the env's hidden "
                  f"target pose, per novice median over steps: {_fmt(e, 2)} (scale units: 10 cm / 0.5 rad)."]
    sel = pl.get("pilot")
    if sel:
        lines += ["", "## Pilot selection (seeds disjoint from the study)", "",
                  "| # | objective | pilot median time (s) | pilot success | models | clusters | segment sequence | vgpnbc |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in sel["table"][:6] + [r for r in sel["table"] if r["index"] == 0 and r not in sel["table"][:6]]:
            if not np.isfinite(r["objective"]):
                lines.append(f"| {r['index']} | failed | - | - | - | - | - | `{json.dumps(r['config']['vgpnbc'])}` |")
                continue
            lines.append(f"| {r['index']}{' (default)' if r['index'] == 0 else ''} | {r['objective']:.2f} | "
                         f"{r['median_time']:.1f} | {r['pilot_success_rate']:.0%} | {r['n_models']} | "
                         f"{r['n_clusters']} | {r.get('sequence', r['order'])} | `{json.dumps(r['config']['vgpnbc'])}` |")
        lines.append(f"\nPilot unguided median time: {sel['pilot_unguided_median_time']:.1f} s.")
    if results.get("figures"):
        lines += [""] + [f"![{n}]({n})" for n in results["figures"]]
    lines.append(f"\nRun time {results['elapsed_s']:.0f} s.")
    return "\n".join(lines) + "\n"


def _figures(out: Path, results: Mapping[str, Any], conds: Sequence[str]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    short = {"guided": "G", "unguided": "UG", "oracle": "oracle\n(upper bound)", "guided_default": "G default\nsegmenter",
             "guided_phases": "G true phases\n(diagnostic)"}
    colors = {"guided": "tab:blue", "unguided": "tab:orange", "oracle": "tab:gray", "guided_default": "tab:cyan",
              "guided_phases": "tab:green"}
    names = []

    def box(ax, data, labels, cols):
        data = [_clean(d) for d in data]
        bp = ax.boxplot([d if d.size else [np.nan] for d in data], patch_artist=True, widths=0.6)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
        for patch, c in zip(bp["boxes"], cols):
            patch.set_facecolor(c)
            patch.set_alpha(0.6)

    # (a) completion time
    fig, ax = plt.subplots(figsize=(4.5, 4))
    box(ax, [results[c]["completion_time"] for c in conds], [short[c] for c in conds], [colors[c] for c in conds])
    ax.axhline(results["settings"]["time_limit_s"], color="r", ls=":", lw=1, label="time limit (failure)")
    ax.set_ylabel("completion time (s)")
    ax.set_title("Fig. 8a: completion time", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    names.append("fig8a_completion_time.png")
    save_figure(fig, out / names[-1], dpi=90)
    # (b) actions and erroneous actions
    fig, axes = plt.subplots(1, 2, figsize=(8, 4))
    for ax, m in zip(axes, ("n_actions", "n_errors")):
        box(ax, [results[c][m] for c in conds], [short[c] for c in conds], [colors[c] for c in conds])
        ax.set_ylabel(_LABELS[m])
        ax.set_title(f"Fig. 8b: {_LABELS[m]}", fontsize=10)
    fig.tight_layout()
    names.append("fig8b_actions_errors.png")
    save_figure(fig, out / names[-1], dpi=90)
    # (c) per cycle, guided vs unguided (oracle for reference)
    cc = [c for c in conds if c in ("guided", "unguided", "oracle")]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for ax, m in zip(axes, METRICS):
        data, labels, cols = [], [], []
        for k in range(results["settings"]["n_cycles"]):
            for c in cc:
                data.append([v[k] for v in results[c]["per_cycle"][m]])
                labels.append(f"{short[c].split(chr(10))[0]} c{k + 1}")
                cols.append(colors[c])
        box(ax, data, labels, cols)
        ax.set_ylabel(_LABELS[m] + " per cycle")
        ax.set_title(f"Fig. 8c: {_LABELS[m]}, cycle 1 vs 2", fontsize=10)
        ax.tick_params(axis="x", labelrotation=45)
    fig.tight_layout()
    names.append("fig8c_cycles.png")
    save_figure(fig, out / names[-1], dpi=90)
    return names
