"""Segmentation evaluation of VGP-NBC on expert truck-loading demonstrations (excavator paper
Sec. 4.1, Fig. 5 and Fig. 7).

Protocol (:func:`evaluate_segmentation`):

1. Expert demonstrations (:class:`~sa_gym.operators.excavator.ExcavatorExpert`) of the three
   Fig. 7 variants (:data:`~sa_gym.operators.excavator.FIG7_VARIANTS`: two cycles in 50 s,
   two in 30 s, one in 30 s), recorded with :func:`~sa_gym.data.collect.collect_demonstrations`
   (the ground-truth phase is kept apart, for evaluation only). Two disjoint master seeds:
   ``tuning_seed`` (segmenter settings are chosen there) and ``eval_seed`` (everything
   reported).
2. Per feature map (:data:`~sa_gym.features.EXCAVATOR_FEATURE_MAPS`: the paper's
   pose -> actuator positions, pose -> lever directions, pose -> joint velocity directions)
   and per variant, one
   :class:`~sa_gym.learning.VGPNBC` runs online over the variant's demonstrations one after
   the other (one stream; models persist across demonstrations, as in the paper: "across
   multiple demonstrations, sequence of these clusters is identified").
3. Metrics against the hidden phases (:func:`segmentation_metrics`): change-point precision /
   recall / F1 with a tolerance (default 10 samples = 1 s; one-to-one matching by the
   Hungarian algorithm on the distances), adjusted Rand index of the labels vs the phases,
   number of models, re-identification rate (:func:`reidentification_rate`), and the key
   poses found (cluster end poses of a :class:`~sa_gym.assist.TaskStructure` vs the
   environment's key poses, Fig. 7's claim).
4. Fig. 5 (input and observation series of one demonstration with the cluster boundaries)
   and Fig. 7 (the three variants, and their cluster end poses overlaid on the key poses) as
   PNG; ``segmentation.json`` and ``segmentation.md`` (atomic writes).

The segmenter settings of each map are chosen by :func:`tune_segmenter` on the tuning seed
(a small grid, targets-first objective :func:`tuning_objective`); the ``quick`` and ``tiny``
sizes (:class:`SegmentationConfig`) skip the search and use :data:`DEFAULT_SEGMENTERS` (the result of the same search, see its comment).
The Markdown states each target (:data:`TARGETS`) as an explicit PASS/FAIL line per map.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import adjusted_rand_score

from sa_gym._io import atomic_write as _atomic_write
from sa_gym._io import dumps_json, to_json
from sa_gym._io import save_figure
from sa_gym.assist.segmentation import DEFAULT_SEGMENTERS, make_segmenter, segment_demos, stream_demonstrations
from sa_gym.data.collect import EXCAVATOR_GROUND_TRUTH_KEYS, collect_excavator_demos
from sa_gym.evaluation.presets import StudyConfig
from sa_gym.features import (
    EXCAVATOR_FEATURE_MAPS,
    EXCAVATOR_INPUT_SCALE,
)

__all__ = [
    "DEFAULT_SEGMENTERS",
    "SegmentationConfig",
    "TARGETS",
    "TUNING_GRIDS",
    "change_point_f1",
    "format_markdown",
    "key_poses_found",
    "collect_expert_demos",
    "evaluate_segmentation",
    "make_segmenter",
    "reidentification_rate",
    "segment_demos",
    "segmentation_metrics",
    "target_checks",
    "target_lines",
    "tune_segmenter",
    "tuning_objective",
]

EXCAVATOR_ID = "sa_gym/ExcavatorTruckLoading-v0"
#: ground truth recorded with every demonstration (hidden from the learner)
GROUND_TRUTH_KEYS = EXCAVATOR_GROUND_TRUTH_KEYS
#: the builders live in the library (re-exported here, where they were first defined)
collect_expert_demos = collect_excavator_demos
_stream = stream_demonstrations

#: The search grids of :func:`tune_segmenter` (24 combinations for ``paper``, 16 for the others).
TUNING_GRIDS: dict[str, dict[str, Sequence[Any]]] = {
    "paper": {"length_scale": (1.0, 2.0, 4.0), "noise": (1e-3, 1e-2), "eta": (0.5, 2.0),
              "min_segment": (0, 5)},
    "levers": {"length_scale": (8.0, 16.0), "set_size": (10, 12), "eta": (1.0, 1.5), "min_segment": (5, 10)},
    "velocity": {"length_scale": (16.0, 32.0), "eta": (1.0, 1.5), "features.velocity_floor": (0.02, 0.05),
                 "min_segment": (5, 10)},
}

#: The segmentation targets (change-point F1, model-count stability, re-identification),
#: checked by :func:`target_checks`.
TARGETS: dict[str, float] = {"min_f1": 0.8, "n_models_tolerance": 1, "reidentification_rate": 0.9}


# ------------------------------------------------------------------------------------ metrics
def change_point_f1(predicted, true, tolerance: int = 10) -> dict[str, float]:
    """Change-point precision, recall and F1 with a tolerance, one-to-one matching.

    A predicted change point can match at most one true change point within ``tolerance``
    samples and vice versa; the matching maximises the number of matches (then minimises the
    total distance) by the Hungarian algorithm.
    """
    p = np.asarray(predicted, dtype=np.int64).reshape(-1)
    t = np.asarray(true, dtype=np.int64).reshape(-1)
    if isinstance(tolerance, bool) or int(tolerance) != tolerance or tolerance < 0:
        raise ValueError(f"tolerance={tolerance!r} must be a non-negative integer (samples)")
    tp = 0
    if p.size and t.size:
        dist = np.abs(p[:, None] - t[None, :]).astype(np.float64)
        big = 1e6
        cost = np.where(dist <= tolerance, dist, big)
        r, c = linear_sum_assignment(cost)
        tp = int(np.sum(cost[r, c] < big))
    precision = tp / p.size if p.size else (1.0 if not t.size else 0.0)
    recall = tp / t.size if t.size else 1.0
    f1 = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    return {"precision": float(precision), "recall": float(recall), "f1": float(f1), "tp": tp,
            "n_predicted": int(p.size), "n_true": int(t.size)}


def _runs(lab: np.ndarray) -> list[tuple[int, int, int]]:
    b = np.r_[0, np.flatnonzero(lab[1:] != lab[:-1]) + 1, lab.shape[0]]
    return [(int(lab[a]), int(a), int(e)) for a, e in zip(b[:-1], b[1:])]


def reidentification_rate(labels, phases) -> float:
    """Share of repeated phase occurrences assigned to the same cluster as the first one.

    An occurrence is a maximal run of one ground-truth phase; its cluster is the majority
    label over the run. For every phase, each occurrence after the first counts as
    re-identified when its cluster equals the first occurrence's. Returns ``nan`` when no
    phase repeats.
    """
    lab = np.asarray(labels, dtype=np.int64)
    ph = np.asarray(phases, dtype=np.int64)
    if lab.shape != ph.shape:
        raise ValueError(f"labels {lab.shape} and phases {ph.shape} must have the same shape")
    first: dict[int, int] = {}
    hits = total = 0
    for p, a, e in _runs(ph):
        c = int(np.bincount(lab[a:e] - lab.min()).argmax() + lab.min())
        if p in first:
            total += 1
            hits += int(c == first[p])
        else:
            first[p] = c
    return float(hits / total) if total else float("nan")


def segmentation_metrics(labels, phases, *, tolerance: int = 10, n_models: int | None = None) -> dict[str, Any]:
    """Change-point F1 (tolerance in samples), ARI, re-identification rate of one stream."""
    lab = np.asarray(labels, dtype=np.int64)
    ph = np.asarray(phases, dtype=np.int64)
    pred_cp = np.flatnonzero(lab[1:] != lab[:-1]) + 1
    true_cp = np.flatnonzero(ph[1:] != ph[:-1]) + 1
    out = change_point_f1(pred_cp, true_cp, tolerance)
    out["ari"] = float(adjusted_rand_score(ph, lab))
    out["reidentification_rate"] = reidentification_rate(lab, ph)
    out["n_models"] = int(len(np.unique(lab)) if n_models is None else n_models)
    return out


def _true_key_poses(dataset) -> np.ndarray:
    rows = {p: [] for p in range(6)}
    for ep in dataset:
        n = ep.n_steps
        ph = np.asarray(ep.ground_truth["phase_index"][:n])
        tp = np.asarray(ep.ground_truth["target_pose"][:n], dtype=np.float64)
        for p in range(6):
            if np.any(ph == p):
                rows[p].append(tp[ph == p])
    return np.array([np.concatenate(rows[p]).mean(axis=0) if rows[p] else np.full(4, np.nan) for p in range(6)])


def key_poses_found(end_poses, key_poses, *, scale=EXCAVATOR_INPUT_SCALE, radius: float = 0.5) -> dict[str, Any]:
    """For each true key pose, the scaled distance to the nearest cluster end pose; a key pose
    is found when that distance is at most ``radius`` (scale units: 5 cm / 0.25 rad)."""
    E = np.asarray(end_poses, dtype=np.float64) / np.asarray(scale)
    K = np.asarray(key_poses, dtype=np.float64) / np.asarray(scale)
    d = np.linalg.norm(K[:, None, :] - E[None, :, :], axis=-1).min(axis=1)
    return {"distance": d.tolist(), "found": int(np.sum(d <= radius)), "of": int(K.shape[0]),
            "mean_distance": float(np.mean(d))}


# ------------------------------------------------------------------------------------ tuning
def _evaluate_config(config, datasets: Mapping[str, Any], tolerance: int) -> dict[str, Any]:
    per = {}
    for variant, ds in datasets.items():
        seg, fs, lab = segment_demos(ds, config)
        per[variant] = segmentation_metrics(lab, fs.labels["phase"], tolerance=tolerance, n_models=seg.n_models_)
    return per


def _aggregate(per: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    n = [v["n_models"] for v in per.values()]
    reid = [v["reidentification_rate"] for v in per.values() if np.isfinite(v["reidentification_rate"])]
    med = float(np.median(n))
    return {
        "f1": float(np.mean([v["f1"] for v in per.values()])),
        "min_f1": float(np.min([v["f1"] for v in per.values()])),
        "ari": float(np.mean([v["ari"] for v in per.values()])),
        "reidentification_rate": float(np.mean(reid)) if reid else float("nan"),
        "n_models": n,
        "n_models_stable": bool(all(abs(x - med) <= TARGETS["n_models_tolerance"] for x in n)),
    }


def target_checks(agg: Mapping[str, Any]) -> dict[str, bool]:
    """The issue's three targets (:data:`TARGETS`) on :func:`_aggregate` metrics: the smallest
    per-variant change-point F1 >= 0.8, the number of models within +-1 of the median across the
    variants, and the mean re-identification rate >= 0.9."""
    reid = agg["reidentification_rate"]
    return {
        "f1_ge_0.8": bool(agg["min_f1"] >= TARGETS["min_f1"]),
        "n_models_stable_pm1": bool(agg["n_models_stable"]),
        "reidentification_ge_0.9": bool(np.isfinite(reid) and reid >= TARGETS["reidentification_rate"]),
    }


def tuning_objective(agg: Mapping[str, Any]) -> float:
    """Score of a setting on the tuning data, targets first (:func:`target_checks`):

    ``[F1 target] + F1 * ([stability target] + [re-identification target])
    + (F1 + ARI + F1 * re-identification rate) / 4``

    (``F1``, ``ARI`` and the rate are means over the variants; ``[.]`` is 1 when the target is
    met). The stability and re-identification targets are weighted by F1 because a segmenter
    that (almost) never changes model meets both trivially (one cluster: every repeated phase
    "re-identified", the same single model in every variant) while finding no change point.
    The last term (< 0.75) rewards margin among settings that meet the same targets."""
    reid = agg["reidentification_rate"] if np.isfinite(agg["reidentification_rate"]) else 0.0
    c = target_checks(agg)
    f1 = float(agg["f1"])
    return float(c["f1_ge_0.8"] + f1 * (c["n_models_stable_pm1"] + c["reidentification_ge_0.9"])
                 + (f1 + agg["ari"] + f1 * reid) / 4.0)


def with_settings(config: Mapping[str, Any], settings: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of a segmenter ``config`` with grid ``settings`` applied: a ``"features.<name>"``
    key sets a feature argument, any other key a VGPNBC one."""
    cfg = copy.deepcopy(dict(config))
    for k, v in settings.items():
        if k.startswith("features."):
            cfg["features"][k[len("features."):]] = v
        else:
            cfg["vgpnbc"][k] = v
    return cfg


