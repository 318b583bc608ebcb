"""The horizon trade-off (the paper's conclusion 1): what a longer horizon does, per formulation.

The paper's move blocking holds the last free input to the end of the horizon, so a longer Np
makes the prediction fly straight on where the path turns: Group 2's max e_d grows from 27 mm
(Np 10) to 89 mm (Np 40) at Nc = 2. The default tail follows the path's feasible inputs after
the free moves; spreading the moves over the horizon (`move_span`) removes the rest of the
growth where there are enough of them (Nc ≥ 5). These tests hold the measured improvements and
the paper's formulation in place.
"""

from __future__ import annotations

import dataclasses

import pytest

from loadersim.controllers.nmpc import NMPCSettings
from loadersim.controllers.nmpc_problem import ProblemShape
from loadersim.exceptions import SettingsError
from loadersim.scenario import load_scenario
from loadersim.simulation import run_controller


def _max_e_d(plant, **settings):
    scenario = load_scenario("group2")
    scenario = scenario.replace(controller_settings={"nmpc": NMPCSettings(**settings)})
    m = run_controller(scenario, "nmpc", plant).metrics
    assert m.completed and m.constraint_violation_count == 0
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
    "the target 'a longer horizon never worse by more than 10 %' is not met at Nc 2: default "
    "formulation, Group 2: max e_d 31.5 mm (Np 10), 37.3 (Np 20, +18 %), 38.0 (Np 40, +21 %); "
    "not noise (±4 % path-speed changes move each by at most 4 mm). Np 10 is the best of Np 8…44 (a plateau "
    "of 34-41 mm from Np 12); the peak sits at position 3 / on the rise, where the path asks the "
    "vehicle to stop and reverse. Tried and measured in docs/nmpc.md: spread moves, decaying or "
    "rate-limited tails, clipped tails, discounting, windowed corrections, a pre-stabilised tail: "
    "none holds at both Np 20 and 40 with two moves. The contour/lag split (lag_weight, tested "
    "below) meets the target on the kinematic plant only (not with drive lag or hydraulics) and "
    "costs 2.5x in max e_theta, so it is an option, not the default. At Nc 2 a longer horizon "
    "is worse in every measure (max e_theta x2.3, rms e_d +18 % at Np 40); e_d flattens only where "
    "theta takes the miss (docs/nmpc.md, 'A longer horizon in every measure'); with the angle "
    "following the lag (theta_lag_limit, tested below) the split meets it at the default's e_theta "
    "within 0.16 deg, an option because hard paths run later. "
    "strict: if this starts to pass, say why."))
def test_a_longer_horizon_is_no_worse_than_10_percent(default_by_np):
    for n_p in (20, 40):
        assert default_by_np[n_p] <= 1.1 * default_by_np[10]


SPLIT = dict(n_c=2, lag_weight=0.03, lag_band=0.05, q_v=100.0)


def test_with_the_contour_lag_split_a_longer_horizon_tracks_no_worse(plant):
    # On the kinematic plant (with drive lag it does not hold, docs/nmpc.md). Measured: max e_d 28.8 (Np 10), 29.7 (Np 20), 27.6 mm (Np 40), against 31.5 / 37.3 / 38.0 mm
    # without the split. The 10 % target, and each within 10 % of its measured value
    # (solver round-off across platforms; the corner and the rise decide the max, and small
    # changes move it by a few mm, docs/nmpc.md).
    by_np = {n_p: _max_e_d(plant, n_p=n_p, **SPLIT) for n_p in (10, 20, 40)}
    for n_p, measured in ((10, 0.0288), (20, 0.0297), (40, 0.0276)):
        assert by_np[n_p] <= 1.1 * measured
    for n_p in (20, 40):
        assert by_np[n_p] <= 1.1 * by_np[10]


