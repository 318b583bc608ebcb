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

SWEEPS = 50  # at most, coordinate-descent passes (3 variables, a strictly convex quadratic)


def bounded_least_squares(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min ‖A x − b‖² over lo ≤ x ≤ hi for a batch: A (n, m, 3), b (n, m) → x (n, 3).

    Exact coordinate minimisation, from the unconstrained solution clipped into the box.
    """
    H = np.einsum("nki,nkj->nij", A, A)  # (n, 3, 3)
    g = np.einsum("nki,nk->ni", A, b)  # (n, 3)
    try:
        free = np.linalg.solve(H, g[..., None])[..., 0]
    except np.linalg.LinAlgError:
        free = np.zeros_like(g)
    x = np.clip(free, lo, hi)
    lo_, hi_ = lo.tolist(), hi.tolist()
    for n in np.flatnonzero(np.any(x != free, axis=1)):  # only where a bound is active
        (h00, h01, h02), (h10, h11, h12), (h20, h21, h22) = H[n].tolist()
        g0, g1, g2 = g[n].tolist()
        x0, x1, x2 = x[n].tolist()
        for _ in range(SWEEPS):  # plain floats: three variables are faster without NumPy
            before = (x0, x1, x2)
            if h00 > 1e-12:
                x0 = min(max((g0 - h01 * x1 - h02 * x2) / h00, lo_[0]), hi_[0])
            if h11 > 1e-12:
                x1 = min(max((g1 - h10 * x0 - h12 * x2) / h11, lo_[1]), hi_[1])
            if h22 > 1e-12:
                x2 = min(max((g2 - h20 * x0 - h21 * x1) / h22, lo_[2]), hi_[2])
            if max(abs(x0 - before[0]), abs(x1 - before[1]), abs(x2 - before[2])) < 1e-13:
                break
        x[n] = (x0, x1, x2)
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
    u = bounded_least_squares(A, b, np.asarray(u_min, float), np.asarray(u_max, float)).tolist()
    lo, hi, dlo, dhi = (np.asarray(v, float).tolist() for v in (u_min, u_max, du_min, du_max))
    for k in range(1, len(u)):  # the rate bounds, step by step (plain floats: short loops)
        u[k] = [min(max(min(max(u[k][i], u[k - 1][i] + dlo[i]), u[k - 1][i] + dhi[i]), lo[i]), hi[i])
                for i in range(3)]
    return np.array(u)
