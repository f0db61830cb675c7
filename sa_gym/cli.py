"""The ``sa-gym`` command line: thin wrappers around library functions.

    sa-gym envs                              list the registered environment ids
    sa-gym rollout ID [--episodes N] ...     run random or scripted rollouts, print a summary
    sa-gym collect [--scenario S --tasks ...] record demonstrations of simulated operators
    sa-gym map SCENARIO --out PNG            draw a scenario with its semantic components
    sa-gym evaluate TARGET [--size S]        the studies: table1|table2|table3|fig2|all (Gao et al.),
                                             segmentation|guidance (excavator), introspection
    sa-gym train excavator|indoor [--guidance hint|none] ...   stable-baselines3 novices
    sa-gym assist-eval [--size S]            task-aware assistance: operators x latency x policy
    sa-gym reproduce [--size S] [--out DIR]  the whole pipeline: report.md, results.json, figures
    sa-gym bench [--seconds S] [--out F.json] steps/s of every id against reference envs
    sa-gym study run PROTOCOL --participant ID [--simulated PROFILE]   one participant of a user study
    sa-gym study report DIR                  statistics and box plots over a study's participants
    sa-gym teleop ID [--device ...]          drive an env yourself in a live window, recorded
    sa-gym replay FILE.npz [--video OUT]     play a recording back in the window or as a video
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import os
import signal
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from sa_gym._io import check_writable, format_table  # noqa: F401 (both part of this module's API)


def _cmd_envs(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import sa_gym

    rows = []
    for env_id in sa_gym.ENV_IDS:
        spec = gym.spec(env_id)
        kwargs = ", ".join(f"{k}={v!r}" for k, v in spec.kwargs.items())
        rows.append((env_id, str(spec.max_episode_steps), kwargs))
    print(format_table(("id", "max steps", "arguments"), rows))
    return 0


def _cmd_rollout(args: argparse.Namespace) -> int:
    from sa_gym.rollout import rollout_summary, run_rollouts

    env_kwargs = {}
    if args.save_frame and Path(args.save_frame).suffix.lower() == ".png":
        check_writable(args.save_frame)
    if args.scenario:
        env_kwargs["scenario"] = args.scenario
    if args.task:
        env_kwargs["task"] = args.task
    results = run_rollouts(
        args.env_id,
        episodes=args.episodes,
        seed=args.seed,
        policy=args.policy,
        profile=args.profile,
        max_steps=args.max_steps,
        env_kwargs=env_kwargs,
        progress=not args.no_progress,
        save_frame=args.save_frame,
    )
    header, rows, totals = rollout_summary(results)
    print(format_table(header, rows))
    print(totals)
    if args.save_frame:
        print(f"last frame written to {args.save_frame}")
    return 0


def _cmd_collect(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sa_gym.data import format_summary
    from sa_gym.data.collect import collect_demonstrations, collect_paper_dataset

    out = Path(args.out)
    if out.suffix != ".npz":
        raise ValueError(f"--out {args.out!r} must end in .npz (a compressed demonstration file)")
    check_writable(out)  # before minutes of recording, not after
    check_free_space(out)
    if args.scenario is None and args.tasks is None:
        # the paper's collection: DC/OI/WF/OB on office, WI/RD/GC on cluttered
        ds = collect_paper_dataset(seed=args.seed, episodes_per_task=args.episodes, profile=args.profile,
                                   progress=not args.no_progress)
    else:
        tasks = args.tasks or ("DC,OI,WF,OB" if (args.scenario or "office") == "office" else "WI,RD,GC")
        ds = collect_demonstrations(args.scenario or "office", tasks, args.episodes, args.profile, args.seed,
                                    progress=not args.no_progress)
    ds.save(out)
    print(format_summary(ds.summary()))
    print(f"{len(ds)} episodes, {ds.total_steps} way points written to {out}")
    return 0


def _cmd_map(args: argparse.Namespace) -> int:
    from sa_gym.envs.indoor.mapview import save_scenario_figure

    if Path(args.out).suffix.lower() != ".png":
        raise ValueError(f"--out {args.out!r} must end in .png (the map is written as a PNG image)")
    print(f"map written to {save_scenario_figure(args.scenario, args.out, labels=not args.no_labels)}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from sa_gym.bench import bench_envs, format_bench
    from sa_gym.bench.envs import bench_results, check_results_path, missing_references, write_results
    from sa_gym.envs._params import real

    seconds = real("--seconds", args.seconds, low=0.0, low_open=True, high=3600.0,
                   fix="seconds of measuring per env, e.g. --seconds 3")
    out = None if args.out is None else check_results_path(args.out)
    if args.vector:
        from sa_gym.training.vec import format_vector_results, vector_results

        results, kind = vector_results(seconds=seconds / 6.0, ppo=not args.no_ppo), "vector"
        print(format_vector_results(results))
    else:
        rows = bench_envs(seconds=seconds, include_references=not args.no_references)
        results, kind = bench_results(rows, seconds, not args.no_references), "envs"
        print(format_bench(rows))
        missing = [] if args.no_references else missing_references()
        if missing:
            print(f"reference envs skipped, not installed here: {', '.join(missing)} "
                  '(pip install "sa_gym[bench]" adds them)')
    if out is not None:
        print(f"figures written to {write_results(out, kind, results)}")
    return 0


#: ``sa-gym evaluate`` targets
EVALUATE_TARGETS = ("table1", "table2", "table3", "fig2", "all", "segmentation", "guidance", "introspection")


def load_or_collect_demos(path: str | os.PathLike, seed: int = 0, progress: bool = True):
    """Load the demonstrations at ``path`` (a ``.npz``); if it does not exist, collect the
    paper's dataset (``collect_paper_dataset(seed)``: 12 expert trajectories per task type)
    and save it there first."""
    from sa_gym.data import DemoDataset
    from sa_gym.data.collect import collect_paper_dataset

    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"--demos {str(path)!r} must be a .npz demonstration file")
    if path.exists():
        return DemoDataset.load(path)
    check_writable(path)  # before the collection, not after
    ds = collect_paper_dataset(seed=seed, progress=progress)
    ds.save(path)
    print(f"collected {len(ds)} episodes ({ds.total_steps} way points) into {path}")
    return ds


def _cmd_evaluate(args: argparse.Namespace) -> int:
    """Prints the Markdown tables, writes them to ``--out`` (an interrupted run resumes with
    the units it had finished)."""

    def kept(**inputs):
        return _kept_units(args.out, f"evaluate-{args.target}", {"size": args.size, "seed": args.seed, **inputs})

    if args.target == "segmentation":  # excavator VGP-NBC segmentation (no indoor demos needed)
        from sa_gym.evaluation import segmentation as sg

        # tuning seed ``seed``, evaluation seed ``seed + 1``
        with kept():
            res = sg.evaluate_segmentation(args.out, args.size, eval_seed=args.seed + 1, tuning_seed=args.seed,
                                           progress=not args.no_progress)
        print(sg.format_markdown(res))
        print(f"written to {Path(args.out) / 'segmentation.json'} and {Path(args.out) / 'segmentation.md'}")
        return 0
    if args.target == "guidance":  # excavator guidance study with scripted novices (Fig. 8)
        from sa_gym.evaluation import guidance as gd

        with kept():
            res = gd.guidance_study(args.out, args.size, seed=args.seed, progress=not args.no_progress)
        print(gd.format_markdown(res))
        print(f"written to {Path(args.out) / 'guidance.json'} and {Path(args.out) / 'guidance.md'}")
        return 0
    if args.target == "introspection":  # unknown-task scores, Table 3 ablation, active-learning loop
        from sa_gym.evaluation import introspection as it

        with kept():
            res = it.run_introspection(args.out, size=args.size, seed=args.seed, progress=not args.no_progress)
        print(it.format_markdown(res))
        print(f"written to {Path(args.out) / 'introspection.json'} and {Path(args.out) / 'introspection.md'}")
        return 0
    import hashlib

    from sa_gym.evaluation import paper_tables as pt

    out = Path(args.out)
    demos = Path(args.demos) if args.demos else out / "demos.npz"
    ds = load_or_collect_demos(demos, seed=args.seed, progress=not args.no_progress)
    cfg = pt.EvalConfig.preset(args.size, progress=not args.no_progress)
    with kept(demos_sha256=hashlib.sha256(demos.read_bytes()).hexdigest()):  # the units of these demonstrations
        if args.target == "all":
            pt.run_all(ds, seed=args.seed, config=cfg, out_dir=out)
        else:
            result = getattr(pt, args.target)(ds, seed=args.seed, config=cfg, out_dir=out)
    if args.target == "all":
        print((out / "report.md").read_text(encoding="utf-8"))
        print(f"results written to {out / 'results.json'} and {out / 'report.md'}")
        return 0
    fmt = getattr(pt, f"format_{args.target}")
    print(fmt(result))
    print(f"written to {out / (args.target + '.json')} and {out / (args.target + '.md')}")
    return 0


def _int_list(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers") from None


def _cmd_train(args: argparse.Namespace) -> int:
    """Prints a per-seed table and where the files are."""
    import json
    import pickle

    from sa_gym.training import format_summary, train
    from sa_gym.training.recipes import TASK_RECIPES

    recipe = TASK_RECIPES.get(args.task, args.task)
    if args.seed_list is not None and args.seeds is not None:
        raise ValueError("give either --seeds N or --seed-list 0,1,..., not both")
    seeds = args.seed_list if args.seed_list is not None else list(range(args.seeds if args.seeds is not None else 5))
    wrapper_kwargs = {}
    if args.hint_mode is not None:
        wrapper_kwargs["mode"] = args.hint_mode
    if args.structure is not None:
        if args.guidance != "hint":
            raise ValueError(f"--structure is for --guidance hint, not --guidance {args.guidance}")
        with open(args.structure, "rb") as f:  # a pickled TaskStructure the user made (trusted file)
            wrapper_kwargs["structure"] = pickle.load(f)
    assistance_kwargs = {}
    if args.recognizer is not None:
        if args.assistance != "blend":
            raise ValueError(f"--recognizer is for --assistance blend, not --assistance {args.assistance}")
        with open(args.recognizer, "rb") as f:  # a pickled TaskRecognizer the user made (trusted file)
            assistance_kwargs["recognizer"] = pickle.load(f)
    try:
        env_kwargs = json.loads(args.env_kwargs) if args.env_kwargs else None
    except json.JSONDecodeError as exc:
        raise ValueError(f"--env-kwargs {args.env_kwargs!r} is not valid JSON ({exc}); give a JSON object, "
                         "e.g. '{\"control_hz\": 10}'") from None
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"--env-kwargs {args.env_kwargs!r} must be a JSON object")
    out = args.out or str(Path("runs") / f"{Path(str(recipe)).stem}_{args.guidance}_{args.assistance}")
    summary = train(recipe, env_id=args.env_id, guidance=args.guidance, assistance=args.assistance, seeds=seeds,
                    total_timesteps=args.steps, out_dir=out, progress=not args.no_progress,
                    env_kwargs=env_kwargs, wrapper_kwargs=wrapper_kwargs or None,
                    assistance_kwargs=assistance_kwargs or None, n_envs=args.n_envs,
                    eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                    vec_env=args.vec_env)
    print(format_summary(summary))
    print(f"models, curves and logs in {out}/seed_<s>/; summary in {out}/summary.json")
    return 0


def _cmd_assist_eval(args: argparse.Namespace) -> int:
    from sa_gym.evaluation import assistance as ae

    changes: dict[str, int] = {}
    if args.seeds is not None:
        changes["n_seeds"] = args.seeds
    if args.jobs is not None:
        changes["n_jobs"] = args.jobs
    cfg = ae.AssistEvalConfig.preset(args.size, **changes)
    with _kept_units(args.out, "assist-eval", cfg.to_dict()):
        result = ae.evaluate_assistance(cfg, out_dir=args.out, progress=not args.no_progress)
    print(ae.format_assistance(result))
    out = Path(args.out)
    print(f"written to {out / 'assist_eval.md'}, {out / 'assist_eval.json'} and {out / 'assist_eval.png'}")
    return 0


@contextlib.contextmanager
def _kept_units(out: str | os.PathLike, command: str, settings: Mapping[str, Any]):
    """The command's finished executor units kept in ``OUT/.<command>.units/`` while it runs
    (:func:`~sa_gym.executors.resume_units`): run again after an interruption with the same
    settings, it resumes with them; the folder goes once the command's results are written."""
    import shutil

    from sa_gym.executors import resume_units

    with resume_units(Path(out) / f".{command}.units", {"settings": settings}) as kept:
        yield kept
    shutil.rmtree(kept, ignore_errors=True)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    """0 when every selected stage finished, 1 otherwise."""
    from sa_gym.reproduce import reproduce

    from sa_gym.reproduce import check_setting

    chosen = None if args.stages is None else {s.strip() for s in args.stages.split(",")}
    params: dict[str, dict] = {}
    for stage, field, value in args.settings:
        if chosen is not None and stage not in chosen:
            raise ValueError(f"--set {stage}.{field}: the {stage} stage is not among --stages {args.stages}; "
                             f"add it there or drop the --set")
        try:
            params.setdefault(stage, {})[field] = check_setting(stage, field, value)
        except ValueError as exc:
            raise ValueError(f"--set: {exc}") from None
    res = reproduce(args.out, args.size, seed=args.seed, stages=args.stages, force=args.force,
                    progress=not args.no_progress, params=params)
    failed = [n for n, s in res["stages"].items() if s["this_run"] not in ("done", "reused", "not selected")]
    print(f"report: {Path(args.out) / 'report.md'}; results: {Path(args.out) / 'results.json'}")
    for n, s in res["stages"].items():
        print(f"  {n:13s} {s['this_run']:12s} {'' if s['duration_s'] is None else format(s['duration_s'], '.1f') + ' s'}"
              f"{'  ' + s['error'] if s['error'] and s['this_run'] != 'reused' else ''}")
    if failed:
        print(f"failed or skipped stages: {', '.join(failed)}", file=sys.stderr)
    return 0 if res["ok"] else 1


