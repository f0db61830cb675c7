"""``sa-gym evaluate table1|table2|table3|fig2|all``: the paper protocols from the command line.

``sa_gym.cli.build_parser`` calls :func:`add_evaluate_parser` with its subparsers;
the handler only parses arguments and calls :mod:`sa_gym.evaluation.paper_tables`.

    sa-gym evaluate all --demos demos/paper.npz --out results/ [--quick] [--seed 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

_TARGETS = ("table1", "table2", "table3", "fig2", "all", "segmentation", "guidance")


def load_or_collect_demos(path: str | Path, seed: int = 0, progress: bool = True):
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
    from sa_gym._io import check_writable

    check_writable(path)  # before the collection, not after
    ds = collect_paper_dataset(seed=seed, progress=progress)
    ds.save(path)
    print(f"collected {len(ds)} episodes ({ds.total_steps} way points) into {path}")
    return ds


def run_evaluate(args: argparse.Namespace) -> int:
    """Handler of ``sa-gym evaluate``: prints the Markdown tables, writes them to ``--out``."""
    if args.target == "segmentation":  # excavator VGP-NBC segmentation (no indoor demos needed)
        from sa_gym.evaluation.segmentation import run_segmentation_from_evaluate

        return run_segmentation_from_evaluate(args)
    if args.target == "guidance":  # excavator guidance study with scripted novices (Fig. 8)
        from sa_gym.evaluation.guidance import run_guidance_from_evaluate

        return run_guidance_from_evaluate(args)
    from sa_gym.evaluation import paper_tables as pt

    out = Path(args.out)
    demos = Path(args.demos) if args.demos else out / "demos.npz"
    ds = load_or_collect_demos(demos, seed=args.seed, progress=not args.no_progress)
    size = args.size or ("quick" if args.quick else "full")
    cfg = pt.EvalConfig.preset(size, progress=not args.no_progress)
    if args.target == "all":
        pt.run_all(ds, seed=args.seed, config=cfg, out_dir=out)
        print((out / "report.md").read_text(encoding="utf-8"))
        print(f"results written to {out / 'results.json'} and {out / 'report.md'}")
        return 0
    func = getattr(pt, args.target)
    result = func(ds, seed=args.seed, config=cfg, out_dir=out)
    fmt = getattr(pt, f"format_{args.target}")
    print(fmt(result))
    print(f"written to {out / (args.target + '.json')} and {out / (args.target + '.md')}")
    return 0


def add_evaluate_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``evaluate`` on ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    p = subparsers.add_parser(
        "evaluate", help="the paper's evaluation protocols (Gao et al. 2016 Tables 1-3, Fig. 2)",
        description="Tables 1-3 and Fig. 2 of Gao et al. 2016 on our demonstrations, with the "
                    "paper's published numbers beside ours (JSON + Markdown, PNG).")
    p.add_argument("target", choices=_TARGETS, help="which table/figure (all: every one plus "
                   "results.json and report.md)")
    p.add_argument("--demos", default=None, metavar="PATH",
                   help="demonstrations .npz (collected with the paper's defaults if missing; "
                        "default OUT/demos.npz)")
    p.add_argument("--out", default="results", metavar="DIR", help="output directory (default results)")
    p.add_argument("--quick", action="store_true",
                   help="4 trajectories per task and smaller model-selection grids (minutes)")
    p.add_argument("--size", choices=("full", "quick", "tiny"), default=None,
                   help="configuration preset (overrides --quick; tiny: 2 trajectories per task, "
                        "for smoke tests)")
    p.add_argument("--seed", type=int, default=0, help="seed of splits and models (and collection)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run_evaluate)
    return p


__all__ = ["add_evaluate_parser", "load_or_collect_demos", "run_evaluate"]