def _segmenter_candidate(params: Mapping[str, Any], base: Mapping[str, Any], datasets: Mapping[str, Any],
                         tolerance: int) -> dict[str, Any]:
    """One candidate of :func:`tune_segmenter`: the aggregate metrics and the objective of
    ``base`` with the grid ``params``."""
    agg = _aggregate(_evaluate_config(with_settings(base, params), datasets, tolerance))
    return {**agg, "objective": tuning_objective(agg)}


def _sweep_backend() -> str:
    """``"ray"`` inside a Ray executor's block (:func:`sa_gym.executors.use_executor`), else ``"local"``."""
    from sa_gym.executors import current_executor

    ex = current_executor()
    return "ray" if ex is not None and ex.name == "ray" else "local"


def tune_segmenter(feature_map: str, datasets: Mapping[str, Any], *, grid: Mapping[str, Sequence[Any]] | None = None,
                   tolerance: int = 10, base: Mapping[str, Any] | None = None,
                   backend: str = "local") -> tuple[dict, list[dict]]:
    """Grid search of the VGP-NBC settings of one map on *tuning* demonstrations.

    Args:
        feature_map: ``"paper"`` or ``"levers"``.
        datasets: variant name -> tuning :class:`~sa_gym.data.DemoDataset`.
        grid: parameter -> values (default :data:`TUNING_GRIDS`); every combination is run.
            A ``"features.<name>"`` key sets a feature argument instead of a VGPNBC one.
        base: the starting config (default :data:`DEFAULT_SEGMENTERS`).
        backend: ``"local"`` (the combinations one after the other here) or ``"ray"`` (one
            Ray Tune experiment, a grid over the combinations, the demonstrations in the object
            store once: :func:`sa_gym.executors.tune_grid`); the same table either way.

    Returns:
        ``(best_config, table)``; ``table`` rows hold the parameters, the aggregate metrics and
        the :func:`tuning_objective`, best first.
    """
    if feature_map not in EXCAVATOR_FEATURE_MAPS:
        raise ValueError(f"feature_map={feature_map!r}; use one of {EXCAVATOR_FEATURE_MAPS}")
    grid = dict(TUNING_GRIDS[feature_map] if grid is None else grid)
    base = copy.deepcopy(dict(base or DEFAULT_SEGMENTERS[feature_map]))
    from sa_gym.executors import tune_grid

    names = sorted(grid)
    params = [dict(zip(names, values)) for values in itertools.product(*(grid[k] for k in names))]
    results = tune_grid(_segmenter_candidate, params, backend=backend, name=f"tune_segmenter_{feature_map}",
                        shared={"base": base, "datasets": dict(datasets), "tolerance": int(tolerance)})
    table = [{"params": p, **r, "config": with_settings(base, p)} for p, r in zip(params, results)]
    table.sort(key=lambda r: -r["objective"])
    return table[0]["config"], table


