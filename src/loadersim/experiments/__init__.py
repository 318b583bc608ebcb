"""Experiments at scale over the run pipeline: sweeps of a grid of settings (`sweep`, with its
tables and figures in `sweep_report`), equal-budget tuning (`tune`) and Monte Carlo studies of
perturbed machines (`montecarlo`), all through one cell store and one executor layer. They use
the top level (scenario, simulation, results) and never the other way round."""
