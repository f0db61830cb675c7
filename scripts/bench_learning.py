"""Benchmark of the task-recognition learners, real paper-size data by default.

Prints, from one run on one dataset: DP-GMM model-selection time (target <= 60 s); SOGP
classifier fit time vs the SVC baseline (grid search and the single tuned refit separately)
and their ratio; per-way-point recognition over all candidate components with
``TaskRecognizer.recognize`` (median, p95; target median <= 2 ms) and the bare
``predict_proba`` on as many rows; held-out accuracy against the DP-GMM labels; VGP-NBC
segmentation throughput (target >= 1000 samples/s) on a synthetic stream and on expert
excavator demonstrations per feature map.
``--data paper`` (default) uses the office demonstrations of ``collect_paper_dataset``
(collected in ~10 s, or ``--demos PATH``); ``--data synthetic`` the synthetic generator.
All logic lives in ``sa_gym.bench.learning``.

    python scripts/bench_learning.py [--data paper|synthetic] [--demos PATH] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

from sa_gym.bench.learning import run_learning_benchmark, run_paper_benchmark


@dataclass
class Args:
    data: str = "paper"
    """"paper": real office features of collect_paper_dataset; "synthetic": generated"""
    demos: str = ""
    """a .npz DemoDataset to use instead of collecting (--data paper)"""
    n: int = 14_500
    """number of way points of the synthetic data (Gao et al. 2016: about 14.5k)"""
    n_clusters: int = 16
    """number of Gaussian motion clusters in the synthetic data"""
    seed: int = 0
    """seed of the data, the split and all models"""
    test_fraction: float = 0.25
    """fraction of trajectories held out for accuracy and latency"""
    json: str = ""
    """also write every figure to this JSON file"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in vars(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    args = Args(**vars(parser.parse_args()))
    if args.data == "paper":
        dataset = None
        if args.demos:
            from sa_gym.data import DemoDataset

            dataset = DemoDataset.load(args.demos)
        r = run_paper_benchmark(dataset, seed=args.seed, test_fraction=args.test_fraction,
                                progress=True)
        print(f"data: {r['data']}: {r['n_points']} way points (paper: {r['n_points_paper']})")
    elif args.data == "synthetic":
        r = run_learning_benchmark(args.n, args.n_clusters, args.seed, args.test_fraction)
    else:
        raise SystemExit(f"--data {args.data!r}: use 'paper' or 'synthetic'")
    c = r["clustering"]
    print(f"DP-GMM model selection {c['dpgmm_model_selection_s']:7.2f} s on {c['dpgmm_n_points']}"
          f" points ({c['dpgmm_n_fits']} fits, truncations {c['dpgmm_truncations']}, n_jobs "
          f"{c['dpgmm_n_jobs']}) -> {c['dpgmm_n_clusters']} clusters (target <= 60 s)")
    print(f"split: n_train={r['n_train']} n_test={r['n_test']} classes={r['n_classes']}")
    print(f"SOGP fit   {r['sogp_fit_s']:7.2f} s  (evidence {r['sogp_hyperparameter_s']:.2f} s"
          f" + SOGP pass {r['sogp_stream_s']:.2f} s), basis {r['sogp_n_basis']}"
          f"/{r['sogp_capacity']}")
    print(f"SVC  grid  {r['svm_grid_search_s']:7.2f} s  refit {r['svm_refit_s']:.2f} s"
          f"  best {r['svm_best_params']}, {r['svm_n_support']} support vectors")
    print(f"ratio SOGP / SVC refit = {r['ratio_sogp_over_svm_refit']:.2f}, "
          f"SOGP / (SVC grid + refit) = {r['ratio_sogp_over_svm_total']:.2f}")
    for name in ("sogp", "svm"):
        lat = r[f"latency_{name}"]
        what = ("TaskRecognizer.recognize over" if "target_median_ms" in lat
                else "predict_proba on")
        print(f"latency {name}: median {lat['median_ms']:.3f} ms, p95 {lat['p95_ms']:.3f} ms "
              f"({what} {lat['n_candidates']} candidates; target median <= 2 ms)")
        bare = r.get(f"predict_proba_latency_{name}")
        if bare:
            print(f"   bare predict_proba on {bare['n_candidates']} rows: median "
                  f"{bare['median_ms']:.3f} ms, p95 {bare['p95_ms']:.3f} ms")
    print(f"accuracy vs DP-GMM labels: SOGP {r['sogp_accuracy']:.3f}, SVC {r['svm_accuracy']:.3f}"
          f" (SVC argmax proba {r['svm_accuracy_argmax_proba']:.3f})")
    # online segmentation: VGP-NBC throughput, target >= 1000 samples/s
    from sa_gym.bench.segmentation import throughput_report

    r["vgpnbc"], lines = throughput_report(seed=args.seed)
    print("\n".join(lines))
    if args.json:
        from sa_gym._io import atomic_write

        atomic_write(args.json, json.dumps(r, indent=2, default=str))


if __name__ == "__main__":
    main()
