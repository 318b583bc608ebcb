"""The inputs that follow the path as well as Eq. 19 allows: the NMPC's prediction tail.

Along the expected progress s_0 … s_Np, the path asks the tip to move by ξ(s_{k+1}) − ξ(s_k) in
each period. At the drive coordinates of the path point, q̄_k = Φk⁻¹(ξ(s_k)), the input that
does this best within the input box solves a 3-variable bounded least-squares problem,

    u_k = argmin ‖W (J(q̄_k) u T − (ξ(s_{k+1}) − ξ(s_k)))‖²,  u_min ≤ u ≤ u_max,

with W the tip-error weights (√Q1). Where the path is feasible this is the exact feed-forward
Φk⁻¹ rate; where it is not (the vehicle would have to reverse in the pile) it is the best the
other drives can do. The rate bounds are then applied step by step.
"""

from __future__ import annotations

import numpy as np

SWEEPS = 12  # coordinate-descent passes: 3 variables, a strictly convex quadratic (J regular)


def bounded_least_squares(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min ‖A x − b‖² over lo ≤ x ≤ hi for a batch: A (n, m, 3), b (n, m) → x (n, 3).

    Exact coordinate minimisation, from the unconstrained solution clipped into the box.
    """
    H = np.einsum("nki,nkj->nij", A, A)  # (n, 3, 3)
    g = np.einsum("nki,nk->ni", A, b)  # (n, 3)
    try:
        x = np.linalg.solve(H, g[..., None])[..., 0]
    except np.linalg.LinAlgError:
        x = np.zeros_like(g)
    x = np.clip(x, lo, hi)
    diag = np.maximum(np.einsum("nii->ni", H), 1e-12)
    for _ in range(SWEEPS):
        for i in range(3):
            residual = g[:, i] - np.einsum("nj,nj->n", H[:, i, :], x) + H[:, i, i] * x[:, i]
            x[:, i] = np.clip(residual / diag[:, i], lo[i], hi[i])
    return x


def path_inputs(kinematics, trajectory, arcs: np.ndarray, period: float, weights, bounds) -> np.ndarray | None:
    """The feasible inputs that follow the path from arc length arcs[k] to arcs[k + 1] [m],
    shape (len(arcs) − 1, 3) [m/s]; None where the path cannot be mapped to drive space.

    Args:
        weights: tip-error weights (x, y, θ) of the cost (Q1).
        bounds: (u_min, u_max, Δu_min, Δu_max) arrays of Eq. 19 for one period.
    """
    poses = trajectory.at_arc(arcs)  # (3, n + 1)
    q_bar = kinematics.inverse(poses[:, :-1], check=False)  # (3, n)
    if not np.all(np.isfinite(q_bar)):
        return None
    w = np.sqrt(np.asarray(weights, dtype=float))
    A = w[None, :, None] * kinematics.jacobians(q_bar) * period  # (n, 3, 3)
    b = w[None, :] * np.diff(poses, axis=1).T  # (n, 3)
    u_min, u_max, du_min, du_max = bounds
    u = bounded_least_squares(A, b, np.asarray(u_min, float), np.asarray(u_max, float))
    for k in range(1, len(u)):  # the rate bounds, step by step
        u[k] = np.clip(np.clip(u[k], u[k - 1] + du_min, u[k - 1] + du_max), u_min, u_max)
    return u
