"""V8 (validation-targets.md, "V8 in detail"): the involute lowers polygonal action averaged over speeds.

The sweep (9 chain speeds x 2 variants, physical sets, equal clamp pressures) runs
once per module; the checks are the case's own (``cvt_sim.validation.v8``), and the
``cvt-sim validate --case V8 --json`` path is exercised on the same runs.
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


def test_v8_every_check_passes(sweep):
    params, summaries = sweep
    checks = v8.checks_of(params, summaries)
    assert len(checks) == 17
    bad = _failures(checks)
    assert not bad, "V8 failed:\n  " + "\n  ".join(bad)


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
