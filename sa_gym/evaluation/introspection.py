"""Knowing when it does not know: introspection scores on unknown task types, the Table 3
ablation, and the active-learning loop (Gao, Kohlhaas & Zöllner, ICINCO 2016, Sec. 4.4 and
its future work, "actively query for an update of the demonstration data").

Three studies, one function (:func:`run_introspection`, ``sa-gym evaluate introspection``):

**Scores** (:func:`pair_scores`, :func:`score_aurocs`). For each of the six Table 3 pairs of
the office task types DC/OI/WF/OB: a stratified ``holdout`` of each known task's trajectories
is held out (at least one), the rest of the pair's trajectories trains the recognisers exactly
as Table 3 does (DP-GMM clustering of the ground-truth-target features, the SOGP classifier
and the SVM baseline on the same cluster labels, the :class:`~sa_gym.evaluation.paper_tables.
EvalConfig` preset's settings); every way point of the two unknown task types and of the
held-out known trajectories is scored (ground-truth-target features, as Table 3) with
:data:`SCORES`:

* ``sogp_entropy`` -- the SOGP's normalised entropy, Table 3's measure
  (``p_c ~ Phi(mu_c / sqrt(sigma^2 + sigma_n^2))``);
* ``sogp_variance`` -- the SOGP's latent predictive variance of the winning cluster over its
  prior variance, the paper's sigma^2(mc) "to discover unmodelled data";
* ``sogp_probit_entropy`` -- the normalised entropy of ``p_c ~ Phi(mu_c / sqrt(1 + sigma^2))``
  (probit likelihood integrated over the latent posterior, Rasmussen & Williams 2006 eq. 3.80);
* ``sogp_margin`` -- ``1 - (p_(1) - p_(2))`` of the SOGP's probabilities;
* ``gmm_density`` -- minus the log density of the fitted DP-GMM mixture;
* ``svm_entropy`` -- the SVM baseline's normalised entropy.

(:meth:`~sa_gym.assist.TaskRecognizer.novelty_scores` computes them.) For each score the
AUROC of separating the unknown-task way points (positives) from the held-out known-task way
points (``sklearn.metrics.roc_auc_score``), per pair and averaged over the pairs, with a
seeded percentile bootstrap over TRAJECTORIES (way points of one trajectory are strongly
correlated; each replicate resamples the unknown and the known trajectories of every pair
with replacement and recomputes every AUROC and their mean).

**Ablation** (:func:`ablation`): the same protocol with one factor of the SOGP changed at a
time -- its noise sigma_n^2 fixed (0.1, 1.0) instead of evidence-optimised (which drives it to
its floor 1e-3), a smaller capacity, the evidence-optimised length scales times 1/3 and 3, and
(diagnostic only) the first ``skip_seconds`` of every trajectory dropped from training and
test (every task starts by aligning with and approaching its target). Measured: the SOGP's
mean entropy on the unknown task types against the SVM's (Table 3's comparison, pairs where
the SOGP's is higher) and the AUROCs of ``sogp_entropy`` and ``sogp_probit_entropy``. The
setting with the best mean ``sogp_entropy`` AUROC is CHOSEN on the tuning data (seed
``seed``) and every setting is REPORTED on the evaluation data (seed ``seed + 1``); the factor
whose change moves the evaluation AUROC most is named with the size of the change. The
published protocol (:func:`~sa_gym.evaluation.paper_tables.table3`) stays the headline table.

**Active-learning loop** (:func:`active_learning`). Per loop seed (``seed + 2`` on), expert
office demonstrations of every task type are collected (``train`` / ``tune`` / ``eval``
trajectories per task). For a known pair and a new task type: a recogniser is fitted on the
pair's training trajectories (``new_clusters="buffer"``), its novelty alarm is chosen on the
pair's tuning trajectories (:meth:`~sa_gym.assist.TaskRecognizer.fit_novelty`,
``false_alarm``, with the score chosen on the tuning data of the score study); a scripted
expert performs the new task (the ``eval`` trajectories) and the alarm is replayed on what the
recogniser chose at each way point: the new task is *flagged* when some trajectory has
``demo_steps`` consecutive novel way points (steps without command skipped, the
:class:`~sa_gym.wrappers.AssistanceWrapper` rule). When flagged, ``budget`` expert
demonstrations of the new task are requested (:func:`~sa_gym.data.collect.collect_demonstrations`,
seeds apart from the evaluation's), absorbed by ``partial_fit`` and, when points fit no cluster,
re-clustered (``refit``); to measure the learning apart from the detection they are
absorbed in every run (``acr_absorbed``). ACR (recognition over every candidate component, the chosen one
against the ground-truth target, Sec. 4.1) on the new task's and the known tasks' evaluation
trajectories before and after. Not flagged: nothing is requested and "after" equals "before".
After the absorption the novelty alarm is chosen again on the same known-task tuning
trajectories (the model it scores has changed: the classifier streamed the points, a
re-clustering made a new mixture). Assisted success (``assist_episodes``):
a scripted ``assist_operator`` drives the new task and the known ones under the
:class:`~sa_gym.wrappers.AssistanceWrapper` of the assistance evaluation (confidence
arbitration, laser safety) with the novelty hold (alpha = 0 while the alarm is on), with the
recogniser before and after the loop, and the new task once without assistance; the same
episode seeds in every condition.

Targets of the study (reported whichever way they fall): the best score's mean AUROC >= 0.8;
after the loop, the new task's ACR >= 0.7 and the known tasks' ACR down by <= 0.05.
"""

from __future__ import annotations

import copy
import itertools
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from sa_gym._io import atomic_write, dumps_json, save_figure, to_json
from sa_gym.evaluation.presets import StudyConfig, check_size

__all__ = [
    "IntrospectionConfig",
    "SCORES",
    "ablation",
    "active_learning",
    "auroc",
    "format_markdown",
    "pair_scores",
    "run_introspection",
    "score_aurocs",
]

OFFICE_TASKS = ("DC", "OI", "WF", "OB")
#: the introspection scores (module docstring): name -> (recogniser, novelty score)
SCORES: dict[str, tuple[str, str]] = {
    "sogp_entropy": ("sogp", "entropy"),
    "sogp_variance": ("sogp", "variance"),
    "sogp_probit_entropy": ("sogp", "probit_entropy"),
    "sogp_margin": ("sogp", "margin"),
    "gmm_density": ("sogp", "density"),
    "svm_entropy": ("svm", "entropy"),
}
_CONTROL_HZ = 10.0


_ABLATION_ALL = ("baseline", "noise_0.1", "noise_1.0", "capacity_small", "lengthscale_x0.33",
                 "lengthscale_x3", "skip_first")


