"""V8 (validation-targets.md, "V8 in detail"): the involute lowers polygonal action averaged over speeds.

The sweep (7 chain speeds 1.65-3.15 m/s x 2 variants, physical sets, equal clamp
pressures; the case's defaults) runs once per module; the checks are the case's own
(``cvt_sim.validation.v8``), and the ``cvt-sim validate --case V8 --json`` path is
exercised on the same runs.

Every check is asserted, the steadiness preconditions included.  The checks that
the case measures but that do not hold are listed in ``KNOWN_FAILING`` with their
figures (README, V8 section); the test asserts that *exactly* those fail, so it
fails when any other check fails and when one of them starts to pass.  Window and
step convergence are measured by ``python -m cvt_sim.analysis.v8_convergence``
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
# Claims of the spec that the model does not meet at the steady speeds (README, V8 section): at
# order 1 the involute is lower in 13 / 21 (displacement) and 12 / 21 (force) speed x point cases,
# under the 2/3 (14 / 21) asked for, while its geometric-mean ratios (0.66, 0.77) pass.
KNOWN_FAILING = {                       # check -> the share measured (cases lower / 21)
    "share_involute_lower_order1_displacement": 13 / 21,
    "share_involute_lower_order1_force": 12 / 21,
}


def test_v8_is_steady_and_every_other_check_holds(sweep):
    """Steadiness (speed, ratio drift, span tensions) at every speed, and every claim not in KNOWN_FAILING."""
    params, summaries = sweep
    checks = v8.checks_of(params, summaries)
    assert len(checks) == 15
    assert {c.quantity for c in checks} >= set(STEADINESS_CHECKS) | set(KNOWN_FAILING)
    bad = _failures(c for c in checks if c.quantity not in KNOWN_FAILING)
    assert not bad, "V8 failed:\n  " + "\n  ".join(bad)
    assert "not steady" not in checks[0].note


def test_v8_known_failures_still_fail(sweep):
    """The listed claims fail with the figures the README reports; if one passes, update README and list."""
    params, summaries = sweep
    checks = {c.quantity: c for c in v8.checks_of(params, summaries)}
    now_passing = [q for q in KNOWN_FAILING if checks[q].passed]
    assert not now_passing, f"now passing (remove from KNOWN_FAILING, update the README): {now_passing}"
    for q, share in KNOWN_FAILING.items():      # deterministic runs: the README's figures exactly
        assert checks[q].measured == pytest.approx(share, abs=1e-12), q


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