# ------------------------------------------------------------------------------------ protocol
@dataclass(frozen=True)
class SegmentationConfig(StudyConfig):
    """Sizes and settings of :func:`evaluate_segmentation` (sizes: ``SegmentationConfig.preset(size,
    **changes)``, :class:`~sa_gym.evaluation.presets.StudyConfig`).

    Attributes:
        n_episodes: evaluation demonstrations per variant.
        n_tuning_episodes: tuning demonstrations per variant (``None``: ``n_episodes``, so the
            tuning streams are as long as the evaluated ones; the number of models grows with
            the stream length).
        tune: run :func:`tune_segmenter` on the tuning seed; otherwise ``configs`` or
            :data:`DEFAULT_SEGMENTERS` are used.
        eval_seed, tuning_seed: disjoint master seeds of the two collections.
        tolerance: change-point tolerance in samples (10 = 1 s at 10 Hz).
        feature_maps, variants: subsets to run (``variants=None``: the three Fig. 7 variants).
        lever_noise: the expert's lever noise (std; 0 = the smooth scripted expert).
        configs: per-map segmenter configs overriding the defaults.
    """

    n_episodes: int = 6
    n_tuning_episodes: int | None = None
    tune: bool = True
    eval_seed: int = 1
    tuning_seed: int = 0
    tolerance: int = 10
    feature_maps: Sequence[str] = EXCAVATOR_FEATURE_MAPS
    variants: Sequence[str] | None = None
    lever_noise: float = 0.0
    configs: Mapping[str, Mapping[str, Any]] | None = None

    #: ``"full"``: 6 demonstrations per variant and the tuning search (~3 min on 2 cores);
    #: ``"quick"``: 2 per variant, no search; ``"tiny"``: 1 demonstration of one variant, the
    #: ``paper`` map (tests)
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "full": {},
        "quick": {"n_episodes": 2, "tune": False},
        "tiny": {"n_episodes": 1, "tune": False, "feature_maps": ("paper",), "variants": ("one_cycle_30s",)},
    }