@dataclass(frozen=True)
class IntrospectionConfig(StudyConfig):
    """Sizes and settings of :func:`run_introspection` (``IntrospectionConfig.preset("full"|
    "quick"|"tiny", **changes)``, :class:`~sa_gym.evaluation.presets.StudyConfig`).

    Attributes:
        eval_preset: the :class:`~sa_gym.evaluation.paper_tables.EvalConfig` preset of the
            models (clustering, SOGP, SVM settings, way-point stride).
        episodes_per_task: expert office trajectories per task type of the score study (per
            data set: tuning and evaluation).
        holdout: fraction of each known task's trajectories held out as known test data.
        n_bootstrap: trajectory-bootstrap replicates of the AUROC intervals.
        separate_tuning: tuning data (seed) apart from the evaluation data (seed + 1); False
            (tiny) scores one data set for both.
        ablation: the SOGP settings compared (module docstring), ``"baseline"`` first.
        skip_seconds: seconds dropped at the start of every trajectory by ``"skip_first"``.
        loop_combos: ordered (known pair -> new task) combinations of the loop (None: all 12).
        loop_seeds: loop seeds (``seed + 2`` on).
        loop_split: (train, tune, eval) expert trajectories per task type in each loop seed.
        budget: expert demonstrations of the new task requested when it is flagged.
        false_alarm: false-alarm rate of the novelty alarm on the tuning trajectories.
        demo_steps: consecutive novel way points that flag a trajectory.
        assist_episodes: assisted episodes per task and condition of every loop run (0: none).
        assist_operator: the operator profile of those episodes.
        max_episode_steps: episode limit of every collection (None: the registration's).
    """

    eval_preset: str = "full"
    episodes_per_task: int = 12
    holdout: float = 0.25
    n_bootstrap: int = 1000
    separate_tuning: bool = True
    ablation: tuple[str, ...] = _ABLATION_ALL
    skip_seconds: float = 3.0
    loop_combos: int | None = None
    loop_seeds: int = 5
    loop_split: tuple[int, int, int] = (6, 2, 4)
    budget: int = 3
    false_alarm: float = 0.05
    demo_steps: int = 20
    assist_episodes: int = 2
    assist_operator: str = "novice"
    max_episode_steps: int | None = None

    #: ``"full"``: 12 trajectories per task, every ablation setting, all 12 loop combinations
    #: over 5 seeds; ``"quick"`` (a few minutes, the size of ``sa-gym reproduce --quick``): 4
    #: per task, the noise ablation only, 3 combinations in 1 seed, 1 assisted episode per
    #: condition; ``"tiny"``: seconds, for tests (one data set, short episodes, one loop run)
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "full": {},
        "quick": {"eval_preset": "quick", "episodes_per_task": 4, "n_bootstrap": 200,
                  "ablation": ("baseline", "noise_1.0"), "loop_combos": 3, "loop_seeds": 1,
                  "loop_split": (3, 1, 2), "assist_episodes": 1},
        "tiny": {"eval_preset": "tiny", "episodes_per_task": 2, "n_bootstrap": 50, "separate_tuning": False,
                 "ablation": ("baseline", "noise_0.1"), "loop_combos": 1, "loop_seeds": 1,
                 "loop_split": (1, 1, 1), "budget": 1, "assist_episodes": 1, "max_episode_steps": 120},
    }

    def __post_init__(self):
        check_size(self.eval_preset, "eval_preset")
        if isinstance(self.assist_episodes, bool) or not isinstance(self.assist_episodes, (int, np.integer)) \
                or self.assist_episodes < 0:
            raise ValueError(f"assist_episodes={self.assist_episodes!r} must be an integer >= 0 (0: no assisted "
                             "episodes).")
        from sa_gym.operators import PROFILES

        if self.assist_operator not in PROFILES:
            raise ValueError(f"assist_operator={self.assist_operator!r} is unknown; choose from {sorted(PROFILES)}.")
        for name in ("episodes_per_task", "loop_seeds", "budget", "demo_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (2 if name == "episodes_per_task"
                                                                                  else 1):
                raise ValueError(f"{name}={v!r} must be an integer >= "
                                 f"{2 if name == 'episodes_per_task' else 1}.")
        if isinstance(self.n_bootstrap, bool) or not isinstance(self.n_bootstrap, (int, np.integer)) \
                or self.n_bootstrap < 0:
            raise ValueError(f"n_bootstrap={self.n_bootstrap!r} must be a non-negative integer.")
        for name in ("holdout", "false_alarm"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v < 1.0:
                raise ValueError(f"{name}={v!r} must be a fraction in (0, 1).")
        bad = [a for a in self.ablation if a not in _ABLATION_ALL]
        if bad or not self.ablation or self.ablation[0] != "baseline":
            raise ValueError(f"ablation={self.ablation!r} must start with 'baseline' and name settings of "
                             f"{_ABLATION_ALL}.")


# ---------------------------------------------------------------------------------------
# AUROC with a trajectory bootstrap
def auroc(unknown, known) -> float:
    """AUROC of a score separating ``unknown`` (positives) from ``known`` way points: the
    probability that an unknown way point scores higher than a known one (ties count 1/2)."""
    from sklearn.metrics import roc_auc_score

    u, k = np.asarray(unknown, float).ravel(), np.asarray(known, float).ravel()
    if u.size == 0 or k.size == 0:
        raise ValueError(f"auroc needs way points of both kinds, got {u.size} unknown and {k.size} "
                         "known; pass non-empty score arrays.")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(k))):
        raise ValueError("auroc: the scores contain NaN or inf.")
    return float(roc_auc_score(np.r_[np.ones(u.size), np.zeros(k.size)], np.r_[u, k]))


def score_aurocs(pairs: Mapping[str, Mapping[str, Any]], *, n_bootstrap: int = 1000, seed: int = 0,
                 level: float = 0.95) -> dict:
    """AUROC of every score per pair and averaged over the pairs, with percentile bootstrap
    intervals over trajectories (module docstring).

    Args:
        pairs: pair -> ``{"scores": {name: (n,) array}, "unknown": (n,) bool, "trajectory":
            (n,) ids}`` (what :func:`pair_scores` returns).
        n_bootstrap: bootstrap replicates (0: no intervals).
        seed: seeds the bootstrap.
        level: coverage of the intervals.

    Returns:
        ``{"pairs": {pair: {score: {"auroc", "ci"}}}, "mean": {score: {"auroc", "ci"}}}``.
    """
    if isinstance(n_bootstrap, bool) or not isinstance(n_bootstrap, (int, np.integer)) or n_bootstrap < 0:
        raise ValueError(f"n_bootstrap={n_bootstrap!r} must be a non-negative integer.")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level={level!r} must be in (0, 1), e.g. 0.95.")
    if not pairs:
        raise ValueError("pairs is empty; pass the scores of at least one pair (pair_scores()).")
    from scipy.stats import rankdata

    names = list(next(iter(pairs.values()))["scores"])
    rng = np.random.default_rng([int(seed), 18])
    point = {p: {s: auroc(d["scores"][s][d["unknown"]], d["scores"][s][~d["unknown"]]) for s in names}
             for p, d in pairs.items()}
    boot = {p: {s: np.empty(n_bootstrap) for s in names} for p in pairs}
    for p, d in pairs.items():
        traj, unk = np.asarray(d["trajectory"]), np.asarray(d["unknown"], bool)
        rows = {int(t): np.flatnonzero(traj == t) for t in np.unique(traj)}
        tu = np.array(sorted({int(t) for t in traj[unk]}))
        tk = np.array(sorted({int(t) for t in traj[~unk]}))
        if np.intersect1d(tu, tk).size:
            raise ValueError(f"pair {p!r}: a trajectory has both unknown and known way points; the "
                             "bootstrap resamples whole trajectories of one kind.")
        for b in range(n_bootstrap):
            iu = np.concatenate([rows[t] for t in rng.choice(tu, tu.size)])
            ik = np.concatenate([rows[t] for t in rng.choice(tk, tk.size)])
            idx, n1, n0 = np.r_[iu, ik], iu.size, ik.size
            for s in names:
                # the Mann-Whitney form of roc_auc_score (mid-ranks for ties), fast enough for
                # thousands of replicates: AUROC = (R_1 - n_1 (n_1 + 1) / 2) / (n_1 n_0)
                r = rankdata(np.asarray(d["scores"][s])[idx])
                boot[p][s][b] = (r[:n1].sum() - n1 * (n1 + 1) / 2.0) / (n1 * n0)
    a = (1.0 - level) / 2.0

    def ci(x):
        return None if x.size == 0 else [float(np.quantile(x, a)), float(np.quantile(x, 1.0 - a))]

    out = {"pairs": {p: {s: {"auroc": point[p][s], "ci": ci(boot[p][s])} for s in names} for p in pairs},
           "mean": {}}
    for s in names:
        m = np.mean([boot[p][s] for p in pairs], axis=0) if n_bootstrap else np.zeros(0)
        out["mean"][s] = {"auroc": float(np.mean([point[p][s] for p in pairs])), "ci": ci(m)}
    return out


