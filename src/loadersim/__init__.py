"""loadersim: MuJoCo co-simulation of a wheel loader's working mechanism under swappable controllers.

The Python API (units: SI, angles in radians unless a name ends in `_deg`; docs/conventions.md):

    import loadersim
    scenario = loadersim.load_scenario("group2", overrides={"trajectory.speed": 0.1})
    comparison = loadersim.run_scenario(scenario, ["nmpc", "pid"], out="runs/g2")
    run = comparison.results[0]                  # a RunResult: arrays t, xi, q, u, … and .metrics
    columns = loadersim.series(run)              # {column: array}, as timeseries.csv
    saved = loadersim.load_run("runs/g2")        # {controller: SavedRun} back from disk
"""

__version__ = "0.3.0"

_API = {
    "load_scenario": "loadersim.scenario",
    "Scenario": "loadersim.scenario",
    "run_scenario": "loadersim.pipeline",
    "Comparison": "loadersim.pipeline",
    "run_controller": "loadersim.simulation",
    "RunResult": "loadersim.simulation",
    "RunMetrics": "loadersim.metrics",
    "Plant": "loadersim.plant",
    "series": "loadersim.results",
    "as_frame": "loadersim.results",
    "load_run": "loadersim.results",
    "SavedRun": "loadersim.results",
    "load_sweep": "loadersim.experiments.sweep",
    "run_sweep": "loadersim.experiments.sweep",
    "CellRecord": "loadersim.experiments.sweep",
    "LoaderSimError": "loadersim.exceptions",
}
__all__ = sorted(_API)


def __getattr__(name: str):
    """The API names, imported on first use (so `import loadersim` stays light)."""
    if name in _API:
        from importlib import import_module

        return getattr(import_module(_API[name]), name)
    raise AttributeError(f"module 'loadersim' has no attribute {name!r}")
