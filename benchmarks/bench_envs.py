"""Benchmark: LoaderDig-v0 environment steps per second on one core (random policy, whole
episodes), on the kinematic plant and on the hydraulic plant digging gravel.

    taskset -c 0 python benchmarks/bench_envs.py [--episodes 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium

import loadersim.envs  # noqa: F401  (registers the environment)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    args = parser.parse_args()
    for scenario in ("group2", "dig_gravel"):
        env = gymnasium.make("loadersim/LoaderDig-v0", scenario=scenario)
        rates = []
        for episode in range(args.episodes):
            env.reset(seed=episode)
            env.action_space.seed(episode)
            steps, start, done = 0, time.perf_counter(), False
            while not done:
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                steps += 1
                done = terminated or truncated
            rates.append(steps / (time.perf_counter() - start))
        print(f"{scenario:<12} {statistics.median(rates):8.0f} steps/s (median of {args.episodes} episodes; "
              f"{env.unwrapped.period * 1e3:.0f} ms of simulated time a step)")


if __name__ == "__main__":
    main()
