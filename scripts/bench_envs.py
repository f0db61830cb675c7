"""Single-env steps/s of every sa_gym id and of reference envs, measured in the same run.

    python scripts/bench_envs.py [--seconds 3] [--ids sa_gym/IndoorTeleop-v0 ...]

Prints the ratio of each id to its reference (indoor: gymnasium-robotics PointMaze_UMaze-v3,
target >= 0.5x; excavator: gymnasium Reacher-v5, target >= 0.5x), then the recording overhead
(``DemonstrationRecorder``-wrapped vs bare steps/s, alternating chunks in one run) and the
assistance overhead (``AssistanceWrapper`` with a recognizer fitted on a few expert
demonstrations of all office task types vs bare; target >= 0.3x). Needs
``pip install "sa_gym[bench]"`` for PointMaze.

    python scripts/bench_envs.py --vector

prints the native vector env figures instead (``sa_gym.training.vec.vector_report``).
"""

from __future__ import annotations

import argparse

from sa_gym.bench import bench_envs, format_bench

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="measuring time per env")
    parser.add_argument("--ids", nargs="*", default=None, help="ids to measure (default: all)")
    parser.add_argument("--recording-steps", type=int, default=3000, help="steps per recording benchmark")
    parser.add_argument("--vector", action="store_true",
                        help="only the native vector env figures (vs SyncVectorEnv and PointMaze, PPO backends, "
                             "scaling, the physics + laser floor)")
    args = parser.parse_args()
    if args.vector:
        from sa_gym.training.vec import vector_report

        print(vector_report())
        raise SystemExit(0)
    print(format_bench(bench_envs(tuple(args.ids) if args.ids else None, seconds=args.seconds)))

    from sa_gym.bench import bench_assistance, bench_recording

    print("\nrecording overhead (DemonstrationRecorder vs bare, same run):")
    for env_id in ("sa_gym/IndoorTeleop-v0", "sa_gym/RobotDocking-v0"):
        r = bench_recording(env_id, steps=args.recording_steps)
        print(f"  {env_id}: bare {r.bare_steps_per_s:,.0f} steps/s, recorded {r.wrapped_steps_per_s:,.0f} "
              f"steps/s, ratio {r.ratio:.2f}")

    from sa_gym.evaluation.assistance import AssistEvalConfig, fit_assistance_models

    cfg = AssistEvalConfig.preset("tiny", tasks={"office": ("DC", "OI", "WF", "OB")}, train_episodes_per_task=2)
    recognizer, _, fit_s = fit_assistance_models(cfg)
    print(f"\nassistance overhead (AssistanceWrapper vs bare, same run; recognizer fitted in {fit_s:.1f} s):")
    for kwargs in ({}, {"recognize_every": 3, "max_candidates": 8}):
        r = bench_assistance(recognizer, steps=args.recording_steps // 3, **kwargs)
        label = ", ".join(f"{k}={v}" for k, v in kwargs.items()) or "defaults"
        print(f"  sa_gym/IndoorTeleop-v0 ({label}): bare {r.bare_steps_per_s:,.0f} steps/s, assisted "
              f"{r.wrapped_steps_per_s:,.0f} steps/s, ratio {r.ratio:.2f}")