def _cmd_study(args: argparse.Namespace) -> int:
    if args.study_command == "run":
        from sa_gym.study.protocol import load_protocol
        from sa_gym.study.runner import run_participant

        proto = load_protocol(args.protocol)
        out = Path(args.out) if args.out else Path("studies") / proto.name
        res = run_participant(proto, args.participant, out, simulated=args.simulated, index=args.index,
                              device=args.device, layout=args.layout, progress=not args.no_progress)
        rows = [(t["id"], t.get("task", "-"), *(_study_cell(t["metrics"].get(m)) for m in _study_columns(proto)))
                for t in res["trials"]]
        print(format_table(("trial", "task", *_study_columns(proto)), rows))
        print(f"participant {args.participant}: order {' -> '.join(res['order'])}; "
              f"{'complete' if res['complete'] else 'incomplete'}; written to {out / args.participant}")
        return 0
    from sa_gym.study.report import format_report, study_report

    rep = study_report(args.dir, alpha=args.alpha, figures=not args.no_figures)
    print(format_report(rep))
    print(f"written to {Path(args.dir) / 'report.md'} and {Path(args.dir) / 'report.json'}")
    return 0


def _study_columns(proto) -> tuple[str, ...]:
    return (("success", "completion_time", "n_actions", "n_errors") if proto.kind == "excavator"
            else ("success", "time_s", "collisions", "effort"))


