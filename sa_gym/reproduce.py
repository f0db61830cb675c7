"""``sa-gym reproduce``: the project's main job -- every study of both papers in one resumable run.

Stages (:data:`STAGES`, run in this order; each writes under ``DIR/<stage>/``):

====================  =========================================================================
``demos``             :func:`~sa_gym.data.collect.collect_paper_dataset` (DC/OI/WF/OB in
                      ``office``, WI/RD/GC in ``cluttered``) -> ``demos/demos.npz``
``paper_tables``      Gao et al. 2016 Tables 1-3 and Fig. 2 on ``demos.npz``
                      (:func:`~sa_gym.evaluation.paper_tables.run_all`; needs ``demos``)
``segmentation``      VGP-NBC on expert excavator demonstrations, Fig. 5/7
                      (:func:`~sa_gym.evaluation.segmentation.evaluate_segmentation`)
``assistance``        operators x latency x arbitration policy
                      (:func:`~sa_gym.evaluation.assistance.evaluate_assistance`)
``guidance``          scripted novices guided vs unguided, Fig. 8
                      (:func:`~sa_gym.evaluation.guidance.guidance_study`)
``introspection``     introspection scores on unknown task types, the Table 3 ablation and
                      the active-learning loop
                      (:func:`~sa_gym.evaluation.introspection.run_introspection`)
``rl``                PPO novices with and without flash-card hints (recipe ``ppo_excavator_bc``:
                      5 expert demonstrations cloned, then PPO), same seeds, demonstrations and
                      budget, learning curves and
                      the retention test (hint-trained agents evaluated without hints); indoor
                      PPO agents (``ppo_indoor``) with and without assistance (``blend`` with a
                      recogniser fitted on expert demonstrations) when the training library
                      supports it (:func:`~sa_gym.training.train`, :func:`~sa_gym.training.evaluate`)
====================  =========================================================================

Sizes (:data:`~sa_gym.evaluation.presets.SIZES`, one preset of every stage's settings class:
:func:`stage_settings`): ``"full"`` (the documented protocols), ``"quick"`` (``--quick``: every
stage at a small size, about 10 minutes on 2 cores; the RL budgets are only large enough to
exercise the pipeline and draw the curves, they cannot show learning) and ``"tiny"`` (tests).
Duration of the full run on a 2-core machine with ``--executor ray`` (measured per stage from
the stages' ``units.json``, ``docs/scaling.md``). On a Xeon at 2.0 GHz: demos 23 s, paper tables
9 min, segmentation with its tuning search 10 min, assistance 32 min (64 min measured at 10 seeds
per cell), guidance with pilot selection 2 min, RL 2 x 5 excavator seeds of 4e5 steps, about
11 min each at 620-670 training steps/s, two at a time: about 1 h. On an AMD EPYC, whose PPO
seeds train 2.4x faster: the 2 x 5 indoor RL seeds of 2e5 steps, 3.2 min unassisted and 8.0 min
assisted per seed (29 min two at a time), and the introspection stage, 33 min (measured whole,
little else running). In all, on the Xeon, about 3.5-4.5 h, depending on how much slower its
cores run those two parts (not measured there).

Resumability and file safety:

* A stage runs in ``DIR/.<stage>.partial/``; when it returns, its ``result.json`` and
  ``section.md`` are written there, the folder is renamed to ``DIR/<stage>/`` and the
  completion marker ``DIR/<stage>/done.json`` is written LAST (temporary file +
  ``os.replace``). An interrupted stage (``KeyboardInterrupt``, crash) leaves no marker and never
  touches ``DIR/<stage>/``; the next run starts it again in an empty ``.partial`` folder,
  except the RL stage (:attr:`Stage.resume_work`), whose ``.partial`` folder is kept when the
  settings are the same: :func:`~sa_gym.training.train` then skips the seeds already trained
  (it writes every file atomically and marks a seed by its ``model.zip``). Every stage keeps
  its finished executor units (assistance cells, novices, fits, ...) in ``DIR/.<stage>.units/``
  (:func:`~sa_gym.executors.resume_units`) while its settings stay the same, so an interrupted
  stage resumes with the units it had finished; the folder goes when the stage is done.
* Beside its results a stage writes ``units.json``: what it ran on its executor, each unit's
  duration and peak memory (:func:`~sa_gym.executors.record_units`); the report's stage table
  counts them and ``scripts/project_scaling.py`` projects the run onto a cluster from them.
* A stage whose marker holds the same settings (size, seed, stage parameters) is reused, not
  recomputed. A marker with *other* settings makes :func:`reproduce` refuse (``ValueError``,
  before anything runs) unless ``force=True``, which recomputes the selected stages: a full run
  is never silently overwritten by a quick one. Use another ``out_dir`` to keep both.
* A failing stage writes ``DIR/<stage>/error.txt`` (message and traceback); the stages that do
  not depend on it still run (``paper_tables`` depends on ``demos``: a missing ``demos`` is
  run first, a failed one skips it); the CLI exits with status 1. A failing ``force`` rerun of
  a *finished* stage keeps the finished ``DIR/<stage>/`` (the new one is built beside it and
  swapped in only when it has finished); its traceback is in ``DIR/.<stage>.partial/error.txt``.
  A full or read-only disk (``ENOSPC``, ``EDQUOT``, ``EROFS``) stops the whole run instead:
  the ``OSError`` is re-raised after the stage's ``error.txt`` is written (when it can be).
* ``DIR/results.json`` and ``DIR/report.md`` are rebuilt from the stage folders at the end of
  every run (also after an interruption), atomically. Paths recorded in them (and in the RL
  stage's ``summary.json`` / ``result.json`` files) are relative to ``DIR`` and name files
  that exist once the stage is in place.
* One run per ``DIR``: :func:`reproduce` holds the lock ``DIR/.sa_gym.lock``
  (:mod:`sa_gym._lock`) for the whole run; a second run on the same folder fails at once with
  :class:`~sa_gym._lock.DirectoryBusyError` (the CLI: exit status 1, the other run's PID). A
  lock left by a killed run is taken over. joblib workers started by the stages watch their
  parent and exit within a second of its death (:mod:`sa_gym._workers`).
"""

