"""Benchmark of the task-recognition learners (issue 4), synthetic paper-size data.

Prints, from one run on one dataset: SOGP classifier fit time vs the SVC baseline (the
grid search and the single tuned refit separately) and their ratio; per-way-point recognition
latency (predict_proba on 20 candidate feature rows: median, p95); held-out accuracy.
All logic lives in ``sa_gym.learning.bench``.

    python scripts/bench_learning.py [--n 14500] [--n-clusters 16] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

from sa_gym.learning.bench import run_learning_benchmark


@dataclass
class Args:
    n: int = 14_500
    """number of way points (Gao et al. 2016: about 14.5k)"""
    n_clusters: int = 16
    """number of Gaussian motion clusters in the synthetic data"""
    seed: int = 0
    """seed of the data, the split and both models"""
    test_fraction: float = 0.25
    """fraction of trajectories held out for accuracy and latency"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in vars(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    args = Args(**vars(parser.parse_args()))
    r = run_learning_benchmark(args.n, args.n_clusters, args.seed, args.test_fraction)
    print(f"data: n_train={r['n_train']} n_test={r['n_test']} classes={r['n_classes']}")
    print(f"SOGP fit   {r['sogp_fit_s']:7.2f} s  (evidence {r['sogp_hyperparameter_s']:.2f} s"
          f" + SOGP pass {r['sogp_stream_s']:.2f} s), basis {r['sogp_n_basis']}"
          f"/{r['sogp_capacity']}")
    print(f"SVC  grid  {r['svm_grid_search_s']:7.2f} s  refit {r['svm_refit_s']:.2f} s"
          f"  best {r['svm_best_params']}, {r['svm_n_support']} support vectors")
    print(f"ratio SOGP / SVC refit = {r['ratio_sogp_over_svm_refit']:.2f}, "
          f"SOGP / (SVC grid + refit) = {r['ratio_sogp_over_svm_total']:.2f}")
    for name in ("sogp", "svm"):
        lat = r[f"latency_{name}"]
        print(f"latency {name}: median {lat['median_ms']:.3f} ms, p95 {lat['p95_ms']:.3f} ms "
              f"(predict_proba on {lat['n_candidates']} candidates; target median <= 2 ms)")
    print(f"accuracy: SOGP {r['sogp_accuracy']:.3f}, SVC {r['svm_accuracy']:.3f} "
          f"(SVC argmax proba {r['svm_accuracy_argmax_proba']:.3f})")
    if r["clustering"]:
        print("clustering/segmentation:", json.dumps(r["clustering"], default=str))


if __name__ == "__main__":
    main()
