"""Benchmark: LoaderDig-v1 environment steps per second on one core (random policy, whole
episodes), on the kinematic plant and on the hydraulic plant digging gravel.

    taskset -c 0 python benchmarks/bench_envs.py [--episodes 5]
"""

from __future__ import annotations

import statistics
import time

import gymnasium
from common import Row, parser, print_rows

import loadersim.envs  # noqa: F401  (registers the environment)


def rows(episodes: int) -> list[Row]:
    out = []
    for scenario in ("group2", "dig_gravel"):
        env = gymnasium.make("loadersim/LoaderDig-v1", scenario=scenario)
        rates = []
        for episode in range(episodes):
            env.reset(seed=episode)
            env.action_space.seed(episode)
            steps, start, done = 0, time.perf_counter(), False
            while not done:
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                steps += 1
                done = terminated or truncated
            rates.append(steps / (time.perf_counter() - start))
        out.append((f"{scenario} ({env.unwrapped.period * 1e3:.0f} ms a step)", "env steps per second",
                    statistics.median(rates), "1/s"))
    return out


def main(argv=None) -> None:
    p = parser(__doc__)
    p.add_argument("--episodes", type=int, default=5)
    args = p.parse_args(argv)
    print_rows(f"LoaderDig-v1, random policy, median of {args.episodes} episodes", rows(2 if args.quick else args.episodes))


if __name__ == "__main__":
    main()
