"""Benchmark: real-time factor (simulated / wall time) of a Group 2 run on each drive level, and
with a gravel pile on the hydraulic level.

    taskset -c 0 python benchmarks/bench_hydraulics.py [--repeats 5] [--controller nmpc]

Targets (issue "Hydraulic drives"): the hydraulic level (L2) at least 30x faster than real time,
and at most 3x the wall time of the kinematic level (L0); issue "Digging": soil adds at most 30 %
to a hydraulic run. Wall time is the whole closed loop
(controller, plant, measurement), medians of `--repeats` runs in one process; pin it to one core.
"""

from __future__ import annotations

import argparse
import statistics

from loadersim.scenario import load_scenario
from loadersim.simulation import build_plant, run_controller

LEVELS = {"kinematic": {}, "lag": {}, "hydraulic": {},
          "hydraulic+soil": {"plant.drives": "hydraulic", "soil.model": "fee"}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--controller", default="nmpc")
    args = parser.parse_args()
    wall, simulated = {}, {}
    for level in LEVELS:
        scenario = load_scenario("group2", LEVELS[level] or {"plant.drives": level})
        plant = build_plant(scenario)
        run_controller(scenario, args.controller, plant)  # warm-up: builds and compiles
        runs = [run_controller(scenario, args.controller, plant) for _ in range(args.repeats)]
        wall[level] = statistics.median(r.wall_time for r in runs)
        simulated[level] = runs[0].t[-1] + plant.control_period
    print(f"Group 2, {args.controller}, median of {args.repeats} runs")
    print(f"{'level':<15} {'simulated [s]':>14} {'wall [s]':>9} {'real-time factor':>17} {'vs kinematic':>13}")
    for level in LEVELS:
        rtf = simulated[level] / wall[level]
        print(f"{level:<15} {simulated[level]:>14.2f} {wall[level]:>9.3f} {rtf:>16.1f}x "
              f"{wall[level] / wall['kinematic']:>12.2f}x")
    per_second = {k: wall[k] / simulated[k] for k in LEVELS}  # the soil run lasts longer (slip)
    print(f"soil on the hydraulic level: {per_second['hydraulic+soil'] / per_second['hydraulic'] - 1:+.0%} "
          "wall time per simulated second")


if __name__ == "__main__":
    main()