# ---------------------------------------------------------------------------------------
# data and models
def _office_features(dataset, stride: int, skip_steps: int = 0):
    """Ground-truth-target features of the office episodes: X, task, trajectory, step."""
    from sa_gym.features import task_features

    eps = [ep for ep in dataset if ep.scenario == "office" and ep.task in OFFICE_TASKS]
    missing = sorted(set(OFFICE_TASKS) - {ep.task for ep in eps})
    if missing:
        raise ValueError(f"the dataset has no office episodes of task(s) {missing}; collect them with "
                         "sa_gym.data.collect.collect_demonstrations('office', ('DC', 'OI', 'WF', 'OB')).")
    from sa_gym.data import DemoDataset

    fs = task_features(DemoDataset(eps), "ground_truth")
    keep = (fs.step % int(stride) == 0) & (fs.step >= int(skip_steps))
    return fs.X[keep], np.asarray(fs.labels["task"])[keep], fs.episode[keep], fs.step[keep]


def _sogp_variant(cfg, name: str, base_rec=None) -> dict:
    """SOGPClassifier keyword arguments of an ablation setting (``base_rec``: the baseline's
    fitted SOGP recogniser, for the length-scale settings)."""
    kw = {k: v for k, v in dict(cfg.sogp).items() if k != "random_state"}
    if name in ("baseline", "skip_first"):
        return kw
    if name.startswith("noise_"):
        v = float(name.split("_")[1])
        return {**kw, "noise": v, "noise_bounds": (v * (1 - 1e-9), v * (1 + 1e-9))}
    if name == "capacity_small":
        cap = kw.get("capacity", 500)
        return {**kw, "capacity": max(int(cap) // 5, 20)}
    if name.startswith("lengthscale_x"):
        from sklearn.base import clone

        f = float(name[len("lengthscale_x"):])
        clf = base_rec.classifier_
        k = clone(clf.kernel_)
        k.set_params(k2__length_scale=np.asarray(k.k2.length_scale, float) * f)
        return {**kw, "kernel": k, "noise": float(clf.noise_), "optimize_hyperparameters": False}
    raise ValueError(f"ablation setting {name!r} is unknown; use one of {_ABLATION_ALL}.")


def _fit_recognizers(X, groups, cfg, seed: int, settings=("baseline",), progress=False) -> tuple:
    """Table 3's models: the DP-GMM clustering, the SOGP recogniser (per SOGP setting, all on
    the same clusters; the baseline holds the clusterer) and the SVM recogniser."""
    from sa_gym.assist import TaskRecognizer
    from sa_gym.learning import MotionClusterer, SOGPClassifier, SVMBaseline

    clu = MotionClusterer(**{"random_state": seed, "progress": progress, **dict(cfg.clusterer)})
    base = TaskRecognizer(clusterer=clu, classifier=SOGPClassifier(random_state=seed, **_sogp_variant(cfg, "baseline")),
                          score=cfg.score, random_state=seed).fit(X, groups=groups)
    labels = base.y_
    sogp = {}
    for name in settings:
        if name in ("baseline", "skip_first"):
            sogp[name] = base
            continue
        est = SOGPClassifier(random_state=seed, **_sogp_variant(cfg, name, base))
        rec = TaskRecognizer(classifier=est, score=cfg.score, random_state=seed).fit(X, cluster_labels=labels)
        rec.clusterer_ = base.clusterer_  # the same mixture: the density score needs it
        sogp[name] = rec
    svm = TaskRecognizer(classifier=SVMBaseline(random_state=seed, **dict(cfg.svm)), score=cfg.score,
                         random_state=seed).fit(X, cluster_labels=labels, groups=groups)
    return sogp, svm


def _held_out(task, traj, pair, holdout: float, seed: int) -> np.ndarray:
    """Trajectory ids held out of the known pair (stratified, at least one per task)."""
    from sa_gym.evaluation.paper_tables import split_trajectories

    ep_task = {int(e): str(task[np.flatnonzero(traj == e)[0]]) for e in np.unique(traj[np.isin(task, pair)])}
    return split_trajectories(ep_task, holdout, seed)


def pair_scores(dataset, *, seed: int = 0, config: Any = "quick", holdout: float = 0.25,
                skip_seconds: float = 0.0, settings: Sequence[str] = ("baseline",),
                progress: bool = False) -> dict:
    """Introspection scores of every test way point of the six Table 3 pairs (module
    docstring), for each SOGP ``settings`` entry (ablation names; ``"baseline"``: the preset).

    Args:
        dataset: demonstrations with office episodes of DC/OI/WF/OB (at least 2 per task).
        seed: seeds the held-out split and the models.
        config: an :class:`~sa_gym.evaluation.paper_tables.EvalConfig` or a preset name.
        holdout: fraction of each known task's trajectories held out as known test data.
        skip_seconds: drop the first seconds of every trajectory (the ``skip_first``
            diagnostic; 0: keep all).
        settings: SOGP settings to score (each on the same clustering).
        progress: a tqdm bar over the pairs.

    Returns:
        ``{setting: {pair: {"train_tasks", "test_tasks", "n_clusters", "unknown" (n,) bool,
        "trajectory" (n,), "task" (n,), "scores": {score: (n,)}}}}``, pairs keyed by the
        unknown (test) task types as Table 3's rows.
    """
    from sa_gym.evaluation.paper_tables import EvalConfig

    cfg = EvalConfig.preset(config) if isinstance(config, str) else config
    return _scores_of([_scores_job(dataset, cfg, seed, holdout, skip_seconds, settings)], progress)[0]


def _scores_job(dataset, cfg, seed: int, holdout: float, skip_seconds: float, settings: Sequence[str]) -> dict:
    """What :func:`_scores_of` needs of one :func:`pair_scores` call."""
    X, task, traj, _ = _office_features(dataset, cfg.step_stride, int(round(skip_seconds * _CONTROL_HZ)))
    return {"X": X, "task": task, "traj": traj, "cfg": cfg, "seed": int(seed), "holdout": holdout,
            "settings": tuple(settings)}


def _scores_of(jobs: Sequence[Mapping[str, Any]], progress: bool = False) -> list[dict]:
    """:func:`pair_scores` of several feature sets (``jobs``: their features and settings),
    every (job, training pair) one unit of the current executor."""
    from sa_gym.evaluation.paper_tables import _executor, _unit_resources

    pairs = list(itertools.combinations(OFFICE_TASKS, 2))
    units = [(j, p) for j in range(len(jobs)) for p in pairs]
    out = _executor().map(_pair_unit, units, shared={"jobs": list(jobs)}, resources=_unit_resources(jobs[0]["cfg"]),
                          progress=progress, desc="introspection (training pairs)")
    results: list[dict] = [{s: {} for s in job["settings"]} for job in jobs]
    for (j, train_pair), per_setting in zip(units, out):
        key = "+".join(t for t in OFFICE_TASKS if t not in train_pair)
        for s, entry in per_setting.items():
            results[j][s][key] = entry
    return results


def _pair_unit(unit: tuple[int, tuple[str, str]], jobs: Sequence[Mapping[str, Any]]) -> dict:
    """One unit of :func:`_scores_of`: the models of one training pair, their scores per setting."""
    j, train_pair = unit
    job = jobs[j]
    X, task, traj, cfg, seed, settings = (job[k] for k in ("X", "task", "traj", "cfg", "seed", "settings"))
    test_pair = tuple(t for t in OFFICE_TASKS if t not in train_pair)
    held = _held_out(task, traj, train_pair, job["holdout"], seed)
    tr = np.isin(task, train_pair) & ~np.isin(traj, held)
    te = np.isin(task, test_pair) | np.isin(traj, held)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="MotionClusterer. the best fit uses all")
        sogp, svm = _fit_recognizers(X[tr], traj[tr], cfg, seed, settings)
    out = {}
    for s in settings:
        rec = {"sogp": sogp[s], "svm": svm}
        scores = {name: rec[who].novelty_scores(X[te], score=kind) for name, (who, kind) in SCORES.items()}
        out[s] = {"train_tasks": list(train_pair), "test_tasks": list(test_pair),
                  "n_clusters": int(sogp[s].n_clusters_), "unknown": np.isin(task[te], test_pair),
                  "trajectory": traj[te], "task": task[te], "scores": scores}
    return out


def _table3_summary(pairs: Mapping[str, Any]) -> dict:
    """Table 3's comparison on the unknown way points: mean SOGP vs SVM entropy per pair."""
    rows = {}
    for p, d in pairs.items():
        u = d["unknown"]
        rows[p] = {"sogp_entropy_mean": float(d["scores"]["sogp_entropy"][u].mean()),
                   "sogp_entropy_std": float(d["scores"]["sogp_entropy"][u].std(ddof=1)) if u.sum() > 1 else None,
                   "svm_entropy_mean": float(d["scores"]["svm_entropy"][u].mean())}
    n = sum(r["sogp_entropy_mean"] > r["svm_entropy_mean"] for r in rows.values())
    return {"pairs": rows, "sogp_higher_pairs": int(n), "n_pairs": len(rows)}


# ---------------------------------------------------------------------------------------
# ablation
def ablation(tuning: Mapping[str, Any], evaluation: Mapping[str, Any], *, n_bootstrap: int = 200,
             seed: int = 0) -> dict:
    """Compare the SOGP settings (module docstring) from :func:`pair_scores` outputs of the
    tuning and the evaluation data: the setting is chosen on ``tuning`` (best mean
    ``sogp_entropy`` AUROC), every setting is reported on ``evaluation``."""
    def summarise(per_setting, boot):
        res = {}
        for s, pairs in per_setting.items():
            sub = {p: {**d, "scores": {k: d["scores"][k] for k in ("sogp_entropy", "sogp_probit_entropy",
                                                                   "sogp_variance")}}
                   for p, d in pairs.items()}
            a = score_aurocs(sub, n_bootstrap=boot, seed=seed)
            t3 = _table3_summary(pairs)
            res[s] = {"auroc_sogp_entropy": a["mean"]["sogp_entropy"],
                      "auroc_sogp_probit_entropy": a["mean"]["sogp_probit_entropy"],
                      "auroc_sogp_variance": a["mean"]["sogp_variance"],
                      "sogp_entropy_unknown_mean": float(np.mean([r["sogp_entropy_mean"]
                                                                  for r in t3["pairs"].values()])),
                      "sogp_entropy_known_mean": float(np.mean([d["scores"]["sogp_entropy"][~d["unknown"]].mean()
                                                                for d in pairs.values()])),
                      "svm_entropy_unknown_mean": float(np.mean([r["svm_entropy_mean"]
                                                                 for r in t3["pairs"].values()])),
                      "sogp_higher_pairs": t3["sogp_higher_pairs"], "n_pairs": t3["n_pairs"]}
        return res

    tune = summarise(tuning, 0)
    ev = summarise(evaluation, n_bootstrap)
    chosen = max(tune, key=lambda s: tune[s]["auroc_sogp_entropy"]["auroc"])
    base = ev["baseline"]["auroc_sogp_entropy"]["auroc"]
    effects = {s: {"delta_auroc_sogp_entropy": r["auroc_sogp_entropy"]["auroc"] - base,
                   "delta_sogp_entropy_unknown": r["sogp_entropy_unknown_mean"]
                   - ev["baseline"]["sogp_entropy_unknown_mean"],
                   "delta_sogp_higher_pairs": r["sogp_higher_pairs"] - ev["baseline"]["sogp_higher_pairs"]}
               for s, r in ev.items() if s != "baseline"}
    mover = max(effects, key=lambda s: abs(effects[s]["delta_auroc_sogp_entropy"])) if effects else None
    t3_mover = max(effects, key=lambda s: abs(effects[s]["delta_sogp_entropy_unknown"])) if effects else None
    return {"tuning": tune, "evaluation": ev, "chosen_on_tuning": chosen, "effects": effects,
            "largest_effect": mover, "largest_effect_on_table3": t3_mover}


# ---------------------------------------------------------------------------------------
# the active-learning loop
_ASSIST_KEYS = ("success_unassisted", "success_before", "success_after", "known_success_before",
                "known_success_after")


def _streak_flag(novel: np.ndarray, u: np.ndarray, demo_steps: int, min_command: float) -> bool:
    """The AssistanceWrapper rule: ``demo_steps`` consecutive novel steps; steps with
    ``max|u| < min_command`` neither extend nor break a streak."""
    streak = 0
    for n, active in zip(novel, np.max(np.abs(u), axis=1) >= min_command):
        if not active:
            continue
        streak = streak + 1 if n else 0
        if streak >= demo_steps:
            return True
    return False


def _acr(rec, feats, rows) -> float:
    from sa_gym.learning.metrics import average_correspondence_rate

    b = rec.recognize_features(feats.X[rows])
    return float(average_correspondence_rate(b.component_index, feats.labels["target_index"][rows],
                                             feats.episode[rows]))


def _loop_combos(n: int | None) -> list[tuple[tuple[str, str], str]]:
    """The ordered (known pair -> new task) combinations: all 12 (every task type new three
    times), or the first ``n``: the six known pairs in turn, each with one of its two new
    tasks (the other follows from ``n`` = 7 on). ``n`` = 6 makes every task type new at least
    once; ``n`` = 3 (the quick size) keeps DC known in all three."""
    combos = []
    for i, pair in enumerate(itertools.combinations(OFFICE_TASKS, 2)):
        rest = [t for t in OFFICE_TASKS if t not in pair]
        combos.append((pair, rest[i % 2]))
    for i, pair in enumerate(itertools.combinations(OFFICE_TASKS, 2)):
        rest = [t for t in OFFICE_TASKS if t not in pair]
        combos.append((pair, rest[(i + 1) % 2]))
    return combos if n is None else combos[: int(n)]


#: seed base of the assisted episodes of the loop (apart from every collection's seeds)
_ASSIST_SEED_BASE = 2_000_003


def _assisted_success(rec, tasks: Sequence[str], episodes: int, seed: int, operator: str,
                      assisted: bool = True, max_episode_steps: int | None = None) -> float:
    """Success rate of :func:`_assisted_episodes`."""
    return float(np.mean([e["success"] for e in _assisted_episodes(rec, tasks, episodes, seed, operator, assisted,
                                                                   max_episode_steps)]))


def _assisted_episodes(rec, tasks: Sequence[str], episodes: int, seed: int, operator: str,
                       assisted: bool = True, max_episode_steps: int | None = None) -> list[dict]:
    """``operator`` on ``episodes`` office episodes of each of ``tasks`` with the assistance of
    ``rec`` (confidence arbitration, laser safety, novelty hold: the
    :class:`~sa_gym.wrappers.AssistanceWrapper` of the assistance evaluation) or, with
    ``assisted=False``, without any. Episode ``i`` of a task uses the env and operator seeds
    :func:`~sa_gym.data.collect.episode_seeds` ``(2_000_003 + seed, task, i)`` in every
    condition (paired). Returns per episode its ``success`` (0/1) and mean ``alpha``."""
    import gymnasium as gym

    import sa_gym  # noqa: F401
    from sa_gym.data.collect import episode_seeds
    from sa_gym.operators import make_operator
    from sa_gym.operators.base import play_episode
    from sa_gym.wrappers import AssistanceWrapper

    kw = {} if max_episode_steps is None else {"max_episode_steps": int(max_episode_steps)}
    env = gym.make("sa_gym/IndoorTeleop-v0", scenario="office", **kw)
    if assisted:
        env = AssistanceWrapper(env, rec, "confidence", safety=True, novelty=True)
    op = make_operator(env, profile=operator, seed=_ASSIST_SEED_BASE + int(seed))
    out = []
    try:
        for task in tasks:
            for i in range(int(episodes)):
                env_seed, op_seed = episode_seeds(_ASSIST_SEED_BASE + int(seed), task, i)
                obs, info = env.reset(seed=env_seed, options={"task": task})
                op.reset(op_seed)
                won, alphas = False, []

                def on_step(action, obs, reward, terminated, truncated, info):
                    nonlocal won
                    won = won or bool(info.get("success", False))
                    alphas.append(float(info.get("alpha", 0.0)))

                play_episode(env, op, obs, info, on_step=on_step)
                out.append({"success": float(won), "alpha": float(np.mean(alphas)) if alphas else 0.0})
    finally:
        env.close()
    return out


def _loop_prep_unit(unit: tuple[str, int, Any], settings: Mapping[str, Any]):
    """A first unit of :func:`active_learning`: ``("data", seed, tasks)`` the seed's expert
    demonstrations and their features, split by role; ``("request", seed, new)`` the features of
    the ``budget`` demonstrations the loop requests of the new task; ``("unassisted", seed,
    new)`` the new task's success without assistance."""
    from sa_gym.data import DemoDataset
    from sa_gym.data.collect import collect_demonstrations
    from sa_gym.features import task_features

    kind, s, what = unit
    steps = settings["max_episode_steps"]
    if kind == "request":  # the scripted expert's demonstrations of the new task
        demos = collect_demonstrations("office", (what,), settings["budget"], "expert", 1_000_003 + s,
                                       progress=False, max_episode_steps=steps)
        return task_features(demos, "ground_truth").X
    if kind == "unassisted":
        return _assisted_success(None, (what,), settings["assist_episodes"], s, settings["assist_operator"], False,
                                 steps)
    n_train, n_tune, n_eval = settings["split"]
    ds = collect_demonstrations("office", what, n_train + n_tune + n_eval, "expert", s, progress=False,
                                max_episode_steps=steps)
    part = {}
    for ep in ds:
        k = sum(1 for e in part if e[0] == ep.task)
        part[(ep.task, k)] = ep
    roles = {(t, k): ("train" if k < n_train else "tune" if k < n_train + n_tune else "eval") for (t, k) in part}
    keys = sorted(part, key=lambda tk: (OFFICE_TASKS.index(tk[0]), tk[1]))
    data = DemoDataset([part[k] for k in keys])
    gt = task_features(data, "ground_truth")
    return {"gt": gt, "cand": task_features(data, "candidates"),
            "ep_task": np.array([keys[e][0] for e in gt.episode]),
            "ep_role": np.array([roles[keys[e]] for e in gt.episode])}


def _loop_unit(unit: tuple[int, tuple[str, str], tuple[str, ...]], prep: Mapping[tuple, Any],
               settings: Mapping[str, Any]) -> list[dict]:
    """A second unit of :func:`active_learning`: seed ``s``'s recogniser of the known ``pair``,
    then the loop for each of its ``news`` (the module docstring); one record per new task."""
    from sa_gym.assist import TaskRecognizer
    from sa_gym.learning import MotionClusterer, SOGPClassifier

    s, pair, news = unit
    d = prep["data", s, None]
    gt, cand, ep_task, ep_role = d["gt"], d["cand"], d["ep_task"], d["ep_role"]
    cfg, score, false_alarm = settings["cfg"], settings["score"], settings["false_alarm"]
    demo_steps, min_command = settings["demo_steps"], settings["min_command"]
    assist_episodes, steps = settings["assist_episodes"], settings["max_episode_steps"]
    known = np.isin(ep_task, pair)
    tr = known & (ep_role == "train")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="MotionClusterer. the best fit uses all")
        base = TaskRecognizer(
            clusterer=MotionClusterer(**{"random_state": s, **dict(cfg.clusterer)}),
            classifier=SOGPClassifier(**{"random_state": s, **dict(cfg.sogp)}),
            score=cfg.score, new_clusters="buffer", random_state=s).fit(gt.X[tr], groups=gt.episode[tr])
    base.fit_novelty(gt.X[known & (ep_role == "tune")], false_alarm=false_alarm, score=score)

    def success(model, tasks):
        return _assisted_success(model, tasks, assist_episodes, s, settings["assist_operator"], True, steps)

    known_before = None  # of the base model: the same for every new task, measured at the first one's end
    rows = []
    for new in news:
        rec = copy.deepcopy(base)
        new_eval = (ep_task == new) & (ep_role == "eval")
        known_eval = known & (ep_role == "eval")
        before = {"new": _acr(rec, cand, new_eval), "known": _acr(rec, cand, known_eval)}

        def flags(rows_):
            b = rec.recognize_features(cand.X[rows_])
            nov = rec.is_novel(b.chosen_features)
            return [_streak_flag(nov[gt.episode[rows_] == e], cand.X[rows_][gt.episode[rows_] == e, 0, 3:6],
                                 demo_steps, min_command) for e in np.unique(gt.episode[rows_])]

        new_flags, known_flags = flags(new_eval), flags(known_eval)
        flagged = any(new_flags)
        # the demonstrations are absorbed in every run so that learning is measured apart
        # from detection ("absorbed"); the closed loop's "after" uses them only when flagged
        refit = False
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="MotionClusterer. the best fit uses all")
            rec.partial_fit(prep["request", s, new])
            if len(rec.pending_features_):
                rec.refit()
                refit = True
        # a changed model (the classifier streamed the points, or a new mixture): the alarm is
        # chosen again on the same known-task tuning data
        rec.fit_novelty(gt.X[known & (ep_role == "tune")], false_alarm=false_alarm, score=score)
        absorbed = {"new": _acr(rec, cand, new_eval), "known": _acr(rec, cand, known_eval)}
        after = absorbed if flagged else dict(before)
        assist = {}
        if assist_episodes:
            if known_before is None:
                known_before = success(base, pair)
            assist = {"success_unassisted": prep["unassisted", s, new], "success_before": success(base, (new,)),
                      "known_success_before": known_before}
            model = rec if flagged else base
            assist["success_after"] = success(model, (new,)) if flagged else assist["success_before"]
            assist["known_success_after"] = success(model, pair) if flagged else assist["known_success_before"]
        rows.append({"seed": s, "known": list(pair), "new": new, "flagged": bool(flagged),
                     "new_trajectories_flagged": int(sum(new_flags)), "new_trajectories": len(new_flags),
                     "known_trajectories_flagged": int(sum(known_flags)),
                     "known_trajectories": len(known_flags), "refit": refit,
                     "n_clusters_before": int(base.n_clusters_), "n_clusters_after": int(rec.n_clusters_),
                     "acr_before": before["new"], "acr_after": after["new"],
                     "known_acr_before": before["known"], "known_acr_after": after["known"],
                     "acr_absorbed": absorbed["new"], "known_acr_absorbed": absorbed["known"], **assist})
    return rows