def evaluate_segmentation(
    out_dir: str | os.PathLike | None = None,
    config: SegmentationConfig | str | None = None,
    *,
    figures: bool = True,
    progress: bool = False,
    **changes: Any,
) -> dict[str, Any]:
    """Run the segmentation protocol (module docstring); write JSON, Markdown and PNGs.

    Args:
        out_dir: where ``segmentation.json``, ``segmentation.md``, ``fig5_<map>.png`` and
            ``fig7_<map>.png`` go (``None``: nothing is written).
        config: the settings: a :class:`SegmentationConfig`, a size name (``"full"``,
            ``"quick"``, ``"tiny"``) or ``None`` (``"full"``).
        figures: write the PNG figures.
        progress: progress bars.
        **changes: settings of :class:`SegmentationConfig` changed from ``config``'s.

    Returns:
        The results dict (also ``segmentation.json``): ``settings``, and per map ``config``,
        ``variants`` (per-variant metrics), ``summary`` (means and the targets' checks) and
        ``key_poses``; ``throughput_samples_per_s`` per map.
    """
    from sa_gym.operators.excavator import FIG7_VARIANTS

    cfg_ = SegmentationConfig.coerce(config, **changes)
    eval_seed, tuning_seed, tolerance = cfg_.eval_seed, cfg_.tuning_seed, cfg_.tolerance
    feature_maps, lever_noise, configs = tuple(cfg_.feature_maps), cfg_.lever_noise, cfg_.configs
    if eval_seed == tuning_seed:
        raise ValueError(f"eval_seed and tuning_seed must differ (both {eval_seed}); never tune on the evaluation data")
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, np.integer)) or tolerance < 0:
        raise ValueError(f"tolerance={tolerance!r} must be a non-negative integer number of samples (10 = 1 s at 10 Hz)")
    for m in feature_maps:
        if m not in EXCAVATOR_FEATURE_MAPS:
            raise ValueError(f"feature map {m!r} is unknown; choose from {EXCAVATOR_FEATURE_MAPS}")
    variants = list(FIG7_VARIANTS if cfg_.variants is None else cfg_.variants)
    for name in ("n_episodes", "n_tuning_episodes"):
        v = getattr(cfg_, name)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
            raise ValueError(f"{name}={v!r} must be a positive integer")
    n_episodes = int(cfg_.n_episodes)
    n_tuning_episodes = int(cfg_.n_tuning_episodes or n_episodes)
    tune = bool(cfg_.tune)
    t_start = time.perf_counter()
    from sa_gym.executors import default_executor

    executor = default_executor()
    collections = [(v, n_episodes, int(eval_seed)) for v in variants]
    if tune:
        collections += [(v, n_tuning_episodes, int(tuning_seed)) for v in variants]
    demos = executor.map(_collect_unit, collections, shared={"lever_noise": float(lever_noise)},
                         progress=progress, desc="expert demonstrations")
    data = dict(zip(variants, demos[:len(variants)]))
    tuning = dict(zip(variants, demos[len(variants):])) if tune else None
    results: dict[str, Any] = {
        "settings": {"n_episodes": n_episodes, "eval_seed": int(eval_seed),
                     "tuning_seed": int(tuning_seed), "tuned": tune,
                     "n_tuning_episodes": n_tuning_episodes if tune else None, "tolerance": int(tolerance),
                     "lever_noise": float(lever_noise), "variants": variants,
                     "durations_s": {v: [float(ep.n_steps * 0.1) for ep in data[v]] for v in variants}},
        "maps": {},
    }
    chosen, tuning_tables = {}, {}
    for fmap in feature_maps:
        cfg = copy.deepcopy(dict((configs or {}).get(fmap, DEFAULT_SEGMENTERS[fmap])))
        tuning_tables[fmap] = None
        if tune:
            cfg, table = tune_segmenter(fmap, tuning, tolerance=tolerance, base=cfg, backend=_sweep_backend())
            tuning_tables[fmap] = [{k: r[k] for k in ("params", "f1", "ari", "reidentification_rate", "n_models",
                                                      "objective")} for r in table[:5]]
        chosen[fmap] = cfg
    units = [(fmap, v) for fmap in feature_maps for v in variants]
    done = dict(zip(units, executor.map(_variant_unit, units, shared={
        "data": data, "configs": chosen, "tolerance": int(tolerance)}, progress=progress,
        desc="segmentation (map x variant)")))
    runs: dict[str, dict[str, Any]] = {}
    for fmap in feature_maps:
        cfg, tuning_table = chosen[fmap], tuning_tables[fmap]
        per = {v: done[fmap, v]["metrics"] for v in variants}
        structures = {v: done[fmap, v]["structure"] for v in variants}
        runs[fmap] = {v: done[fmap, v] for v in variants}
        n_samples = sum(done[fmap, v]["n_samples"] for v in variants)
        seconds = sum(done[fmap, v]["seconds"] for v in variants)
        agg = _aggregate(per)
        summary = {
            **agg,
            "checks": target_checks(agg),
        }
        summary["all_checks"] = bool(all(summary["checks"].values()))
        results["maps"][fmap] = {
            "config": _jsonable_config(cfg),
            "variants": per,
            "summary": summary,
            "tuning_top5": tuning_table,
            "throughput_samples_per_s": float(n_samples / seconds) if seconds > 0 else float("nan"),
            "true_key_poses": {v: _true_key_poses(data[v]).tolist() for v in variants},
            "end_poses": {v: structures[v].end_poses_.tolist() for v in variants},
        }
    results["elapsed_s"] = float(time.perf_counter() - t_start)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if figures:
            results["figures"] = _figures(out, runs, data, variants)
        _atomic_write(out / "segmentation.json", dumps_json(results))
        _atomic_write(out / "segmentation.md", format_markdown(results))
    return results


