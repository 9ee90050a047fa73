"""The mock TCU on the lubricated, valve-actuated plant meets the four figures of a production chain CVT
(issue "A plant a transmission engineer would trust", item 4), offline (``cvt-sim run --scenario``, the
code ``tcu_node`` runs), with the shipped ``tcu_node`` parameters and the default integrator:

* a kickdown 0.5 -> 2.0 settles within 2 % in at most 1.5 s;
* an upshift ramp at 0.3 /s is tracked within 3 % (after the first 0.2 s of the ramp);
* a ratio setpoint is held within 1 % through a torque step 20 -> 80 N m;
* no gross slip: the speed ratio within 2 % of the geometric ratio outside the first 0.2 s after a step.

Both the ``kickdown`` bench scenario (all four) and the product's ``default`` scenario (launch, upshift,
kickdown, tip-out) are judged.  The same figures over ROS lockstep: ``tests/ros/test_tcu.py``.
"""
from __future__ import annotations

import pytest

from cvt_sim.params import load_config
from cvt_sim.scenario import load_scenario
from cvt_sim.sil import run_scenario, shift_figures, tcu_parameters

pytestmark = pytest.mark.slow

KICKDOWN_SETTLE_MAX_S = 1.5     # issue: 0.5 -> 2.0 within 2 % in <= 1.5 s (production units: 0.5-1.5 s)
RAMP_TRACK_TOL = 0.03           # issue: a 0.3 /s upshift ramp tracked within 3 %
TORQUE_HOLD_TOL = 0.01          # issue: the setpoint held within 1 % through 20 -> 80 N m
SLIP_TOL = 0.02                 # issue: speed ratio within 2 % of the geometric ratio (no gross slip)


@pytest.fixture(scope="module", params=["kickdown", "default"])
def figures(request):
    cfg = load_config("physical_involute")
    sc = load_scenario(request.param)
    res = run_scenario(cfg, sc, tcu_parameters())
    return request.param, shift_figures(res.series, sc)


def test_a_kickdown_settles_within_2_percent_in_1_5_s(figures):
    name, f = figures
    kd = [s for s in f.ratio_steps if s["from"] <= 0.5 and s["to"] >= 2.0]
    assert kd, f"{name}: no kickdown 0.5 -> 2.0 in the scenario: {f.ratio_steps}"
    for s in kd:
        assert s["settling_time_s"] <= KICKDOWN_SETTLE_MAX_S, f"{name}: kickdown at {s['t_s']} s: {s}"


def test_every_ratio_step_settles(figures):
    name, f = figures
    for s in f.ratio_steps:
        assert s["settling_time_s"] <= KICKDOWN_SETTLE_MAX_S, f"{name}: step at {s['t_s']} s: {s}"


def test_an_upshift_ramp_at_0_3_per_s_is_tracked_within_3_percent(figures):
    name, f = figures
    ups = [r for r in f.ramps if r["judged"] and r["rate_per_s"] <= -0.29]
    assert ups, f"{name}: no judged upshift ramp at 0.3 /s: {f.ramps}"
    for r in f.ramps:
        if r["judged"]:
            assert r["error_max_rel"] <= RAMP_TRACK_TOL, f"{name}: ramp from {r['t_s']} s: {r}"


def test_the_ratio_is_held_within_1_percent_through_a_torque_step(figures):
    name, f = figures
    if name != "kickdown":
        pytest.skip("the default scenario has no torque step at a held ratio (its tip-out shifts at once)")
    big = [s for s in f.torque_steps if s["from_Nm"] <= 20.0 and s["to_Nm"] >= 80.0]
    assert big, f"no 20 -> 80 N m step at a held ratio: {f.torque_steps}"
    for s in f.torque_steps:
        assert s["error_max_rel"] <= TORQUE_HOLD_TOL, f"{name}: torque step at {s['t_s']} s: {s}"


def test_no_gross_slip_outside_the_first_0_2_s_after_a_step(figures):
    name, f = figures
    assert f.slip_max_rel <= SLIP_TOL, f"{name}: speed ratio {f.slip_max_rel:.2%} off the geometric ratio"
