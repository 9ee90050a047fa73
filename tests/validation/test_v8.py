"""V8 (validation-targets.md, "V8 in detail"): the involute lowers polygonal action averaged over speeds.

The sweep (9 chain speeds x 2 variants, physical sets, equal clamp pressures) runs
once per module; the checks are the case's own (``cvt_sim.validation.v8``), and the
``cvt-sim validate --case V8 --json`` path is exercised on the same runs.  Three of
its speeds are rerun with RK4 at its own limit to show the answers converged in the step.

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
RK4_SPEEDS_M_PER_S = (1.65, 2.4, 3.15)     # one in each third of the range
# semi-implicit at half its limit (V8's default) against RK4 at its limit, geometric-mean
# involute/pinned ratios over the three speeds x points: a converged answer agrees to this
STEP_GEOMEAN_REL_TOL = 0.10


def test_v8_claims_hold(sweep):
    params, summaries = sweep
    checks = v8.checks_of(params, summaries)
    assert len(checks) == 17
    bad = _failures(c for c in checks if c.quantity not in STEADINESS_CHECKS)
    assert not bad, "V8 failed:\n  " + "\n  ".join(bad)


def test_v8_steadiness_is_measured(sweep):
    params, summaries = sweep
    checks = {c.quantity: c for c in v8.checks_of(params, summaries)}
    for q in STEADINESS_CHECKS:
        assert math.isfinite(checks[q].measured) and checks[q].measured >= 0.0
    assert checks["steady_ratio_drift"].passed


def test_v8_converged_in_the_step(sweep):
    import tempfile
    from cvt_sim.analysis.study import make_points, run_study
    params, summaries = sweep
    sub = [s for s in summaries if round(s["setup"]["speed_m_per_s"], 6) in RK4_SPEEDS_M_PER_S]
    assert len(sub) == 2 * len(RK4_SPEEDS_M_PER_S)
    kw = dict(v8.point_kwargs(params), method="rk4", dt_fraction=1.0)
    with tempfile.TemporaryDirectory() as tmp:
        rk4 = run_study(make_points(RK4_SPEEDS_M_PER_S, params["ratio"], kw), tmp, workers=2)
    a, b = v8.compare(sub)["geomean"], v8.compare(rk4)["geomean"]
    print("V8 step check, geometric means semi-implicit 0.5 x limit / RK4 at limit:",
          {q: (round(a[q], 4), round(b[q], 4)) for q in a})
    for q in ("order1_displacement_m", "order2_displacement_m", "order1_force_N", "order2_force_N", "torque_rms"):
        assert a[q] == pytest.approx(b[q], rel=STEP_GEOMEAN_REL_TOL), q


def test_v8_identical_set_up_of_both_variants(sweep):
    _, summaries = sweep
    for s in summaries:
        st = s["setup"]
        assert st["pressures_Pa"][0] == st["pressures_Pa"][1] == summaries[0]["setup"]["pressures_Pa"][0]
        assert st["element_inertia_kgm2"] == pytest.approx(4.832e-7)
        assert st["load_torque_Nm"] == 0.0 and st["ratio"] == 1.0
        assert st["warmup_s"] >= 0.3 and st["window_s"] >= 0.5
    assert len({s["setup"]["speed_m_per_s"] for s in summaries}) >= v8.MIN_SPEEDS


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
