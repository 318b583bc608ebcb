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
