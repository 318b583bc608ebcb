"""The `loadersim` command line: a thin layer over the library's functions."""

from __future__ import annotations

import argparse
import sys

from loadersim.exceptions import LoaderSimError


def _model_check(args: argparse.Namespace) -> int:
    from loadersim.model_check import check_model, describe, format_report

    plant, report = check_model(args.path, grid=args.grid)
    print(describe(plant))
    print(format_report(report))
    return 0 if report.ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="loadersim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    model = sub.add_parser("model", help="inspect and check a loader MJCF model")
    model_sub = model.add_subparsers(dest="model_command", required=True)
    check = model_sub.add_parser("check", help="print pins, strokes, stops; check kinematics vs MuJoCo")
    check.add_argument("path", nargs="?", default=None, help="MJCF file (default: the reference loader)")
    check.add_argument("--grid", type=int, default=5, help="grid poses per axis (default 5)")
    check.set_defaults(func=_model_check)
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