def active_learning(*, seeds: Sequence[int], config: Any = "quick", split=(3, 1, 2), budget: int = 3,
                    combos: int | None = None, score: str = "density", false_alarm: float = 0.05,
                    demo_steps: int = 20, min_command: float = 0.05, max_episode_steps: int | None = None,
                    assist_episodes: int = 2, assist_operator: str = "novice",
                    progress: bool = False) -> dict:
    """The loop of the module docstring over ``seeds`` and the ordered (known pair -> new
    task) ``combos`` (None: all 12). Returns per unit and mean ACRs before/after, flags and
    the false flags on known-task trajectories; with ``assist_episodes > 0`` also the
    assisted success (:func:`_assisted_success`, ``assist_operator``) on the new task without
    assistance, before and after, and on the known tasks before and after."""
    from sa_gym.evaluation.paper_tables import EvalConfig, _executor, _unit_resources

    cfg = EvalConfig.preset(config) if isinstance(config, str) else config
    n_train, n_tune, n_eval = (int(v) for v in split)
    if min(n_train, n_tune, n_eval) < 1:
        raise ValueError(f"split={tuple(split)!r} must be three positive trajectory counts (train, tune, eval).")
    if isinstance(budget, bool) or int(budget) != budget or budget < 1:
        raise ValueError(f"budget={budget!r} must be a positive number of demonstrations.")
    if isinstance(assist_episodes, bool) or int(assist_episodes) != assist_episodes or assist_episodes < 0:
        raise ValueError(f"assist_episodes={assist_episodes!r} must be a number of episodes >= 0 (0: no "
                         "assisted episodes).")
    todo = _loop_combos(combos)
    executor = _executor()
    settings = {"split": (n_train, n_tune, n_eval), "budget": int(budget), "score": score,
                "false_alarm": float(false_alarm), "demo_steps": int(demo_steps), "min_command": float(min_command),
                "max_episode_steps": max_episode_steps, "assist_episodes": int(assist_episodes),
                "assist_operator": assist_operator, "cfg": cfg}
    # units 1: per seed its demonstrations, per (seed, new task) the expert's requested
    # demonstrations and the unassisted episodes (every unit of the seed uses the same)
    tasks = tuple(sorted({t for pair, new in todo for t in (*pair, new)}, key=OFFICE_TASKS.index))
    news = list(dict.fromkeys(new for _, new in todo))
    prep_units = ([("data", int(s), tasks) for s in seeds]
                  + [("request", int(s), new) for s in seeds for new in news]
                  + ([("unassisted", int(s), new) for s in seeds for new in news] if assist_episodes else []))
    prep = dict(zip(((kind, s, x if kind != "data" else None) for kind, s, x in prep_units),
                    executor.map(_loop_prep_unit, prep_units, shared={"settings": settings}, progress=progress,
                                 desc="active learning (data)")))
    # units 2: per (seed, known pair) its base model and every new task of the pair in turn
    pairs = list(dict.fromkeys(pair for pair, _ in todo))
    loop_units = [(int(s), pair, tuple(new for q, new in todo if q == pair)) for s in seeds for pair in pairs]
    done = executor.map(_loop_unit, loop_units, shared={"prep": prep, "settings": settings}, progress=progress,
                        resources=_unit_resources(cfg), desc="active learning (seed x known pair)")
    by_combo = {(s, pair, u["new"]): u for (s, pair, _), rows in zip(loop_units, done) for u in rows}
    units = [by_combo[int(s), pair, new] for s in seeds for pair, new in todo]
    keys = ("acr_before", "acr_after", "known_acr_before", "known_acr_after", "acr_absorbed", "known_acr_absorbed",
            *(_ASSIST_KEYS if assist_episodes else ()))
    mean = {k: float(np.mean([u[k] for u in units])) for k in keys}
    # the units of one seed share its data (and some assisted episodes): the s.e.m. is over the
    # seeds' means, the independent replicates
    per_seed = {k: [np.mean([u[k] for u in units if u["seed"] == int(s)]) for s in seeds] for k in keys}
    sem = {k: float(np.std(v, ddof=1) / np.sqrt(len(v))) if len(v) > 1 else None for k, v in per_seed.items()}
    return {**mean, "sem": sem, "flag_rate": float(np.mean([u["flagged"] for u in units])),
            "known_false_flag_rate": float(sum(u["known_trajectories_flagged"] for u in units)
                                           / max(sum(u["known_trajectories"] for u in units), 1)),
            "known_acr_drop": mean["known_acr_before"] - mean["known_acr_after"],
            "settings": {"seeds": [int(s) for s in seeds], "split": [n_train, n_tune, n_eval],
                         "budget": int(budget), "score": score, "false_alarm": float(false_alarm),
                         "demo_steps": int(demo_steps), "min_command": float(min_command),
                         "assist_episodes": int(assist_episodes), "assist_operator": assist_operator,
                         "combinations": [f"{'+'.join(p)}->{n}" for p, n in todo]},
            "units": units}


