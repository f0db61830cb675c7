"""``sa-gym train``: train simulated novices from a recipe (thin: parses, calls :func:`train`).

``sa_gym.cli.build_parser`` calls :func:`add_train_parser` with its subparsers.
Registering the parser imports neither stable-baselines3 nor torch.

    sa-gym train excavator --guidance hint --seeds 5 --steps 200000 --out runs/exc_hint
    sa-gym train excavator-1cycle --guidance none --seeds 5 --steps 200000 --out runs/exc_none
    sa-gym train indoor --assistance none --seeds 3 --steps 100000 --out runs/indoor
    sa-gym train indoor --assistance blend --seeds 3 --steps 100000 --out runs/indoor_assisted
    sa-gym train agents/my_recipe.json --env-id sa_gym/WallFollowing-v0 ...
"""

from __future__ import annotations

import argparse
import json

#: short task names -> bundled recipes (anything else is a recipe name or path)
TASK_RECIPES = {
    "excavator": "ppo_excavator_bc",
    "excavator-scratch": "ppo_excavator",
    "excavator-1cycle": "ppo_excavator_1cycle",
    "excavator-shaped": "ppo_excavator_1cycle_shaped",
    "indoor": "ppo_indoor",
}


def _int_list(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers") from None


def run_train(args: argparse.Namespace) -> int:
    """Handler of ``sa-gym train``: prints a per-seed table and where the files are."""
    import pickle
    from pathlib import Path

    from sa_gym.training import format_summary, train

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
    env_kwargs = json.loads(args.env_kwargs) if args.env_kwargs else None
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"--env-kwargs {args.env_kwargs!r} must be a JSON object")
    out = args.out or str(Path("runs") / f"{Path(str(recipe)).stem}_{args.guidance}_{args.assistance}")
    summary = train(recipe, env_id=args.env_id, guidance=args.guidance, assistance=args.assistance, seeds=seeds,
                    total_timesteps=args.steps, out_dir=out, progress=not args.no_progress,
                    env_kwargs=env_kwargs, wrapper_kwargs=wrapper_kwargs or None,
                    assistance_kwargs=assistance_kwargs or None, n_envs=args.n_envs,
                    eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                    vec_env="subproc" if args.subproc else "dummy")
    print(format_summary(summary))
    print(f"models, curves and logs in {out}/seed_<s>/; summary in {out}/summary.json")
    return 0


def add_train_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``train`` on ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    from sa_gym.training.envs import ASSISTANCE_WRAPPERS, GUIDANCE_WRAPPERS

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
    p.add_argument("--subproc", action="store_true", help="SubprocVecEnv instead of DummyVecEnv")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run_train)
    return p
