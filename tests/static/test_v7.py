"""V7 through the shared validation-case machinery (validation-targets.md V7)."""
import pytest

from cvt_sim.validation import v7
from cvt_sim.validation.base import CaseParamError, run_case


@pytest.fixture(scope="module")
def result():
    return run_case(v7.CASE)


def test_v7_passes(result):
    failed = [(c.quantity, c.measured, c.expected, c.tolerance, c.note) for c in result.checks if not c.passed]
    assert result.passed, failed


def test_v7_reports_the_quoted_numbers(result):
    q = {c.quantity.split(" [")[0]: c for c in result.checks}
    assert any(k.startswith("involute dh at R = 34.9 mm") for k in q)
    assert any(k.startswith("pinned dh at R = 34.9 mm") for k in q)
    assert any(k.startswith("mean-dh reduction") for k in q)
    assert "max residual norm over all solves" in q
    js = result.to_json()
    assert js["id"] == "V7" and js["passed"]
    assert set(v7.CASE.defaults) <= set(js["params"])


def test_v7_defaults_are_the_shipped_thesis_geometry():
    from cvt_sim.params import load_config

    ch = load_config("thesis_involute").chain
    d = v7.CASE.defaults
    assert d["rb_involute_m"] == ch.base_radius_m
    assert (d["pulley_contact_x_m"], d["pulley_contact_y_m"]) == tuple(ch.pulley_contact_m)


def test_v7_rejects_unknown_parameter():
    with pytest.raises(CaseParamError):
        run_case(v7.CASE, {"no_such_param": 1.0})


def test_v7_with_set_parameters_runs():
    """Parameterised (``--set``): a coarser sweep still evaluates every statement, and they hold."""
    r = run_case(v7.CASE, {"radius_step_m": 8e-3, "n_rotation_steps": 9})
    assert r.params["radius_step_m"] == 8e-3
    assert all(c.measured == c.measured for c in r.checks)  # every quantity evaluated (no NaN)
    indicators = [c for c in r.checks if c.expected == 1.0 and c.tolerance == 0.0]
    assert indicators and all(c.passed for c in indicators), [(c.quantity, c.note) for c in indicators]