def _collect_unit(unit: tuple[str, int, int], lever_noise: float):
    """One unit of :func:`evaluate_segmentation`: ``n`` expert demonstrations of a variant."""
    variant, n, seed = unit
    return collect_expert_demos(variant, n, seed, lever_noise=lever_noise, progress=False)


def _variant_unit(unit: tuple[str, str], data: Mapping[str, Any], configs: Mapping[str, Mapping[str, Any]],
                  tolerance: int) -> dict[str, Any]:
    """One unit of :func:`evaluate_segmentation`: a variant's demonstrations segmented with a
    map's settings; the metrics, the task structure, and what the figures show."""
    from sa_gym.assist.task_structure import TaskStructure

    fmap, v = unit
    t0 = time.perf_counter()
    seg, fs, lab = segment_demos(data[v], configs[fmap])
    seconds = time.perf_counter() - t0
    metrics = segmentation_metrics(lab, fs.labels["phase"], tolerance=tolerance, n_models=seg.n_models_)
    eps = [lab[fs.episode == e] for e in np.unique(fs.episode)]
    poses = [fs.pose[fs.episode == e] for e in np.unique(fs.episode)]
    st = TaskStructure.from_segmentation(eps, poses)
    kp = key_poses_found(st.end_poses_, _true_key_poses(data[v]))
    metrics["n_clusters_structure"] = st.n_clusters
    metrics["order"] = list(st.order_)
    metrics["key_poses_found"] = kp["found"]
    metrics["key_pose_distance"] = kp["mean_distance"]
    return {"metrics": metrics, "structure": st, "features": fs, "labels": lab, "n_models": int(seg.n_models_),
            "seconds": seconds, "n_samples": int(fs.X.shape[0])}


