"""Dead-time compensation: the commands a controller has sent that have not acted yet.

A command computed at t_k acts from t_k + D, D the delay between controller and drives (loop
latency plus the valves' dead time), D = n·T + r with 0 ≤ r < T. The state a new command meets
is therefore the measured one moved on by the commands still in the pipeline: u_{k−n−1} for r,
then u_{k−n} … u_{k−1} for T each. A controller that plans from that state (a Smith-predictor
style prediction through its own model) is not surprised by its own last commands.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from loadersim.controllers.nmpc_problem import lag_factors, lag_step
from loadersim.exceptions import SettingsError

Segment = tuple[np.ndarray, float]
"""A command [m/s] and how long it acts [s]."""


class CommandPipeline:
    """The commands sent in the last D + T seconds, for a delay D [s] and control period T [s]."""

    def __init__(self, delay: float, period: float):
        if not (math.isfinite(delay) and delay >= 0 and period > 0):
            raise SettingsError(f"a command delay needs delay >= 0 [s] and period > 0 [s], got {delay}, {period}")
        self.delay, self.period = delay, period
        self.steps = int(math.floor(delay / period + 1e-9))  # n: whole periods (1e-9: round-off of D/T)
        rest = delay - self.steps * period
        self.rest = 0.0 if rest < 1e-9 else rest  # r [s]; below 1 ns it is round-off
        self.reset()

    def reset(self) -> None:
        """Nothing sent yet: the pipeline holds zeros (the machine at rest)."""
        self._sent = deque([np.zeros(3)] * (self.steps + 2), maxlen=self.steps + 2)  # newest last

    def push(self, command) -> None:
        """Records the command sent last, u_{k−1} [m/s]."""
        self._sent.append(np.asarray(command, float).copy())

    def _sent_ago(self, j: int) -> np.ndarray:
        """u_{k−j}: the command sent j periods ago (j ≥ 1)."""
        return self._sent[-j]

    def last_period(self) -> list[Segment]:
        """What acted on the drives over [t_{k−1}, t_k): u_{k−n−2} for r, then u_{k−n−1}."""
        n, r, T = self.steps, self.rest, self.period
        return [(self._sent_ago(n + 2), r), (self._sent_ago(n + 1), T - r)]

    def pending(self) -> list[Segment]:
        """What will act over [t_k, t_k + D) whatever is decided now: u_{k−n−1} for r, then
        u_{k−n} … u_{k−1} for T each."""
        n, r, T = self.steps, self.rest, self.period
        return [(self._sent_ago(n + 1), r)] + [(self._sent_ago(j), T) for j in range(n, 0, -1)]

    def first_move(self, q, rates, lag_time=None, offset=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(the drives' rates w now [m/s]; the drives q0 [m] and rates w0 [m/s] a command computed
        now meets): the last period's commands acted on `rates` (`last_period`), then the ones
        still pending (`pending`, with the disturbance `offset`), through `advance`. Without a lag
        and a delay nothing is pending and the rates are the last command: that answer is given
        without stepping (a tenth of the cost, the same numbers)."""
        if lag_time is None and self.delay == 0:
            now = self._sent_ago(1)
            return now, np.array(q, dtype=float), now
        now = advance(q, rates, self.last_period(), lag_time)[1]
        q0, w0 = advance(q, now, self.pending(), lag_time, offset)
        return now, q0, w0


def advance(q, rates, segments: list[Segment], lag_time=None, offset=None) -> tuple[np.ndarray, np.ndarray]:
    """Drive coordinates q [m] and rates w [m/s] after the commands of `segments` acted.

    Without `lag_time` the drives move at the commanded rates (Eq. 22), w = the last command;
    with it (τ per drive [s], 0 = none) the rates follow the commands through the first-order
    lag of the NMPC's prediction (`nmpc_problem.lag_step`, Eq. 22 with the valves' lag), exact
    for a command held over its segment. `offset` [m/s] is added to every command (the NMPC's
    drive-rate disturbance). Zero-length segments change nothing.
    """
    q, w = np.asarray(q, float).copy(), np.asarray(rates, float).copy()
    for u, dt in segments:
        if dt <= 0:
            continue
        u = u if offset is None else u + offset
        if lag_time is None:
            q, w = q + dt * u, u.copy()
        else:
            q, w = lag_step(q, w, u, lag_factors(lag_time, dt), dt)
    return q, w
