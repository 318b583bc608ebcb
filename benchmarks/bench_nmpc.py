"""Benchmark: NMPC solve time per step (compiled, interpreted, tuned IPOPT; compiled with the
tip error whole at Np 10 and 40, and the default with 6 instead of 2 Gauss–Newton steps) on the
closed-loop Group 2 run, and a whole run's wall time against bare MuJoCo stepping of the same
simulated time (the same commands replayed open loop, so MuJoCo's constraint solver does the same
work).

    python benchmarks/bench_nmpc.py [--repeats 3]

Run by hand on a quiet machine; all figures come from one process, so ratios are comparable.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from loadersim.controllers.nmpc import NMPCSettings
from loadersim.plant import Plant
from loadersim.scenario import load_scenario
from loadersim.simulation import run_controller


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    scenario = load_scenario("group2")
    plant = Plant()
    solve, wall, last = {}, {}, {}
    whole = dict(tracking="contouring")  # the tip error whole, the default before the split
    variants = {"compiled": {}, "interpreted": dict(solver="interpreted"), "ipopt": dict(solver="ipopt"),
                "whole Np 10": whole, "Np 40": dict(n_p=40), "whole Np 40": dict(n_p=40, **whole),
                "6 GN steps Np 10": dict(gn_iterations=6)}
    for solver, settings in variants.items():
        s = scenario.replace(controller_settings={"nmpc": NMPCSettings(**settings)})
        run_controller(s, "nmpc", plant)  # warm-up: builds and compiles
        times, walls = [], []
        for _ in range(args.repeats):
            r = run_controller(s, "nmpc", plant)
            times.append(r.diagnostics["solve_time"])
            walls.append(r.wall_time)
        solve[solver] = np.concatenate(times) * 1e3
        wall[solver] = statistics.median(walls)
        last[solver] = r
    r = last["compiled"]  # the default: the run the bare stepping is compared with
    sim_time = float(r.t[-1] + plant.control_period)
    # Whole run against the same motion replayed open loop (MuJoCo's share of the run), in
    # interleaved pairs so that the shared machine's drift hits both sides of each ratio alike.
    bare, ratios = [], {"compiled": [], "interpreted": []}
    for _ in range(args.repeats):
        for name in ratios:
            s = scenario.replace(controller_settings={"nmpc": NMPCSettings(solver=name)})
            run = run_controller(s, "nmpc", plant)
            start = time.perf_counter()
            plant.replay(run.u)
            bare.append(time.perf_counter() - start)
            ratios[name].append(run.wall_time / bare[-1])
    bare_wall = statistics.median(bare)
    print(f"Group 2 closed loop, {len(r.t)} control steps, {args.repeats} runs each\n")
    print(f"{'solver':12s} {'median ms':>10s} {'p95 ms':>8s} {'max ms':>8s} {'vs IPOPT':>9s} {'run wall s':>11s}")
    for name, st in solve.items():
        ratio = np.median(solve["ipopt"]) / np.median(st)
        print(f"{name:12s} {np.median(st):10.4f} {np.percentile(st, 95):8.4f} {st.max():8.4f} "
              f"{ratio:8.1f}x {wall[name]:11.3f}")
    print(f"\nbare MuJoCo stepping of the same {sim_time:.2f} s (the run's commands replayed "
          f"open loop): {bare_wall:.3f} s wall")
    for name, values in ratios.items():
        print(f"whole run ({name}) / bare MuJoCo: median {statistics.median(values):.2f}x "
              f"(pairs: {', '.join(f'{v:.2f}' for v in values)})")


if __name__ == "__main__":
    main()
