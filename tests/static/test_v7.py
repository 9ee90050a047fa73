"""V7 through the shared validation-case machinery (validation-targets.md V7)."""
import math

import pytest

from cvt_sim.validation import v7
from cvt_sim.validation.base import CaseParamError, run_case

# model-spec §2 and §8, written out (not read from the configuration the case reads)
SPEC_RB_GCI_M = 56.2327e-3
SPEC_PITCH_M = 9.33e-3
SPEC_A_B_M = (-3.7152e-3, -1.5371e-3)
SPEC_B_B_M = (5.6149e-3, -1.5371e-3)
SPEC_A_BC_M = (-5.5269e-3, 0.0)
SPEC_RADIUS_RANGE_M = (34.9e-3, 78e-3, 2e-3)        # thesis Appendix 1: 0.0349:0.002:0.078
# The pinned static chain has the chordal closed form dh = R - sqrt(R^2 - p^2/4) (tests/static/
# test_discrete.py holds it to 1e-14 m); through the case and its sweep, to the solver's residual.
CHORDAL_TOL_M = 1e-12

QUANTITIES = {"involute_dh_at_min_radius_m", "pinned_dh_at_min_radius_m", "mean_dh_reduction_large_vs_involute_rb_pct",
              "dh_involute_below_pinned_all_radii", "incidence_falls_with_radius_pinned",
              "incidence_falls_with_radius_involute", "incidence_involute_below_pinned_all_radii",
              "element5_amplitude_does_not_grow_with_rb", "every_sweep_converged", "max_residual_norm_m"}


@pytest.fixture(scope="module")
def result():
    return run_case(v7.CASE)


def test_v7_passes(result):
    failed = [(c.quantity, c.measured, c.expected, c.tolerance, c.note) for c in result.checks if not c.passed]
    assert result.passed, failed


def test_v7_reports_the_quoted_numbers(result):
    q = {c.quantity: c for c in result.checks}
    assert set(q) == QUANTITIES
    assert q["pinned_dh_at_min_radius_m"].expected == 0.30e-3        # thesis 34.9 - 34.6 mm
    assert q["mean_dh_reduction_large_vs_involute_rb_pct"].expected == 62.0
    js = result.to_json()
    assert js["id"] == "V7" and js["passed"]
    assert set(v7.CASE.defaults) <= set(js["params"])


def test_v7_defaults_are_the_spec_values():
    d = v7.CASE.defaults
    assert d["rb_involute_m"] == pytest.approx(SPEC_RB_GCI_M, rel=1e-12)
    assert d["pitch_m"] == pytest.approx(SPEC_PITCH_M, rel=1e-12)
    assert (d["rear_contact_x_m"], d["rear_contact_y_m"]) == pytest.approx(SPEC_A_B_M, rel=1e-12)
    assert (d["front_contact_x_m"], d["front_contact_y_m"]) == pytest.approx(SPEC_B_B_M, rel=1e-12)
    assert (d["pulley_contact_x_m"], d["pulley_contact_y_m"]) == pytest.approx(SPEC_A_BC_M, rel=1e-12, abs=1e-15)
    assert (d["radius_min_m"], d["radius_max_m"], d["radius_step_m"]) == pytest.approx(SPEC_RADIUS_RANGE_M)
    assert d["rb_large_m"] == 75e-3


def test_v7_rejects_unknown_parameter():
    with pytest.raises(CaseParamError):
        run_case(v7.CASE, {"no_such_param": 1.0})


def test_v7_refuses_a_radius_range_too_short_for_a_trend():
    """"Incidence falls with radius" cannot be decided on one or two radii: refused, not passed vacuously."""
    with pytest.raises(CaseParamError, match="at least"):
        run_case(v7.CASE, {"radius_min_m": 40e-3, "radius_max_m": 40e-3})


def test_v7_with_set_parameters_follows_them():
    """Parameterised (``--set``): a coarser sweep from another radius; keys stay, the closed forms follow."""
    r = run_case(v7.CASE, {"radius_min_m": 36e-3, "radius_step_m": 8e-3, "n_rotation_steps": 9})
    assert r.params["radius_step_m"] == 8e-3 and r.params["radius_min_m"] == 36e-3
    q = {c.quantity: c for c in r.checks}
    assert set(q) == QUANTITIES                                       # keys independent of --set
    rad, p = 36e-3, SPEC_PITCH_M
    assert q["pinned_dh_at_min_radius_m"].measured == pytest.approx(rad - math.sqrt(rad ** 2 - p ** 2 / 4),
                                                                    abs=CHORDAL_TOL_M)
    assert abs(q["involute_dh_at_min_radius_m"].measured) < q["pinned_dh_at_min_radius_m"].measured
    for name in ("dh_involute_below_pinned_all_radii", "incidence_falls_with_radius_pinned",
                 "incidence_falls_with_radius_involute", "incidence_involute_below_pinned_all_radii",
                 "every_sweep_converged", "max_residual_norm_m"):
        assert q[name].passed, (name, q[name].note)
    assert "over 6 radii" in q["incidence_falls_with_radius_pinned"].note   # 36, 44, ..., 76 mm
