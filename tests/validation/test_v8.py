"""V8 (validation-targets.md, "V8 in detail"): the involute lowers polygonal action averaged over speeds.

The sweep (7 chain speeds 1.65-3.15 m/s x 2 variants, physical sets, equal clamp
pressures; the case's defaults) runs once per module; the checks are the case's own
(``cvt_sim.validation.v8``), and the ``cvt-sim validate --case V8 --json`` path is
exercised on the same runs.

Every check is asserted, the steadiness preconditions included, with the revised
shares of validation-targets.md (2026-12-18: order 1 in more than half of the cases,
order 2 in >= 2/3).  V8 runs at Table 5's friction explicitly (the physical sets run
lubricated); the test checks that the runs used it.  Window and
step convergence are measured by ``python -m cvt_sim.sweep.v8_convergence``
(a benchmark that prints figures, not a test).
"""
from __future__ import annotations

import json

import pytest

from cvt_sim.cli import main
from cvt_sim.validation import CaseParamError, all_cases, run_case
from cvt_sim.validation import v8

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sweep():
    params = dict(v8.CASE.defaults)
    return params, v8.run_sweep(params)


def _failures(checks):
    return [f"{c.quantity}: measured {c.measured:.6g}, expected {c.expected:.6g}, error {c.error:.3g} > "
            f"tol {c.tolerance:.3g} ({c.note})" for c in checks if not c.passed]


STEADINESS_CHECKS = ("steady_chain_speed_deviation", "steady_ratio_drift", "steady_span_tension_mismatch")
SHARE_CHECKS = tuple(f"share_involute_lower_order{o}_{q}" for o in (1, 2) for q in ("displacement", "force"))


def test_v8_is_steady_and_every_check_holds(sweep):
    """Steadiness (speed, ratio drift, span tensions) at every speed, and every claim of the case."""
    params, summaries = sweep
    checks = v8.checks_of(params, summaries)
    assert len(checks) == 15
    assert {c.quantity for c in checks} >= set(STEADINESS_CHECKS) | set(SHARE_CHECKS)
    bad = _failures(checks)
    assert not bad, "V8 failed:\n  " + "\n  ".join(bad)
    assert "not steady" not in checks[0].note


def test_v8_runs_at_the_thesis_friction(sweep):
    """V8 keeps Table 5's friction explicitly: the physical sets' own (lubricated) friction is lower."""
    params, summaries = sweep
    from cvt_sim.params import load_config
    assert (params["mu_static"], params["mu_dynamic"]) == (0.21, 0.20)
    assert load_config("physical_involute").friction.mu_static < params["mu_dynamic"]
    for s in summaries:
        assert (s["setup"]["mu_static"], s["setup"]["mu_dynamic"]) == (0.21, 0.20)


@pytest.mark.parametrize("order, n_cases, lower, passes", [
    ("order1", 21, 11, True), ("order1", 21, 10, False), ("order1", 24, 12, False), ("order1", 24, 13, True),
    ("order2", 21, 14, True), ("order2", 21, 13, False)])
def test_share_thresholds_of_the_revised_spec(order, n_cases, lower, passes):
    """Order 1 "more than half" (11/21, 13/24 pass; 10/21 and exactly half, 12/24, do not); order 2 >= 2/3."""
    assert (abs(lower / n_cases - 1.0) <= v8.share_tolerance(order, n_cases)) is passes


def test_counted_polygonal_frequency_beats_the_mean_speed(sweep):
    """The two independent counts (pitch passings, pulley speed / angular pitch) agree; v/p is biased."""
    _, summaries = sweep
    for s in summaries:
        po = s["polygonal"]
        assert po["f_pulley_Hz"] == pytest.approx(po["f_p_Hz"], rel=3e-3)
        assert po["mean_speed_bias"] > 3e-3


def test_validate_cli_json_for_v8(sweep, monkeypatch, capsys):
    params, summaries = sweep
    monkeypatch.setattr(v8, "run_sweep", lambda p, variants=("involute", "pinned"): summaries)
    rc = main(["validate", "--case", "V8", "--json"])
    doc = json.loads(capsys.readouterr().out)
    case = doc[0] if isinstance(doc, list) else doc["cases"][0]
    assert case["id"] == "V8"
    assert case["params"]["n_speeds"] == params["n_speeds"]
    assert "geomean_ratio_order1_displacement" in case["measured"]
    assert rc == (0 if case["passed"] else 1)


@pytest.mark.parametrize("override, needle", [
    ({"n_speeds": 3}, "n_speeds"), ({"window_s": 0.2}, "window"), ({"integrator": 7}, "integrator"),
    ({"speed_min_m_per_s": 3.0, "speed_max_m_per_s": 2.0}, "speed_min"),
])
def test_v8_refuses_a_set_up_outside_the_spec(override, needle):
    with pytest.raises(CaseParamError, match=needle):
        run_case(all_cases()["V8"], override)
