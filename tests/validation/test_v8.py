"""V8 (validation-targets.md, "V8 in detail"): the involute lowers polygonal action averaged over speeds.

The sweep (9 chain speeds x 2 variants, physical sets, equal clamp pressures) runs
once per module; the checks are the case's own (``cvt_sim.validation.v8``), and the
``cvt-sim validate --case V8 --json`` path is exercised on the same runs.

Step convergence is NOT shown (README, V8 section): halving the semi-implicit step
moved the speed-averaged ratios by up to 15 %, and RK4 at its limit gave an order-1
displacement ratio of 0.40 against 0.63 at three of the speeds; no test asserts it.

Steadiness.  V8's preconditions (speed within 0.5 %, ratio drift < 0.1 %, span
tensions of the two variants within 10 %) do NOT all hold at the spec's example
range: the pinned chain resonates near the ends of it (f_p at the 2nd span mode
near 1.4 m/s, and again near 3.4 m/s) and its span tension falls 11-35 % below the
involute's.  So ``cvt-sim validate --case V8`` reports FAIL ("not steady"), as the
spec requires; this test asserts every other check of the case and that the
steadiness figures are computed, and the README reports the failing ones.
"""
from __future__ import annotations

import json
import math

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


def test_v8_claims_hold(sweep):
    params, summaries = sweep
    checks = v8.checks_of(params, summaries)
    assert len(checks) == 15
    bad = _failures(c for c in checks if c.quantity not in STEADINESS_CHECKS)
    assert not bad, "V8 failed:\n  " + "\n  ".join(bad)


def test_v8_steadiness_is_measured(sweep):
    params, summaries = sweep
    checks = {c.quantity: c for c in v8.checks_of(params, summaries)}
    for q in STEADINESS_CHECKS:
        assert math.isfinite(checks[q].measured) and checks[q].measured >= 0.0
    assert checks["steady_ratio_drift"].passed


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
