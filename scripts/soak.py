"""Soak every registered id: N steps each with resets, random and scripted actions.

    python scripts/soak.py [--ids sa_gym/IndoorTeleop-v0 ...] [--steps 1000000] [--seed 0] [--json OUT]

Prints the RSS every 100k steps after a warm-up and, per id, the counts of non-finite values
in observations / rewards / info, observations outside the observation space, physics errors
and exceptions (all of which must be 0), then a Markdown table. With ``--json`` the results
are written atomically after every id. The logic is :mod:`sa_gym.soak`.
"""

from __future__ import annotations

import argparse

from sa_gym import ENV_IDS
from sa_gym.soak import format_results, soak_many

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ids", nargs="*", default=None, help="ids to soak, one after the other (default: all)")
    parser.add_argument("--steps", type=int, default=1_000_000, help="steps per id")
    parser.add_argument("--seed", type=int, default=0, help="drives env, actions and operator")
    parser.add_argument("--every", type=int, default=100_000, help="RSS sampling interval (steps)")
    parser.add_argument("--warmup", type=int, default=None, help="steps before the first RSS sample "
                        "(default: min(every, steps/10))")
    parser.add_argument("--json", default=None, metavar="OUT", help="write the results to this JSON file")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args()
    try:
        results = soak_many(tuple(args.ids) if args.ids else ENV_IDS, json_out=args.json, steps=args.steps,
                            seed=args.seed, every=args.every, warmup=args.warmup, progress=not args.no_progress,
                            report=lambda line: print(line, flush=True))
    except ValueError as exc:  # bad arguments: a usage error, not a traceback
        parser.error(str(exc))
    print(format_results(results))
    raise SystemExit(1 if any(r.problems for r in results) else 0)
