"""Benchmark: the 44-cell Table-4 sweep with 1 and 2 workers, and the per-cell cost against a
single run of the same scenario in this process.

    python benchmarks/bench_sweep.py

Run by hand on a quiet machine; the speed-up target is >= 1.8x with 2 workers.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from loadersim.paths import scenarios_dir
from loadersim.plant import Plant
from loadersim.scenario import load_scenario
from loadersim.simulation import run_controller
from loadersim.experiments.sweep import load_sweep, run_sweep


def main() -> None:
    sweep = load_sweep(scenarios_dir() / "sweep_table4.toml")
    walls = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            records = run_sweep(sweep, Path(tmp), workers=workers)
            walls[workers] = time.perf_counter() - start
        assert all(r.ok for r in records), [r for r in records if not r.ok]
    cell_walls = [r.wall_time for r in records]
    plant, scenario = Plant(), load_scenario("group2")
    run_controller(scenario, "nmpc", plant)  # build and load the compiled solver once
    singles = []
    for _ in range(5):
        start = time.perf_counter()
        run_controller(scenario, "nmpc", plant)
        singles.append(time.perf_counter() - start)
    single = statistics.median(singles)
    print(f"{sweep.name}: {sweep.size} cells")
    print(f"1 worker : {walls[1]:6.2f} s wall")
    print(f"2 workers: {walls[2]:6.2f} s wall  -> speed-up {walls[1] / walls[2]:.2f}x")
    print(f"per cell (in a worker, median): {statistics.median(cell_walls):.3f} s; "
          f"a single Group-2 run in this process (median of 5): {single:.3f} s "
          f"({statistics.median(cell_walls) / single:.2f}x)")
    print(f"1-worker sweep per cell, all overheads included: {walls[1] / sweep.size:.3f} s")


if __name__ == "__main__":
    main()
