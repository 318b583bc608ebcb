"""The plant against the analytic model, its stops, forces and warnings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from loadersim.exceptions import SettingsError, SimulationError
from loadersim.plant import Plant


def _varied_drive_profile(home, t):
    """A drive-space path from home up near the top of the lift and back, with the vehicle
    reversing and the tilt wiggling [m]; its derivative is the command."""
    top = np.array([0.0, 2.30, 2.03])
    a = 0.5 * (1 - np.cos(np.pi * min(t, 18.0) / 9.0))
    return home + a * (top - home) + np.array([0.8 * np.sin(0.5 * t), 0.0, 0.04 * np.sin(1.1 * t)])


def test_mujoco_follows_the_analytic_model_over_20_s():
    plant = Plant()
    meas = plant.reset()
    kin, T = plant.kinematics, plant.control_period
    home, integral = meas.q.copy(), meas.q.copy()
    worst = dict(tip=0.0, angle=0.0, drive=0.0, loop=0.0)
    for k in range(int(20 / T)):
        u = (_varied_drive_profile(home, (k + 1) * T) - _varied_drive_profile(home, k * T)) / T
        if 100 <= k < 110:
            u = np.zeros(3)  # a hold
        meas = plant.step(u)
        integral += u * T
        xi = kin.forward(meas.q)  # also asserts the pose stays inside the workspace
        worst["tip"] = max(worst["tip"], float(np.hypot(*(meas.xi[:2] - xi[:2]))))
        worst["angle"] = max(worst["angle"], abs(float(meas.xi[2] - xi[2])))
        worst["drive"] = max(worst["drive"], float(np.max(np.abs(meas.q - integral))))
        worst["loop"] = max(worst["loop"], meas.loop_opening)
    assert meas.t == pytest.approx(20.0)
    assert worst["tip"] < 0.5e-3
    assert worst["angle"] < math.radians(0.05)
    assert worst["drive"] < 0.5e-3
    assert worst["loop"] < 0.05e-3


def test_lift_cylinder_carries_the_boom_in_compression():
    plant = Plant()
    plant.reset()
    for _ in range(10):
        meas = plant.step(np.zeros(3))
    # boom + bucket (2.4 t) at ~2-4 m from O2 on a 0.9 m lever: tens of kN of push.
    assert 2e4 < meas.cylinder_force[0] < 3e5
    assert not meas.stops


def test_a_stroke_end_shows_in_the_measurement():
    plant = Plant()
    meas = plant.reset()
    for _ in range(40):  # retract the tilt cylinder at 0.2 m/s for 2 s: 0.4 m asked, ~0.18 m left
        meas = plant.step(np.array([0.0, 0.0, -0.2]))
    assert "tilt_min" in meas.stops or "bucket_dump" in meas.stops
    assert meas.q[2] > plant.reset().q[2] - 0.4 + 0.1  # it did not follow the command through


def test_a_diverged_state_raises():
    plant = Plant()
    plant.reset()
    plant.data.qvel[0] = np.nan
    with pytest.raises(SimulationError, match="mjWARN_BADQVEL"):
        plant.step(np.zeros(3))


def test_bad_command_and_period_are_rejected():
    plant = Plant()
    with pytest.raises(SimulationError, match="3 finite"):
        plant.step([0.0, np.inf, 0.0])
    with pytest.raises(SettingsError, match="multiple of the physics step"):
        Plant(control_period=0.0505)