from __future__ import annotations

import errno
import contextlib
import importlib
import importlib.metadata
import json
import os
import platform
import re
import shutil
import time
import traceback
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from sa_gym._io import atomic_write as _atomic_write
from sa_gym._io import dumps_json, to_json
from sa_gym._lock import lock_directory
from sa_gym._workers import watched_workers
from sa_gym.executors import current_executor, record_units, resume_units, use_executor
from sa_gym.evaluation.presets import StudyConfig, check_size

#: 2: the markers record every setting of the stage (:meth:`StudyConfig.to_dict`)
SCHEMA_VERSION = 2
MARKER = "done.json"
ERROR = "error.txt"
#: each stage's record of its executor units (:func:`~sa_gym.executors.record_units`)
UNITS = "units.json"
#: operating-system errors that end the whole run (every later stage would fail the same way)
_FATAL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)

# --------------------------------------------------------------------------------------------
# sizes: every stage's settings are a StudyConfig with the three presets (full, quick, tiny)
@dataclass(frozen=True)
class DemosConfig(StudyConfig):
    """Settings of the ``demos`` stage: expert trajectories per task of the paper's collection."""

    episodes_per_task: int = 12

    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "full": {}, "quick": {"episodes_per_task": 4}, "tiny": {"episodes_per_task": 2}}


@dataclass(frozen=True)
class RLStageConfig(StudyConfig):
    """Settings of the ``rl`` stage.

    Attributes:
        recipe, seeds, total_timesteps, eval_every, eval_episodes: the excavator runs
            (unguided and with hints; ``None``: the recipe's); seeds are offsets to the run's
            master seed.
        indoor: also train indoor agents with and without assistance.
        indoor_recipe, indoor_timesteps, indoor_seeds: the indoor runs.
        recognizer_episodes: expert doorway-crossing demonstrations of the assistance's
            recogniser.
        vec_env: the training envs of every run (:func:`~sa_gym.training.make_vec_env`:
            ``"auto"``, the native vector env where it supports the run, ``"dummy"``,
            ``"subproc"`` or ``"native"``).
    """

    recipe: str = "ppo_excavator_bc"
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    total_timesteps: int = 400_000
    eval_every: int | None = None
    eval_episodes: int | None = None
    indoor: bool = True
    indoor_recipe: str = "ppo_indoor"
    indoor_timesteps: int = 200_000
    indoor_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    recognizer_episodes: int = 6
    vec_env: str = "auto"

    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "full": {},
        "quick": {"seeds": (0,), "total_timesteps": 4096, "eval_every": 2048, "eval_episodes": 2,
                  "indoor_timesteps": 2048, "indoor_seeds": (0,), "recognizer_episodes": 2},
        "tiny": {"seeds": (0,), "total_timesteps": 2048, "eval_every": 2048, "eval_episodes": 1, "indoor": False,
                 "indoor_timesteps": 1024, "indoor_seeds": (0,), "recognizer_episodes": 1},
    }


def _config_class(stage: str) -> type[StudyConfig]:
    """The settings class of a stage (imported when needed: ``sa-gym --help`` stays fast)."""
    if stage == "demos":
        return DemosConfig
    if stage == "rl":
        return RLStageConfig
    module, name = {"paper_tables": ("paper_tables", "EvalConfig"),
                    "segmentation": ("segmentation", "SegmentationConfig"),
                    "assistance": ("assistance", "AssistEvalConfig"),
                    "guidance": ("guidance", "GuidanceConfig"),
                    "introspection": ("introspection", "IntrospectionConfig")}[stage]
    return getattr(importlib.import_module(f"sa_gym.evaluation.{module}"), name)


def stage_settings(stage: str, size: str = "full", seed: int = 0, /, **changes: Any) -> StudyConfig:
    """The settings of ``stage`` at ``size`` for master seed ``seed`` (the studies' own seeds
    derive from it), with ``changes`` (lists become tuples) applied; a change may name a
    setting ``seed`` (the guidance study's own seed), which then wins over the derived one."""
    changes = {k: (tuple(v) if isinstance(v, list) else v) for k, v in changes.items()}
    seeds = {"segmentation": {"eval_seed": seed + 1, "tuning_seed": seed},
             "assistance": {"train_seed": seed, "test_seed": seed + 1000},
             "guidance": {"seed": seed}}.get(stage, {})
    return _config_class(stage).preset(size, **{**seeds, **changes})


@dataclass(frozen=True)
class StageContext:
    """What a stage function gets: its work folder (write everything there), the run's output
    folder (to read the outputs of the stages it depends on), size, seed, its settings."""

    work: Path
    out_dir: Path
    size: str
    seed: int
    #: the stage's settings (:func:`stage_settings`)
    config: StudyConfig
    progress: bool

    @property
    def params(self) -> dict[str, Any]:
        """The settings as recorded in the marker (JSON)."""
        return self.config.to_dict()


#: A stage function returns ``(result, markdown)``: a JSON-able result (goes to
#: ``result.json`` and into ``DIR/results.json``) and a Markdown section whose relative image
#: links point into the stage folder.
StageFn = Callable[[StageContext], "tuple[dict[str, Any], str]"]


# --------------------------------------------------------------------------------------------
# files
def _write_json(path: Path, obj) -> None:
    _atomic_write(path, dumps_json(obj, indent=1))


