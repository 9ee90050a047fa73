"""Thesis validation cases V1-V6 (validation-targets.md): every check of every case passes.

Each case runs once with its defaults and once with a ``--set``-style override
whose closed-form answer differs from the default one, proving that the
expected values are recomputed from the parameters rather than hard-coded.
"""
from __future__ import annotations

import math

import pytest

from cvt_sim.validation import CaseParamError, run_case
from cvt_sim.validation import v1, v2, v3, v4, v5, v6

CASES = {"V1": v1.CASE, "V2": v2.CASE, "V3": v3.CASE, "V4": v4.CASE, "V5": v5.CASE, "V6": v6.CASE}

# one override per case, chosen so that the closed-form answer moves
OVERRIDES = {
    "V1": {"mass_kg": 0.031, "inertia_ratio": 2.0, "theta0_rad": 0.3},      # unequal periods, pendulum correction
    "V2": {"tension_N": 2748.0, "linear_density_kg_per_m": 0.992},          # thesis Table 1, second row
    "V3": {"mass_kg": 0.031, "v0_m_per_s": 0.3},
    "V4": {"theta0_rad": math.radians(-40.0), "mass_kg": 0.05},
    "V5": {"mu_d": 0.3, "mu_s": 0.35, "v0_m_per_s": 2.0},
    "V6": {"spring_N_per_m": 80.0},
}


def _assert_passed(result) -> None:
    bad = [f"{c.quantity}: measured {c.measured:.6g}, expected {c.expected:.6g}, error {c.error:.3g} > "
           f"tol {c.tolerance:.3g} ({c.note})" for c in result.checks if not c.passed]
    assert result.checks, f"{result.id} produced no checks"
    assert not bad, f"{result.id} failed:\n  " + "\n  ".join(bad)


@pytest.fixture(scope="module")
def default_results():
    return {}


@pytest.mark.parametrize("cid", list(CASES))
def test_case_defaults(cid, default_results):
    res = run_case(CASES[cid])
    default_results[cid] = res
    _assert_passed(res)
    assert set(res.params) == set(CASES[cid].defaults)
    for c in res.checks:
        assert math.isfinite(c.measured) and math.isfinite(c.expected) and c.tolerance >= 0


@pytest.mark.parametrize("cid", list(CASES))
def test_case_override(cid, default_results):
    res = run_case(CASES[cid], OVERRIDES[cid])
    _assert_passed(res)
    assert all(res.params[k] == pytest.approx(v) for k, v in OVERRIDES[cid].items())
    base = default_results.get(cid) or run_case(CASES[cid])
    moved = [c.quantity for c, b in zip(res.checks, base.checks)
             if b.expected != 0 and abs(c.expected / b.expected - 1) > 1e-3]
    if cid != "V5":      # V5 compares with the Coulomb line itself (expected deviation 0): the line moves
        assert moved, f"{cid}: no expected value moved with the override"


def test_expected_values_follow_params():
    """Spot checks of the closed forms against hand values (validation-targets.md)."""
    n = 9.81 / math.sin(math.radians(11.0))
    v6_50 = run_case(v6.CASE).checks
    assert v6_50[0].expected == pytest.approx(n * 0.18 / 50, rel=1e-12)     # 0.185 m
    assert v6_50[1].expected == pytest.approx(n * 0.15 / 50, rel=1e-12)     # 0.154 m
    assert v6_50[0].expected == pytest.approx(0.185, abs=5e-4)
    ex = v3.expected(dict(v3.CASE.defaults))
    assert ex["d_max"] == pytest.approx(8.09e-5, rel=2e-3)                  # thesis Table 2 analytical
    assert ex["f_max"] == pytest.approx(1.545e4, rel=2e-3)
    assert ex["t_c"] == pytest.approx(2.381e-4, rel=2e-3)
    assert v3.HERTZ_TC_CONSTANT == pytest.approx(2.9433, abs=1e-4)
    tau, tau_rot = v1.expected_periods(dict(v1.CASE.defaults))
    assert tau == pytest.approx(2 * math.pi * math.sqrt(0.01 / 6e12), rel=1e-12)
    assert tau_rot == pytest.approx(tau, rel=1e-6)                          # I = M C^2, small theta0


def test_unreasonable_params_are_refused():
    with pytest.raises(CaseParamError):
        run_case(v3.CASE, {"steps_per_contact": 100})                      # dt > t_c / 200
    with pytest.raises(CaseParamError):
        run_case(v5.CASE, {"stick_band_m_per_s": 1e-5})                    # DV below one slip step's jump
    with pytest.raises(CaseParamError):
        run_case(v6.CASE, {"not_a_parameter": 1.0})


def test_v2_holds_with_linear_implicit_joints():
    """The real-time integrator (joints implicit) keeps the span mode: at the physical chain's step limit."""
    res = run_case(v2.CASE, {"integrator": 2, "dt_s": 2.7e-5})
    assert res.passed, [(c.quantity, c.measured, c.expected, c.error) for c in res.checks]


def test_v2_holds_with_linear_implicit_2d():
    """linear_implicit_2d keeps the span mode at the physical chain's step limit too."""
    res = run_case(v2.CASE, {"integrator": 6, "dt_s": 2.3e-5})
    assert res.passed, [(c.quantity, c.measured, c.expected, c.error) for c in res.checks]
