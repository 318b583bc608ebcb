"""The horizon trade-off (the paper's conclusion 1): what a longer horizon does, per formulation.

The paper's move blocking holds the last free input to the end of the horizon, so a longer Np
makes the prediction fly straight on where the path turns: Group 2's max e_d grows from 27 mm
(Np 10) to 89 mm (Np 40) at Nc = 2. The default tail follows the path's feasible inputs after
the free moves; these tests hold the measured improvement and the paper's formulation in place.
"""

from __future__ import annotations

import pytest

from loadersim.controllers.nmpc import NMPCSettings
from loadersim.scenario import load_scenario
from loadersim.simulation import run_controller


def _max_e_d(plant, **settings):
    scenario = load_scenario("group2")
    scenario = scenario.replace(controller_settings={"nmpc": NMPCSettings(**settings)})
    m = run_controller(scenario, "nmpc", plant).metrics
    assert m.completed
    return m.max_e_d


@pytest.fixture(scope="module")
def default_by_np(plant):
    return {n_p: _max_e_d(plant, n_p=n_p, n_c=2) for n_p in (10, 20, 40)}


def test_the_papers_formulation_is_selectable_and_reproduces_its_growth(plant):
    paper = dict(tracking="paper", tail="held", n_c=2)
    assert _max_e_d(plant, n_p=10, **paper) == pytest.approx(0.0274, abs=3e-3)  # the golden Np 10
    assert _max_e_d(plant, n_p=40, **paper) == pytest.approx(0.0888, abs=5e-3)  # 3.2x worse


def test_a_longer_horizon_costs_far_less_with_the_default_tail(default_by_np):
    # measured: 31.5, 37.3, 38.0 mm (x1.18, x1.21) against the paper's 27.4, 50.7, 88.8 (x3.2)
    for n_p in (20, 40):
        assert default_by_np[n_p] <= 1.3 * default_by_np[10]
        assert default_by_np[n_p] < 0.5 * 0.0888


@pytest.mark.xfail(strict=True, reason=(
    "the target 'a longer horizon never worse by more than 10 %' is not met: default formulation, "
    "Group 2, Nc 2: max e_d 31.5 mm (Np 10), 37.3 (Np 20, +18 %), 38.0 (Np 40, +21 %). The rest "
    "of the growth sits after position 3, where the path asks the vehicle to reverse (structural); "
    "see docs/nmpc.md. strict: if this starts to pass, say why."))
def test_a_longer_horizon_is_no_worse_than_10_percent(default_by_np):
    for n_p in (20, 40):
        assert default_by_np[n_p] <= 1.1 * default_by_np[10]
