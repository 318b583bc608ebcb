"""Shared fixtures: one compiled reference model per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from loadersim.plant import Plant

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def plant() -> Plant:
    return Plant()


@pytest.fixture(scope="session")
def kin(plant):
    return plant.kinematics


PAPER_GROUPS = ("group1", "group2", "group3")
PAPER_CONTROLLERS = ("nmpc", "pid", "smc")


@pytest.fixture(scope="session")
def paper_runs(plant):
    """Every controller on every paper group, run once per test session: {(group, name): result}."""
    from loadersim.scenario import load_scenario
    from loadersim.simulation import run_controller

    return {(g, c): run_controller(load_scenario(g), c, plant)
            for g in PAPER_GROUPS for c in PAPER_CONTROLLERS}