def _read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def _savefig(fig, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    _atomic_write(path, buf.getvalue())


def _rel_images(md: str, stage: str) -> str:
    """Prefix relative PNG links of a stage's Markdown with the stage folder, and demote its
    headings by one level (they sit under the stage's ``##`` heading)."""
    md = re.sub(r"(!\[[^\]]*\]\()(?!https?:|/)([^)\s]+\.png)\)", lambda m: f"{m[1]}{stage}/{m[2]})", md)
    return re.sub(r"^(#+) ", r"#\1 ", md, flags=re.M)


def _figure_links(work: Path, md: str, stage: str) -> str:
    """Links to the stage's PNGs that its Markdown does not embed yet."""
    missing = [p.name for p in sorted(work.glob("*.png")) if f"({p.name})" not in md]
    return "".join(f"\n\n![{name}]({stage}/{name})" for name in missing)


# --------------------------------------------------------------------------------------------
# stages
def _stage_demos(ctx: StageContext):
    from sa_gym.data.collect import collect_paper_dataset

    n = int(ctx.config.episodes_per_task)
    ds = collect_paper_dataset(seed=ctx.seed, episodes_per_task=n, progress=ctx.progress)
    ds.save(ctx.work / "demos.npz")
    result = {"file": "demos/demos.npz", "n_episodes": len(ds), "way_points": int(ds.total_steps),
              "episodes_per_task": n}
    md = (f"Expert demonstrations of the paper's collection (DC/OI/WF/OB in `office`, WI/RD/GC in "
          f"`cluttered`): {len(ds)} trajectories, {int(ds.total_steps)} way points, seed {ctx.seed} "
          f"(`demos/demos.npz`).")
    return result, md


def _stage_paper_tables(ctx: StageContext):
    from sa_gym.data.dataset import DemoDataset
    from sa_gym.evaluation import paper_tables as pt

    ds = DemoDataset.load(ctx.out_dir / "demos" / "demos.npz")
    cfg = ctx.config.replace(progress=ctx.progress)
    res = pt.run_all(ds, seed=ctx.seed, config=cfg, out_dir=ctx.work)
    md = (f"Our numbers beside the published ones of **Gao, Kohlhaas, Zöllner (ICINCO 2016)**; columns "
          f"marked *paper* are the paper's, copied for comparison. Protocol size: "
          f"`EvalConfig.preset({ctx.size!r})`.\n\n"
          + "\n\n".join([pt.format_findings(res).replace("## ", "### ", 1),
                         pt.format_table1(res["table1"]), pt.format_table2(res["table2"]),
                         pt.format_table3(res["table3"]), pt.format_fig2(res["fig2"])]))
    return res, md


def _stage_segmentation(ctx: StageContext):
    from sa_gym.evaluation import segmentation as seg

    res = seg.evaluate_segmentation(ctx.work, ctx.config, progress=ctx.progress)
    md_path = ctx.work / "segmentation.md"
    md = md_path.read_text() if md_path.exists() else seg.format_markdown(res)
    return res, md


def _stage_assistance(ctx: StageContext):
    from sa_gym.evaluation import assistance as ae

    res = ae.evaluate_assistance(ctx.config, ctx.work, progress=ctx.progress)
    md_path = ctx.work / "assist_eval.md"
    md = md_path.read_text() if md_path.exists() else ae.format_assistance(res)
    # per-episode records stay in assistance/assist_eval.json; results.json keeps the summary
    summary = {k: v for k, v in res.items() if k != "records"}
    summary["records_file"] = "assistance/assist_eval.json"
    return summary, md


def _stage_guidance(ctx: StageContext):
    from sa_gym.evaluation import guidance as gd

    res = gd.guidance_study(ctx.work, ctx.config, progress=ctx.progress)
    md_path = ctx.work / "guidance.md"
    md = md_path.read_text() if md_path.exists() else gd.format_markdown(res)
    return res, md


def _stage_introspection(ctx: StageContext):
    from sa_gym.evaluation import introspection as it

    res = it.run_introspection(ctx.work, ctx.config, seed=ctx.seed, progress=ctx.progress)
    md_path = ctx.work / "introspection.md"
    md = md_path.read_text() if md_path.exists() else it.format_markdown(res)
    return res, md


def _indoor_recognizer(n_episodes: int, seed: int, progress: bool):
    """A TaskRecognizer fitted on expert doorway-crossing demonstrations (training seed ``seed``):
    :func:`sa_gym.training.default_recognizer`, timed."""
    from sa_gym.training import default_recognizer

    t0 = time.perf_counter()
    rec = default_recognizer(seed=int(seed), n_episodes=int(n_episodes))
    return rec, time.perf_counter() - t0


def _curve_plot(path: Path, panels: Sequence[tuple[str, Mapping[str, Mapping]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 2, figsize=(10, 3.4 * len(panels)), squeeze=False)
    for row, (title, runs) in enumerate(panels):
        for col, (key, label) in enumerate((("success_rate", "evaluation success rate"),
                                            ("mean_return", "evaluation return"))):
            ax = axes[row, col]
            for name, summary in runs.items():
                c = summary["aggregate"]["curve"]
                t = np.asarray(c["timesteps"], float)
                m, s = np.asarray(c[f"{key}_mean"], float), np.asarray(c[f"{key}_std"], float)
                ax.plot(t, m, marker="o", label=name)
                ax.fill_between(t, m - s, m + s, alpha=0.2)
            ax.set_xlabel("env steps")
            ax.set_ylabel(label)
            ax.set_title(f"{title}: {label}")
            ax.legend()
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def _rl_condition_row(name: str, s: Mapping) -> str:
    a = s["aggregate"]

    def f(st, spec=".2f"):
        return "-" if not st or st.get("mean") is None else f"{format(st['mean'], spec)} ± {format(st['std'], spec)}"

    reached = a["steps_to_threshold"]
    ret = a.get("retention_success_rate")
    steps = [r["num_timesteps"] for r in s["seeds"].values()]
    sps = [r.get("steps_per_second") for r in s["seeds"].values() if r.get("steps_per_second")]
    return (f"| {name} | {len(a['seeds'])} | {max(steps) if steps else '-'} | {f(a['final_success_rate'])} | "
            f"{f(a['final_mean_return'])} | {reached['n']}/{len(a['seeds'])} (mean {f(reached, '.0f')}) | "
            f"{f(ret) if ret else '-'} | {f'{np.mean(sps):.0f}' if sps else '-'} |")


def _stage_rl(ctx: StageContext):
    from sa_gym import training

    p = ctx.params
    seeds = [int(s) + ctx.seed for s in p["seeds"]]
    common = dict(total_timesteps=int(p["total_timesteps"]), progress=ctx.progress, vec_env=p["vec_env"],
                  eval_every=p.get("eval_every"), eval_episodes=p.get("eval_episodes"))
    runs: dict[str, dict] = {}
    # the runs are built in ctx.work and moved to DIR/rl/ afterwards: their JSON files record
    # the final paths, relative to DIR like every path in results.json
    final = Path("rl")
    executor = current_executor()  # conditions x seeds as units of one map (None: one after the other here)
    specs = [dict(recipe=p["recipe"], guidance=g, seeds=seeds, out_dir=ctx.work / f"excavator_{g}",
                  record_dir=final / f"excavator_{g}", **common) for g in ("none", "hint")]
    runs.update(zip(("excavator_none", "excavator_hint"), training.train_runs(specs, executor, progress=ctx.progress)))
    result: dict[str, Any] = {"recipe": p["recipe"], "seeds": seeds, "total_timesteps": int(p["total_timesteps"]),
                              "excavator": {"unguided": runs["excavator_none"], "guided": runs["excavator_hint"]}}
    panels = [("excavator (PPO)", {"unguided": runs["excavator_none"], "hint (guided)": runs["excavator_hint"]})]

    indoor_reason = None
    if not p.get("indoor"):
        indoor_reason = f"not part of the {ctx.size!r} size"
    elif training.ASSISTANCE_WRAPPERS.get("blend") is None:
        indoor_reason = "sa_gym.training has no assistance='blend' factory"
    else:
        try:
            importlib.import_module("sa_gym.wrappers.assistance").AssistanceWrapper  # noqa: B018
            importlib.import_module("sa_gym.evaluation.assistance").fit_assistance_models  # noqa: B018
        except (ImportError, AttributeError) as exc:
            indoor_reason = f"the assistance wrapper or its recogniser fitting is not available ({exc})"
    if indoor_reason is None:
        rec, fit_s = _indoor_recognizer(p["recognizer_episodes"], ctx.seed, ctx.progress)
        iseeds = [int(s) + ctx.seed for s in p["indoor_seeds"]]
        icommon = {**common, "total_timesteps": int(p["indoor_timesteps"])}
        specs = [dict(recipe=p["indoor_recipe"], assistance=a, seeds=iseeds, out_dir=ctx.work / f"indoor_{a}",
                      record_dir=final / f"indoor_{a}", **icommon,
                      **({"assistance_kwargs": {"recognizer": rec}} if a == "blend" else {}))
                 for a in ("none", "blend")]
        runs.update(zip(("indoor_none", "indoor_blend"), training.train_runs(specs, executor, progress=ctx.progress)))
        result["indoor"] = {"recipe": p["indoor_recipe"], "recognizer_fit_seconds": fit_s,
                            "unassisted": runs["indoor_none"], "assisted": runs["indoor_blend"],
                            "assistance_speeds_learning": training.compare_learning_speed(
                                runs["indoor_blend"], runs["indoor_none"], names=("assisted", "unassisted", "assistance"))}
        panels.append(("indoor (PPO)", {"unassisted": runs["indoor_none"], "assisted (blend)": runs["indoor_blend"]}))
    else:
        result["indoor"] = {"skipped": indoor_reason}

    _curve_plot(ctx.work / "learning_curves.png", panels)
    speed_cmp = training.compare_learning_speed(runs["excavator_hint"], runs["excavator_none"])
    speed = speed_cmp["statement"]
    result["hints_speed_learning"] = speed_cmp
    header = ("| condition | seeds | steps | final success | final return | seeds reaching threshold "
              "(steps) | retention success (no hint / no assistance) | train steps/s |\n|---|---|---|---|---|---|---|---|")
    rows = [_rl_condition_row("excavator, unguided", runs["excavator_none"]),
            _rl_condition_row("excavator, hint", runs["excavator_hint"])]
    if "indoor_none" in runs:
        rows += [_rl_condition_row("indoor, unassisted", runs["indoor_none"]),
                 _rl_condition_row("indoor, assisted", runs["indoor_blend"])]
    note = ("\n\n**Budget note:** this is the quick/tiny budget; it exercises the pipeline and draws the curves "
            "but is far too small to show learning." if ctx.size != "full" else "")
    md = (f"PPO novices (recipe `{p['recipe']}`) trained with and without flash-card hints "
          f"(`SubgoalHintWrapper`), seeds {seeds}, {int(p['total_timesteps'])} env steps each, same seeds and "
          f"budget in both conditions. *Retention*: the hint-trained agents evaluated with the hint "
          f"switched off.\n\n" + header + "\n" + "\n".join(rows)
          + f"\n\nHints and learning speed: {speed}\n\nIndoor agents: "
          + (f"`{p['indoor_recipe']}` with and without `AssistanceWrapper` blending (recogniser fitted on "
             f"{p['recognizer_episodes']} expert doorway demonstrations); assisted vs unassisted: "
             + result["indoor"]["assistance_speeds_learning"]["statement"]
             if "indoor_none" in runs
             else f"skipped ({indoor_reason}).")
          + "\n\n![learning curves](learning_curves.png)" + note)
    return result, md


@dataclass(frozen=True)
class Stage:
    """One stage: its function, the stages whose outputs it reads, a one-line description."""

    name: str
    depends: tuple[str, ...]
    title: str
    #: keep the work folder of an interrupted or failed run with the same settings (the stage
    #: skips what it already finished there and writes every file atomically); otherwise
    #: every attempt starts from an empty work folder
    resume_work: bool = False


#: The stages in running order.
STAGES: dict[str, Stage] = {s.name: s for s in (
    Stage("demos", (), "Demonstrations (indoor, paper collection)"),
    Stage("paper_tables", ("demos",), "Gao et al. 2016: Tables 1-3 and Fig. 2"),
    Stage("segmentation", (), "Excavator: VGP-NBC segmentation (Fig. 5, Fig. 7)"),
    Stage("assistance", (), "Indoor: task-aware assistance evaluation"),
    Stage("guidance", (), "Excavator: scripted novices guided vs unguided (Fig. 8)"),
    Stage("introspection", (), "Gao et al. 2016: introspection on unknown task types, the active-learning loop"),
    Stage("rl", (), "RL novices (PPO) with and without guidance / assistance", resume_work=True),
)}

#: Stage name -> function (tests monkeypatch entries).
STAGE_FUNCS: dict[str, StageFn] = {
    "demos": _stage_demos, "paper_tables": _stage_paper_tables, "segmentation": _stage_segmentation,
    "assistance": _stage_assistance, "guidance": _stage_guidance, "introspection": _stage_introspection,
    "rl": _stage_rl,
}


# --------------------------------------------------------------------------------------------
# the runner
def _stage_config(name: str, size: str, seed: int, config: StudyConfig) -> dict[str, Any]:
    """What a stage's marker records of its settings (a finished stage is reused when they match)."""
    return to_json({"stage": name, "size": size, "seed": int(seed), "params": config.to_dict(),
                    "schema_version": SCHEMA_VERSION})


def check_setting(stage: str, name: str, value: Any) -> Any:
    """``value`` as setting ``name`` of ``stage`` (a ``params`` entry, ``--set`` on the command
    line), checked against the setting's type: a number, a bool, a string, ``None`` where the
    setting allows it, a list for a sequence setting (a single value becomes a one-element
    tuple: ``rl.seeds=5`` is seed 5 alone), an object for a mapping. Raises ``ValueError``
    naming the stage, the setting, the value and what it takes."""
    cls = _config_class(stage)
    if name not in cls.field_names():
        hint = {"size": " (the size is --size)", "seed": " (the master seed is --seed)"}.get(name, "")
        raise ValueError(f"the {stage} stage has no setting {name!r}{hint}; its settings are "
                         f"{', '.join(cls.field_names())}")
    try:
        kind = typing.get_type_hints(cls)[name]
    except Exception:  # an annotation that does not resolve: nothing to check against  # noqa: BLE001
        return value
    ok, checked = _fits(kind, value)
    if not ok:
        raise ValueError(f"{stage}.{name}={json.dumps(value)} is not {_kind_name(kind)}; e.g. "
                         f"{stage}.{name}={_format_setting(getattr(cls.preset('full'), name))}")
    return checked


def _fits(kind: Any, value: Any) -> tuple[bool, Any]:
    """Whether ``value`` fits the annotation ``kind``, and the value to use."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if kind is Any:
        return True, value
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return type(None) in args, None
        for arg in args:
            ok, checked = _fits(arg, value) if arg is not type(None) else (False, value)
            if ok:
                return True, checked
        return False, value
    if kind is bool:
        ok = isinstance(value, (bool, np.bool_))
        return ok, bool(value) if ok else value
    if kind is int:  # 1e5 (a float in JSON) is the integer 100000; NumPy integers are integers
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            return True, int(value)
        ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        return ok, int(value) if ok else value
    if kind is float:
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
        return ok, float(value) if ok else value
    if kind is str:
        return isinstance(value, str), value
    if origin in (tuple, list, Sequence):
        items = list(value) if isinstance(value, (list, tuple)) else [value]
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):  # fixed length
            kinds = list(args)
            if len(kinds) != len(items):
                return False, value
        else:
            kinds = [args[0] if args else Any] * len(items)
        checked = [_fits(k, v) for k, v in zip(kinds, items)]
        return all(ok for ok, _ in checked), tuple(v for _, v in checked)
    if origin in (dict, Mapping):
        return isinstance(value, Mapping), value
    return True, value


def _kind_name(kind: Any) -> str:
    names = {int: ("an integer", "integers"), float: ("a number", "numbers"), bool: ("true or false", "bools"),
             str: ("a string", "strings")}
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if kind in names:
        return names[kind][0]
    if origin in (tuple, list, Sequence) and args and args[0] in names and (len(args) == 1 or args[1] is Ellipsis):
        return f"a list of {names[args[0]][1]}"
    text = str(kind).replace("typing.", "").replace("collections.abc.", "")
    return f"of the type {text}"


def changed_settings(name: str, marker: Mapping[str, Any]) -> dict[str, Any]:
    """The settings of a finished stage (its marker) that differ from its size's at its seed:
    what ``params`` (``--set``) changed; ``{}`` when the marker is not readable as such."""
    params = marker.get("params")
    if marker.get("schema_version") != SCHEMA_VERSION or not isinstance(params, Mapping):
        return {}  # another version's marker: its settings are not comparable
    try:
        default = stage_settings(name, marker["size"], int(marker["seed"])).to_dict()
    except (KeyError, TypeError, ValueError):
        return {}
    return {k: v for k, v in params.items() if k not in default or default[k] != v}


def _differing_settings(old: Any, new: Mapping[str, Any]) -> str:
    """``name: old -> new`` for the settings in which a marker's ``old`` params differ from ``new``."""
    if not isinstance(old, Mapping):
        return ""
    keys = [k for k in {**old, **new} if old.get(k) != new.get(k)]
    return ", ".join(f"{k}: {_format_setting(old.get(k))} -> {_format_setting(new.get(k))}" for k in keys)


def _format_setting(value: Any) -> str:
    """A setting for the report: integer runs of more than 3 as ``A..B``."""
    if isinstance(value, (list, tuple)) and len(value) > 3 and all(type(v) is int for v in value) \
            and list(value) == list(range(value[0], value[0] + len(value))):
        return f"{value[0]}..{value[-1]}"
    return json.dumps(value)


def stage_status(out_dir: str | os.PathLike, name: str) -> dict[str, Any]:
    """What the folder says about a stage: ``{"status": "done"|"failed"|"missing", ...}``
    (the marker's content for ``done``, the error's first line for ``failed``)."""
    d = Path(out_dir) / name
    marker = _read_json(d / MARKER)
    if marker is not None:
        return {"status": "done", **marker}
    if (d / ERROR).exists():
        text = (d / ERROR).read_text(errors="replace")
        return {"status": "failed", "error": text.splitlines()[0] if text else "", "error_file": f"{name}/{ERROR}"}
    return {"status": "missing"}


def _parse_stages(stages) -> list[str]:
    if stages is None:
        return list(STAGES)
    if isinstance(stages, str):
        stages = [s.strip() for s in stages.split(",") if s.strip()]
    stages = list(stages)
    bad = [s for s in stages if s not in STAGES]
    if bad or not stages:
        raise ValueError(f"stages={stages!r}: unknown or empty ({bad}); choose from {list(STAGES)} "
                         f"(comma-separated on the command line).")
    return [s for s in STAGES if s in stages]


def _recover(out: Path, name: str) -> None:
    """Finish a swap that a crash interrupted: ``DIR/.<stage>.old`` is the previous stage folder
    while the new one moves in; it goes back unless ``DIR/<stage>/`` holds a finished stage."""
    final, old = out / name, out / f".{name}.old"
    shutil.rmtree(out / f".{name}.failed", ignore_errors=True)  # an error folder not swapped in
    if not old.exists():
        return
    if _read_json(final / MARKER) is None:
        if final.exists():
            shutil.rmtree(final)
        os.replace(old, final)
    else:
        shutil.rmtree(old, ignore_errors=True)


def _swap_in(new: Path, final: Path, old: Path) -> None:
    """Put the folder ``new`` in the place of ``final``; the previous ``final`` waits in ``old``
    (deleted by the caller once the new folder is complete, restored by :func:`_recover`)."""
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(new, final)


def _record_failure(name: str, out: Path, text: str, duration: float) -> dict:
    """Write a failed stage's traceback; return its run status."""
    final, work, old = out / name, out / f".{name}.partial", out / f".{name}.old"
    first = text.splitlines()[0]
    if _read_json(final / MARKER) is not None:  # a forced rerun failed: the finished stage stays
        _atomic_write(work / ERROR, text)
        return {"status": "failed", "duration_s": duration,
                "error": f"{first} (the finished {name}/ from before is kept; traceback in .{name}.partial/{ERROR})"}
    failed = out / f".{name}.failed"
    shutil.rmtree(failed, ignore_errors=True)
    failed.mkdir(parents=True)
    _atomic_write(failed / ERROR, text)
    _swap_in(failed, final, old)
    shutil.rmtree(old, ignore_errors=True)
    return {"status": "failed", "duration_s": duration, "error": first}


def _run_one(name: str, out: Path, cfg: dict, size: str, seed: int, config: StudyConfig, progress: bool,
             force: bool = False) -> dict:
    final, work, old = out / name, out / f".{name}.partial", out / f".{name}.old"
    work_cfg = _read_json(work / ".config.json") if work.exists() else None
    if work.exists() and (work_cfg != cfg or not STAGES[name].resume_work):
        shutil.rmtree(work)
    # the stage's finished executor units, kept across interrupted runs with the same settings
    # and the same inputs (the markers of the stages it depends on)
    kept = out / f".{name}.units"
    if force:  # recompute: nothing from an earlier attempt
        shutil.rmtree(kept, ignore_errors=True)
    identity = {"config": cfg, "inputs": {d: _read_json(out / d / MARKER) for d in STAGES[name].depends}}
    work.mkdir(parents=True, exist_ok=True)
    (work / ERROR).unlink(missing_ok=True)  # a previous attempt's traceback
    _write_json(work / ".config.json", cfg)
    t0 = time.perf_counter()
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    try:
        with record_units() as maps, resume_units(kept, identity):
            result, md = STAGE_FUNCS[name](StageContext(work=work, out_dir=out, size=size, seed=seed,
                                                        config=config, progress=progress))
        duration = time.perf_counter() - t0
        _write_json(work / UNITS, {"stage": name, "duration_s": duration, "maps": maps})
        _write_json(work / "result.json", result)
        _atomic_write(work / "section.md", _rel_images(md, name) + _figure_links(work, md, name) + "\n")
        (work / ".config.json").unlink()
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # the stage failed: record it, keep the others going
        duration = time.perf_counter() - t0
        text = (f"stage {name!r} failed after {duration:.1f} s: {type(exc).__name__}: {exc}\n\n"
                + traceback.format_exc())
        fatal = isinstance(exc, OSError) and exc.errno in _FATAL_ERRNOS
        try:
            status = _record_failure(name, out, text, duration)
        except OSError:
            if not fatal:
                raise
        if fatal:  # a full or read-only disk fails every later stage too: stop the run
            raise
        return status
    _swap_in(work, final, old)
    shutil.rmtree(kept, ignore_errors=True)  # before the marker: a finished stage leaves no kept units
    marker = {**cfg, "status": "done", "started": started, "duration_s": duration,
              "files": sorted(p.name for p in final.iterdir() if not p.name.startswith("."))}
    _write_json(final / MARKER, marker)  # marks the stage finished
    shutil.rmtree(old, ignore_errors=True)  # LAST: the previous stage folder
    return {"status": "done", "duration_s": duration}


def reproduce(out_dir: str | os.PathLike = "results", size: str = "full", seed: int = 0,
              stages: Sequence[str] | str | None = None, force: bool = False, progress: bool = True, *,
              params: Mapping[str, Mapping[str, Any]] | None = None, executor=None) -> dict[str, Any]:
    """Run the selected stages (module docstring) into ``out_dir``; rebuild ``results.json`` and
    ``report.md``; return the ``results.json`` dict (its ``"stages"`` holds every stage's
    status and duration, ``"ok"`` whether every selected stage finished).

    Args:
        out_dir: output folder (created).
        size: ``"full"`` (about 2 h 30 min on 2 cores), ``"quick"`` (about 10 min) or ``"tiny"``
            (tests): :data:`~sa_gym.evaluation.presets.SIZES`, the same for every stage.
        seed: master seed of every stage (recorded in the markers).
        stages: subset of :data:`STAGES` (names or a comma-separated string; default all).
            An unfinished dependency of a selected stage is added.
        force: recompute the selected stages even when finished; needed when a stage's marker
            holds other settings (else ``ValueError``).
        progress: tqdm bars (over the stages, and the stages' own).
        params: per stage, settings changed from the size's (:func:`stage_settings`; recorded
            in the marker), e.g. ``{"guidance": {"n_novices": 40}}``; each value is checked
            against the setting's type (:func:`check_setting`).
        executor: where the stages' independent units run (:mod:`sa_gym.executors`: the paper
            tables' fits, the segmentations, assistance cells, guidance novices, the
            introspection study's fits and loop runs, RL conditions x seeds); ``None``: each
            stage's local default (:func:`~sa_gym.executors.default_executor`). No result
            depends on it; it is not recorded in the markers.

    Raises:
        ValueError: bad arguments, or a finished stage with other settings without ``force``.
        DirectoryBusyError: another live run holds ``out_dir`` (nothing was touched).
        KeyboardInterrupt: re-raised after the report is rebuilt (the interrupted stage has no
            marker; re-running resumes).
    """
    size = check_size(size)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative integer.")
    seed = int(seed)
    selected = _parse_stages(stages)
    params = dict(params or {})
    bad = [k for k in params if k not in STAGES]
    if bad:
        raise ValueError(f"params has unknown stages {bad}; choose from {list(STAGES)}.")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = {}
    for n in STAGES:
        known = _config_class(n).field_names()
        changes = {k: check_setting(n, k, v) if k in known else v for k, v in dict(params.get(n, {})).items()}
        try:
            settings[n] = stage_settings(n, size, seed, **changes)
        except TypeError as exc:
            raise TypeError(f"params[{n!r}]: {exc}") from None
    configs = {n: _stage_config(n, size, seed, settings[n]) for n in STAGES}
    # executor=None keeps the enclosing block's executor (``sa-gym reproduce --executor ray`` sets it)
    chosen = use_executor(executor) if executor is not None else contextlib.nullcontext()
    with lock_directory(out), watched_workers(), chosen:  # one run per out_dir; no orphans
        return _reproduce_locked(out, configs, settings, size, seed, selected, force, progress)


def _reproduce_locked(out: Path, configs: Mapping[str, dict], settings: Mapping[str, StudyConfig], size: str,
                      seed: int, selected: list[str], force: bool, progress: bool) -> dict[str, Any]:
    for n in STAGES:
        _recover(out, n)

    def finished(n):
        m = _read_json(out / n / MARKER)
        return m is not None and {k: m.get(k) for k in configs[n]} == configs[n]

    for n in list(selected):  # unfinished dependencies run first
        for d in STAGES[n].depends:
            if d not in selected and not finished(d):
                selected.append(d)
    selected = [s for s in STAGES if s in selected]
    if not force:
        clash = []
        for n in selected:
            m = _read_json(out / n / MARKER)
            if m is not None and not finished(n):
                older = (f", written by another sa_gym version (schema {m.get('schema_version')!r})"
                         if m.get("schema_version") != SCHEMA_VERSION else "")
                differ = _differing_settings(m.get("params"), configs[n]["params"])
                clash.append(f"{n} (finished with size={m.get('size')!r}, seed={m.get('seed')!r}{older}"
                             f"{'; settings that differ: ' + differ if differ else ''})")
        if clash:
            raise ValueError(f"{out} holds finished stages with other settings: {', '.join(clash)}; "
                             f"pass force=True (--force) to recompute them, or use another out_dir.")

    run_status: dict[str, dict] = {}
    from tqdm.auto import tqdm

    bar = tqdm(selected, desc="reproduce", unit="stage", disable=not progress)
    try:
        for n in bar:
            bar.set_postfix_str(n)
            if finished(n) and not force:
                run_status[n] = {"status": "reused"}
                continue
            failed_deps = [d for d in STAGES[n].depends if not finished(d)]
            if failed_deps:
                run_status[n] = {"status": "skipped", "error": f"needs {failed_deps}, which did not finish"}
                continue
            run_status[n] = {"status": "running"}
            run_status[n] = _run_one(n, out, configs[n], size, seed, settings[n], progress, force)
    except KeyboardInterrupt:
        for n, s in run_status.items():
            if s["status"] == "running":
                s["status"] = "interrupted"
        build_report(out, run_status, size=size)
        raise
    finally:
        bar.close()
    results = build_report(out, run_status, size=size)
    results["ok"] = all(run_status[n]["status"] in ("done", "reused") for n in selected)
    return results


# --------------------------------------------------------------------------------------------
# results.json and report.md
_VERSION_PACKAGES = ("sa_gym", "numpy", "scipy", "scikit-learn", "mujoco", "gymnasium", "gymnasium-robotics",
                     "torch", "stable-baselines3", "matplotlib", "tqdm")


def _units_summary(path: Path) -> dict[str, Any] | None:
    """A stage's units (``units.json``): how many, their summed and longest durations, the time
    of its maps from start to last result, and the rest of the stage (the driver's share)."""
    rec = _read_json(path)
    if rec is None:
        return None
    secs = [t for m in rec["maps"] for t in m["unit_s"] if t is not None]
    mapped = sum(m["wall_s"] for m in rec["maps"])
    return {"units": sum(m["units"] for m in rec["maps"]), "maps": len(rec["maps"]),
            "unit_seconds": sum(secs), "longest_unit_s": max(secs, default=None), "map_wall_s": mapped,
            "driver_s": max(rec["duration_s"] - mapped, 0.0)}


def _units_cell(units: Mapping[str, Any] | None) -> str:
    if not units or not units["units"]:
        return "-"
    longest = units["longest_unit_s"]
    return f"{units['units']}, {units['unit_seconds']:.0f}, {'-' if longest is None else format(longest, '.0f')}"


def machine_facts() -> dict[str, Any]:
    """Cores, Python, platform and the versions of the packages the results depend on."""
    versions = {}
    for pkg in _VERSION_PACKAGES:
        try:
            versions[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            versions[pkg] = None
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count()
    return {"cpu_count": os.cpu_count(), "usable_cores": usable, "python": platform.python_version(),
            "platform": platform.platform(), "machine": platform.machine(), "packages": versions}


def build_report(out_dir: str | os.PathLike, run_status: Mapping[str, Mapping] | None = None, *,
                 size: str | None = None) -> dict[str, Any]:
    """Rebuild ``results.json`` and ``report.md`` of ``out_dir`` from its stage folders (atomic
    writes) and return the ``results.json`` dict. ``run_status``: this run's statuses
    (``reused``, ``skipped``, ``interrupted`` ...) shown beside what the folders say."""
    out = Path(out_dir)
    run_status = dict(run_status or {})
    results: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "table1": None, "table2": None, "table3": None,
                               "fig2": None, "assistance": None, "segmentation": None, "guidance": None,
                               "introspection": None, "rl": None, "demos": None}
    stages, sections = {}, []
    for name, st in STAGES.items():
        disk = stage_status(out, name)
        this = run_status.get(name, {})
        status = {"status": disk["status"], "this_run": this.get("status", "not selected"),
                  "duration_s": disk.get("duration_s", this.get("duration_s")),
                  "size": disk.get("size"), "seed": disk.get("seed"), "error": disk.get("error", this.get("error"))}
        units = _units_summary(out / name / UNITS) if disk["status"] == "done" else None
        if units is not None:
            status["timings"] = units
        stages[name] = status
        if disk["status"] == "done":
            res = _read_json(out / name / "result.json") or {}
            if name == "paper_tables":
                for k in ("table1", "table2", "table3", "fig2"):
                    results[k] = res.get(k)
            else:
                results[name] = res
            md_path = out / name / "section.md"
            body = md_path.read_text() if md_path.exists() else "(no section)"
        elif disk["status"] == "failed":
            body = f"**FAILED**: {disk['error']} (traceback in [`{name}/{ERROR}`]({name}/{ERROR}))."
        else:
            body = f"**not run** ({status['this_run']}{': ' + status['error'] if status['error'] else ''})."
        dur = "-" if status["duration_s"] is None else f"{status['duration_s']:.1f} s"
        changed = changed_settings(name, disk) if disk["status"] == "done" else {}
        if changed:
            status["changed_settings"] = changed
        note = ("; changed from the size: " + ", ".join(f"`{k}` = {_format_setting(v)}" for k, v in changed.items())
                if changed else "")
        sections.append(f"## {st.title} (`{name}`)\n\nStatus: **{disk['status']}** (this run: "
                        f"{status['this_run']}); duration {dur}; size {status['size'] or '-'}, seed "
                        f"{status['seed'] if status['seed'] is not None else '-'}{note}.\n\n{body.strip()}\n")
    results["stages"] = stages
    results["machine"] = machine_facts()
    results["generated"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    _write_json(out / "results.json", results)

    m = results["machine"]
    rows = "\n".join(
        f"| `{n}` | {s['status']} | {s['this_run']} | "
        f"{'-' if s['duration_s'] is None else format(s['duration_s'], '.1f')} | {_units_cell(s.get('timings'))} | "
        f"{s['size'] or '-'} | {(s['error'] or '').replace('|', '/')[:120]} |" for n, s in stages.items())
    total = sum(s["duration_s"] or 0.0 for s in stages.values() if s["status"] == "done")
    pkgs = ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v)
    md = (f"# sa_gym reproduction report\n\nGenerated {results['generated']} by `sa-gym reproduce`"
          f"{' (size ' + size + ')' if size else ''}. Numbers labelled *paper* are the published ones, "
          f"copied for comparison; every other number and figure was computed by this run from data it "
          f"produced. Machine-readable results: [`results.json`](results.json).\n\n"
          f"## Stages\n\n| stage | status | this run | duration (s) | units: count, sum, longest (s) | size | error |\n"
          f"|---|---|---|---|---|---|---|\n{rows}\n\nTotal computing time of the finished stages: {total:.0f} s. "
          f"Units are what the stage ran on its executor (the rest ran on the driver); each one's "
          f"duration is in `<stage>/{UNITS}`, and `scripts/project_scaling.py` projects the run onto "
          f"a cluster from them.\n\n"
          f"## Machine\n\n{m['usable_cores']} usable cores ({m['cpu_count']} CPUs), Python {m['python']}, "
          f"{m['platform']}.\n\nPackages: {pkgs}.\n\n" + "\n".join(sections))
    _atomic_write(out / "report.md", md)
    return results
