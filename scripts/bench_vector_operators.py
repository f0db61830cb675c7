"""Does a study whose scripted operators act per env gain from the native vector env?

    python scripts/bench_vector_operators.py [--envs 16] [--episodes 32] [--rounds 3]

Runs unguided scripted novices as in the guidance study (excavator, 2 cycles) one env after
another and on one native vector env (each finished env refilled with the next episode),
alternated ``--rounds`` times, checks that both give the same steps per episode, and prints
the median ratio of episodes/s and the share of the vector env's env-steps spent idle while
the last episodes end (``sa_gym.bench.vector.bench_scripted_novices``).
"""

from __future__ import annotations

import argparse

from sa_gym.bench.vector import bench_scripted_novices, format_ratios

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", type=int, default=16, help="envs of the native vector env")
    parser.add_argument("--episodes", type=int, default=48, help="novice episodes per round")
    parser.add_argument("--rounds", type=int, default=3, help="alternations (>= 3)")
    args = parser.parse_args()
    print(format_ratios([bench_scripted_novices(args.envs, args.episodes, args.rounds)]))
