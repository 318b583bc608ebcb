"""The NMPC's optimisation problem (Eqs. 20–30), built once as CasADi functions.

Prediction model: the drive coordinates are the state, q_{k+1} = q_k + T·u_k, ξ_k = Φk(q_k) — the
paper's kinematic model discretised exactly. Inputs u_0 … u_{Nc−1} are free, then held. Unknowns
z = (u_0, …, u_{Nc−1}, ε). Because q_k is affine in z, every constraint is linear in z:

    u_min ≤ u_i ≤ u_max,  Δu_min ≤ u_i − u_{i−1} ≤ Δu_max  (u_{−1} = previous command; hard)
    L_min − ε ≤ l_{·,k} ≤ L_max + ε,  ε ≥ 0                 (cylinder strokes; soft)

Cost (Eq. 27): Σ_k ‖ξ_k − ξr_k‖²_Q1 + Σ_i ‖Δu_i‖²_Q2 + Q3·ε². The fast path takes a fixed number
of Gauss–Newton steps, each a dense QP solved exactly by DAQP; all of it is one CasADi Function.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from loadersim.kinematics import Kinematics

BIG = 1e6
"""Stand-in for an infinite bound in the QP, in the bound's unit ([m/s] for inputs, [m] for the
strokes and ε): DAQP and the generated C dislike inf."""


@dataclass(frozen=True)
class ProblemShape:
    n_p: int
    n_c: int
    period: float

    @property
    def n_z(self) -> int:
        return 3 * self.n_c + 1

    @property
    def n_param(self) -> int:
        # q0 (3), u_prev (3), tracking points (3 Np), u_min, u_max, du_min, du_max (12)
        return 6 + 3 * self.n_p + 12


class NMPCProblem:
    """Symbolic NMPC problem for one machine, weights and horizon.

    Args:
        kinematics: Φk of the machine (its CasADi expression is used).
        shape: horizons and period.
        q1, q2: diagonal weights of the tip error (x, y [1/m²], θ [1/rad²]) and of Δu [s²/m²].
        q3: weight of the stroke slack ε [1/m²].
        gn_iterations: Gauss–Newton steps in the fast path.
    """

    def __init__(self, kinematics: Kinematics, shape: ProblemShape, q1, q2, q3: float,
                 gn_iterations: int):
        self.shape = s = shape
        lim = kinematics.geometry.limits
        z = ca.SX.sym("z", s.n_z)
        p = ca.SX.sym("p", s.n_param)
        q0, u_prev = p[0:3], p[3:6]
        xr = ca.reshape(p[6:6 + 3 * s.n_p], 3, s.n_p)
        bounds = p[6 + 3 * s.n_p:]
        u = [z[3 * i:3 * i + 3] for i in range(s.n_c)]
        eps = z[-1]
        w1, w2 = np.sqrt(np.asarray(q1, float)), np.sqrt(np.asarray(q2, float))
        residuals, strokes = [], []
        q = q0
        for k in range(s.n_p):  # Eq. 22, exact: q_{k+1} = q_k + T u_k
            q = q + s.period * u[min(k, s.n_c - 1)]
            residuals.append(w1 * (kinematics.forward_expr(q) - xr[:, k]))  # Eq. 27, 1st term
            strokes += [q[1] + eps, q[1] - eps, q[2] + eps, q[2] - eps]
        deltas = [u[0] - u_prev] + [u[i] - u[i - 1] for i in range(1, s.n_c)]  # Eq. 28
        residuals += [w2 * d for d in deltas]
        residuals.append(ca.sqrt(q3) * eps)
        r = ca.vertcat(*residuals)
        g = ca.vertcat(*deltas, *strokes)
        # Eq. 29: hard rate rows, then soft stroke rows; hard input bounds and ε >= 0 on z itself
        lba = ca.vertcat(*([bounds[6:9]] * s.n_c), *([lim.lift.lo, -BIG, lim.tilt.lo, -BIG] * s.n_p))
        uba = ca.vertcat(*([bounds[9:12]] * s.n_c), *([BIG, lim.lift.hi, BIG, lim.tilt.hi] * s.n_p))
        lbx = ca.vertcat(*([bounds[0:3]] * s.n_c), 0)
        ubx = ca.vertcat(*([bounds[3:6]] * s.n_c), BIG)
        self.cost = ca.Function("nmpc_cost", [z, p], [ca.sumsqr(r)])  # Eq. 27
        self._z, self._p, self._r, self._g = z, p, r, g
        self._bounds = (lba, uba, lbx, ubx)
        self._ipopt_bounds = ca.Function("ipopt_bounds", [p], [lba, uba, lbx, ubx])
        self.step = self._gauss_newton(gn_iterations)

    def _gauss_newton(self, iterations: int) -> ca.Function:
        """One Function: `iterations` Gauss–Newton steps from z0, each QP solved by DAQP.

        Returns (z, cost(z)) stacked in one vector.
        """
        z, p, r, g = self._z, self._p, self._r, self._g
        residual = ca.Function("residual", [z, p], [r, ca.jacobian(r, z)])
        # g is affine in z: g = A z + g0, so A, g0 and the bounds are evaluated once, not per step.
        zero = ca.DM.zeros(z.shape)
        A = ca.jacobian(g, z)
        linear = ca.Function("linear", [p], [ca.substitute(A, z, zero), ca.substitute(g, z, zero),
                                             *self._bounds])
        qp = ca.conic("nmpc_qp", "daqp", {"h": ca.Sparsity.dense(z.numel(), z.numel()),
                                          "a": ca.Sparsity.dense(*A.shape)}, {"error_on_fail": False})
        z0, pk = ca.MX.sym("z0", z.numel()), ca.MX.sym("p", p.numel())
        Ak, g0k, lbak, ubak, lbxk, ubxk = linear(pk)
        Ak, lbak, ubak = ca.densify(Ak), lbak - g0k, ubak - g0k  # bounds on A z
        zk = z0
        for _ in range(iterations):
            rk, Jk = residual(zk, pk)
            H = ca.mtimes(Jk.T, Jk)  # Gauss–Newton Hessian of Eq. 27
            grad = ca.mtimes(Jk.T, rk - ca.mtimes(Jk, zk))  # QP in z itself, not the step
            sol = qp(h=ca.densify(H), g=grad, a=Ak, lba=lbak, uba=ubak, lbx=lbxk, ubx=ubxk)
            zk = sol["x"]
        # The cost at the answer rides along: one call gives the plan and its Eq. 27 value.
        return ca.Function("nmpc_step", [z0, pk], [ca.vertcat(zk, self.cost(zk, pk))])

    def params(self, q0, u_prev, tracking, bounds: tuple) -> np.ndarray:
        """Packs the parameter vector: state, previous command, points 1…Np, bounds."""
        u_min, u_max, du_min, du_max = (np.clip(b, -BIG, BIG) for b in bounds)
        return np.concatenate([q0, u_prev, np.asarray(tracking, float).T.ravel(),
                               u_min, u_max, du_min, du_max])

    def ipopt(self, tol: float = 1e-6) -> ca.Function:
        """The same problem for IPOPT with the exact Hessian, tuned for warm-started re-solves
        (PLATFORM_NOTES: primal warm start, adaptive μ from 1e-4); `tol` 1e-6 is the tuned
        benchmark setting, 1e-10 the tests' tight reference."""
        nlp = {"x": self._z, "p": self._p, "f": ca.sumsqr(self._r), "g": self._g}
        opts = {"print_time": False, "ipopt": {
            "print_level": 0, "sb": "yes", "tol": tol, "acceptable_tol": tol,
            "mu_strategy": "adaptive", "mu_init": 1e-4, "bound_relax_factor": 0.0,
            "warm_start_init_point": "yes", "max_iter": 200}}
        return ca.nlpsol("nmpc_ipopt", "ipopt", nlp, opts)

    def ipopt_bounds(self, p) -> dict:
        """Bounds of z and of the linear constraints for parameters p, as nlpsol arguments."""
        lba, uba, lbx, ubx = self._ipopt_bounds(p)
        return dict(lbg=lba, ubg=uba, lbx=lbx, ubx=ubx)