# ---------------------------------------------------------------------------------------
# the whole study
def _collect_unit(seed: int, episodes: int, max_episode_steps: int | None):
    """One unit of :func:`run_introspection`: expert office demonstrations of every task type."""
    from sa_gym.data.collect import collect_demonstrations

    return collect_demonstrations("office", OFFICE_TASKS, episodes, "expert", int(seed), progress=False,
                                  max_episode_steps=max_episode_steps)


def run_introspection(out_dir: str | os.PathLike | None, config: IntrospectionConfig | str | None = None, *,
                      size: str = "full", seed: int = 0, progress: bool = True) -> dict:
    """The three studies of the module docstring with the settings of ``size``
    (:class:`IntrospectionConfig` presets: ``"full"`` 12 trajectories per task and all 12 loop
    combinations; ``"quick"`` 4 per task, 3 combinations in 1 seed; ``"tiny"`` seconds, for tests: the
    tuning data is the evaluation data), or of ``config`` when given (an
    :class:`IntrospectionConfig` or a size name; it overrides ``size``). Tuning data: seed
    ``seed``; evaluation: ``seed + 1``; loop seeds ``seed + 2`` on. With ``out_dir`` writes
    ``introspection.json``, ``introspection.md``, ``introspection_roc.png`` and
    ``introspection_acr.png`` atomically. Returns the JSON's content.

    The independent parts are units of the current executor (:func:`sa_gym.executors.use_executor`;
    else one after the other here): the two collections of demonstrations, the models of every
    training pair of every feature set (:func:`pair_scores`), and the loop's data and its seed x
    known pair (:func:`active_learning`); the results do not depend on where they run."""
    from tqdm.auto import tqdm

    from sa_gym.evaluation.paper_tables import EvalConfig, _executor

    sz = IntrospectionConfig.coerce(check_size(size) if config is None else config)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative integer.")
    seed = int(seed)
    if out_dir is not None:
        from sa_gym._io import check_writable

        check_writable(Path(out_dir) / "introspection.json")
    t0 = time.perf_counter()
    stages = tqdm(total=4, disable=not progress, desc="introspection")

    settings = sz.ablation
    skip = float(sz.skip_seconds)
    cfg = EvalConfig.preset(sz.eval_preset) if isinstance(sz.eval_preset, str) else sz.eval_preset
    data_seeds = [seed, seed + 1] if sz.separate_tuning else [seed]  # tuning, evaluation
    datasets = _executor().map(_collect_unit, data_seeds, shared={
        "episodes": sz.episodes_per_task, "max_episode_steps": sz.max_episode_steps},
        progress=progress, desc="introspection (demonstrations)")
    stages.update(1)
    plain = [s for s in settings if s != "skip_first"]
    jobs, owner = [], []  # every feature set of both data sets: one map over their training pairs
    for ds, s in zip(datasets, data_seeds):
        jobs.append(_scores_job(ds, cfg, s, sz.holdout, 0.0, plain))
        owner.append(s)
        if "skip_first" in settings:
            jobs.append(_scores_job(ds, cfg, s, sz.holdout, skip, ["skip_first"]))
            owner.append(s)
    scored = _scores_of(jobs, progress)
    by_seed: dict[int, dict] = {s: {} for s in data_seeds}
    for s, res in zip(owner, scored):
        by_seed[s].update(res)
    tune, ev = by_seed[seed], by_seed[data_seeds[-1]]
    stages.update(1)
    aur = score_aurocs(ev["baseline"], n_bootstrap=sz.n_bootstrap, seed=seed)
    aur_tune = score_aurocs(tune["baseline"], n_bootstrap=0, seed=seed)
    lib_scores = {name: kind for name, (who, kind) in SCORES.items() if who == "sogp"}
    chosen_score = max(lib_scores, key=lambda n: aur_tune["mean"][n]["auroc"])
    abl = ablation(tune, ev, n_bootstrap=min(sz.n_bootstrap, 200), seed=seed)
    stages.update(1)
    loop = active_learning(seeds=[seed + 2 + i for i in range(sz.loop_seeds)], config=sz.eval_preset,
                           split=sz.loop_split, budget=sz.budget, combos=sz.loop_combos,
                           score=lib_scores[chosen_score], false_alarm=sz.false_alarm, demo_steps=sz.demo_steps,
                           max_episode_steps=sz.max_episode_steps, assist_episodes=sz.assist_episodes,
                           assist_operator=sz.assist_operator, progress=progress)
    stages.update(1)
    stages.close()
    best = max(aur["mean"], key=lambda n: aur["mean"][n]["auroc"])
    result = {
        "pairs": aur["pairs"],
        "mean": aur["mean"],
        "best_score": best,
        "table3_unknown": _table3_summary(ev["baseline"]),
        "novelty_score": {"chosen_on_tuning": chosen_score, "library_score": lib_scores[chosen_score],
                          "tuning_mean_auroc": {n: aur_tune["mean"][n]["auroc"] for n in SCORES}},
        "ablation": abl,
        "active_learning": loop,
        "targets": {
            "best_mean_auroc": {"target": 0.8, "value": aur["mean"][best]["auroc"],
                                "met": aur["mean"][best]["auroc"] >= 0.8},
            "new_task_acr_after": {"target": 0.7, "value": loop["acr_after"], "met": loop["acr_after"] >= 0.7},
            "known_acr_drop": {"target": 0.05, "value": loop["known_acr_drop"],
                               "met": loop["known_acr_drop"] <= 0.05},
        },
        "meta": {"size": size if config is None else (config if isinstance(config, str) else None),
                 "config": sz.to_dict(), "seed": seed, "tuning_seed": seed,
                 "evaluation_seed": seed + 1 if sz.separate_tuning else seed,
                 "tuning_is_evaluation": not sz.separate_tuning, "episodes_per_task": sz.episodes_per_task,
                 "eval_preset": sz.eval_preset, "holdout": sz.holdout, "skip_seconds": skip,
                 "n_bootstrap": sz.n_bootstrap, "seconds": None},
        "files": [],
    }
    result["meta"]["seconds"] = time.perf_counter() - t0
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _plot_roc(out / "introspection_roc.png", ev["baseline"], aur)
        _plot_acr(out / "introspection_acr.png", loop)
        result["files"] = ["introspection.json", "introspection.md", "introspection_roc.png",
                           "introspection_acr.png"]
        atomic_write(out / "introspection.md", format_markdown(result) + "\n")
        atomic_write(out / "introspection.json", dumps_json(to_json(result), indent=2))
    return result


