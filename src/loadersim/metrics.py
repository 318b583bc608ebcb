"""Metrics of a run (SPEC §7), the same for every controller.

e_d(t) is the distance of the measured tip to the nearest point of the target path (position
only); e_θ(t) = θ_P − θ_Pr at that nearest point.
"""

from __future__ import annotations

import math

import numpy as np

from loadersim.constraints import DRIVES, SystemConstraints
from loadersim.trajectory import Trajectory

COMPLETION_TOLERANCE = 0.02
"""The tip counts as at position 5 once its nearest path point is this close to it [m]."""
REVERSAL_THRESHOLD = 1e-6
"""|Δu| below this [m/s] is no change of direction (solver round-off, holds)."""


def path_errors(trajectory: Trajectory, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e_d [m], e_θ [rad], nearest arc length [m]) for tip poses xi of shape (n, 3)."""
    arc = np.array([trajectory.nearest_arc(p) for p in xi])
    ref = trajectory.at_arc(arc).T  # (n, 3)
    e_d = np.hypot(xi[:, 0] - ref[:, 0], xi[:, 1] - ref[:, 1])
    return e_d, xi[:, 2] - ref[:, 2], arc


def sign_reversals(u: np.ndarray) -> list[int]:
    """Number of sign changes of Δu per input (jitter), ignoring |Δu| < REVERSAL_THRESHOLD."""
    out = []
    for du in np.diff(u, axis=0).T:
        signs = np.sign(du[np.abs(du) >= REVERSAL_THRESHOLD])
        out.append(int(np.sum(signs[1:] != signs[:-1])))
    return out


def compute_metrics(trajectory: Trajectory, t: np.ndarray, xi: np.ndarray, u: np.ndarray,
                    constraints: SystemConstraints, period: float, final_xi: np.ndarray,
                    diagnostics: dict[str, np.ndarray] | None = None, errors=None) -> dict:
    """All metrics of one run as plain JSON-ready values.

    Args:
        t: (n,) times of the control steps [s]; xi: (n, 3) measured tip poses there;
        u: (n, 3) commands applied from each step [m/s]; final_xi: the pose after the last step.
        errors: `path_errors(trajectory, xi)` if the caller has it already.
    """
    e_d, e_th, arc = errors if errors is not None else path_errors(trajectory, xi)
    i_d, i_th = int(np.argmax(e_d)), int(np.argmax(np.abs(e_th)))
    final_arc = trajectory.nearest_arc(final_xi)
    done = np.flatnonzero(np.append(arc, final_arc) >= trajectory.length - COMPLETION_TOLERANCE)
    t_all = np.append(t, t[-1] + period)
    t3 = trajectory.times[3]
    after3 = t >= t3
    u_from_rest = np.vstack([np.zeros(3), u])  # the machine starts at rest, u = 0
    du = np.diff(u_from_rest, axis=0)
    growing = None
    if after3.sum() >= 3:
        growing = bool(np.polyfit(t[after3], e_d[after3], 1)[0] > 0)  # trend of e_d after 3
    metrics = {
        "max_e_d": float(e_d[i_d]),
        "max_e_d_t": float(t[i_d]),
        "max_e_d_near_position": trajectory.nearest_position(arc[i_d]),
        "rms_e_d": float(np.sqrt(np.mean(e_d ** 2))),
        "max_e_theta_deg": float(math.degrees(abs(e_th[i_th]))),
        "max_e_theta_t": float(t[i_th]),
        "max_e_theta_near_position": trajectory.nearest_position(arc[i_th]),
        "rms_e_theta_deg": float(math.degrees(np.sqrt(np.mean(e_th ** 2)))),
        "max_e_d_before_p3": float(e_d[~after3].max()) if (~after3).any() else None,
        "max_e_d_after_p3": float(e_d[after3].max()) if after3.any() else None,
        "e_d_growing_after_p3": growing,
        "completion": float(final_arc / trajectory.length),
        "time_to_position_5": float(t_all[done[0]]) if done.size else None,
        "total_variation": {d: float(np.abs(du[:, i]).sum()) for i, d in enumerate(DRIVES)},
        "sign_reversals": dict(zip(DRIVES, sign_reversals(u_from_rest))),
        "max_rate": {d: float(np.abs(du[:, i]).max() / period) for i, d in enumerate(DRIVES)},
        "constraint_violations": constraints.violations(u, period),
    }
    v = metrics["constraint_violations"]
    metrics["constraint_violation_count"] = sum(v["input"].values()) + sum(v["rate"].values())
    diagnostics = diagnostics or {}
    if "solve_time" in diagnostics:
        st = np.asarray(diagnostics["solve_time"], dtype=float)
        metrics["solve_time_ms"] = {"median": float(np.median(st) * 1e3),
                                    "p95": float(np.percentile(st, 95) * 1e3),
                                    "max": float(st.max() * 1e3)}
    if "status" in diagnostics:
        names, counts = np.unique(np.asarray(diagnostics["status"]).astype(str), return_counts=True)
        metrics["solver_status"] = {str(n): int(c) for n, c in zip(names, counts)}
        metrics["solver_fallbacks"] = metrics["solver_status"].get("fallback", 0)
    return metrics
