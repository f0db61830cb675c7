"""The ``sa-gym`` command line: thin wrappers around library functions.

    sa-gym envs                              list the registered environment ids
    sa-gym rollout ID [--episodes N] ...     run random or scripted rollouts, print a summary
    sa-gym collect [--scenario S --tasks ...] record demonstrations of simulated operators
    sa-gym map SCENARIO --out PNG            draw a scenario with its semantic components
    sa-gym evaluate table1|table2|table3|fig2|segmentation|all   the papers' protocols
    sa-gym train excavator|indoor [--guidance hint|none] ...   stable-baselines3 novices
    sa-gym assist-eval [--quick]             task-aware assistance: operators x latency x policy
    sa-gym reproduce [--quick] [--out DIR]   the whole pipeline: report.md, results.json, figures
    sa-gym bench [--seconds S]               steps/s of every id against reference envs
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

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

    print(format_bench(bench_envs(seconds=args.seconds, include_references=not args.no_references)))
    return 0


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

    from sa_gym.evaluation.cli import add_evaluate_parser

    add_evaluate_parser(sub)

    from sa_gym.training.cli import add_train_parser

    add_train_parser(sub)

    from sa_gym.evaluation.assistance import add_assist_eval_parser
    from sa_gym.reproduce import add_reproduce_parser

    add_assist_eval_parser(sub)
    add_reproduce_parser(sub)

    p = sub.add_parser("bench", help="single-env steps/s of every id against reference envs")
    p.add_argument("--seconds", type=float, default=3.0, help="measuring time per env (default 3)")
    p.add_argument("--no-references", action="store_true", help="skip the gymnasium reference envs")
    p.set_defaults(func=_cmd_bench)
    return parser


#: commands whose output directory (``--out``) is locked here for the whole command
#: (``train`` and ``reproduce`` lock theirs in the library functions)
LOCKED_OUTPUT_DIRS = ("evaluate", "assist-eval")
#: commands that resume when run again after an interruption
RESUMABLE = ("train", "reproduce")
#: arguments that name something the command writes
_OUTPUT_ARGS = ("out", "save_frame", "demos")


def main(argv: Sequence[str] | None = None) -> int:
    from sa_gym._lock import DirectoryBusyError, command_line, lock_directory
    from sa_gym._workers import watched_workers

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
    except KeyboardInterrupt:
        again = (f"; run the same command again to resume: {command_line('sa-gym', argv)}"
                 if args.command in RESUMABLE else "")
        print(f"interrupted{again}", file=sys.stderr)
        return 128 + signalled[0] if signalled else 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