def _study_cell(v) -> str:
    return "-" if v is None else (str(v) if isinstance(v, (bool, int)) else f"{v:.1f}")


def check_free_space(path: str | os.PathLike, min_free: int = 2**20) -> None:
    """``OSError(ENOSPC)`` naming ``path`` when less than ``min_free`` bytes are free in its
    folder: a full disk is found before a long recording (an almost full one only when the
    file is written)."""
    import shutil

    if shutil.disk_usage(Path(path).parent).free < min_free:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def describe_os_error(exc: OSError, outputs: Sequence[str | os.PathLike | None] = ()) -> str:
    """One line for an operating-system error: the user's path and the reason. ``outputs`` are
    the paths the user gave for output; an error on a file in one of them (or on a temporary
    file beside one) names the user's path, not the file."""
    reason = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        reason += " (free some space or write elsewhere)"
    elif exc.errno in (errno.EEXIST, errno.ENOTDIR):
        reason += " (a file stands where a folder is needed)"
    paths = _error_paths(exc)
    out = _output_of(exc, outputs)
    if out is None and not paths and outputs:  # e.g. ENOSPC from write(): no file named
        out = next((Path(o) for o in outputs if o is not None), None)
    if out is not None:
        return f"{out}: {reason}"
    return f"{paths[0]}: {reason}" if paths else reason


