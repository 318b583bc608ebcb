"""Paper-style PNG figures of a scenario's runs (in the manner of the paper's Figs 7–13)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from loadersim.constraints import DRIVES, SystemConstraints  # noqa: E402
from loadersim.simulation import RunResult  # noqa: E402
from loadersim.style import controller_color as _color  # noqa: E402

FIGSIZE = (8.0, 6.0)  # [in]
DPI = 100  # so every figure is 800 × 600 px
def _label(r: RunResult) -> str:
    """A run's legend entry: its controller, flagged when it did not reach position 5."""
    return r.controller if r.metrics.completed else f"{r.controller} (INCOMPLETE)"


def _mark_positions(ax, results: Sequence[RunResult]) -> None:
    for t_i in results[0].trajectory.times:
        ax.axvline(t_i, color="0.8", lw=0.8, zorder=0)


def tip_paths(results: Sequence[RunResult], path: Path) -> Path:
    """Tip paths of every controller over the target path, positions 0–5 marked."""
    traj = results[0].trajectory
    fig, ax = plt.subplots(figsize=FIGSIZE, dpi=DPI)
    ax.plot(*traj.positions.T, "k--", lw=1.5, label="target path")
    ax.plot(*traj.pile_outline().T, color="saddlebrown", lw=1, label="pile surface")
    for i, p in enumerate(traj.positions):
        ax.plot(*p, "ko", ms=4)
        ax.annotate(str(i), p, textcoords="offset points", xytext=(-12, 4))
    for r in results:
        ax.plot(r.xi[:, 0], r.xi[:, 1], color=_color(r.controller), lw=1.5, label=_label(r))
    ax.set(xlabel="x_P [m]", ylabel="y_P [m]", title=f"{results[0].scenario}: bucket-tip paths")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def errors(results: Sequence[RunResult], path: Path) -> Path:
    """Displacement and bucket-angle errors against time."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=FIGSIZE, dpi=DPI, sharex=True)
    for r in results:
        a1.plot(r.t, r.e_d, color=_color(r.controller), label=_label(r))
        a2.plot(r.t, np.degrees(r.e_theta), color=_color(r.controller), label=_label(r))
    for ax in (a1, a2):
        _mark_positions(ax, results)
        ax.grid(alpha=0.3)
        ax.legend()
    a1.set(ylabel="displacement error e_d [m]", title=f"{results[0].scenario}: tracking errors "
           "(grey lines: arrival at positions 0-5)")
    a2.set(xlabel="time [s]", ylabel="bucket-angle error e_θ [°]")
    return _save(fig, path)


def inputs(results: Sequence[RunResult], constraints: SystemConstraints, path: Path) -> Path:
    """The three inputs against time with their limits."""
    fig, axes = plt.subplots(3, 1, figsize=FIGSIZE, dpi=DPI, sharex=True)
    for i, (ax, drive) in enumerate(zip(axes, DRIVES)):
        for r in results:
            ax.step(r.t, r.u[:, i], where="post", color=_color(r.controller), label=_label(r))
        for bound, label in ((constraints.u_min[i], "u_min"), (constraints.u_max[i], "u_max")):
            if np.isfinite(bound):
                ax.axhline(bound, color="k", ls=":", lw=1.2, label=label)
        ax.set_ylabel(f"{drive} [m/s]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize="small", ncol=5)
    axes[0].set_title(f"{results[0].scenario}: inputs (vehicle speed, lift and tilt rod speeds)")
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def write_figures(results: Sequence[RunResult], constraints: SystemConstraints, folder: Path) -> list[Path]:
    """Writes tip_paths.png, errors.png and inputs.png into folder; returns their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [tip_paths(results, folder / "tip_paths.png"), errors(results, folder / "errors.png"),
            inputs(results, constraints, folder / "inputs.png")]
