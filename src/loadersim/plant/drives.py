"""Drive levels of the plant: how a velocity command becomes motion (docs/hydraulics.md).

- ``kinematic`` (L0, the paper's prototype): stiff velocity servos follow ∫u; MuJoCo steps a
  whole control period in C. No object here: `Plant` steps it itself.
- ``lag`` (L1, `LagDrives`): each cylinder's velocity follows the command through the valve's
  first-order lag (updated exactly), optionally after a dead time; the pump's flow is shared
  when the two ask for more than Q_P; the servo's force range is the relief pressure × area,
  so a cylinder stalls where a relief would open.
- ``hydraulic`` (L2, `HydraulicDrives`): valves, chamber pressures and the pump of
  `plant.hydraulics`; the piston force goes into MuJoCo as a joint force.

In both L1 and L2 the vehicle is a velocity servo whose force is limited to ±μ·N, N the machine's
weight with its payload, reset every control period (`Traction`): it slips instead of pushing
harder. Commands stay velocities [m/s]: a cylinder's command opens its valve by u·A/Q_rated,
Q_rated the valve's rated flow (the machine table sets it to A_A·u_max of Eq. 19), so every
controller runs unchanged on every level. In L1 the same mapping is exact: the lagged velocity
is the command itself, capped only by the pump.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import mujoco

from loadersim.exceptions import SettingsError
from loadersim.plant.hydraulic_machine import HydraulicMachine
from loadersim.plant.hydraulics import CylinderState, pump_state

DRIVE_LEVELS = ("kinematic", "lag", "hydraulic")
GRAVITY = 9.81  # [m/s²]
AT_LIMIT = 0.999  # a servo force above this share of its range counts as at the limit [-]
LAG_SERVO_KP = 5e7  # [N/m] the order of an oil column's stiffness β·A/L (docs/hydraulics.md)
LAG_SERVO_KV = 2e5  # [N·s/m] light damping, like an oil column; it acts on the absolute rate, so more would eat the relief force
SLIP_MIN_COMMAND = 0.01  # [m/s] below this vehicle command the slip is reported as 0


@dataclass(frozen=True)
class PlantSettings:
    """The plant's physics level.

    Attributes:
        drives: "kinematic" (default, the paper's), "lag" or "hydraulic" (see the module doc).
        dead_time: lag and hydraulic levels: how long every command waits before it acts [s]
            (a multiple of the physics step; 0 = none).
        payload: a constant load in the bucket [kg], its weight at the bucket's centre of mass
            (inertia neglected); it counts in the traction's normal force.
    """

    drives: str = "kinematic"
    dead_time: float = 0.0
    payload: float = 0.0

    def __post_init__(self) -> None:
        if self.drives not in DRIVE_LEVELS:
            raise SettingsError(f"[plant] drives {self.drives!r} unknown; choose one of {DRIVE_LEVELS}")
        if not (math.isfinite(self.dead_time) and 0 <= self.dead_time <= 1.0):
            raise SettingsError(f"[plant] dead_time must be in [0, 1] s, got {self.dead_time!r}")
        if not (math.isfinite(self.payload) and 0 <= self.payload <= 1e5):
            raise SettingsError(f"[plant] payload must be in [0, 100000] kg, got {self.payload!r}")


class DriveIndex:
    """Where the vehicle, lift and tilt live in a MuJoCo model: joint qpos/dof, actuator, act."""

    def __init__(self, model, names=("vehicle", "lift", "tilt")):
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        self.qpos = [int(model.jnt_qposadr[j]) for j in jid]
        self.dof = [int(model.jnt_dofadr[j]) for j in jid]
        self.actuator = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names]
        self.act = [int(model.actuator_actadr[a]) for a in self.actuator]
        self.kp = [float(model.actuator_gainprm[a, 0]) for a in self.actuator]


class Traction:
    """The vehicle servo's force limited to ±μ·N [N], N = (machine + payload)·g + the soil's
    downward force, set once per control period; slip = 1 − ṡ_v/u_v."""

    def __init__(self, model, index: DriveIndex, mu: float, payload: float):
        self.model, self.index, self.mu = model, index, mu
        self.machine_mass = float(model.body_subtreemass[0])  # [kg], everything on the wheels
        self.payload = payload
        a = index.actuator[0]
        model.actuator_forcelimited[a] = 1
        self.limit = 0.0
        self.set_normal_force()

    def set_normal_force(self, soil_vertical: float = 0.0) -> None:
        """Resets the force range from the weight and a downward soil force [N]."""
        normal = (self.machine_mass + self.payload) * GRAVITY + soil_vertical
        self.limit = self.mu * max(normal, 0.0)
        self.model.actuator_forcerange[self.index.actuator[0]] = (-self.limit, self.limit)

    def limited(self, data) -> bool:
        return abs(float(data.actuator_force[self.index.actuator[0]])) >= AT_LIMIT * self.limit

    def slip(self, data, command: float) -> float:
        """1 − ṡ_v/u_v [-] (0 for a standing command)."""
        if abs(command) < SLIP_MIN_COMMAND:
            return 0.0
        return 1.0 - float(data.qvel[self.index.dof[0]]) / command


def clamp_windup(data, index: DriveIndex, i: int, lo: float, hi: float) -> None:
    """Keeps an integrating servo's setpoint within the force range of its joint: while the force
    is saturated the setpoint would run away and make the drive jump when the load drops."""
    q = float(data.qpos[index.qpos[i]])
    a = index.act[i]
    kp = index.kp[i]
    act = float(data.act[a])
    if act > q + hi / kp:
        data.act[a] = q + hi / kp
    elif act < q + lo / kp:
        data.act[a] = q + lo / kp


class Tallies:
    """Time [s] at a relief, with the pump saturated and with traction at its limit, and the
    pump's hydraulic energy ∫p_P·Q dt [J], since the reset."""

    def __init__(self):
        self.relief = self.pump_saturated = self.traction_limited = self.energy = 0.0

    def as_signals(self) -> dict[str, float]:
        return {"time_at_relief": self.relief, "time_pump_saturated": self.pump_saturated,
                "time_traction_limited": self.traction_limited, "hydraulic_energy": self.energy}


class _Drives:
    """What L1 and L2 share: the dead-time queue, the traction, the tallies and the command."""

    def __init__(self, model, data, machine: HydraulicMachine, settings: PlantSettings):
        self.model, self.data, self.machine, self.settings = model, data, machine, settings
        self.index = DriveIndex(model)
        self.h = float(model.opt.timestep)
        steps = settings.dead_time / self.h
        if abs(steps - round(steps)) > 1e-6:
            raise SettingsError(f"[plant] dead_time {settings.dead_time} s must be a multiple of the "
                                f"physics step {self.h} s")
        self.delay_steps = int(round(steps))
        self.traction = Traction(model, self.index, machine.circuit.traction_coefficient, settings.payload)

    def reset(self) -> None:
        self.queue = deque([(0.0, 0.0, 0.0)] * self.delay_steps)
        self.command = (0.0, 0.0, 0.0)  # the command acting now (after the dead time)
        self.held = (0.0, 0.0, 0.0)  # the command of this control period
        self.tallies = Tallies()
        self.q_pump = 0.0

    def begin_period(self, u) -> None:
        """A new control period: the command to hold [m/s], and the traction limit."""
        self.held = (float(u[0]), float(u[1]), float(u[2]))
        self.traction.set_normal_force()

    def _next_command(self):
        if self.delay_steps:
            self.queue.append(self.held)
            return self.queue.popleft()
        return self.held

    def _after_step(self, saturated: bool, relief: bool) -> None:
        t = self.tallies
        if saturated:
            t.pump_saturated += self.h
        if relief:
            t.relief += self.h
        if self.traction.limited(self.data):
            t.traction_limited += self.h

    def signals(self) -> dict[str, float]:
        d = self.data
        return {"q_pump": self.q_pump, "f_vehicle": float(d.actuator_force[self.index.actuator[0]]),
                "traction_limit": self.traction.limit,
                "slip": self.traction.slip(d, self.command[0]), **self.tallies.as_signals()}


class LagDrives(_Drives):
    """L1: first-order velocity lag, flow sharing and relief-limited servo forces."""

    def __init__(self, model, data, machine, settings):
        super().__init__(model, data, machine, settings)
        tau = machine.circuit.spool_time_constant
        self.alpha = 1.0 - math.exp(-self.h / tau)  # exact for a command held over the step
        for a in self.index.actuator[1:]:
            model.actuator_forcelimited[a] = 1
            model.actuator_gainprm[a, 0] = LAG_SERVO_KP
            model.actuator_biasprm[a, 1:3] = (-LAG_SERVO_KP, -LAG_SERVO_KV)
        self.index = DriveIndex(model)  # with the new gains

    def reset(self) -> None:
        super().reset()
        self.w = [0.0, 0.0]  # lagged cylinder velocities [m/s]

    def physics_step(self) -> None:
        m, d, idx, c = self.model, self.data, self.index, self.machine.circuit
        u = self.command = self._next_command()
        cyl = (self.machine.lift, self.machine.tilt)
        demand = 0.0
        for i in (0, 1):
            self.w[i] += (u[i + 1] - self.w[i]) * self.alpha
            demand += cyl[i].flow(self.w[i])
        share = min(1.0, c.pump_flow / demand) if demand > 0 else 1.0
        d.ctrl[idx.actuator[0]] = u[0]
        ranges, power = [], 0.0
        for i in (0, 1):
            w, a = self.w[i] * share, idx.actuator[i + 1]
            d.ctrl[a] = w
            # pumping: the main relief limits; holding against a load: the port relief
            hi = (c.main_relief if w > 0 else cyl[i].port_relief_cap) * cyl[i].area_cap
            lo = -(c.main_relief if w < 0 else cyl[i].port_relief_rod) * cyl[i].area_rod
            m.actuator_forcerange[a] = (lo, hi)
            ranges.append((lo, hi))
        mujoco.mj_step(m, d)
        relief = False
        load = 0.0
        for i in (0, 1):
            lo, hi = ranges[i]
            f = float(d.actuator_force[idx.actuator[i + 1]])
            relief = relief or f >= AT_LIMIT * hi or f <= AT_LIMIT * lo
            w = self.w[i] * share
            if w != 0.0:
                load = max(load, abs(f) / cyl[i].area(w))
            clamp_windup(d, idx, i + 1, lo, hi)
        lim = self.traction.limit
        clamp_windup(d, idx, 0, -lim, lim)
        self.q_pump = min(demand, c.pump_flow)
        if self.q_pump > 0:
            power = min(load + c.ls_margin, c.main_relief) * self.q_pump
        self.tallies.energy += power * self.h
        self._after_step(demand > c.pump_flow, relief)

    def signals(self) -> dict[str, float]:
        return {**super().signals(), "f_lift": float(self.data.actuator_force[self.index.actuator[1]]),
                "f_tilt": float(self.data.actuator_force[self.index.actuator[2]])}


class HydraulicDrives(_Drives):
    """L2: valves, chamber pressures and one shared pump (`plant.hydraulics`)."""

    def __init__(self, model, data, machine, settings):
        super().__init__(model, data, machine, settings)
        c = machine.circuit
        self.alpha = 1.0 - math.exp(-self.h / c.spool_time_constant)
        idx = self.index
        for a in idx.actuator[1:]:  # the cylinders are pushed by their oil, not by a servo
            model.actuator_gainprm[a, 0] = 0.0
            model.actuator_biasprm[a, 1:3] = 0.0
        self.friction = []
        for i, name in ((1, "lift"), (2, "tilt")):
            cyl = machine.cylinder(name)
            coulomb = c.coulomb_fraction * c.main_relief * cyl.area_cap
            model.dof_frictionloss[idx.dof[i]] = coulomb  # MuJoCo's friction rows: implicit, no chatter
            model.dof_damping[idx.dof[i]] = c.viscous_friction
        self.cylinders = [CylinderState(machine.lift, c), CylinderState(machine.tilt, c)]

    def reset(self) -> None:
        super().reset()
        for cyl in self.cylinders:
            cyl.x = 0.0
            cyl.clear_tallies()

    def hold(self, forces) -> None:
        """Chamber pressures that hold the cylinders' static axial forces [N] (at reset)."""
        for cyl, f in zip(self.cylinders, forces):
            cyl.set_holding(float(f))

    def physics_step(self) -> None:
        m, d, idx, c = self.model, self.data, self.index, self.machine.circuit
        u = self.command = self._next_command()
        d.ctrl[idx.actuator[0]] = u[0]
        mujoco.mj_step1(m, d)
        cylinders = self.cylinders
        for i, cyl in enumerate(cylinders):
            v = u[i + 1]
            target = v * (cyl.area_cap if v >= 0 else cyl.area_rod) / cyl.rated_flow
            target = max(-1.0, min(1.0, target))  # the spool's travel
            cyl.x += (target - cyl.x) * self.alpha
        share, pressure, saturated = pump_state(cylinders, c)
        relief, q_pump = False, 0.0
        for i, cyl in enumerate(cylinders):
            q_pump += cyl.meter_in_flow(share, pressure)
            dof = idx.dof[i + 1]
            s, s_dot = float(d.qpos[idx.qpos[i + 1]]), float(d.qvel[dof])
            relief = cyl.update(s, s_dot, share, pressure, self.h) or relief
            d.qfrc_applied[dof] = cyl.force
            m.dof_damping[dof] = c.viscous_friction + self._cushion(cyl, s, s_dot)
        mujoco.mj_step2(m, d)
        lim = self.traction.limit
        clamp_windup(d, idx, 0, -lim, lim)
        self.q_pump = q_pump
        self.tallies.energy += pressure * q_pump * self.h
        self._after_step(saturated, relief or pressure >= c.main_relief)

    def _cushion(self, cyl: CylinderState, s: float, s_dot: float) -> float:
        """Extra damping [N·s/m] inside the end cushions, when moving toward the end."""
        c, length = self.machine.circuit, self.machine.circuit.cushion_length
        if length <= 0:
            return 0.0
        to_end = cyl.cylinder.stroke_max - s if s_dot > 0 else s - cyl.cylinder.stroke_min
        if to_end >= length:
            return 0.0
        return c.cushion_damping * (1.0 - max(to_end, 0.0) / length)

    def signals(self) -> dict[str, float]:
        lift, tilt = self.cylinders
        return {**super().signals(), "p_lift_cap": lift.p_cap, "p_lift_rod": lift.p_rod,
                "p_tilt_cap": tilt.p_cap, "p_tilt_rod": tilt.p_rod,
                "f_lift": lift.force, "f_tilt": tilt.force}