def _jsonable_config(cfg: Mapping[str, Any]) -> dict[str, Any]:
    return to_json(cfg)


def target_lines(fmap: str, summary: Mapping[str, Any]) -> list[str]:
    """One explicit ``PASS``/``FAIL`` Markdown line per issue target for one map's summary."""
    c = summary["checks"]
    n = summary["n_models"]
    med = float(np.median(n))

    def word(ok):
        return "PASS" if ok else "FAIL"

    return [
        f"- `{fmap}` change-point F1 >= {TARGETS['min_f1']} in every variant (min {summary['min_f1']:.2f}): "
        f"**{word(c['f1_ge_0.8'])}**",
        f"- `{fmap}` number of models stable (+-{TARGETS['n_models_tolerance']} of the median {med:g}) across "
        f"the variants ({n}): **{word(c['n_models_stable_pm1'])}**",
        f"- `{fmap}` repeated phases re-identified >= {TARGETS['reidentification_rate']:.0%} "
        f"(mean over the variants {summary['reidentification_rate']:.2f}): **{word(c['reidentification_ge_0.9'])}**",
    ]


def format_markdown(results: Mapping[str, Any]) -> str:
    """The Markdown report of :func:`evaluate_segmentation` results."""
    s = results["settings"]
    lines = [
        "# Online segmentation of expert truck-loading demonstrations (VGP-NBC)",
        "",
        f"{s['n_episodes']} expert demonstrations per Fig. 7 variant (master seed {s['eval_seed']}); "
        f"segmenter settings {'tuned on seed ' + str(s['tuning_seed']) if s['tuned'] else 'from DEFAULT_SEGMENTERS'}"
        f"; change-point tolerance {s['tolerance']} samples ({s['tolerance'] / 10:.1f} s); "
        f"expert lever noise {s['lever_noise']}.",
        "",
        "Targets: change-point F1 >= 0.8, number of models stable (+-1) across the variants, "
        "repeated phases re-identified >= 90 %.",
        "",
        "| map | variant | F1 | precision | recall | ARI | models | re-id rate | key poses found |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for fmap, r in results["maps"].items():
        for v, m in r["variants"].items():
            reid = m["reidentification_rate"]
            lines.append(f"| {fmap} | {v} | {m['f1']:.2f} | {m['precision']:.2f} | {m['recall']:.2f} | "
                         f"{m['ari']:.2f} | {m['n_models']} | {reid:.2f} | {m['key_poses_found']}/6 |")
    lines += ["", "| map | mean F1 | min F1 | mean ARI | models per variant | re-id rate | checks passed | "
              "throughput (samples/s) |", "|---|---|---|---|---|---|---|---|"]
    for fmap, r in results["maps"].items():
        sm = r["summary"]
        passed = ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in sm["checks"].items())
        lines.append(f"| {fmap} | {sm['f1']:.2f} | {sm['min_f1']:.2f} | {sm['ari']:.2f} | {sm['n_models']} | "
                     f"{sm['reidentification_rate']:.2f} | {passed} | {r['throughput_samples_per_s']:.0f} |")
    lines += ["", "## Targets (pass/fail per map)", ""]
    for fmap, r in results["maps"].items():
        sm = r["summary"]
        lines += target_lines(fmap, sm)
    lines += ["", "Feature maps: `paper` = input (h, r, theta, bucket angle) -> actuator positions (the paper's; "
              "a phase-independent kinematic function, so only input-space novelty can be detected); "
              "`levers` = the same input -> lever direction u/max(|u|, floor); `velocity` = the same input -> "
              "joint velocity direction v/max(|v|, floor) (v in units of the full-lever joint speeds).", ""]
    for fmap, r in results["maps"].items():
        lines.append(f"- `{fmap}` settings: `{json.dumps(r['config']['vgpnbc'])}`")
    if results.get("figures"):
        lines += [""] + [f"![{name}]({name})" for name in results["figures"]]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ figures
