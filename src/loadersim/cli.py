"""The `loadersim` command line: a thin layer over the library's functions."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from loadersim.exceptions import LoaderSimError


def _model_check(args: argparse.Namespace) -> int:
    from loadersim.model_check import check_model, describe, format_report

    plant, report = check_model(args.path, grid=args.grid)
    print(describe(plant))
    print(format_report(report))
    return 0 if report.ok else 1


def _run(args: argparse.Namespace) -> int:
    from loadersim import controllers
    from loadersim.plant import Plant
    from loadersim.results import comparison, format_table, write_run
    from loadersim.scenario import load_scenario
    from loadersim.simulation import build_trajectory, run_controller

    scenario = load_scenario(args.scenario)
    names = list(scenario.controllers) if args.controller == "all" else [args.controller]
    for name in names:
        controllers.controller_class(name)  # unknown names fail before anything runs
    out = Path(args.out) if args.out else Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    plant = Plant(scenario.simulation.model, scenario.simulation.control_period)
    trajectory = build_trajectory(scenario, plant)  # an unreachable path fails before any run
    conflicts = trajectory.rate_conflicts(plant.kinematics, scenario.constraints)
    if conflicts:  # part of every controller's error there is structural (docs/trajectory.md)
        print("note: the target path demands drive rates the constraints forbid:\n  "
              + "\n  ".join(conflicts), file=sys.stderr)
    recording = None
    if not args.no_rerun:
        from loadersim.recording import open_recording

        rrd = Path(args.rerun) if args.rerun else out / "recording.rrd"
        try:
            recording = open_recording(rrd, scenario, trajectory, spawn=args.spawn)
        except LoaderSimError as exc:  # no live viewer: still write the file, lose nothing
            print(f"loadersim: no live viewer: {exc}; writing {rrd} only", file=sys.stderr)
            recording = open_recording(rrd, scenario, trajectory)
    results, failed = [], []
    for name in names:
        print(f"running {name} on {scenario.name} ...", file=sys.stderr, flush=True)
        try:
            result = run_controller(scenario, name, plant, trajectory=trajectory)
        except LoaderSimError as exc:  # keep the other controllers' results
            print(f"loadersim: {name} failed: {exc}", file=sys.stderr)
            failed.append(name)
            continue
        write_run(result, out)
        if recording:
            recording.add_run(result, plant)  # a live viewer shows each run as it finishes
        results.append(result)
    if recording:
        from loadersim.replay import check_recording

        recording.close()
        check_recording(rrd)  # what we promise is a file that reads back
        print(f"Rerun recording: {rrd}  (open with: loadersim replay {rrd})", file=sys.stderr)
    if results:
        from loadersim.figures import write_figures

        write_figures(results, scenario.constraints, out)
        print(f"\n{scenario.name}: {scenario.description}")
        print(format_table(results, scenario.paper))
        sentence = comparison(results)
        if sentence:
            print(sentence)
        print(f"\nwritten to {out}/")
    return 1 if failed else 0


def _replay(args: argparse.Namespace) -> int:
    from loadersim.replay import replay

    return replay(args.file)


def _sweep(args: argparse.Namespace) -> int:
    from loadersim.sweep import load_sweep, run_sweep
    from loadersim.sweep_report import summary, write_cells_csv, write_sweep_figures

    sweep = load_sweep(args.sweep)
    out = Path(args.out) if args.out else Path("runs") / f"{sweep.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    print(f"results in {out}/ (re-run with --out {out} to resume)", file=sys.stderr)
    records = run_sweep(sweep, out, workers=args.workers, executor=args.executor,
                        scheduler=args.scheduler, progress=lambda m: print(m, file=sys.stderr, flush=True))
    write_cells_csv(sweep, records, out)
    write_sweep_figures(sweep, records, out)
    print(summary(sweep, records))
    print(f"\nwritten to {out}/: cells.csv, max_errors.png, heatmap.png, cells/")
    return 0 if all(r["status"] == "ok" for r in records) else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="loadersim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    model = sub.add_parser("model", help="inspect and check a loader MJCF model")
    model_sub = model.add_subparsers(dest="model_command", required=True)
    check = model_sub.add_parser("check", help="print pins, strokes, stops; check kinematics vs MuJoCo")
    check.add_argument("path", nargs="?", default=None, help="MJCF file (default: the reference loader)")
    check.add_argument("--grid", type=int, default=5, help="grid poses per axis (default 5)")
    check.set_defaults(func=_model_check)
    run = sub.add_parser("run", help="run a scenario with one or all of its controllers")
    run.add_argument("scenario", help="scenario TOML file, or the name of a bundled one (group2)")
    run.add_argument("--controller", default="all", help="controller name, or 'all' (default)")
    run.add_argument("--out", default=None, help="output folder (default runs/<scenario>-<time>/)")
    run.add_argument("--rerun", default=None, metavar="FILE.rrd",
                     help="Rerun recording to write (default <out>/recording.rrd)")
    run.add_argument("--no-rerun", action="store_true", help="write no Rerun recording")
    run.add_argument("--spawn", action="store_true", help="also stream to a live viewer on 127.0.0.1")
    run.set_defaults(func=_run)
    sweep = sub.add_parser("sweep", help="run a grid of scenarios (e.g. the paper's 44 trajectories)")
    sweep.add_argument("sweep", help="sweep TOML file, e.g. scenarios/sweep_table4.toml")
    sweep.add_argument("--out", default=None, help="results folder (default runs/<sweep>-<time>/); reuse it to resume")
    sweep.add_argument("--workers", type=int, default=None, help="worker processes (default: the cores)")
    sweep.add_argument("--executor", choices=("local", "dask"), default="local")
    sweep.add_argument("--scheduler", default=None, help="Dask scheduler address, with --executor dask")
    sweep.set_defaults(func=_sweep)
    replay = sub.add_parser("replay", help="open a saved .rrd recording in the Rerun viewer")
    replay.add_argument("file", help=".rrd file written by loadersim run")
    replay.set_defaults(func=_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except LoaderSimError as exc:
        print(f"loadersim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
