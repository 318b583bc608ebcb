"""All controllers derive from Controller: built from settings, reset, then one command a step.

A controller sees only what a real one could: the measurement, the reference and its own
previous command, plus the analytic model of the machine it was designed with (`ControlContext`).
It never sees the plant.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping

import numpy as np

from loadersim.constraints import SystemConstraints
from loadersim.kinematics import Kinematics
from loadersim.plant import Measurement
from loadersim.trajectory import Trajectory


@dataclass(frozen=True)
class ControlContext:
    """What a controller is designed with.

    Attributes:
        kinematics: the analytic model Φk, Φk⁻¹ of the machine.
        constraints: the system constraints of Eq. 19.
        period: control period T [s].
    """

    kinematics: Kinematics
    constraints: SystemConstraints
    period: float


class Reference:
    """Access to the target: time-indexed ξr(t), its drive-space image, and tracking points."""

    def __init__(self, trajectory: Trajectory, kinematics: Kinematics):
        self.trajectory = trajectory
        self._kinematics = kinematics

    def pose(self, t: float) -> np.ndarray:
        """ξr(t) (Eq. 18) [m, m, rad]."""
        return self.trajectory.reference(t)

    def drive(self, t: float) -> np.ndarray:
        """L_drive,r(t) = Φk⁻¹(ξr(t)) (Eq. 33) [m]."""
        return self._kinematics.inverse(self.trajectory.reference(t))

    def tracking_points(self, tip, count: int, period: float) -> np.ndarray:
        """Tracking points of Eqs. 25–26 from the tip position, shape (3, count + 1)."""
        return self.trajectory.tracking_points(tip, count, period)


@dataclass(frozen=True)
class Command:
    """A velocity command u = (ṡ_v, l̇_l, l̇_t) [m/s] with the controller's diagnostics.

    Diagnostics are scalars keyed by name (e.g. ``solve_time`` [s], ``status``); the runner
    records them as time series without per-controller code.
    """

    u: np.ndarray
    diagnostics: Mapping[str, Any] = field(default_factory=dict)


class Controller(ABC):
    """Base class of every trajectory-tracking controller.

    Subclasses set `Settings` (a frozen dataclass validated in `__post_init__`) and implement
    `reset` and `compute`.
    """

    Settings: ClassVar[type]
    description: ClassVar[str] = ""

    def __init__(self, settings, context: ControlContext):
        if not isinstance(settings, self.Settings):
            raise TypeError(f"{type(self).__name__} needs {self.Settings.__name__}, got {type(settings).__name__}")
        self.settings = settings
        self.context = context

    @abstractmethod
    def reset(self) -> None:
        """Forgets every internal state before a run."""

    @abstractmethod
    def compute(self, measurement: Measurement, reference: Reference, previous: np.ndarray) -> Command:
        """Maps the measurement at time t to the command held over [t, t + T).

        Args:
            measurement: what the plant measured at t.
            reference: the target trajectory.
            previous: the command applied over [t − T, t) [m/s]; zeros at the start.
        """
