"""Benchmark: the whole control step and the whole run against bare MuJoCo.

    python benchmarks/bench_step.py [--repeats 5]

- NMPC (Group 2): `compute()` timed around every call beside the QP solve it reports
  (`solve_time`), median / p95 / max [ms] and their ratios.
- Group 2 NMPC and PID, and the hydraulic plant digging gravel (dig_gravel) with PID and NMPC: the
  run (`run_controller`, everything from build to metrics, and its loop alone) against bare MuJoCo
  of the same motion. Bare MuJoCo: on the kinematic plant the run's commands replayed open loop
  (`Plant.replay`, one `mj_step(m, d, nstep)` per period); on the hydraulic plant the run's
  applied joint forces replayed physics step by physics step (`mj_step` per step: the least any
  plant that computes a force each step pays).

Run by hand on a quiet machine; all figures come from one process, in interleaved repeats, so
ratios are comparable. Medians of `--repeats` runs.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from loadersim.scenario import load_scenario
from loadersim.simulation import build_plant, run_controller


def _timed_compute(controller_class):
    """Wraps `controller_class.compute` with a timer; returns the list it appends to [s]."""
    times, original = [], controller_class.compute

    def compute(self, *args):
        start = time.perf_counter()
        out = original(self, *args)
        times.append(time.perf_counter() - start)
        return out

    controller_class.compute = compute
    return times


def _forces_of(plant, scenario, name):
    """A run with every physics step's applied joint forces and body wrenches recorded (stepped
    in Python, where the MuJoCo calls can be watched; the same numbers as in C)."""
    forces = []
    step2 = mujoco.mj_step2 if plant.drives is not None and plant.settings.drives == "hydraulic" else None
    original = mujoco.mj_step2 if step2 else mujoco.mj_step

    def record(m, d, *rest):
        forces.append((d.qfrc_applied.copy(), d.xfrc_applied.copy()))
        return original(m, d, *rest)

    setattr(mujoco, "mj_step2" if step2 else "mj_step", record)
    native, plant._native = getattr(plant, "_native", None), None  # the Python steps call MuJoCo from Python
    try:
        run = run_controller(scenario, name, plant)
    finally:
        setattr(mujoco, "mj_step2" if step2 else "mj_step", original)
        plant._native = native
    return run, forces


def _bare_forces(plant, forces) -> float:
    """Wall time [s] of mj_step over the recorded forces, one physics step each, from home."""
    plant.reset()
    m, d = plant.model, plant.data
    start = time.perf_counter()
    for qfrc, xfrc in forces:
        d.qfrc_applied[:] = qfrc
        d.xfrc_applied[:] = xfrc
        mujoco.mj_step(m, d)
    return time.perf_counter() - start


def _whole(scenario, name, plant):
    start = time.perf_counter()
    run = run_controller(scenario, name, plant)
    return run, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    from loadersim.controllers.nmpc import NMPC

    group2 = load_scenario("group2")
    plant = build_plant(group2)
    run_controller(group2, "nmpc", plant)  # warm-up: builds and compiles
    times = _timed_compute(NMPC)
    solve = []
    rows = {}
    for _ in range(args.repeats):
        for name in ("nmpc", "pid"):
            run, whole = _whole(group2, name, plant)
            start = time.perf_counter()
            plant.replay(run.u)
            bare = time.perf_counter() - start
            rows.setdefault(f"group2 {name}", []).append((whole, run.wall_time, bare, run.t[-1] + plant.control_period))
            if name == "nmpc":
                solve.extend(run.diagnostics["solve_time"])
    compute = np.array(times) * 1e3
    solve = np.array(solve) * 1e3
    print(f"NMPC Group 2, {len(compute)} steps: compute() median {np.median(compute):.3f} ms, p95 "
          f"{np.percentile(compute, 95):.3f}, max {compute.max():.3f}; solve median {np.median(solve):.3f} ms, "
          f"p95 {np.percentile(solve, 95):.3f}, max {solve.max():.3f}")
    print(f"  compute / solve: median {np.median(compute) / np.median(solve):.2f}x, "
          f"p95 {np.percentile(compute, 95) / np.percentile(solve, 95):.2f}x\n")

    dig = load_scenario("dig_gravel")
    dig_plant = build_plant(dig)
    for name in ("pid", "nmpc"):
        run_controller(dig, name, dig_plant)  # warm-up
        for _ in range(args.repeats):
            _, forces = _forces_of(dig_plant, dig, name)
            run, whole = _whole(dig, name, dig_plant)
            rows.setdefault(f"dig_gravel {name}", []).append(
                (whole, run.wall_time, _bare_forces(dig_plant, forces), run.t[-1] + dig_plant.control_period))
    print(f"{'run':<16} {'simulated s':>11} {'whole s':>8} {'loop s':>7} {'bare s':>7} {'whole/bare':>10} "
          f"{'loop/bare':>9} {'x real time':>11}")
    for label, values in rows.items():
        whole, loop, bare, sim = (statistics.median(v[i] for v in values) for i in range(4))
        print(f"{label:<16} {sim:11.2f} {whole:8.3f} {loop:7.3f} {bare:7.3f} "
              f"{statistics.median(v[0] / v[2] for v in values):9.2f}x "
              f"{statistics.median(v[1] / v[2] for v in values):8.2f}x {sim / whole:10.0f}x")

if __name__ == "__main__":
    main()
