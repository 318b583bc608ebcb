"""The MJCF model: generated from the table, pins as in the reference geometry, home pose, stepping."""

from __future__ import annotations

import math
import tomllib

import mujoco
import numpy as np
import pytest

from loadersim.geometry import PIN_NAMES, Geometry
from loadersim.model_generator import generate
from loadersim.paths import default_model_path, models_dir

TABLE = models_dir() / "loader_geometry.toml"


def test_committed_model_is_the_generators_output():
    assert default_model_path().read_text() == generate(TABLE), (
        "models/loader.xml is stale: python -m loadersim.model_generator "
        "models/loader_geometry.toml models/loader.xml")


def test_pins_match_the_reference_geometry_within_1_mm(plant):
    table = tomllib.loads(TABLE.read_text())
    dig = table["poses"]["dig_flat"]
    home = plant.kinematics.drive_points(plant.reset().q)
    for name in PIN_NAMES:
        expected = dig.get(name) or table["frame"][name]
        assert np.hypot(*(np.subtract(home[name], expected))) < 1e-3, name
    model_pins, table_pins = plant.geometry.pins, Geometry.from_table(TABLE).pins
    for name in PIN_NAMES:
        np.testing.assert_allclose(getattr(model_pins, name), getattr(table_pins, name), atol=1e-6)
    assert model_pins.link_length == pytest.approx(table_pins.link_length, abs=1e-6)


def test_limits_are_the_tables_strokes_and_stops(plant):
    lim, ref = plant.geometry.limits, Geometry.from_table(TABLE).limits
    for name in ("lift", "tilt", "bucket", "rocker"):
        assert getattr(lim, name).lo == pytest.approx(getattr(ref, name).lo, abs=1e-9)
        assert getattr(lim, name).hi == pytest.approx(getattr(ref, name).hi, abs=1e-9)


def test_home_keyframe_is_the_flat_dig_pose(plant):
    table = tomllib.loads(TABLE.read_text())
    dig = table["poses"]["dig_flat"]
    meas = plant.reset()
    assert meas.xi[1] == pytest.approx(0.0, abs=1e-6)  # tip on the ground
    assert math.degrees(meas.xi[2]) == pytest.approx(dig["psi_deg"], abs=1e-4)  # floor level
    assert meas.xi[0] == pytest.approx(dig["P"][0], abs=1e-3)
    assert meas.q[1] == pytest.approx(dig["l_l"], abs=1e-3)
    assert meas.q[2] == pytest.approx(dig["l_t"], abs=1e-3)
    np.testing.assert_allclose(plant.data.act, meas.q, atol=1e-9)  # drives seeded: nothing moves


def test_model_steps_under_random_commands_without_warnings():
    model = mujoco.MjModel.from_xml_path(str(default_model_path()))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(0)
    for _ in range(100):
        data.ctrl[:] = rng.uniform(-0.05, 0.05, size=model.nu)
        mujoco.mj_step(model, data, 50)
    assert all(data.warning[i].number == 0 for i in range(len(data.warning)))
    assert np.all(np.isfinite(data.qpos))
