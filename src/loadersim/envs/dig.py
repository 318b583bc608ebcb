"""`LoaderDigEnv`: one dig of a scenario as a Gymnasium episode.

- **Action**: the three velocity commands (ṡ_v, l̇_l, l̇_t) [m/s], a Box within the scenario's
  input bounds (±1 m/s where a bound is infinite); the rate limits of Eq. 19 are applied to it
  as the system constraints apply them to every controller (`info["rate_limited"]` says when).
- **Observation** (float64): drive coordinates q [m] (3), tip pose ξ [m, m, rad] (3), progress
  along the path [-] (1), the reference ξr(t + i·T) for i = 1 … `preview` relative to the tip
  [m, m, rad] (3·preview), and on the lag and hydraulic plants the four chamber pressures [MPa]
  (4), with a soil model the payload [t] (1).
- **Reward** per step: 10·Δprogress (the share of the path gained) − 10·e_d [m] (distance to the
  path) − 0.01·|Δu|² [(m/s)²]; at position 5 a bonus of 1.
- **terminated** when the tip reaches position 5 (within `END_RADIUS` of it); **truncated** at
  the scenario's timeout.
- **info**: e_d [m], e_theta [rad], progress, time [s], stops, rate_limited, and the drive signals.

Deterministic for a seed (the seed also seeds the plant's measurement noise, if the scenario has any).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np

from loadersim.interface import Reference
from loadersim.metrics import path_errors, reached_end
from loadersim.scenario import Scenario, load_scenario
from loadersim.simulation import build_plant, build_trajectory, pile_of, run_steps

UNBOUNDED_COMMAND = 1.0  # [m/s] the action bound where the scenario sets none
END_RADIUS = 0.3
"""[m] the episode ends at position 5 only with the tip this close to it: a tip far off the
path has its nearest path point at the end too (a random policy's). The bundled controllers
reach the end within 0.22 m of it (PID digging gravel; docs/metrics.md)."""
PROGRESS_WEIGHT = 10.0  # reward per whole path gained [1]
ERROR_WEIGHT = 10.0  # penalty per metre of e_d, each step [1/m]
EFFORT_WEIGHT = 0.01  # penalty per (m/s)² of command change, each step [s²/m²]
FINISH_BONUS = 1.0  # at position 5 [1]


class LoaderDigEnv(gymnasium.Env):
    """A scenario's dig as an episode (module docstring).

    Args:
        scenario: a bundled name ("group2"), a scenario file, or a `Scenario`.
        overrides: dotted settings on top of the file ({"plant.drives": "hydraulic"}).
        preview: how many future reference poses the observation holds.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: str | Scenario = "group2", overrides: dict[str, Any] | None = None,
                 preview: int = 5):
        super().__init__()
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
        if isinstance(preview, bool) or not (isinstance(preview, int) and 0 <= preview <= 100):
            raise ValueError(f"preview must be an integer in [0, 100], got {preview!r}")
        self.preview = preview
        self.plant = build_plant(self.scenario)
        self.trajectory = build_trajectory(self.scenario, self.plant)
        self.plant.set_soil(self.scenario.soil, pile_of(self.trajectory))
        self.reference = Reference(self.trajectory, self.plant.kinematics)
        self.period = self.plant.control_period
        self.max_steps = run_steps(self.scenario, self.trajectory, self.period)
        c = self.scenario.constraints
        low = np.where(np.isfinite(c.u_min), c.u_min, -UNBOUNDED_COMMAND)
        high = np.where(np.isfinite(c.u_max), c.u_max, UNBOUNDED_COMMAND)
        self.action_space = gymnasium.spaces.Box(low=low, high=high, dtype=np.float64)
        first = self.plant.reset()
        self._extras = [k for k in ("p_lift_cap", "p_lift_rod", "p_tilt_cap", "p_tilt_rod") if k in first.drive_signals]
        self._payload = "payload" in first.drive_signals
        size = 7 + 3 * preview + len(self._extras) + int(self._payload)
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        self.measurement = first
        self.previous = np.zeros(3)

    def _progress(self, xi) -> float:
        return self.trajectory.nearest_arc(xi[:2]) / self.trajectory.length

    def _observation(self) -> np.ndarray:
        m = self.measurement
        parts = [m.q, m.xi, [self._progress(m.xi)]]
        if self.preview:
            times = m.t + self.period * np.arange(1, self.preview + 1)
            ahead = self.trajectory.reference(times).T - m.xi  # (preview, 3), relative to the tip
            parts.append(ahead.ravel())
        parts.append([m.drive_signals[k] / 1e6 for k in self._extras])
        if self._payload:
            parts.append([m.drive_signals["payload"] / 1e3])
        return np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts])

    def _errors(self, xi) -> tuple[float, float, float]:
        """(e_d [m], e_θ [rad], progress [-]) of a tip pose, as the metrics measure them."""
        e_d, e_th, arc = path_errors(self.trajectory, np.asarray(xi)[None, :])
        return float(e_d[0]), float(e_th[0]), float(arc[0]) / self.trajectory.length

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.measurement = self.plant.reset(noise_seed=seed)  # the episode's seed seeds the noise too
        self.previous = np.zeros(3)
        self.steps = 0
        e_d, e_th, self._last_progress = self._errors(self.plant.true_measurement.xi)
        return self._observation(), {"e_d": e_d, "e_theta": e_th, "progress": self._last_progress, "t": 0.0}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(3), self.action_space.low, self.action_space.high)
        u = self.scenario.constraints.apply(a, self.previous, self.period)
        limited = bool(np.any(np.abs(u - a) > 1e-12))
        self.measurement = self.plant.step(u)
        true = self.plant.true_measurement
        self.steps += 1
        e_d, e_th, progress = self._errors(true.xi)
        done = (reached_end(self.trajectory, true.xi)
                and math.hypot(*(true.xi[:2] - self.trajectory.positions[5])) <= END_RADIUS)
        reward = (PROGRESS_WEIGHT * (progress - self._last_progress) - ERROR_WEIGHT * e_d
                  - EFFORT_WEIGHT * float(np.sum((u - self.previous) ** 2)) + (FINISH_BONUS if done else 0.0))
        self._last_progress = progress
        self.previous = u
        info = {"e_d": e_d, "e_theta": e_th, "progress": progress, "t": true.t, "stops": true.stops,
                "rate_limited": limited, "command": u, **true.drive_signals}
        return self._observation(), float(reward), bool(done), bool(self.steps >= self.max_steps and not done), info
