"""The README's Python API example: Group 2 with NMPC and PID, written to runs/api-demo, read back.

    python examples/api.py
"""

import loadersim

scenario = loadersim.load_scenario("group2", overrides={"trajectory.speed": 0.25})
comparison = loadersim.run_scenario(scenario, ["nmpc", "pid"], out="runs/api-demo", recording=False)
print(comparison.table())
nmpc = comparison.results[0]                 # RunResult: t [s], xi (n, 3) [m, m, rad], q, u, ...
m = nmpc.metrics                             # RunMetrics: max_e_d [m], completed, lateness [s], ...
print(f"NMPC max e_d {m.max_e_d * 1e3:.1f} mm, late {m.lateness:+.2f} s")
columns = loadersim.series(nmpc)             # {column: array}, the columns of timeseries.csv
saved = loadersim.load_run("runs/api-demo")  # {controller: SavedRun}, read back from disk
assert saved["pid"].metrics.completed
# with pandas installed (pip install "loadersim[pandas]"): saved["pid"].frame() is a DataFrame
