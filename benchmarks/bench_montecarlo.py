"""Benchmark: Monte Carlo throughput (runs per second) with 1 and 2 workers, on the kinematic
plant and on the hydraulic plant digging gravel.

    python benchmarks/bench_montecarlo.py [--samples 20]

Target (issue "Experiments at scale"): at least 10 runs/s on 2 cores on the kinematic plant. A run
is one sample × one controller (NMPC, PID, SMC); the samples perturb noise, latency, payload and
pins (and the hydraulics on the hydraulic plant). Each measurement starts from an empty folder.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from loadersim.experiments.montecarlo import load_montecarlo, run_montecarlo
from loadersim.paths import scenarios_dir

PLANTS = {
    "kinematic": ("group2.toml", ""),
    "hydraulic+soil": ("dig_gravel.toml", "pump_flow_scale = [0.85, 1.15]\nspool_time_scale = [0.6, 1.9]\n"
                                          "bulk_modulus_scale = [0.6, 1.4]\nsoil_density = [1500.0, 1900.0]\n"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20)
    args = parser.parse_args()
    print(f"{'plant':<16} {'workers':>7} {'runs':>5} {'wall [s]':>9} {'runs/s':>7}")
    for plant, (base, extra) in PLANTS.items():
        for workers in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "mc.toml"
                path.write_text(f'name = "bench"\nbase = "{scenarios_dir() / base}"\ncontrollers = ["nmpc", "pid", "smc"]\n'
                                f"samples = {args.samples}\nseed = 1\n[perturbations]\n"
                                "measurement_noise = [0.002, 0.002, 0.0017, 0.001, 0.0005, 0.0005]\n"
                                f"latency_steps = [0, 1]\npayload = [0.0, 2000.0]\npin_mm = 2.0\n{extra}")
                mc = load_montecarlo(path)
                start = time.perf_counter()
                results = run_montecarlo(mc, Path(tmp) / "out", workers=workers)
                wall = time.perf_counter() - start
                runs = sum(len(r) for r in results.values())
                print(f"{plant:<16} {workers:>7} {runs:>5} {wall:>9.2f} {runs / wall:>7.1f}")


if __name__ == "__main__":
    main()
