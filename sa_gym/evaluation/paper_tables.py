"""The evaluation protocols of Gao, Kohlhaas & Zöllner (ICINCO 2016), Sec. 4: Tables 1-3 and
Fig. 2, computed from our demonstrations, with the paper's published numbers beside ours.

- :func:`table1` (Sec. 4.2, known task types): office demonstrations of DC/OI/WF/OB split at
  random BY TRAJECTORY with test fractions 0.25 / 0.5 / 0.75; the training part (features of
  the ground-truth target components, unlabelled) is clustered by the DP-GMM; the SOGP
  classifier and the SVM baseline are fitted on (features, cluster labels); every test way
  point is recognised over ALL candidate components of the scenario
  (:class:`~sa_gym.assist.TaskRecognizer`): ACR (the chosen component is the ground-truth
  target), MICAD (L2 distance of the chosen component's feature to all training points of the
  chosen cluster), paired t-tests on per-trajectory CR and per-point ICAD.
- :func:`table2` (Sec. 4.3, new task types): train on all office demonstrations, test on
  WI/RD/GC in ``cluttered`` over the cluttered scenario's candidates.
- :func:`table3` (Sec. 4.4, unknown task types): for each of the 6 pairs of the 4 office task
  types, train on the pair and classify the ground-truth-target features of the other two:
  mean +- std of the normalised entropy of the cluster distribution and MICAD, paired t-tests
  (per point) of entropy and ICAD.
- :func:`fig2`: all office demonstrations clustered; (a) stacked histogram of the clusters by
  task type, (b)/(c) the features in the (x_eta, y_eta) plane by task type / by cluster.

Choices the paper leaves open (documented, fixed before any test result was computed, except
where the :mod:`sa_gym.assist.recognition` docstring says otherwise):

- Split: stratified by task type (``stratify=True``): of each task's trajectories
  ``round(f * n)`` are held out, at least 1 and at most ``n - 1``, so every known task type
  is in the training part at every fraction. The hidden task label is used for the split only.
- Candidates: every semantic component of the scenario (``TaskRecognizer`` defaults).
- Score that picks the component: the max class probability (``EvalConfig.score="proba"``,
  same rule for both classifiers). For the SOGP the ACR under eq. (4)'s max posterior mean
  rule is also reported (``acr_eq4_mean_rule``) as a sensitivity figure.
- Probabilities: SOGP ``p_c ~ Phi(mu_c / sqrt(sigma^2 + sigma_n^2))``
  (:class:`~sa_gym.learning.SOGPClassifier`); SVM: LIBSVM's Platt scaling + pairwise coupling.
- MICAD units: ``micad`` on features standardised by the TRAINING features' mean and std (the
  task features mix metres, radians and joystick units); ``micad_raw`` in original units.
- Hyperparameters: SOGP by full-GP evidence maximisation on a training subsample, SVM by grid
  search with grouped (by trajectory) CV on the training data. The SOGP streams the training
  points in a seeded random order (``shuffle=True``) with the model's default numerical
  safeguards (the recursive ``Q = inv(K_BB)`` is recomputed exactly whenever its error shows,
  see :class:`~sa_gym.learning.SparseOnlineGP`; the fixed ``refresh_every=100`` this protocol
  needed before on the quick preset's WF+OB pair is no longer necessary), and the fitted
  model's invariants are reported (``sogp.invariants_ok``).
- Table 2 uses all collected cluttered trajectories (the paper had 2 per new task type).

Every function returns a plain JSON-able dict following the ``results.json`` schema of
``sa-gym reproduce`` and, with ``out_dir``, writes ``<name>.json`` (ours + the paper's + run
metadata) and ``<name>.md`` atomically (temporary file + ``os.replace``).
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from sa_gym._io import atomic_write as _atomic_write
from sa_gym._io import atomic_write_stream as _atomic_write_stream
from sa_gym._io import dumps_json, to_json
from sa_gym.evaluation.presets import StudyConfig
from sa_gym.features import TaskFeatureSet, task_features

__all__ = [
    "EvalConfig",
    "OFFICE_TASKS",
    "NEW_TASKS",
    "PAPER_DATASET",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "fig2",
    "run_all",
    "split_trajectories",
    "table1",
    "table2",
    "table3",
]

OFFICE_TASKS = ("DC", "OI", "WF", "OB")
NEW_TASKS = ("WI", "RD", "GC")

# ---------------------------------------------------------------------------------------
# The paper's published numbers (Gao, Kohlhaas & Zöllner, ICINCO 2016, Sec. 4). Shown beside
# ours for comparison only; nothing below is computed from them.
# ---------------------------------------------------------------------------------------
#: Sec. 4.2: way points per task type of the 12 office trajectories each (14,471 in total)
PAPER_DATASET = {"DC": 2254, "OI": 6286, "WF": 4104, "OB": 1827}
#: Table 1 of the paper (known task types, by test fraction)
PAPER_TABLE1 = {
    "0.25": {"n_train": 10284, "n_clusters": 14,
             "sogp": {"acr": 0.93, "micad": 0.88, "capacity": 500},
             "svm": {"acr": 0.80, "micad": 1.11, "n_support": 1894}},
    "0.5": {"n_train": 7718, "n_clusters": 16,
            "sogp": {"acr": 0.88, "micad": 0.87, "capacity": 500},
            "svm": {"acr": 0.74, "micad": 1.16, "n_support": 896}},
    "0.75": {"n_train": 3540, "n_clusters": 12,
             "sogp": {"acr": 0.88, "micad": 0.87, "capacity": 500},
             "svm": {"acr": 0.79, "micad": 1.32, "n_support": 513}},
}
#: Table 2 of the paper (new task types WI/RD/GC, trained on all office data)
PAPER_TABLE2 = {"n_train": 14471, "n_clusters": 18,
                "sogp": {"acr": 0.82, "micad": 0.90, "capacity": 500},
                "svm": {"acr": 0.74, "micad": 1.11, "n_support": 2723}}
#: Table 3 of the paper, keyed by the TEST task types (the paper's rows, e.g. "OB and OI" is
#: "OI+OB" here: codes in the order DC, OI, WF, OB); the paper's column says "µ ± std.err."
#: in the header and "mean and standard deviation" in the caption.
PAPER_TABLE3 = {
    "OI+WF": {"sogp": {"entropy_mean": 0.703, "entropy_std": 0.402, "micad": 1.30},
              "svm": {"entropy_mean": 0.498, "entropy_std": 0.351, "micad": 1.52}},
    "WF+OB": {"sogp": {"entropy_mean": 0.900, "entropy_std": 0.232, "micad": 1.44},
              "svm": {"entropy_mean": 0.151, "entropy_std": 0.290, "micad": 2.08}},
    "OI+OB": {"sogp": {"entropy_mean": 0.796, "entropy_std": 0.369, "micad": 1.52},
              "svm": {"entropy_mean": 0.354, "entropy_std": 0.215, "micad": 1.56}},
    "DC+WF": {"sogp": {"entropy_mean": 0.550, "entropy_std": 0.331, "micad": 1.00},
              "svm": {"entropy_mean": 0.218, "entropy_std": 0.286, "micad": 1.05}},
    "DC+OB": {"sogp": {"entropy_mean": 0.535, "entropy_std": 0.367, "micad": 1.01},
              "svm": {"entropy_mean": 0.304, "entropy_std": 0.332, "micad": 1.12}},
    "DC+OI": {"sogp": {"entropy_mean": 0.857, "entropy_std": 0.271, "micad": 1.41},
              "svm": {"entropy_mean": 0.641, "entropy_std": 0.263, "micad": 1.56}},
}
_PAPER_LABEL = "paper (Gao et al. 2016)"
_CLASSIFIERS = ("sogp", "svm")


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EvalConfig(StudyConfig):
    """Sizes and model settings of the protocols (:class:`~sa_gym.evaluation.presets.StudyConfig`:
    ``EvalConfig.preset("full"|"quick"|"tiny", **changes)``).

    Attributes:
        clusterer: keyword arguments of :class:`~sa_gym.learning.MotionClusterer`
            (``random_state`` is the protocol's seed).
        sogp: keyword arguments of :class:`~sa_gym.learning.SOGPClassifier`.
        svm: keyword arguments of :class:`~sa_gym.learning.SVMBaseline`.
        max_episodes_per_task: use only the first k trajectories of each task (None: all).
        step_stride: keep every k-th way point of each trajectory (1: all).
        score: the recogniser's component score (:class:`~sa_gym.assist.TaskRecognizer`).
        stratify: split the trajectories per task type (module docstring).
        progress: tqdm progress bars.
    """

    clusterer: Mapping[str, Any] = field(default_factory=lambda: {"n_jobs": 2})
    sogp: Mapping[str, Any] = field(default_factory=lambda: {"shuffle": True})
    svm: Mapping[str, Any] = field(default_factory=dict)
    max_episodes_per_task: int | None = None
    step_stride: int = 1
    score: str = "proba"
    stratify: bool = True
    progress: bool = True

    #: ``"full"``: the paper's protocol on every trajectory with the models' defaults
    #: (minutes); ``"quick"``: 4 trajectories per task, smaller model-selection grids (about
    #: two minutes in all); ``"tiny"``: for tests (seconds)
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "full": {},
        "quick": {"clusterer": {"truncations": (1, 5, 10, 20, 30), "n_restarts": 1, "n_jobs": 2},
                  "sogp": {"shuffle": True, "n_hyperparameter_samples": 500},
                  "svm": {"n_grid_samples": 1000},
                  "max_episodes_per_task": 4},
        "tiny": {"clusterer": {"truncations": (1, 6, 12), "n_restarts": 1, "max_iter": 100},
                 "sogp": {"shuffle": True, "n_hyperparameter_samples": 150, "capacity": 100},
                 "svm": {"C_grid": (1.0, 10.0), "gamma_grid": (0.1, 1.0), "cv": 2, "n_grid_samples": 300},
                 "max_episodes_per_task": 2, "step_stride": 3, "progress": False},
    }
    UNRECORDED: ClassVar[tuple[str, ...]] = ("progress",)


def _config(config) -> EvalConfig:
    return EvalConfig.coerce(config)


# ---------------------------------------------------------------------------------------
# data
def _select(dataset, scenario: str, tasks: Sequence[str], cfg: EvalConfig):
    """Episodes of ``scenario`` with a task in ``tasks`` (first k per task if configured)."""
    from sa_gym.data import DemoDataset

    eps, count = [], {}
    for ep in dataset:
        if ep.scenario != scenario or ep.task not in tasks:
            continue
        count[ep.task] = count.get(ep.task, 0) + 1
        if cfg.max_episodes_per_task is None or count[ep.task] <= cfg.max_episodes_per_task:
            eps.append(ep)
    missing = [t for t in tasks if t not in count]
    if missing:
        raise ValueError(f"the dataset has no {scenario!r} episodes of task(s) {missing}; collect "
                         "them with sa_gym.data.collect.collect_paper_dataset().")
    return DemoDataset(eps)


@dataclass
class _Features:
    """Ground-truth-target and candidate features of one scenario's episodes (aligned rows)."""

    gt: TaskFeatureSet
    cand: TaskFeatureSet
    task: np.ndarray  # (n,) hidden task label per row
    episode: np.ndarray  # (n,)
    episode_task: dict  # episode index -> task

    @classmethod
    def of(cls, episodes, stride: int) -> _Features:
        gt = task_features(episodes, "ground_truth")
        cand = task_features(episodes, "candidates")
        keep = gt.step % stride == 0
        gt = TaskFeatureSet(gt.X[keep], gt.episode[keep], gt.step[keep],
                            {k: v[keep] for k, v in gt.labels.items()}, gt.candidate_ids)
        cand = TaskFeatureSet(cand.X[keep], cand.episode[keep], cand.step[keep],
                              {k: v[keep] for k, v in cand.labels.items()}, cand.candidate_ids)
        task = gt.labels["task"]
        ep_task = {int(e): str(task[np.flatnonzero(gt.episode == e)[0]]) for e in np.unique(gt.episode)}
        return cls(gt, cand, task, gt.episode, ep_task)


def split_trajectories(episode_task: Mapping[int, str], test_fraction: float, seed: int,
                       stratify: bool = True) -> np.ndarray:
    """Test trajectory ids: a random ``test_fraction`` of the trajectories (per task type when
    ``stratify``: ``round(f * n)`` of each task's ``n``, clipped to [1, n - 1])."""
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test fraction {test_fraction!r} must be in (0, 1).")
    rng = np.random.default_rng([int(seed), int(round(test_fraction * 1000))])
    ids = np.array(sorted(episode_task))
    if not stratify:
        n = int(np.clip(round(test_fraction * ids.size), 1, ids.size - 1))
        return np.sort(rng.choice(ids, size=n, replace=False))
    out = []
    for task in sorted(set(episode_task.values())):
        tids = np.array([e for e in ids if episode_task[e] == task])
        if tids.size < 2:
            raise ValueError(f"task {task!r} has {tids.size} trajectory; a split by trajectory "
                             "needs at least 2 per task type.")
        n = int(np.clip(round(test_fraction * tids.size), 1, tids.size - 1))
        out.append(rng.choice(tids, size=n, replace=False))
    return np.sort(np.concatenate(out))


# ---------------------------------------------------------------------------------------
# models and metrics
def _fit_models(X, groups, cfg: EvalConfig, seed: int):
    """Cluster the training features once, fit both recognisers on the same cluster labels."""
    from sa_gym.assist import TaskRecognizer
    from sa_gym.learning import MotionClusterer, SOGPClassifier, SVMBaseline

    t0 = time.perf_counter()
    clusterer = MotionClusterer(**{"random_state": seed, "progress": cfg.progress,
                                   **dict(cfg.clusterer)}).fit(X)
    timings = {"clustering_s": time.perf_counter() - t0}
    labels = clusterer.labels_
    recs = {}
    for name in _CLASSIFIERS:
        est = (SOGPClassifier(**{"random_state": seed, **dict(cfg.sogp)}) if name == "sogp"
               else SVMBaseline(**{"random_state": seed, **dict(cfg.svm)}))
        t0 = time.perf_counter()
        recs[name] = TaskRecognizer(classifier=est, score=cfg.score, random_state=seed).fit(
            X, cluster_labels=labels, groups=groups)
        timings[f"{name}_fit_s"] = time.perf_counter() - t0
    return clusterer, labels, recs, timings


def _sparsity(name, rec) -> dict:
    clf = rec.classifier_
    if name == "sogp":
        gp = clf.gp_
        qc = np.diagonal(gp.Q_ + gp.C_)
        ok = bool(np.all(np.isfinite(gp.alpha_)) and qc.size and np.all(qc > 0))
        return {"capacity": int(clf.capacity), "n_basis": int(clf.n_basis_),
                "noise": float(clf.noise_), "kernel": str(clf.kernel_), "invariants_ok": ok,
                "min_diag_q_plus_c": float(qc.min()) if np.all(np.isfinite(qc)) else None}
    return {"n_support": int(clf.n_support_),
            "best_params": {k: float(v) for k, v in clf.best_params_.items()}}


def _icad(query, clusters, X_train, y_train):
    """Per-point ICAD in standardised (training mean/std) and raw units."""
    from sa_gym.learning.metrics import micad

    mean, std = X_train.mean(axis=0), X_train.std(axis=0)
    std = np.where(std > 0, std, 1.0)
    _, per_std = micad((query - mean) / std, clusters, (X_train - mean) / std, y_train,
                       return_per_point=True)
    _, per_raw = micad(query, clusters, X_train, y_train, return_per_point=True)
    return per_std, per_raw


def _ttest(a, b) -> dict:
    from sa_gym.learning.metrics import paired_t_test

    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 2 or np.allclose(a, b):
        return {"statistic": None, "pvalue": None, "df": int(max(a.size - 1, 0)),
                "mean_difference": float(np.mean(a - b)) if a.size else None}
    r = paired_t_test(a, b)
    return {"statistic": r.statistic, "pvalue": r.pvalue, "df": r.df,
            "mean_difference": float(np.mean(a - b))}


def _candidate_metrics(recs, feats: _Features, rows, X_train, y_train) -> dict:
    """ACR / MICAD of both recognisers on the candidate features of ``rows``."""
    from sa_gym.learning.metrics import average_correspondence_rate

    Fc = feats.cand.X[rows]
    target = feats.cand.labels["target_index"][rows]
    traj = feats.episode[rows]
    tasks = feats.task[rows]
    out, per_traj, per_point = {}, {}, {}
    for name, rec in recs.items():
        b = rec.recognize_features(Fc)
        acr, ids, cr = average_correspondence_rate(b.component_index, target, traj,
                                                   return_per_trajectory=True)
        icad_std, icad_raw = _icad(b.chosen_features, b.cluster, X_train, y_train)
        res = {"acr": acr, "micad": float(icad_std.mean()), "micad_raw": float(icad_raw.mean()),
               "point_correspondence": float(np.mean(b.component_index == target)),
               "entropy_mean": float(b.normalized_entropy.mean()),
               **_sparsity(name, rec)}
        res["acr_by_task"] = {
            str(t): float(np.mean([c for i, c in zip(ids, cr) if feats.episode_task[int(i)] == t]))
            for t in sorted(set(tasks))}
        if name == "sogp":  # sensitivity: eq. (4)'s max posterior mean picks the component
            mu, _ = rec.classifier_.predict_latent(Fc.reshape(-1, Fc.shape[2]))
            comp = mu.max(axis=1).reshape(Fc.shape[:2]).argmax(axis=1)
            res["acr_eq4_mean_rule"] = average_correspondence_rate(comp, target, traj)
        out[name] = res
        per_traj[name], per_point[name] = cr, icad_std
    out["t_test"] = {"cr": _ttest(per_traj["sogp"], per_traj["svm"]),
                     "icad": _ttest(per_point["sogp"], per_point["svm"])}
    out["n_test"] = int(rows.sum())
    out["n_test_trajectories"] = int(np.unique(traj).size)
    return out


def _agreement(labels, tasks) -> dict:
    from sa_gym.learning.metrics import cluster_agreement

    return cluster_agreement(labels, tasks)


# ---------------------------------------------------------------------------------------
# the protocols
def _executor():
    """The current executor of :func:`sa_gym.executors.use_executor`, else a loop here
    (:func:`~sa_gym.executors.default_executor`)."""
    from sa_gym.executors import default_executor

    return default_executor()


def _office(dataset, cfg: EvalConfig) -> _Features:
    return _Features.of(_select(dataset, "office", OFFICE_TASKS, cfg), cfg.step_stride)


def _cluttered(dataset, cfg: EvalConfig) -> _Features:
    return _Features.of(_select(dataset, "cluttered", NEW_TASKS, cfg), cfg.step_stride)


def _save(out_dir, name: str, result: Mapping, dataset, cfg: EvalConfig, seed: int, feats: _Features) -> None:
    """``<name>.json`` (ours, the paper's, the run's metadata) and ``<name>.md`` in ``out_dir``."""
    paper, fmt = {"table1": (PAPER_TABLE1, format_table1), "table2": (PAPER_TABLE2, format_table2),
                  "table3": (PAPER_TABLE3, format_table3)}[name]
    _write(out_dir, name, {name: result, f"paper_{name}": paper, "meta": _meta(dataset, cfg, seed, feats)},
           fmt(result))


def _unit_resources(cfg: EvalConfig) -> dict:
    """A fit's cores: the clusterer's joblib workers."""
    n = dict(cfg.clusterer).get("n_jobs") or 1
    return {"num_cpus": max(1, int(n))}


def _table1_fraction(f: float, feats: _Features, cfg: EvalConfig, seed: int) -> dict:
    """One repetition of Table 1: the split at test fraction ``f``, the models, the metrics."""
    test_ids = split_trajectories(feats.episode_task, float(f), seed, cfg.stratify)
    test = np.isin(feats.episode, test_ids)
    X_train, g_train = feats.gt.X[~test], feats.episode[~test]
    clusterer, labels, recs, timings = _fit_models(X_train, g_train, cfg, seed)
    entry = {"test_fraction": float(f), "n_train": int((~test).sum()),
             "n_train_trajectories": int(np.unique(g_train).size),
             "n_clusters": int(clusterer.n_clusters_),
             "cluster_agreement": _agreement(labels, feats.task[~test])}
    entry.update(_candidate_metrics(recs, feats, test, X_train, labels))
    entry["timings"] = timings
    return entry


def table1(dataset, fractions: Sequence[float] = (0.25, 0.5, 0.75), seed: int = 0,
           config: EvalConfig | str | None = None,
           out_dir: str | os.PathLike | None = None) -> dict:
    """Table 1 (Sec. 4.2): known task types, random split by trajectory (module docstring).

    Returns ``{"0.25": {n_train, n_test, n_clusters, cluster_agreement, sogp: {acr, micad,
    capacity, n_basis, ...}, svm: {acr, micad, n_support, ...}, t_test: {cr, icad}}, ...}``.
    """
    cfg = _config(config)
    feats = _office(dataset, cfg)
    entries = _executor().map(_table1_fraction, [float(f) for f in fractions], shared={  # a unit per fraction
        "feats": feats, "cfg": cfg, "seed": seed}, resources=_unit_resources(cfg),
        progress=cfg.progress, desc="Table 1 (test fractions)")
    result = {_fkey(f): entry for f, entry in zip(fractions, entries)}
    if out_dir is not None:
        _save(out_dir, "table1", result, dataset, cfg, seed, feats)
    return result


def table2(dataset, seed: int = 0, config: EvalConfig | str | None = None,
           out_dir: str | os.PathLike | None = None) -> dict:
    """Table 2 (Sec. 4.3): train on all office demonstrations (DC/OI/WF/OB), recognise the new
    task types WI/RD/GC in ``cluttered`` over the cluttered scenario's candidates."""
    cfg = _config(config)
    train = _office(dataset, cfg)
    result, _ = _table2_fit(train, _cluttered(dataset, cfg), cfg, seed)
    if out_dir is not None:
        _save(out_dir, "table2", result, dataset, cfg, seed, train)
    return result


def _table2_fit(train: _Features, test: _Features, cfg: EvalConfig, seed: int):
    """Table 2 and the cluster labels of all office features it fitted (Fig. 2 plots the same fit)."""
    X_train = train.gt.X
    clusterer, labels, recs, timings = _fit_models(X_train, train.episode, cfg, seed)
    result = {"n_train": int(X_train.shape[0]), "n_clusters": int(clusterer.n_clusters_),
              "cluster_agreement": _agreement(labels, train.task)}
    result.update(_candidate_metrics(recs, test, np.ones(test.episode.size, bool), X_train, labels))
    result["timings"] = timings
    return result, np.asarray(labels)


def _pair_key(tasks) -> str:
    return "+".join(sorted(tasks, key=OFFICE_TASKS.index))


def _table3_pair(train_pair: tuple[str, str], feats: _Features, cfg: EvalConfig, seed: int) -> dict:
    """One repetition of Table 3: train on ``train_pair``, classify the other two task types."""
    test_pair = tuple(t for t in OFFICE_TASKS if t not in train_pair)
    tr = np.isin(feats.task, train_pair)
    te = np.isin(feats.task, test_pair)
    X_train, X_test = feats.gt.X[tr], feats.gt.X[te]
    clusterer, labels, recs, timings = _fit_models(X_train, feats.episode[tr], cfg, seed)
    entry = {"train_tasks": list(train_pair), "test_tasks": list(test_pair),
             "n_train": int(tr.sum()), "n_test": int(te.sum()),
             "n_clusters": int(clusterer.n_clusters_),
             "cluster_agreement": _agreement(labels, feats.task[tr])}
    ent, icad = {}, {}
    for name, rec in recs.items():
        b = rec.recognize_features(X_test)
        icad_std, icad_raw = _icad(X_test, b.cluster, X_train, labels)
        ent[name], icad[name] = b.normalized_entropy, icad_std
        entry[name] = {"entropy_mean": float(ent[name].mean()),
                       "entropy_std": float(ent[name].std(ddof=1)),
                       "entropy_sem": float(ent[name].std(ddof=1) / np.sqrt(ent[name].size)),
                       "micad": float(icad_std.mean()), "micad_raw": float(icad_raw.mean()),
                       **_sparsity(name, rec)}
    entry["t_test"] = {"entropy": _ttest(ent["sogp"], ent["svm"]),
                       "icad": _ttest(icad["sogp"], icad["svm"])}
    entry["timings"] = timings
    return entry


def table3(dataset, seed: int = 0, config: EvalConfig | str | None = None,
           out_dir: str | os.PathLike | None = None) -> dict:
    """Table 3 (Sec. 4.4): for each pair of the 4 office task types, train on the pair and
    classify the ground-truth-target features of the other two (unknown) task types.

    Returns ``{"OI+WF": {train_tasks, test_tasks, n_train, n_test, n_clusters, sogp:
    {entropy_mean, entropy_std, micad, ...}, svm: {...}, t_test: {entropy, icad}}, ...}``
    keyed by the TEST task types, like the paper's rows.
    """
    cfg = _config(config)
    feats = _office(dataset, cfg)
    pairs = _TABLE3_PAIRS
    entries = _executor().map(_table3_pair, pairs, shared={"feats": feats, "cfg": cfg, "seed": seed},  # a unit per pair
                              resources=_unit_resources(cfg), progress=cfg.progress, desc="Table 3 (training pairs)")
    result = _table3_result(entries)
    if out_dir is not None:
        _save(out_dir, "table3", result, dataset, cfg, seed, feats)
    return result


#: Table 3's training pairs (the table's rows are the other two task types)
_TABLE3_PAIRS = list(itertools.combinations(OFFICE_TASKS, 2))


def _table3_result(entries: Sequence[dict]) -> dict:
    return {_pair_key(tuple(t for t in OFFICE_TASKS if t not in p)): e for p, e in zip(_TABLE3_PAIRS, entries)}


def fig2(dataset, seed: int = 0, config: EvalConfig | str | None = None,
         out_dir: str | os.PathLike | None = None, clusterer=None) -> dict:
    """Fig. 2: all office demonstrations (ground-truth-target features) clustered by the
    DP-GMM; (a) stacked histogram of the clusters by task type, (b) the features in the
    (x_eta, y_eta) plane coloured by task type, (c) coloured by cluster. ``clusterer``: an
    already fitted :class:`~sa_gym.learning.MotionClusterer` on exactly these features
    (e.g. Table 2's) to reuse. Writes ``fig2.png`` (and ``fig2.json``) with ``out_dir``.
    Returns the cluster x task counts, ARI/NMI and the file names."""
    from sa_gym.learning import MotionClusterer

    cfg = _config(config)
    feats = _office(dataset, cfg)
    if clusterer is None:
        clusterer = MotionClusterer(**{"random_state": seed, "progress": cfg.progress,
                                       **dict(cfg.clusterer)}).fit(feats.gt.X)
    elif getattr(clusterer, "labels_", np.zeros(0)).shape != (feats.gt.X.shape[0],):
        raise ValueError("clusterer was not fitted on these features (labels_ has a different "
                         "length); pass clusterer=None to fit one.")
    return _fig2_of(feats, np.asarray(clusterer.labels_), dataset, cfg, seed, out_dir)


def _fig2_of(feats: _Features, labels: np.ndarray, dataset, cfg: EvalConfig, seed: int, out_dir) -> dict:
    """Fig. 2 from the cluster labels of all office features."""
    X = feats.gt.X
    counts = {int(c): {t: int(np.sum((labels == c) & (feats.task == t))) for t in OFFICE_TASKS}
              for c in np.unique(labels)}
    result = {"n_points": int(X.shape[0]), "n_clusters": int(np.unique(labels).size),
              "points_by_task": {t: int(np.sum(feats.task == t)) for t in OFFICE_TASKS},
              "cluster_agreement": _agreement(labels, feats.task), "counts": counts, "files": []}
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _plot_fig2(out / "fig2.png", X, labels, feats.task)
        result["files"] = ["fig2.png"]
        _write(out_dir, "fig2", {"fig2": result, "paper_dataset": PAPER_DATASET,
                                 "meta": _meta(dataset, cfg, seed, feats)}, format_fig2(result))
    return result


def _paper_unit(unit: tuple[str, Any], feats: _Features, cluttered: _Features, cfg: EvalConfig, seed: int):
    """One unit of :func:`run_all`: a Table 1 fraction, Table 2 (with its clusterer), a Table 3 pair."""
    kind, arg = unit
    if kind == "table1":
        return _table1_fraction(arg, feats, cfg, seed)
    if kind == "table2":
        return _table2_fit(feats, cluttered, cfg, seed)
    return _table3_pair(arg, feats, cfg, seed)


def run_all(dataset, seed: int = 0, config: EvalConfig | str | None = None,
            out_dir: str | os.PathLike | None = None, fractions: Sequence[float] = (0.25, 0.5, 0.75)) -> dict:
    """Tables 1-3 and Fig. 2; with ``out_dir`` also ``results.json`` and ``report.md`` holding
    all of them.

    Every fit is one unit of the current executor (:func:`sa_gym.executors.use_executor`; else
    one after the other here): Table 2 (first: the longest), Table 1's test fractions, Table 3's
    training pairs. Fig. 2 plots Table 2's clustering of all office features (the same data,
    seed and settings), so it needs no fit of its own. The results are those of
    :func:`table1`, :func:`table2`, :func:`fig2` and :func:`table3` called one by one.
    """
    cfg = _config(config)
    t0 = time.perf_counter()
    feats = _office(dataset, cfg)
    units = ([("table2", None)] + [("table1", float(f)) for f in fractions]
             + [("table3", p) for p in _TABLE3_PAIRS])
    out = _executor().map(_paper_unit, units, shared={"feats": feats, "cluttered": _cluttered(dataset, cfg),
                                                      "cfg": cfg, "seed": seed},
                          resources=_unit_resources(cfg), progress=cfg.progress, desc="Tables 1-3 (fits)")
    (table2_result, labels), t1, t3 = out[0], out[1:1 + len(fractions)], out[1 + len(fractions):]
    res = {"table1": {_fkey(f): e for f, e in zip(fractions, t1)}, "table2": table2_result}
    res["fig2"] = _fig2_of(feats, labels, dataset, cfg, seed, out_dir)
    res["table3"] = _table3_result(t3)
    if out_dir is not None:
        for name in ("table1", "table2", "table3"):
            _save(out_dir, name, res[name], dataset, cfg, seed, feats)
    res["meta"] = {**_meta(dataset, cfg, seed, feats), "seconds": time.perf_counter() - t0}
    if out_dir is not None:
        md = "\n\n".join([format_findings(res), format_table1(res["table1"]), format_table2(res["table2"]),
                          format_table3(res["table3"]), format_fig2(res["fig2"])])
        _atomic_write(Path(out_dir) / "results.json", _dumps(
            {**res, "paper": {"table1": PAPER_TABLE1, "table2": PAPER_TABLE2,
                              "table3": PAPER_TABLE3, "dataset": PAPER_DATASET}}))
        _atomic_write(Path(out_dir) / "report.md", "# Gao et al. 2016, Tables 1-3 and Fig. 2\n\n"
                      + md + "\n")
    return res


def paper_findings(res: Mapping) -> list[tuple[str, bool, str]]:
    """The paper's three claims checked on our results: (claim, holds, evidence).

    Computed from the result dicts (never typed in): Table 1, SOGP ACR higher and MICAD lower
    than the SVM's at every test fraction; Table 2, the same on the new task types; Table 3,
    the SOGP's mean normalised entropy higher than the SVM's in every pair.
    """
    out = []
    if "table1" in res:
        rows = [(k, r["sogp"]["acr"] > r["svm"]["acr"], r["sogp"]["micad"] < r["svm"]["micad"])
                for k, r in res["table1"].items()]
        ok = all(a and m for _, a, m in rows)
        ev = "; ".join(f"fraction {k}: ACR {'better' if a else 'not better'}, MICAD {'better' if m else 'not better'}"
                       for k, a, m in rows)
        out.append(("Table 1: SOGP ACR and MICAD better than SVM at every test fraction", ok, ev))
    if "table2" in res:
        r = res["table2"]
        a, m = r["sogp"]["acr"] > r["svm"]["acr"], r["sogp"]["micad"] < r["svm"]["micad"]
        out.append(("Table 2: SOGP ACR and MICAD better than SVM on the new task types", a and m,
                    f"ACR {r['sogp']['acr']:.2f} vs {r['svm']['acr']:.2f}, "
                    f"MICAD {r['sogp']['micad']:.2f} vs {r['svm']['micad']:.2f}"))
    if "table3" in res:
        pairs = [(k, r["sogp"]["entropy_mean"] > r["svm"]["entropy_mean"]) for k, r in res["table3"].items()]
        n = sum(h for _, h in pairs)
        out.append(("Table 3: SOGP mean normalised entropy higher than SVM's on unknown task types in all six pairs",
                    n == len(pairs), f"higher in {n} of {len(pairs)} pairs"
                    + (f" (not in {', '.join(k for k, h in pairs if not h)})" if n < len(pairs) else "")))
    return out


def format_findings(res: Mapping) -> str:
    """Markdown lines: does each of the paper's findings hold on our data?"""
    lines = ["## Do the paper's findings hold on our data?", ""]
    for claim, holds, evidence in paper_findings(res):
        lines.append(f"- **{'holds' if holds else 'does NOT hold'}** — {claim}: {evidence}.")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# formatting and files
def _fkey(f) -> str:
    return f"{float(f):g}"


def _num(v, fmt="{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def _p(t) -> str:
    return "-" if t["pvalue"] is None else f"t={t['statistic']:.2f}, p={t['pvalue']:.2g}"


def _md(header, rows) -> str:
    line = lambda cells: "| " + " | ".join(str(c) for c in cells) + " |"  # noqa: E731
    return "\n".join([line(header), "|" + "|".join("---" for _ in header) + "|",
                      *(line(r) for r in rows)])


def format_table1(result: Mapping) -> str:
    """Markdown: ours beside the paper's Table 1, per test fraction and classifier."""
    rows = []
    for key, e in result.items():
        p = PAPER_TABLE1.get(key, {})
        for name in _CLASSIFIERS:
            ours, pp = e[name], p.get(name, {})
            sp = (f"c: {ours['capacity']} (basis {ours['n_basis']})" if name == "sogp"
                  else f"sv: {ours['n_support']}")
            psp = (f"c: {pp['capacity']}" if name == "sogp" and pp else
                   f"sv: {pp['n_support']}" if pp else "-")
            rows.append([key, name.upper(), e["n_train"], p.get("n_train", "-"), e["n_clusters"],
                         p.get("n_clusters", "-"), sp, psp, _num(ours["acr"]), _num(pp.get("acr")),
                         _num(ours["micad"]), _num(pp.get("micad"))])
    tests = [f"- test fraction {k}: CR {_p(e['t_test']['cr'])}; ICAD {_p(e['t_test']['icad'])}; "
             f"SOGP ACR with eq. (4)'s max-mean rule {e['sogp']['acr_eq4_mean_rule']:.2f}; "
             f"clusters vs task types ARI {e['cluster_agreement']['ari']:.2f}, NMI "
             f"{e['cluster_agreement']['nmi']:.2f}" for k, e in result.items()]
    return ("## Table 1: known task types (office, DC/OI/WF/OB), split by trajectory\n\n"
            + _md(["test fraction", "classifier", "n train (ours)", f"n train ({_PAPER_LABEL})",
                   "clusters (ours)", "clusters (paper)", "sparsity (ours)", "sparsity (paper)",
                   "ACR (ours)", "ACR (paper)", "MICAD (ours)", "MICAD (paper)"], rows)
            + "\n\nPaired t-tests SOGP vs SVM (per-trajectory CR, per-point ICAD):\n"
            + "\n".join(tests)
            + "\n\nMICAD (ours) on features standardised by the training data; the paper's "
              "units are not stated.")


def format_table2(result: Mapping) -> str:
    """Markdown: ours beside the paper's Table 2."""
    p = PAPER_TABLE2
    rows = []
    for name in _CLASSIFIERS:
        o = result[name]
        sp = f"c: {o['capacity']} (basis {o['n_basis']})" if name == "sogp" else f"sv: {o['n_support']}"
        psp = f"c: {p['sogp']['capacity']}" if name == "sogp" else f"sv: {p['svm']['n_support']}"
        by_task = ", ".join(f"{t} {v:.2f}" for t, v in o["acr_by_task"].items())
        rows.append([name.upper(), sp, psp, _num(o["acr"]), _num(p[name]["acr"]), _num(o["micad"]),
                     _num(p[name]["micad"]), by_task])
    return ("## Table 2: new task types (cluttered, WI/RD/GC), trained on all office data\n\n"
            f"n train: {result['n_train']} (paper {p['n_train']}); clusters: "
            f"{result['n_clusters']} (paper {p['n_clusters']}); test: {result['n_test']} way "
            f"points in {result['n_test_trajectories']} trajectories.\n\n"
            + _md(["classifier", "sparsity (ours)", f"sparsity ({_PAPER_LABEL})", "ACR (ours)",
                   "ACR (paper)", "MICAD (ours)", "MICAD (paper)", "ACR by task (ours)"], rows)
            + f"\n\nPaired t-tests SOGP vs SVM: CR {_p(result['t_test']['cr'])}; ICAD "
              f"{_p(result['t_test']['icad'])}. SOGP ACR with eq. (4)'s max-mean rule: "
              f"{result['sogp']['acr_eq4_mean_rule']:.2f}.")


def format_table3(result: Mapping) -> str:
    """Markdown: ours beside the paper's Table 3 (rows keyed by the test task types)."""
    rows = []
    for key, e in result.items():
        p = PAPER_TABLE3.get(key, {})
        for name in _CLASSIFIERS:
            o, pp = e[name], p.get(name, {})
            paper_h = (f"{pp['entropy_mean']:.3f} ± {pp['entropy_std']:.3f}" if pp else "-")
            rows.append([key.replace("+", " and "), "+".join(e["train_tasks"]), name.upper(),
                         f"{o['entropy_mean']:.3f} ± {o['entropy_std']:.3f}", paper_h,
                         _num(o["micad"]), _num(pp.get("micad"))])
    tests = [f"- test {k}: entropy {_p(e['t_test']['entropy'])}; ICAD {_p(e['t_test']['icad'])}"
             for k, e in result.items()]
    return ("## Table 3: unknown task types (train on two office task types, test on the others)"
            "\n\n" + _md(["test task types", "trained on", "classifier",
                          "normalised entropy mean ± std (ours)",
                          f"normalised entropy ({_PAPER_LABEL})", "MICAD (ours)", "MICAD (paper)"],
                         rows)
            + "\n\nPaired t-tests SOGP vs SVM (per test way point):\n" + "\n".join(tests))


def format_fig2(result: Mapping) -> str:
    """Markdown summary of Fig. 2's clustering."""
    pts = ", ".join(f"{t} {n} (paper {PAPER_DATASET[t]})" for t, n in result["points_by_task"].items())
    return (f"## Fig. 2: motion clusters of all office demonstrations\n\n"
            f"{result['n_points']} way points (paper 14471): {pts}; {result['n_clusters']} "
            f"clusters (paper, Table 2: 18); clusters vs task types ARI "
            f"{result['cluster_agreement']['ari']:.2f}, NMI {result['cluster_agreement']['nmi']:.2f}."
            + ("\n\n![Fig. 2](fig2.png)" if result["files"] else ""))


def _plot_fig2(path: Path, X, labels, tasks) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    clusters = np.unique(labels)
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.2))
    colors = dict(zip(OFFICE_TASKS, ("tab:red", "tab:blue", "tab:purple", "tab:green")))
    bottom = np.zeros(clusters.size)
    for t in OFFICE_TASKS:
        h = np.array([np.sum((labels == c) & (tasks == t)) for c in clusters])
        axes[0].bar(np.arange(clusters.size), h, bottom=bottom, color=colors[t], label=t)
        bottom += h
    axes[0].set(xlabel="motion cluster", ylabel="way points", title="(a) clusters by task type")
    axes[0].set_xticks(np.arange(clusters.size), [str(c) for c in clusters], fontsize=6)
    axes[0].legend()
    for t in OFFICE_TASKS:
        m = tasks == t
        axes[1].scatter(X[m, 0], X[m, 1], s=2, color=colors[t], label=t, alpha=0.5)
    axes[1].legend(markerscale=5)
    cmap = plt.get_cmap("tab20", max(clusters.size, 1))
    axes[2].scatter(X[:, 0], X[:, 1], s=2, c=np.searchsorted(clusters, labels), cmap=cmap, alpha=0.6)
    for ax, title in ((axes[1], "(b) by task type"), (axes[2], "(c) by motion cluster")):
        ax.set(xlabel="x_eta [m]", ylabel="y_eta [m]", title=title, aspect="equal")
    fig.tight_layout()
    try:
        _atomic_write_stream(path, lambda f: fig.savefig(f, format="png", dpi=110))
    finally:
        plt.close(fig)


def _dumps(obj) -> str:
    return dumps_json(obj, indent=2)



def _write(out_dir, name: str, payload: Mapping, markdown: str) -> None:
    out = Path(out_dir)
    _atomic_write(out / f"{name}.json", _dumps(payload))
    _atomic_write(out / f"{name}.md", markdown + "\n")


def _meta(dataset, cfg: EvalConfig, seed: int, feats: _Features) -> dict:
    cfg_d = asdict(cfg)
    return {"seed": int(seed), "config": to_json(cfg_d),
            "n_points_office": int(feats.gt.X.shape[0]),
            "collection": to_json(getattr(dataset, "metadata", {}).get("collection"))}
