"""Choose the confidence ramp of the ``"confidence"`` arbitration on tuning seeds.

Fits the task recogniser exactly as ``sa-gym assist-eval`` does (expert demonstrations, train
seed 0), then runs :func:`sa_gym.evaluation.assistance.tune_confidence`: every ramp of
``CONFIDENCE_GRID`` drives novice and laggy operators at 0.3 s command latency, and the
expert, on seeds of ``--tuning-seed`` (never the evaluation's test seed). Prints one row per
ramp and the chosen one; ``--out`` writes the JSON. The defaults of
``sa_gym.assist.arbitration.ConfidenceAlpha`` are this script's choice.

``--backend ray`` runs the candidates as one Ray Tune experiment (a grid; same rows, same choice).

    python scripts/tune_confidence.py [--tuning-seed 2000] [--n-seeds 3] [--backend local|ray] [--out tune.json]
"""

from __future__ import annotations

import argparse
import json

from sa_gym._io import atomic_write
from sa_gym.evaluation.assistance import AssistEvalConfig, fit_assistance_models, tune_confidence


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tuning-seed", type=int, default=2000)
    p.add_argument("--n-seeds", type=int, default=3)
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: one candidate after the other; ray: a Ray Tune grid experiment")
    p.add_argument("--out", default=None, help="write the results as JSON here")
    a = p.parse_args(argv)
    config = AssistEvalConfig()
    recognizer, _, fit_s = fit_assistance_models(config, progress=True)
    print(f"recogniser: {recognizer.n_clusters_} clusters, fitted in {fit_s:.0f} s")
    res = tune_confidence(recognizer, config, tuning_seed=a.tuning_seed, n_seeds=a.n_seeds, backend=a.backend)
    ref = res["reference"]
    print(f"no assistance: novice/laggy success "
          f"{(ref['novice']['success'] + ref['laggy']['success']) / 2:.3f}, expert time {ref['expert']['time_s']:.1f} s")
    print("| measure | low | high | success (novice, laggy) | collisions | mean alpha | expert d time (s) | eligible |")
    print("|---|---|---|---|---|---|---|---|")
    for r in res["rows"]:
        k, po = r["kwargs"], r["per_operator"]
        alpha = (po["novice"]["alpha"] + po["laggy"]["alpha"]) / 2
        print(f"| {k['measure']} | {k['low']} | {k['high']} | {r['success']:.3f} | {r['collisions']:.2f} | {alpha:.2f} "
              f"| {po['expert']['time_s'] - ref['expert']['time_s']:+.2f} | {'yes' if r['eligible'] else 'no'} |")
    print("chosen:", res["best"])
    if a.out:
        atomic_write(a.out, json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
