"""Nonlinear model predictive control (Eqs. 20–30) with a fast Gauss–Newton/DAQP solve.

The problem is built once per controller (`NMPCProblem`); a step packs the parameters, warm
starts from the previous plan shifted by one step, and calls one CasADi function — compiled C
where a C compiler exists (`codegen`), CasADi's interpreter otherwise, with the same results.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from loadersim.controllers.base import Command, Controller
from loadersim.controllers.nmpc_problem import NMPCProblem, ProblemShape
from loadersim.exceptions import SettingsError

SOLVERS = ("auto", "compiled", "interpreted", "ipopt")
FEASIBILITY_TOLERANCE = 1e-7
"""A QP answer outside a hard bound by more than this [m/s] counts as a failure."""


@dataclass(frozen=True)
class NMPCSettings:
    """Horizons, weights and solver of the NMPC.

    The paper gives no weights. Ours normalise each term by the size of error we accept, so that
    one unit of cost means the same in every term:

    Attributes:
        n_p: prediction horizon Np [steps] (Table 2: 10).
        n_c: control horizon Nc [steps]: inputs free for Nc steps, then held (Table 2: 2).
        q1: tip-error weights (x, y, θ_P): (1/(1 cm)², 1/(1 cm)², 1/(0.5°)²) — a 1 cm miss
            costs as much as a 0.5° miss, the ratio of the paper's reported displacement and
            angle errors (0.052 m vs 2.58°).
        q2: Δu weights, 1/(0.025 m/s)² · 0.1 per input: 0.025 m/s is the largest step the
            Table-3 rate bound allows per period; the 0.1 keeps smoothing subordinate to
            accuracy (a full-rate step costs as much as a 3 mm miss held one step).
        q3: stroke-slack weight [1/m²]: 1e8, i.e. 1 mm past a stroke end costs as much as
            a 10 cm miss, so the slack is used only where the strokes force it.
        gn_iterations: Gauss–Newton steps per control period (each one exact QP).
        solver: "auto" (compiled C if a compiler is found, else interpreted), "compiled",
            "interpreted", or "ipopt" (the tight-tolerance reference, slow).
    """

    n_p: int = 10
    n_c: int = 2
    q1: tuple[float, float, float] = (1e4, 1e4, 1.0 / np.radians(0.5) ** 2)
    q2: tuple[float, float, float] = (160.0, 160.0, 160.0)
    q3: float = 1e8
    gn_iterations: int = 2
    solver: str = "auto"

    def __post_init__(self) -> None:
        if not (isinstance(self.n_p, int) and isinstance(self.n_c, int) and 1 <= self.n_c <= self.n_p):
            raise SettingsError(f"NMPC needs integers 1 <= n_c <= n_p, got n_p={self.n_p}, n_c={self.n_c}")
        for name in ("q1", "q2"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3 or not all(v > 0 for v in value):
                raise SettingsError(f"NMPC {name} needs 3 positive weights, got {getattr(self, name)}")
            object.__setattr__(self, name, value)
        if not self.q3 > 0:
            raise SettingsError(f"NMPC q3 must be > 0, got {self.q3}")
        if not (isinstance(self.gn_iterations, int) and self.gn_iterations >= 1):
            raise SettingsError(f"NMPC gn_iterations must be an integer >= 1, got {self.gn_iterations}")
        if self.solver not in SOLVERS:
            raise SettingsError(f"NMPC solver {self.solver!r} unknown; choose one of {SOLVERS}")


def predicted_drive(q0, plan, n_p: int, n_c: int, period: float) -> np.ndarray:
    """Drive coordinates q_1 … q_Np that a plan z = (u_0 … u_{Nc−1}, ε) predicts from q0
    (Eq. 22, inputs held after Nc), shape (3, Np) [m]."""
    u = np.asarray(plan)[:-1].reshape(n_c, 3)
    steps = u[np.minimum(np.arange(n_p), n_c - 1)]
    return (np.asarray(q0)[None, :] + period * np.cumsum(steps, axis=0)).T


class NMPC(Controller):
    """Tracks the tracking points of Eqs. 25–26 with the NMPC of Eqs. 20–30; see module doc."""

    Settings = NMPCSettings
    description = "nonlinear MPC, Gauss-Newton + DAQP (Eqs. 20-30)"

    def __init__(self, settings: NMPCSettings, context):
        super().__init__(settings, context)
        s = settings
        self.problem = NMPCProblem(context.kinematics, ProblemShape(s.n_p, s.n_c, context.period),
                                   s.q1, s.q2, s.q3, s.gn_iterations)
        self._bounds = context.constraints.arrays(context.period)
        self.backend = s.solver
        if s.solver == "ipopt":
            self._ipopt = self.problem.ipopt(tol=1e-6)
            self._solve = self._solve_ipopt
        else:
            from loadersim.controllers import codegen

            fn = None
            if s.solver in ("auto", "compiled"):
                fn = codegen.compiled(self.problem.step, required=s.solver == "compiled")
            self.backend = "compiled" if fn is not None else "interpreted"
            self._step = fn or codegen.interpreted(self.problem.step)
            self._solve = self._solve_fast

    def reset(self) -> None:
        self._plan: np.ndarray | None = None  # z of the previous step
        self.fallbacks = 0
        self.last_params: np.ndarray | None = None

    def _solve_fast(self, z0: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float]:
        out = self._step(z0, p)
        return out[:-1], float(out[-1])

    def _solve_ipopt(self, z0: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float]:
        sol = self._ipopt(x0=z0, p=p, **self.problem.ipopt_bounds(p))
        return np.array(sol["x"]).ravel(), float(sol["f"])

    def _shifted(self, previous: np.ndarray) -> np.ndarray:
        """The previous plan one step on: (u_1, …, u_{Nc−1}, u_{Nc−1}, ε); feasible for the rate
        bounds against the command just applied, since it was the previous solution."""
        n_c = self.settings.n_c
        if self._plan is None:
            return np.concatenate([np.tile(previous, n_c), [0.0]])
        u = self._plan[:-1].reshape(n_c, 3)
        return np.concatenate([u[1:].ravel(), u[-1], self._plan[-1:]])

    def _feasible(self, z: np.ndarray, previous: np.ndarray) -> bool:
        """Whether a QP answer is finite and inside every hard bound (within round-off)."""
        u = z[:-1].reshape(self.settings.n_c, 3)
        du = np.diff(np.vstack([previous, u]), axis=0)
        u_min, u_max, du_min, du_max = self._bounds
        worst = max((u_min - u).max(), (u - u_max).max(), (du_min - du).max(), (du - du_max).max(), -z[-1])
        return bool(np.isfinite(z).all() and worst <= FEASIBILITY_TOLERANCE)

    def compute(self, measurement, reference, previous) -> Command:
        s, T = self.settings, self.context.period
        previous = np.asarray(previous, dtype=float)
        points = reference.tracking_points(measurement.xi[:2], s.n_p, T)[:, 1:]  # Eqs. 25-26
        p = self.problem.params(measurement.q, previous, points, self._bounds)
        z0 = self._shifted(previous)
        start = time.perf_counter()
        z, cost = self._solve(z0, p)
        solve_time = time.perf_counter() - start
        status = "ok"
        if not self._feasible(z, previous):
            z, status = z0, "fallback"  # the shifted plan satisfies every hard bound
            cost = float(self.problem.cost(z, p))
            self.fallbacks += 1
        self._plan = z
        self.last_params = p
        # Remove solver round-off (< FEASIBILITY_TOLERANCE) so no bound is ever exceeded.
        u = self.context.constraints.apply(z[:3], previous, T)  # the first move is applied
        return Command(u, {"solve_time": solve_time, "status": status, "slack": float(z[-1]),
                           "cost": cost, "plan": z.copy()})