def _figures(out: Path, runs, data, variants) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sa_gym.envs.excavator.phases import PHASES

    names = []
    colors = plt.get_cmap("tab10")
    for fmap, per in runs.items():
        # Fig. 5: input and observation of the first demonstration of the first variant
        v0 = variants[0]
        fs, lab = per[v0]["features"], per[v0]["labels"]
        rows = fs.episode == 0
        t = np.arange(rows.sum())
        ep = data[v0][0]
        n = ep.n_steps
        obs_y = (ep.observations["actuator_pos"][:n] if fmap == "paper" else fs.Y[rows])
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True,
                                 gridspec_kw={"height_ratios": [0.5, 2, 2]})
        ph = fs.labels["phase"][rows]
        axes[0].imshow(ph[None, :], aspect="auto", cmap="tab10", vmin=0, vmax=9,
                       extent=(-0.5, len(t) - 0.5, 0, 1))
        axes[0].set_yticks([])
        axes[0].set_title(f"Fig. 5 ({fmap} map): ground-truth phases (hidden; colours: "
                          + ", ".join(f"{i}={p}" for i, p in enumerate(PHASES)) + ")", fontsize=8)
        for i, name in enumerate(("h", "r", "theta", "beta")):
            axes[1].plot(t, fs.pose[rows][:, i], label=name, color=colors(i))
        axes[1].set_ylabel("input (m, rad)")
        axes[1].legend(fontsize=7, ncol=4)
        labels_y = ("swing motor", "boom cyl.", "stick cyl.", "bucket cyl.") if fmap == "paper" else \
            ("swing", "boom", "stick", "bucket")
        for i in range(4):
            axes[2].plot(t, obs_y[:, i], label=labels_y[i], color=colors(i))
        axes[2].set_ylabel("observation")
        axes[2].legend(fontsize=7, ncol=4)
        cps = np.flatnonzero(lab[rows][1:] != lab[rows][:-1]) + 1
        for ax in axes[1:]:
            for c in cps:
                ax.axvline(c, color="k", ls=":", lw=1)
        axes[2].set_xlabel("time (tenths of a second)")
        fig.tight_layout()
        name = f"fig5_{fmap}.png"
        save_figure(fig, out / name, dpi=90)
        names.append(name)
        # Fig. 7: the three variants and the cluster end poses found
        fig, axes = plt.subplots(len(variants) + 1, 1, figsize=(9, 2.3 * (len(variants) + 1)))
        for ax, v in zip(axes, variants):
            fs, lab = per[v]["features"], per[v]["labels"]
            rows = fs.episode == 0
            t = np.arange(rows.sum())
            for i, nm in enumerate(("h", "r", "theta", "beta")):
                ax.plot(t, fs.pose[rows][:, i], color=colors(i), label=nm)
            for c in np.flatnonzero(lab[rows][1:] != lab[rows][:-1]) + 1:
                ax.axvline(c, color="k", ls=":", lw=1)
            ax.set_title(f"{v}: {per[v]['n_models']} models", fontsize=9)
        axes[0].legend(fontsize=7, ncol=4)
        ax = axes[-1]
        key = _true_key_poses(data[variants[0]])
        ax.scatter(key[:, 2], key[:, 0], marker="x", s=80, color="k", label="true key poses")
        for j, v in enumerate(variants):
            st = per[v]["structure"]
            ax.scatter(st.end_poses_[:, 2], st.end_poses_[:, 0], s=30, facecolors="none",
                       edgecolors=colors(j), label=f"end poses {v}")
        ax.set_xlabel("theta (rad)")
        ax.set_ylabel("h (m)")
        ax.legend(fontsize=7)
        ax.set_title("cluster end poses (circles) vs the task's key poses (x)", fontsize=9)
        fig.tight_layout()
        name = f"fig7_{fmap}.png"
        save_figure(fig, out / name, dpi=90)
        names.append(name)
    return names