# ---------------------------------------------------------------------------------------
# report
def _ci(e) -> str:
    return f"{e['auroc']:.3f}" + (f" [{e['ci'][0]:.3f}, {e['ci'][1]:.3f}]" if e.get("ci") else "")


def format_markdown(result: Mapping[str, Any]) -> str:
    """The Markdown section of :func:`run_introspection`'s result."""
    from sa_gym._io import format_table

    names = list(result["mean"])
    rows = [[p, *(_ci(result["pairs"][p][n]) for n in names)] for p in result["pairs"]]
    rows.append(["**mean**", *(_ci(result["mean"][n]) for n in names)])
    m = result["meta"]
    t3 = result["table3_unknown"]
    lines = [
        "## Introspection: flagging unknown task types (Gao et al. 2016, Sec. 4.4)", "",
        f"AUROC of each score separating the way points of the two unknown task types from held-out "
        f"way points of the two known ones (rows: the unknown task types, as Table 3), "
        f"{int(100 * (1 - 0.05))}% trajectory-bootstrap intervals ({m['n_bootstrap']} replicates); size "
        f"{m['size']}, evaluation seed {m['evaluation_seed']}"
        + (" (tiny: the tuning data is the evaluation data)" if m["tuning_is_evaluation"] else "") + ".", "",
        format_table(["unknown task types", *names], rows), "",
        f"Best score: **{result['best_score']}** (mean AUROC {result['mean'][result['best_score']]['auroc']:.3f}; "
        f"target >= 0.8: {'met' if result['targets']['best_mean_auroc']['met'] else 'missed'}). "
        f"Table 3's comparison on these models (trained without the held-out trajectories): the SOGP's mean "
        f"entropy on the unknown task types is above the SVM's in {t3['sogp_higher_pairs']} of "
        f"{t3['n_pairs']} pairs.", "",
        "![ROC curves](introspection_roc.png)", "",
    ]
    abl = result["ablation"]
    arows = [[s, _ci(r["auroc_sogp_entropy"]), _ci(r["auroc_sogp_probit_entropy"]),
              f"{r['sogp_entropy_unknown_mean']:.3f}", f"{r['sogp_entropy_known_mean']:.3f}",
              f"{r['svm_entropy_unknown_mean']:.3f}",
              f"{r['sogp_higher_pairs']}/{r['n_pairs']}"] for s, r in abl["evaluation"].items()]
    lines += ["### Ablation of the SOGP (Table 3 explained)", "",
              "One factor changed at a time; chosen on the tuning data, reported on the evaluation data."
              + (f" `skip_first` drops the first {m['skip_seconds']:g} s of every trajectory (a diagnostic, not a "
                 "protocol)." if "skip_first" in abl["evaluation"] else ""), "",
              format_table(["setting", "AUROC sogp_entropy", "AUROC sogp_probit_entropy",
                            "SOGP entropy (unknown)", "SOGP entropy (held-out known)", "SVM entropy (unknown)",
                            "SOGP > SVM pairs"], arows), "",
              f"Chosen on the tuning data: `{abl['chosen_on_tuning']}`. Largest effect on the evaluation data: "
              + (f"`{abl['largest_effect']}` (sogp_entropy AUROC "
                 f"{abl['effects'][abl['largest_effect']]['delta_auroc_sogp_entropy']:+.3f}, SOGP entropy on "
                 f"unknown way points {abl['effects'][abl['largest_effect']]['delta_sogp_entropy_unknown']:+.3f})."
                 if abl["largest_effect"] else "-")
              + (f" Largest effect on Table 3's comparison: `{abl['largest_effect_on_table3']}` (SOGP entropy on "
                 f"unknown way points "
                 f"{abl['effects'][abl['largest_effect_on_table3']]['delta_sogp_entropy_unknown']:+.3f}, pairs "
                 f"with the SOGP above the SVM "
                 f"{abl['effects'][abl['largest_effect_on_table3']]['delta_sogp_higher_pairs']:+d}, sogp_entropy "
                 f"AUROC {abl['effects'][abl['largest_effect_on_table3']]['delta_auroc_sogp_entropy']:+.3f})."
                 if abl["largest_effect_on_table3"] else ""), ""]
    al = result["active_learning"]
    st = al["settings"]
    lines += ["### Active-learning loop", "",
              f"Known pair -> new task ({len(st['combinations'])} combinations: {', '.join(st['combinations'])}), "
              f"seeds {st['seeds']}; {st['split'][0]}/{st['split'][1]}/{st['split'][2]} train/tune/eval "
              f"trajectories per task, novelty score `{st['score']}` at false-alarm {st['false_alarm']}, "
              f"budget {st['budget']} expert demonstrations. New task flagged in {al['flag_rate']:.0%} of the "
              f"runs; known-task trajectories falsely flagged: {al['known_false_flag_rate']:.0%}.", "",
              format_table(["ACR", "before", "after (closed loop)", "after (demonstrations always absorbed)"],
                           [["new task", f"{al['acr_before']:.3f}", f"{al['acr_after']:.3f}",
                             f"{al['acr_absorbed']:.3f}"],
                            ["known tasks", f"{al['known_acr_before']:.3f}", f"{al['known_acr_after']:.3f}",
                             f"{al['known_acr_absorbed']:.3f}"]]), "",
              *(_assist_lines(al) if "success_before" in al else []),
              f"Targets: new-task ACR after >= 0.7: "
              f"{'met' if result['targets']['new_task_acr_after']['met'] else 'missed'} ({al['acr_after']:.3f}); "
              f"known-task ACR drop <= 0.05: {'met' if result['targets']['known_acr_drop']['met'] else 'missed'} "
              f"({al['known_acr_drop']:+.3f}).", "",
              "![ACR before and after](introspection_acr.png)"]
    return "\n".join(lines)


