"""What a sweep writes: cells.csv, a Table-5-like summary, and figures like the paper's Figs 15–16."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from loadersim.files import write_atomic
from loadersim.sweep import CellRecord, Sweep

FIXED_COLUMNS = ("max_e_d_mm", "max_e_theta_deg", "completed", "completion", "lateness_s",
                 "max_e_d_near_position", "max_e_theta_near_position", "rms_e_d_mm",
                 "max_e_t_mm", "rms_e_t_mm", "time_to_position_5", "solve_time_median_ms",
                 "solve_time_p95_ms", "solve_time_max_ms", "solver_fallbacks",
                 "constraint_violations", "status", "error", "key")


def _row(sweep: Sweep, record: CellRecord) -> list:
    m = record.metrics.as_dict() if record.metrics else {}
    st = m.get("solve_time_ms") or {}
    ok = record.ok

    def num(v, scale=1.0):
        return "" if v is None or not ok else f"{v * scale:.6g}"

    completed = "" if not ok else ("yes" if m.get("completed") else "no")
    return [*(record.values[a.column] for a in sweep.axes),
            num(m.get("max_e_d"), 1e3), num(m.get("max_e_theta_deg")), completed,
            num(m.get("completion")), num(m.get("lateness")),
            m.get("max_e_d_near_position", "") if ok else "", m.get("max_e_theta_near_position", "") if ok else "",
            num(m.get("rms_e_d"), 1e3), num(m.get("max_e_t"), 1e3), num(m.get("rms_e_t"), 1e3),
            num(m.get("time_to_position_5")),
            num(st.get("median")), num(st.get("p95")), num(st.get("max")),
            m.get("solver_fallbacks", "") if ok else "", m.get("constraint_violation_count", "") if ok else "",
            record.status, record.error, record.key]


def write_cells_csv(sweep: Sweep, records: list[CellRecord], folder: Path) -> Path:
    """cells.csv: the axis columns (e.g. s1, theta_p3), then max_e_d_mm, max_e_theta_deg, …"""
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow([*(a.column for a in sweep.axes), *FIXED_COLUMNS])
    for r in records:
        writer.writerow(_row(sweep, r))
    return write_atomic(Path(folder) / "cells.csv", text.getvalue())


def _grid(sweep: Sweep, records: list[CellRecord], metric: str, scale: float = 1.0) -> np.ndarray:
    """(len(axis 0), len(axis 1)) array of a metric, NaN where a cell failed."""
    a0, a1 = sweep.axes[0], sweep.axes[1]
    out = np.full((len(a0.values), len(a1.values)), np.nan)
    for r in records:
        if r.ok:
            i = a0.values.index(r.values[a0.column])
            j = a1.values.index(r.values[a1.column])
            out[i, j] = getattr(r.metrics, metric) * scale
    return out


def summary(sweep: Sweep, records: list[CellRecord]) -> str:
    """A Table-5-like text table (rows: first axis, columns: second axis) and the failures."""
    lines = []
    if len(sweep.axes) == 2:
        a0, a1 = sweep.axes
        e_d, e_th = _grid(sweep, records, "max_e_d", 1e3), _grid(sweep, records, "max_e_theta_deg")
        lines.append(f"max |e_d| [mm] / max |e_theta| [deg]; rows {a0.column}, columns {a1.column}")
        lines.append(f"{a0.column:>8s}" + "".join(f"{f'{a1.column}={v}':>18s}" for v in a1.values))
        done = _grid(sweep, records, "completed")
        for i, v0 in enumerate(a0.values):
            cells = "".join(f"{'failed':>18s}" if np.isnan(e_d[i, j]) else
                            (f"{e_d[i, j]:9.1f} / {e_th[i, j]:5.2f}" + ("" if done[i, j] else "*")).rjust(18)
                            for j in range(len(a1.values)))
            lines.append(f"{v0:>8}" + cells)
    failed = [r for r in records if not r.ok]
    incomplete = [r for r in records if r.ok and not r.metrics.completed]
    late = [r.metrics.lateness for r in records if r.ok and r.metrics.completed]
    lines.append(f"{len(records) - len(failed)} of {len(records)} cells ok, "
                 f"{len(records) - len(failed) - len(incomplete)} complete"
                 + (f" (lateness median {np.median(late):+.2f} s, max {max(late):+.2f} s)" if late else ""))
    if incomplete:
        lines.append("* incomplete (did not reach position 5 before the timeout; not comparable):")
        for r in incomplete:
            lines.append(f"  {r.values}: completion {100 * r.metrics.completion:.1f} %")
    if failed:
        lines.append("failed:")
    for r in failed:
        lines.append(f"  {r.values}: {r.error}")
    return "\n".join(lines)


def write_sweep_figures(sweep: Sweep, records: list[CellRecord], folder: Path) -> list[Path]:
    """max_errors.png (Figs 15–16: max errors against the first axis, a line per second-axis
    value) and heatmap.png (max displacement error over the grid). Needs a 2-axis grid."""
    if len(sweep.axes) != 2:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a0, a1 = sweep.axes
    e_d, e_th = _grid(sweep, records, "max_e_d", 1e3), _grid(sweep, records, "max_e_theta_deg")
    done = _grid(sweep, records, "completed")
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), dpi=100, sharex=True)
    for j, v in enumerate(a1.values):
        line, = ax1.plot(a0.values, e_d[:, j], "o-", label=f"{a1.column} = {v}")
        ax2.plot(a0.values, e_th[:, j], "o-", label=f"{a1.column} = {v}")
        late = done[:, j] == 0  # incomplete cells: hollow red rings, not comparable
        for ax, values in ((ax1, e_d), (ax2, e_th)):
            ax.plot(np.asarray(a0.values)[late], values[late, j], "o", ms=11, mfc="none", mec="r")
    ax1.plot([], [], "o", ms=11, mfc="none", mec="r", label="incomplete run")
    ax1.set(ylabel="max displacement error [mm]", title=f"{sweep.name}: maximum errors per cell")
    ax2.set(xlabel=f"{a0.column} [m]" if a0.column == "s1" else a0.column, ylabel="max bucket-angle error [°]")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    lines_path = Path(folder) / "max_errors.png"
    fig.savefig(lines_path)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 6), dpi=100)
    im = ax.imshow(e_d.T, origin="lower", aspect="auto", cmap="viridis",
                   extent=[-0.5, len(a0.values) - 0.5, -0.5, len(a1.values) - 0.5])
    ax.set_xticks(range(len(a0.values)), [str(v) for v in a0.values])
    ax.set_yticks(range(len(a1.values)), [str(v) for v in a1.values])
    for i in range(len(a0.values)):
        for j in range(len(a1.values)):
            label = "x" if np.isnan(e_d[i, j]) else f"{e_d[i, j]:.0f}" + ("" if done[i, j] else "*")
            ax.text(i, j, label, ha="center", va="center", color="w", fontsize=8)
    ax.set(xlabel=a0.column, ylabel=a1.column,
           title=f"{sweep.name}: max displacement error [mm] (x = failed, * = incomplete)")
    fig.colorbar(im, ax=ax, label="[mm]")
    fig.tight_layout()
    heat_path = Path(folder) / "heatmap.png"
    fig.savefig(heat_path)
    plt.close(fig)
    return [lines_path, heat_path]