def _error_paths(exc: OSError) -> list[str]:
    return [os.fsdecode(p) for p in (exc.filename, exc.filename2) if p is not None]


def _output_of(exc: OSError, outputs: Sequence[str | os.PathLike | None]) -> Path | None:
    """The output path (of ``outputs``) that the error's file is, is in, or is a temporary
    file beside; ``None`` when the error names no such file."""
    for out in (Path(o) for o in outputs if o is not None):
        out_abs = Path(os.path.abspath(out))
        beside = (f".{out_abs.name}.", f"{out_abs.name}.", "tmp")  # temporary files, probes
        for p in _error_paths(exc):
            p_abs = Path(os.path.abspath(p))
            if p_abs == out_abs or out_abs in p_abs.parents or p_abs in out_abs.parents or (
                    p_abs.parent == out_abs.parent and p_abs.name.startswith(beside)):
                return out  # the output, a file in it, a folder on its way or a temporary file
    return None


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[list[int]]:
    """Inside the block, SIGTERM raises ``KeyboardInterrupt`` (the run cleans up and says how to
    resume, as after Ctrl-C); the yielded list receives the signal number."""
    received: list[int] = []

    def handler(signum, frame):
        received.append(signum)
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield received
        return
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, previous)


def build_parser() -> argparse.ArgumentParser:
    import sa_gym

    parser = argparse.ArgumentParser(prog="sa-gym", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"sa-gym {sa_gym.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("envs", help="list the registered environment ids")
    p.set_defaults(func=_cmd_envs)

    p = sub.add_parser("rollout", help="run rollouts of an environment and print a summary")
    p.add_argument("env_id", help="a registered id, e.g. sa_gym/IndoorTeleop-v0 (see `sa-gym envs`)")
    p.add_argument("--episodes", type=int, default=3, help="number of episodes (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    p.add_argument("--policy", choices=("random", "scripted"), default="scripted",
                   help="random actions or the scripted simulated operator (default scripted)")
    p.add_argument("--profile", default="expert", help="operator profile for --policy scripted (default expert)")
    p.add_argument("--max-steps", type=int, default=None, help="cap on steps per episode")
    p.add_argument("--scenario", default=None, help="override the scenario (bundled name or JSON path)")
    p.add_argument("--task", default=None, help="override the task type (e.g. DC, OI, WF)")
    p.add_argument("--save-frame", default=None, metavar="PNG", help="write the last frame to this PNG")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_rollout)

    p = sub.add_parser("collect", help="record demonstrations of simulated operators to a .npz dataset")
    p.add_argument("--scenario", default=None,
                   help="office, cluttered or a scenario JSON (default: the paper's collection on both)")
    p.add_argument("--tasks", default=None, help="comma-separated task codes, e.g. DC,OI,WF,OB")
    p.add_argument("--episodes", type=int, default=12, help="episodes per task type (default 12, as the paper)")
    p.add_argument("--profile", default="expert", help="operator profile (default expert)")
    p.add_argument("--seed", type=int, default=0, help="collection seed (default 0)")
    p.add_argument("--out", default="demos/paper.npz", help="output file (default demos/paper.npz)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_collect)

    p = sub.add_parser("map", help="draw a scenario's map with its semantic components (PNG)")
    p.add_argument("scenario", help="office, cluttered or a scenario JSON path")
    p.add_argument("--out", default=None, help="output PNG (default <scenario>.png)")
    p.add_argument("--no-labels", action="store_true", help="no component labels")
    p.set_defaults(func=_cmd_map)

    add_evaluate_parser(sub)
    add_train_parser(sub)
    add_assist_eval_parser(sub)
    add_reproduce_parser(sub)
    add_study_parser(sub)
    add_teleop_parser(sub)
    add_replay_parser(sub)

    p = sub.add_parser("bench", help="single-env steps/s of every id against reference envs")
    p.add_argument("--seconds", type=float, default=3.0, help="measuring time per env (default 3)")
    p.add_argument("--no-references", action="store_true", help="skip the gymnasium reference envs")
    p.add_argument("--vector", action="store_true",
                   help="the native vector env figures instead: vs SyncVectorEnv and PointMaze, PPO native vs "
                        "DummyVecEnv, scaling by N and threads, the physics + laser floor (--seconds / 6 per chunk)")
    p.add_argument("--no-ppo", action="store_true", help="with --vector: skip the PPO figure (imports torch)")
    p.add_argument("--out", default=None, metavar="FILE.json",
                   help="also write the figures to this JSON file, with the machine they were measured on "
                        "(CPU, cores, SIMD level, package versions); written atomically at the end")
    p.set_defaults(func=_cmd_bench)
    return parser


def add_evaluate_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``evaluate`` on ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    p = subparsers.add_parser(
        "evaluate", help="the paper's evaluation protocols (Gao et al. 2016 Tables 1-3, Fig. 2)",
        description="Tables 1-3 and Fig. 2 of Gao et al. 2016 on our demonstrations, with the "
                    "paper's published numbers beside ours (JSON + Markdown, PNG).")
    p.add_argument("target", choices=EVALUATE_TARGETS, help="which table/figure (all: every one plus "
                   "results.json and report.md)")
    p.add_argument("--demos", default=None, metavar="PATH",
                   help="demonstrations .npz (collected with the paper's defaults if missing; "
                        "default OUT/demos.npz)")
    p.add_argument("--out", default="results", metavar="DIR", help="output directory (default results)")
    add_size_arguments(p, "paper tables: 4 trajectories per task and smaller model-selection grids; "
                          "segmentation: 2 demonstrations per variant, no tuning search; guidance: 2 demonstrations, "
                          "the default segmenter, no oracle (minutes)")
    p.add_argument("--seed", type=int, default=0, help="seed of splits and models (and collection)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_arguments(p)
    p.set_defaults(func=_cmd_evaluate)
    return p


def add_train_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``train`` on ``subparsers``; imports neither stable-baselines3 nor torch."""
    from sa_gym.training.envs import ASSISTANCE_WRAPPERS, GUIDANCE_WRAPPERS
    from sa_gym.training.recipes import TASK_RECIPES

    p = subparsers.add_parser(
        "train", help="train simulated novices (PPO) with or without guidance / assistance",
        description="Train a stable-baselines3 recipe on several seeds; writes models, learning curves "
                    "(success rate and return vs env steps), SB3 logs and summary.json. Re-running with the "
                    "same --out skips finished seeds.")
    p.add_argument("task", help=f"{' | '.join(TASK_RECIPES)} (bundled recipes "
                   f"{', '.join(TASK_RECIPES.values())}), another bundled recipe name, or a recipe .json path")
    p.add_argument("--guidance", default="none", choices=sorted(GUIDANCE_WRAPPERS),
                   help="guidance wrapper (hint: SubgoalHintWrapper flash cards; default none)")
    p.add_argument("--assistance", default="none", choices=sorted(ASSISTANCE_WRAPPERS),
                   help="assistance wrapper (default none)")
    p.add_argument("--seeds", type=int, default=None, help="train seeds 0..N-1 (default 5)")
    p.add_argument("--seed-list", type=_int_list, default=None, metavar="S,S,...", help="explicit seeds")
    p.add_argument("--steps", type=int, default=None, help="env steps per seed (default: the recipe's)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default runs/<recipe>_<guidance>_<assistance>)")
    p.add_argument("--env-id", default=None, help="override the recipe's environment id")
    p.add_argument("--env-kwargs", default=None, metavar="JSON",
                   help='extra gym.make arguments merged over the recipe\'s, e.g. \'{"n_cycles": 1}\'')
    p.add_argument("--n-envs", type=int, default=None, help="training envs (default: the recipe's)")
    p.add_argument("--eval-every", type=int, default=None, help="env steps between curve points")
    p.add_argument("--eval-episodes", type=int, default=None, help="evaluation episodes per curve point")
    p.add_argument("--hint-mode", default=None, choices=("pose+levers", "pose", "none"),
                   help="SubgoalHintWrapper mode for --guidance hint (default pose+levers)")
    p.add_argument("--structure", default=None, metavar="PKL",
                   help="pickled TaskStructure for --guidance hint (default: learned by VGP-NBC from 3 "
                        "expert demonstrations, sa_gym.training.default_task_structure)")
    p.add_argument("--recognizer", default=None, metavar="PKL",
                   help="pickled TaskRecognizer for --assistance blend (default: fitted on 6 expert "
                        "doorway-crossing demonstrations, sa_gym.training.default_recognizer)")
    vec = p.add_mutually_exclusive_group()
    vec.add_argument("--vec-env", choices=("auto", "native", "dummy", "subproc"), default="auto",
                     help="the training envs: auto (default: the id's native vector env where it supports the "
                          "run -- guidance none or hint, assistance none or blend, the intent observation, the "
                          "phase_progress shaping -- else DummyVecEnv), native (refuse otherwise), dummy "
                          "(DummyVecEnv) or subproc (SubprocVecEnv)")
    vec.add_argument("--subproc", dest="vec_env", action="store_const", const="subproc", help="--vec-env subproc")
    vec.add_argument("--native", dest="vec_env", action="store_const", const="native", help="--vec-env native")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_arguments(p)
    p.set_defaults(func=_cmd_train)
    return p


def add_assist_eval_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``assist-eval`` on ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    p = subparsers.add_parser(
        "assist-eval", help="does task-aware assistance help? operators x latency x arbitration",
        description="Fit the task recogniser on expert demonstrations, then run scripted operators "
                    "(expert, novice, laggy, noisy) under command latency 0 / 0.3 / 0.6 s with and "
                    "without assistance; success, time, collisions, path length, effort with 95%% "
                    "intervals over seeds (Markdown, JSON, PNG).")
    p.add_argument("--out", default="results/assist", metavar="DIR", help="output directory (default results/assist)")
    add_size_arguments(p, "the expert and the novice at latency 0 and 0.3 s, no assistance vs confidence+safety, "
                          "2 seeds, 3 demonstrations per task (about 2 minutes on 2 cores)")
    p.add_argument("--seeds", type=int, default=None, metavar="N", help="seeds (replicates) per cell")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="worker processes (default 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    add_executor_arguments(p)
    p.set_defaults(func=_cmd_assist_eval)
    return p


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--executor local|ray`` and ``--ray-address auto|HOST:PORT`` (:mod:`sa_gym.executors`):
    where a study's independent units run; :func:`main` makes it the current executor."""
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="where the independent units run: local (this machine, default) or ray (one Ray task "
                        "per unit; pip install \"sa_gym[ray]\"); results are the same")
    p.add_argument("--ray-address", default=None, metavar="auto|HOST:PORT",
                   help="with --executor ray: the cluster to join (default: start a local Ray instance and "
                        "shut it down at the end)")


def executor_context(args: argparse.Namespace) -> contextlib.AbstractContextManager:
    """The block in which ``args``' executor is the current one (nothing for ``local``)."""
    name, address = getattr(args, "executor", "local"), getattr(args, "ray_address", None)
    if name == "local":
        if address is not None:
            raise ValueError(f"--ray-address {address} needs --executor ray")
        return contextlib.nullcontext()
    from sa_gym.executors import make_executor, use_executor

    stack = contextlib.ExitStack()
    stack.enter_context(use_executor(stack.enter_context(make_executor(name, address))))
    return stack


def add_size_arguments(p: argparse.ArgumentParser, quick_help: str) -> None:
    """``--size full|quick|tiny`` (:data:`~sa_gym.evaluation.presets.SIZES`, default full) and
    ``--quick`` (the same as ``--size quick``) on a study's parser: ``args.size``."""
    from sa_gym.evaluation.presets import SIZES

    g = p.add_mutually_exclusive_group()
    g.add_argument("--size", choices=SIZES, default="full",
                   help="study size: full (the documented protocol, default), quick (minutes), tiny (tests)")
    g.add_argument("--quick", dest="size", action="store_const", const="quick", help=f"--size quick: {quick_help}")


def _setting_value(text: str) -> Any:
    """A ``--set`` value: JSON (``10``, ``0.5``, ``true``, ``"x"``, ``[0, 1]``), an inclusive
    integer range ``A..B``, a comma-separated list of such items, or else the text itself."""
    text = text.strip()
    try:
        return json.loads(text)
    except ValueError:
        pass
    if "," in text:  # a list; a range inside it adds its integers
        items: list = []
        for part in (p for p in text.split(",") if p.strip()):
            value = _setting_value(part)
            items += value if isinstance(value, list) and ".." in part else [value]
        return items
    a, sep, b = text.partition("..")
    if sep:
        try:
            lo, hi = int(a), int(b)
        except ValueError:
            pass
        else:
            if hi < lo:
                raise argparse.ArgumentTypeError(f"the range {text!r} is empty; write A..B with A <= B")
            return list(range(lo, hi + 1))
    return text


def stage_setting(item: str) -> tuple[str, str, Any]:
    """``STAGE.SETTING=VALUE`` (``--set`` of ``sa-gym reproduce``) as ``(stage, setting, value)``;
    the stage is checked here, the setting by the stage's settings class."""
    from sa_gym.reproduce import STAGES

    key, sep, text = item.partition("=")
    stage, dot, field = key.strip().partition(".")
    if not sep or not dot or not stage or not field:
        raise argparse.ArgumentTypeError(
            f"{item!r} is not STAGE.SETTING=VALUE (e.g. rl.seeds=0..19 or assistance.n_seeds=10)")
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{item!r} has no value; write {key.strip()}=VALUE")
    if stage not in STAGES:
        raise argparse.ArgumentTypeError(f"{item!r}: {stage!r} is not a stage; the stages are {', '.join(STAGES)}")
    return stage, field, _setting_value(text)


def add_reproduce_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``reproduce [--quick] [--out DIR] [--seed S] [--stages a,b] [--force] [--set S.K=V]`` on
    ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    from sa_gym import reproduce as rp

    p = subparsers.add_parser(
        "reproduce", help="run every study of both papers into DIR (report.md, results.json, figures); resumable",
        description=rp.__doc__.split("\n\n")[0])
    add_size_arguments(p, "every stage at its quick size: about 10 minutes on 2 cores")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--stages", default=None, help=f"comma-separated subset of {','.join(rp.STAGES)}")
    p.add_argument("--force", action="store_true", help="recompute the selected stages even if finished")
    p.add_argument("--set", dest="settings", action="append", type=stage_setting, default=[],
                   metavar="STAGE.SETTING=VALUE",
                   help="change one setting of a stage from the size's (repeatable; recorded in the stage's "
                        "marker), e.g. --set rl.seeds=0..19 --set assistance.n_seeds=10; VALUE is JSON, a "
                        "comma-separated list or an inclusive integer range A..B, checked against the "
                        "setting's type (one value for a list setting is a one-element list: rl.seeds=5 is "
                        "seed 5 alone); a changed finished stage needs --force")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_arguments(p)
    p.set_defaults(func=_cmd_reproduce)
    return p


def _teleop_models(args: argparse.Namespace, kind: str, env_kwargs: dict):
    """The recogniser (indoor ``--assist``) or task structure (excavator ``--hints learned``)
    of a teleop session: from ``--models DIR`` (``recognizer.pkl`` / ``structure.pkl``, fitted
    and saved there first when missing) or fitted on expert demonstrations
    (``sa_gym.training.default_recognizer`` over the scenario's paper tasks,
    ``default_task_structure``)."""
    import pickle

    from sa_gym._io import atomic_write

    if not ((kind == "indoor" and args.assist != "none") or (kind == "excavator" and args.hints == "learned")):
        return None  # nothing to fit (and no need to import the training layer)
    from sa_gym.training import envs as tr

    if kind == "indoor" and args.assist != "none":
        name = "recognizer.pkl"
        scenario = str(env_kwargs.get("scenario", "office"))
        tasks = (env_kwargs["task"],) if env_kwargs.get("task") else (
            ("DC", "OI", "WF", "OB") if scenario == "office" else ("WI", "RD", "GC"))

        def fit():
            print(f"fitting the task recogniser on 6 expert demonstrations of {','.join(tasks)} in {scenario} ...")
            return tr.default_recognizer(0, 6, scenario, tuple(tasks))
    elif kind == "excavator" and args.hints == "learned":
        name = "structure.pkl"

        def fit():
            print("learning the flash cards (VGP-NBC on 3 expert demonstrations) ...")
            return tr.default_task_structure()
    else:
        return None
    if args.models is None:
        return fit()
    path = Path(args.models) / name
    if path.exists():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    model = fit()
    atomic_write(path, pickle.dumps(model))
    print(f"saved {path}")
    return model


def _cmd_teleop(args: argparse.Namespace) -> int:
    import json

    import gymnasium as gym

    from sa_gym.teleop import HumanOperator, make_device
    from sa_gym.teleop.session import build_teleop_env, run_session
    from sa_gym.teleop.window import TeleopWindow

    for out, suffix in ((args.record, ".npz"), (args.screenshot, ".png")):
        if out is not None:
            if Path(out).suffix.lower() != suffix:
                raise ValueError(f"{out!r} must end in {suffix}")
            check_writable(out)
    env_kwargs = json.loads(args.env_kwargs) if args.env_kwargs else {}
    if args.task:
        env_kwargs["task"] = args.task
    if args.scenario:
        env_kwargs["scenario"] = args.scenario
    import sa_gym  # noqa: F401 (registers the ids)

    try:
        entry = str(gym.spec(args.env_id).entry_point)
    except gym.error.Error as exc:
        raise ValueError(f"{args.env_id!r} is not a registered id ({exc}); see `sa-gym envs`") from exc
    kind = "indoor" if "indoor" in entry else "excavator"
    model = _teleop_models(args, kind, env_kwargs)
    env = build_teleop_env(args.env_id, assist=args.assist, recognizer=model if kind == "indoor" else None,
                           hints=args.hints, structure=model if kind == "excavator" else None,
                           latency=args.latency, env_kwargs=env_kwargs)
    device = make_device(args.device, action_dim=int(env.action_space.shape[0]), layout=args.layout)
    operator = HumanOperator(device, participant=args.participant, dt=float(env.unwrapped.dt))
    try:
        window = TeleopWindow(env, title=f"sa-gym teleop {args.env_id}",
                              n_steps=env.session_metadata.get("hint_n_steps"))
    except RuntimeError as exc:  # no display
        print(f"sa-gym teleop: error: {exc}", file=sys.stderr)
        return 1
    try:
        result = run_session(env, operator, window=window, episodes=args.episodes, seed=args.seed,
                             seconds=args.seconds, record=args.record, screenshot=args.screenshot,
                             realtime=not args.no_realtime)
    except RuntimeError as exc:  # the MuJoCo view failed (OpenGL); the recording is saved
        print(f"sa-gym teleop: error: {exc}" + (f"; the recording is in {args.record}" if args.record else ""),
              file=sys.stderr)
        return 1
    finally:
        window.close()
    rows = [(i, e.get("seed"), e.get("steps"), f"{e.get('time', 0.0):.1f}", e.get("success"), e.get("collisions"),
             e.get("interrupted")) for i, e in enumerate(result.episodes)]
    print(format_table(("episode", "seed", "steps", "time s", "success", "collisions", "interrupted"), rows))
    tm = result.timing
    parts = [f"{k} {tm[k]['mean_ms']:.1f}" for k in ("sim", "recognition", "render", "draw", "frame") if k in tm]
    print(f"ms per frame: {', '.join(parts)}; missed deadlines {tm.get('missed', 0)} of {tm.get('frames', 0)} "
          f"({tm.get('missed_per_minute', 0.0):.1f} per minute at {1e3 / tm.get('period_ms', 100.0):.0f} Hz)")
    if args.record:
        print(f"recording written to {args.record}")
    if args.screenshot:
        print(f"last frame written to {args.screenshot}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from sa_gym.teleop.replay import replay_episode

    if args.video is not None:
        check_writable(args.video)
    out = replay_episode(args.file, args.episode, video=args.video, realtime=not args.no_realtime)
    print(f"replayed {out['steps']} steps of episode {args.episode} (largest pose deviation from the recording "
          f"{out['drift']:.2g})" + (f"; video written to {out['video']}" if out["video"] else ""))
    return 0


def add_teleop_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``teleop ID`` (drive an env yourself in a live window) on ``subparsers``."""
    p = subparsers.add_parser(
        "teleop", help="drive an environment yourself in a live window (keyboard, gamepad or a script)",
        description="A live window: the MuJoCo view beside a map / flash-card panel with the assistance or "
                    "hint overlays; P pauses, R resets, C switches the camera, Esc or closing the window quits. "
                    "The recording is saved at every episode end and on quit or Ctrl-C.")
    p.add_argument("env_id", help="sa_gym/IndoorTeleop-v0 or sa_gym/ExcavatorTruckLoading-v0 (see `sa-gym envs`)")
    p.add_argument("--device", default="keyboard", help="keyboard | gamepad | script:FILE (CSV t,u0,u1,...)")
    p.add_argument("--layout", choices=("iso", "sae"), default="iso",
                   help="excavator control pattern of the two sticks (default iso)")
    p.add_argument("--assist", default="none",
                   help="indoor blending: none | confidence | entropy_gated | fixed:A (default none)")
    p.add_argument("--models", default=None, metavar="DIR",
                   help="recognizer.pkl / structure.pkl in DIR (fitted on expert demonstrations and saved "
                        "there when missing; default: fitted for this session)")
    p.add_argument("--hints", choices=("learned", "oracle", "none"), default="none",
                   help="excavator flash cards: learned (VGP-NBC task structure), oracle (ground truth), none")
    p.add_argument("--latency", type=float, default=0.0, metavar="SECONDS", help="command latency (default 0)")
    p.add_argument("--record", default=None, metavar="PATH.npz", help="save the recording here")
    p.add_argument("--episodes", type=int, default=1, help="episodes (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    p.add_argument("--seconds", type=float, default=None, help="stop after this many seconds of env time")
    p.add_argument("--screenshot", default=None, metavar="PATH.png", help="write the window's last frame here")
    p.add_argument("--participant", default=None, help="participant id stored in the recording")
    p.add_argument("--task", default=None, help="indoor task code (e.g. DC)")
    p.add_argument("--scenario", default=None, help="indoor scenario (office, cluttered or a JSON path)")
    p.add_argument("--env-kwargs", default=None, metavar="JSON", help="extra gym.make arguments")
    p.add_argument("--no-realtime", action="store_true", help="run as fast as possible (scripts)")
    p.set_defaults(func=_cmd_teleop)
    return p


def add_replay_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``replay FILE.npz [--episode K] [--video OUT]`` on ``subparsers``."""
    p = subparsers.add_parser("replay", help="play a recorded dataset back in the window or write a video",
                              description="Re-simulates an episode from its seed and executed commands and "
                                          "draws it with the recorded overlays.")
    p.add_argument("file", help="a .npz recording (sa-gym teleop --record, sa-gym collect)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--video", default=None, metavar="OUT.gif|OUT.mp4", help="write a video instead of a window")
    p.add_argument("--no-realtime", action="store_true", help="as fast as possible")
    p.set_defaults(func=_cmd_replay)
    return p


def add_study_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``study run`` and ``study report`` on ``subparsers``."""
    p = subparsers.add_parser(
        "study", help="user studies: run one participant through a protocol, or report over all participants",
        description="A user study: a protocol file (conditions, trials, practice, breaks, NASA-TLX, seeds; "
                    "see sa_gym.study.protocol), one resumable folder per participant, and the report.")
    sub = p.add_subparsers(dest="study_command", required=True)
    r = sub.add_parser("run", help="run (or resume) one participant; finished trials are skipped")
    r.add_argument("protocol", help="protocol JSON file, or a bundled name (guided_vs_unguided, assistance_latency)")
    r.add_argument("--participant", required=True, metavar="ID",
                   help="participant id (folder name; its trailing number is the Latin-square index)")
    r.add_argument("--simulated", nargs="?", const=True, default=None, metavar="PROFILE",
                   help="a simulated participant (scripted novice) of PROFILE (default: the protocol's)")
    r.add_argument("--index", type=int, default=None, help="Latin-square index (default: the id's number)")
    r.add_argument("--device", default=None, help="a person's device: keyboard (default), gamepad or script:FILE")
    r.add_argument("--layout", default="iso", choices=("iso", "sae"), help="excavator control pattern (default iso)")
    r.add_argument("--out", default=None, metavar="DIR", help="the study folder (default studies/<protocol name>)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r = sub.add_parser("report", help="aggregate every participant of a study folder: report.md, report.json, PNGs")
    r.add_argument("dir", help="the study folder (the --out of study run)")
    r.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    r.add_argument("--no-figures", action="store_true", help="no box plots")
    p.set_defaults(func=_cmd_study)
    return p


#: commands whose output directory (``--out``) is locked here for the whole command
#: (``train`` and ``reproduce`` lock theirs in the library functions)
LOCKED_OUTPUT_DIRS = ("evaluate", "assist-eval")
#: commands that resume when run again after an interruption
RESUMABLE = ("train", "reproduce", "study", "assist-eval", "evaluate")
#: arguments that name something the command writes
_OUTPUT_ARGS = ("out", "save_frame", "demos", "record", "screenshot", "video")


def main(argv: Sequence[str] | None = None) -> int:
    from sa_gym._lock import DirectoryBusyError, command_line, lock_directory
    from sa_gym._workers import watched_workers
    from sa_gym.executors import UnitsFailed

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "command", None) == "map" and args.out is None:
        args.out = f"{Path(args.scenario).stem}.png"
    outputs = [getattr(args, k, None) for k in _OUTPUT_ARGS]
    try:
        with contextlib.ExitStack() as stack:
            signalled = stack.enter_context(terminate_as_interrupt())
            if args.command in LOCKED_OUTPUT_DIRS:
                stack.enter_context(lock_directory(args.out))
            stack.enter_context(watched_workers())
            stack.enter_context(executor_context(args))
            return int(args.func(args) or 0)
    except DirectoryBusyError as exc:
        print(f"sa-gym {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except FileNotFoundError as exc:
        if _output_of(exc, outputs) is None:  # a missing input: a bad argument
            print(f"sa-gym {args.command}: error: {exc}", file=sys.stderr)
            return 2
        print(f"sa-gym {args.command}: error: {describe_os_error(exc, outputs)}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"sa-gym {args.command}: error: {describe_os_error(exc, outputs)}", file=sys.stderr)
        return 1
    except (ValueError, ImportError) as exc:
        print(f"sa-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except UnitsFailed as exc:  # units on an executor: one line per failed unit, the others finished
        shown = "".join(f"\n  {f}" for f in exc.failures[:10])
        more = f"\n  (and {len(exc.failures) - 10} more)" if len(exc.failures) > 10 else ""
        print(f"sa-gym {args.command}: error: {len(exc.failures)} of {len(exc.results)} units failed:{shown}{more}",
              file=sys.stderr)
        return 2 if all(f.error.startswith("ValueError") for f in exc.failures) else 1
    except KeyboardInterrupt:
        again = (f"; run the same command again to resume: {command_line('sa-gym', argv)}"
                 if args.command in RESUMABLE else "")
        print(f"interrupted{again}", file=sys.stderr)
        return 128 + signalled[0] if signalled else 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