def test_with_the_angle_following_the_lag_the_split_keeps_its_flat_horizon_and_the_orientation(plant):
    # theta_lag_limit 0.04: θ compared where the lag puts the tip. Measured, Group 2, Nc 2, Np 10 /
    # 20 / 40: max e_d 31.7 / 30.1 / 28.5 mm at max e_θ 0.70 / 0.83 / 1.29° (the split alone:
    # 28.8 / 29.7 / 27.6 mm at 1.37 / 1.40 / 1.86°; the default 31.5 / 37.3 / 38.0 at 0.54 / 0.67 /
    # 1.23°). Bounds: the 10 %, each measured value + 10 % (round-off across platforms),
    # and e_θ below the split's.
    scenario = load_scenario("group2")
    runs = {n_p: run_controller(scenario.replace(controller_settings={"nmpc": NMPCSettings(
        n_p=n_p, q_v_speed=0.5, theta_lag_limit=0.04, **SPLIT)}), "nmpc", plant).metrics for n_p in (10, 20, 40)}
    for n_p, e_d, e_theta in ((10, 0.0317, 0.70), (20, 0.0301, 0.83), (40, 0.0285, 1.29)):
        m = runs[n_p]
        assert m.completed and m.constraint_violation_count == 0
        assert m.max_e_d <= 1.1 * e_d and m.max_e_theta_deg <= 1.1 * e_theta
        assert m.max_e_d <= 1.1 * runs[10].max_e_d
    assert max(m.max_e_theta_deg for m in runs.values()) < 1.4  # the split alone: 1.86°


def test_the_split_keeps_slow_paths_on_time_with_a_speed_relative_progress_weight(plant):
    # q_v 100 is an absolute weight: at v_r 0.05 m/s the split ran Group 2 5.7 s late (measured,
    # 7 % of the 83 s nominal). Held at 0.5 m/s and scaled by (0.5/v_r)² it is on time (measured
    # −0.10 s); the bound is the 5 % the default is held to (tests/test_finishing.py).
    base = load_scenario("group2")
    scenario = base.replace(trajectory=dataclasses.replace(base.trajectory, speed=0.05),
                            controller_settings={"nmpc": NMPCSettings(**SPLIT, q_v_speed=0.5)})
    m = run_controller(scenario, "nmpc", plant).metrics
    assert m.completed and abs(m.lateness) < 0.05 * m.nominal_time_to_position_5
    assert m.max_e_d < 0.035  # measured 31.2 mm (the default: 36.1)


def test_moves_spread_over_the_horizon_keep_long_horizons_from_tracking_worse(plant):
    # Nc 5, the moves spread over the first half of the horizon: measured 30.9 (Np 20) and 33.0 mm
    # (Np 40) against 52.0 mm for Np 40 with consecutive moves; the bound adds 10 % to the measured
    # values for solver round-off across platforms, well below the consecutive layout's 52 mm.
    spread = {n_p: _max_e_d(plant, n_p=n_p, n_c=5, move_span=n_p // 2 - 1) for n_p in (20, 40)}
    consecutive = _max_e_d(plant, n_p=40, n_c=5)
    assert spread[20] <= 1.1 * 0.0309 and spread[40] <= 1.1 * 0.0330
    assert spread[40] < 0.75 * consecutive


def test_the_blend_spreads_moves_as_straight_lines_and_defaults_to_the_papers_blocking():
    ramp = ProblemShape(n_p=6, n_c=2, period=0.05, knots=(0, 3)).blend
    assert ramp[:, 1] == pytest.approx([0, 1 / 3, 2 / 3, 1, 1, 1])
    assert ramp.sum(axis=1) == pytest.approx(1.0)
    assert ProblemShape(n_p=6, n_c=2, period=0.05, knots=(0, 3)).gaps == (1, 3)
    held = ProblemShape(n_p=4, n_c=2, period=0.05).blend  # moves at steps 0 and 1, then held
    assert held.tolist() == [[1, 0], [0, 1], [0, 1], [0, 1]]
    assert NMPCSettings(n_p=40, n_c=5, move_span=19).knots == (0, 5, 10, 14, 19)  # even, rounded


@pytest.mark.parametrize("kwargs", [dict(n_p=10, n_c=2, move_span=10), dict(n_p=10, n_c=3, move_span=1),
                                    dict(n_p=10, n_c=1, move_span=3), dict(n_p=10, n_c=2, move_span=2.5)])
def test_a_move_span_outside_the_horizon_is_refused_with_the_valid_range(kwargs):
    with pytest.raises(SettingsError, match="move_span needs n_c >= 2 and an integer from"):
        NMPCSettings(**kwargs)