def _assist_lines(al: Mapping[str, Any]) -> list[str]:
    """The assisted-success table of the loop (Markdown lines)."""
    from sa_gym._io import format_table

    st, sem = al["settings"], al["sem"]

    def cell(k):
        return f"{al[k]:.2f}" + (f" ± {sem[k]:.2f}" if sem.get(k) is not None else "")

    n = st["assist_episodes"]
    return [f"Assisted success (operator `{st['assist_operator']}`, {n} episode{'' if n == 1 else 's'} per task and "
            f"condition in every run, the same episode seeds in every condition; confidence arbitration with the "
            f"laser safety layer and the novelty hold, alpha = 0 while the alarm is on; mean over the runs ± "
            f"s.e.m. over the seeds' means):", "",
            format_table(["success", "no assistance", "assisted, before", "assisted, after (closed loop)"],
                         [["new task", cell("success_unassisted"), cell("success_before"), cell("success_after")],
                          ["known tasks", "-", cell("known_success_before"), cell("known_success_after")]]), ""]


def _plot_roc(path: Path, pairs: Mapping[str, Any], aur: Mapping[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from sklearn.metrics import roc_curve

    keys = list(pairs)
    fig, axes = plt.subplots(2, 3, figsize=(13, 8), squeeze=False)
    for ax, p in zip(axes.ravel(), keys):
        d = pairs[p]
        for name in d["scores"]:
            fpr, tpr, _ = roc_curve(d["unknown"].astype(int), d["scores"][name])
            ax.plot(fpr, tpr, label=f"{name} {aur['pairs'][p][name]['auroc']:.2f}", lw=1.2)
        ax.plot([0, 1], [0, 1], color="grey", lw=0.6, ls=":")
        ax.set(title=f"unknown {p.replace('+', ' and ')}", xlabel="false alarms (known)",
               ylabel="unknown flagged", xlim=(0, 1), ylim=(0, 1))
        ax.legend(fontsize=6, loc="lower right")
    for ax in axes.ravel()[len(keys):]:
        ax.axis("off")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def _plot_acr(path: Path, loop: Mapping[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    units = loop["units"]
    combos = list(dict.fromkeys(f"{'+'.join(u['known'])}->{u['new']}" for u in units))
    panels = [("acr_before", "acr_after", "ACR", "new task"),
              ("known_acr_before", "known_acr_after", "ACR", "known tasks")]
    if "success_before" in loop:
        panels += [("success_before", "success_after", "assisted success", "new task"),
                   ("known_success_before", "known_success_after", "assisted success", "known tasks")]
    fig, axes = plt.subplots(len(panels) // 2, 2, figsize=(12, 4.5 * (len(panels) // 2)), squeeze=False)
    for ax, (kb, ka, what, title) in zip(axes.ravel(), panels):
        x = np.arange(len(combos))
        for off, k, lab in ((-0.2, kb, "before"), (0.2, ka, "after")):
            vals = [[u[k] for u in units if f"{'+'.join(u['known'])}->{u['new']}" == c] for c in combos]
            ax.bar(x + off, [np.mean(v) for v in vals], width=0.4, label=lab,
                   yerr=[np.std(v) if len(v) > 1 else 0 for v in vals], capsize=2)
        ax.set_xticks(x, combos, rotation=45, ha="right", fontsize=7)
        ax.set(ylim=(0, 1), ylabel=what, title=f"{what} on the {title} (mean, std over seeds)")
        ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
