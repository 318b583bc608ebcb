"""The co-simulation loop: controller and plant exchange command and measurement every T.

The machine starts at rest on position 0 (its home pose). A run ends at the task: once the tip
has reached position 5 (`metrics.reached_end`) and the scenario's settle time has passed, or at
the timeout (default 2·t5 + settle time), when the run is incomplete. The command is held over
each period (ZOH).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from loadersim import controllers
from loadersim.controllers import ControlContext, Reference
from loadersim.exceptions import SettingsError, SimulationError
from loadersim.metrics import RunMetrics, compute_metrics, path_errors, reached_end
from loadersim.plant import Plant
from loadersim.scenario import Scenario
from loadersim.trajectory import Trajectory


@dataclass
class RunResult:
    """Every time series of one closed-loop run, one row per control step, and its metrics.

    Row k holds the measurement at t_k and the command computed from it, held over
    [t_k, t_k + T). Arrays: t (n,) [s]; xi, xi_ref (n, 3) [m, m, rad]; q, q_ref (n, 3) [m];
    u (n, 3) [m/s]; e_d (n,) [m]; e_theta (n,) [rad]; cylinder_force (n, 2) [N];
    body_xpos (n, nbody, 3) [m] and body_xquat (n, nbody, 4) (w, x, y, z) as MuJoCo has them;
    final_xi, the tip pose after the last step.
    """

    scenario: str
    controller: str
    trajectory: Trajectory
    t: np.ndarray
    xi: np.ndarray
    q: np.ndarray
    u: np.ndarray
    xi_ref: np.ndarray
    q_ref: np.ndarray
    e_d: np.ndarray
    e_theta: np.ndarray
    loop_opening: np.ndarray
    cylinder_force: np.ndarray
    stops: list[tuple[str, ...]]
    diagnostics: dict[str, np.ndarray]
    metrics: RunMetrics
    wall_time: float
    final_xi: np.ndarray
    body_xpos: np.ndarray
    body_xquat: np.ndarray

    @property
    def completed(self) -> bool:
        """Whether the tip reached position 5 before the timeout."""
        return self.metrics.completed


def build_trajectory(scenario: Scenario, plant: Plant) -> Trajectory:
    """The scenario's trajectory starting at the plant's home tip, checked against the workspace."""
    home = plant.reset()
    trajectory = Trajectory(scenario.trajectory, start=home.xi[:2])
    trajectory.check_reachable(plant.kinematics)
    return trajectory


def build_controller(scenario: Scenario, name: str, plant: Plant):
    """The scenario's controller `name`, designed with the plant's analytic model."""
    context = ControlContext(plant.kinematics, scenario.constraints, plant.control_period)
    return controllers.controller_class(name)(scenario.settings_for(name), context)


def run_length_limit(scenario: Scenario, trajectory: Trajectory) -> float:
    """The timeout of a run [s]: the scenario's, or 2·t5 + the settle time."""
    sim = scenario.simulation
    if sim.timeout is not None:
        return sim.timeout
    return 2.0 * float(trajectory.times[-1]) + sim.settle_time


def run_controller(scenario: Scenario, name: str, plant: Plant | None = None,
                   progress=None, controller=None, trajectory: Trajectory | None = None) -> RunResult:
    """Runs one controller on the scenario and returns the whole record.

    Args:
        plant: the plant to reuse (default: a new one from the scenario's model).
        progress: optional callable(step, total) for long runs.
        controller: a controller built for this scenario and plant, to reuse (it is reset).
        trajectory: the scenario's trajectory from `build_trajectory`, if the caller has it.
    Raises:
        UnreachableTrajectoryError: the trajectory leaves the workspace (before any step).
        SimulationError: MuJoCo warned, or the controller gave a non-finite command.
    """
    sim = scenario.simulation
    plant = plant or Plant(sim.model, sim.control_period)
    if abs(plant.control_period - sim.control_period) > 1e-12:
        raise SettingsError(f"the plant holds commands for {plant.control_period} s but the scenario "
                            f"asks for {sim.control_period} s")
    trajectory = trajectory or build_trajectory(scenario, plant)
    T = plant.control_period
    controller = controller or build_controller(scenario, name, plant)
    controller.reset()
    reference = Reference(trajectory, plant.kinematics)
    n = int(math.ceil(run_length_limit(scenario, trajectory) / T - 1e-9))  # at most
    settle_steps = int(math.ceil(sim.settle_time / T - 1e-9))
    reached_at: int | None = None  # the step after which the tip was at position 5
    meas = plant.reset()
    rows = {k: [] for k in ("t", "xi", "q", "u", "loop", "force", "stops", "xpos", "xquat")}
    diag: dict[str, list] = {}
    previous = np.zeros(3)
    start = time.perf_counter()
    for k in range(n):
        cmd = controller.compute(meas, reference, previous)
        u = np.asarray(cmd.u, dtype=float)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            raise SimulationError(f"controller {name!r} returned {cmd.u!r} at t = {meas.t:.2f} s")
        for key, value in cmd.diagnostics.items():
            diag.setdefault(key, [None] * k).append(value)
        for values in diag.values():
            if len(values) < k + 1:
                values.append(None)
        rows["t"].append(meas.t)
        rows["xi"].append(meas.xi)
        rows["q"].append(meas.q)
        rows["u"].append(u)
        rows["loop"].append(meas.loop_opening)
        rows["force"].append(meas.cylinder_force)
        rows["stops"].append(meas.stops)
        xpos, xquat = plant.body_poses()  # for the recording: the mechanism as MuJoCo has it
        rows["xpos"].append(xpos)
        rows["xquat"].append(xquat)
        meas = plant.step(u)
        previous = u
        if progress:
            progress(k + 1, n)
        if reached_at is None and reached_end(trajectory, meas.xi):
            reached_at = k + 1
        if reached_at is not None and k + 1 >= reached_at + settle_steps:
            break  # the task is done and the machine has settled
    wall = time.perf_counter() - start
    arr = {k: np.array(v) for k, v in rows.items() if k != "stops"}
    arr["xi_ref"] = trajectory.reference(arr["t"]).T  # (n, 3), after the loop: one vector call
    arr["q_ref"] = plant.kinematics.inverse(arr["xi_ref"].T).T
    diagnostics = {k: _as_array(v) for k, v in diag.items()}
    errors = path_errors(trajectory, arr["xi"])
    e_d, e_th, _ = errors
    metrics = compute_metrics(
        trajectory, arr["t"], arr["xi"], arr["u"], scenario.constraints, T, meas.xi, diagnostics,
        errors, max_loop_opening_mm=float(arr["loop"].max() * 1e3),
        steps_at_a_stop=int(sum(bool(s) for s in rows["stops"])), wall_time_s=wall)
    return RunResult(
        scenario=scenario.name, controller=name, trajectory=trajectory, t=arr["t"], xi=arr["xi"],
        q=arr["q"], u=arr["u"], xi_ref=arr["xi_ref"], q_ref=arr["q_ref"], e_d=e_d, e_theta=e_th,
        loop_opening=arr["loop"], cylinder_force=arr["force"], stops=rows["stops"],
        diagnostics=diagnostics, metrics=metrics, wall_time=wall, final_xi=meas.xi,
        body_xpos=arr["xpos"], body_xquat=arr["xquat"])


def _as_array(values: list) -> np.ndarray:
    """A diagnostic's per-step values as an array: float (n,) or (n, m), or object for text."""
    if any(isinstance(v, str) for v in values):
        return np.array(values, dtype=object)
    return np.array(values, dtype=float)
