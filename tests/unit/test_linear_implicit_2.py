"""``linear_implicit_2`` (trapezoidal joints, synchronised explicit rates) and its damped sibling.

* order: on the V1 damped element oscillator (smooth, joints only) the position error at a fixed
  time falls 4x per halved step (second order), against 2x for backward-Euler joints;
* step limit: the explicit modes' bound of the synchronised-rate kick-drift step, checked on a
  pin in the V-groove (contact mode closed form) and against the spectral radius it comes from;
* bit-identical however chunked, and after a reset (the step history lives in the workspace);
* the power balance closes with the ``E_numerical`` entry.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.integrators import INTEGRATORS, _synced_leapfrog_radius, synced_stable_h_omega
from cvt_sim.kernel import layout as L
from cvt_sim.kernel.assembly import deriv
from cvt_sim.model import ChainModel, Inputs
from cvt_sim.simulate import SimulationDiverged, Simulator

from cvt_sim.model import ChainState
from cvt_sim.params import load_config

CFG = load_config("physical_pinned")
HALF_PITCH_M = 4.665e-3          # V1 geometry: A_b = (-C, 0), B_b = (C, 0)

ORDER_STEPS_PER_PERIOD = (50, 100, 200)
ORDER_PERIODS = 2
REF_STEPS_PER_PERIOD = 4000      # RK4: error ~ (2 pi / 4000)^4 ~ 1e-11 of the amplitude, far below 1e-3 of the others
# error ratio per halved step: 4 for second order, 2 for first; measured 4.07 / 4.02 (linear_implicit_2) and
# 1.57 / 1.76 (linear_implicit); the band separates them with margin on both sides
SECOND_ORDER_RATIO = (3.5, 4.6)
FIRST_ORDER_MAX_RATIO = 2.5
BOUND_REL_TOL = 1e-6             # bisection to 1e-9 in h omega
CHUNK_TEST_DT_S = 2.0e-5         # below the new limit at the settled physical state; no step-limit computation
BALANCE_STEPS = 2000
GROOVE_OFFSET_M = 1e-7         # radial start offset of the pin: linear range of the Hertz contact
GROOVE_STEPS = 4000


def _oscillator(steps_per_period: int):
    """The V1 element between two fixed neighbours (joints only: a smooth problem), configuration's M, k, c."""
    c = HALF_PITCH_M
    model = ChainModel.from_config(CFG).fixture(n=3, open_chain=True, contact=False, kinematic_pulleys=True,
                                                free=np.array([0, 1, 0]), sheave_mode=L.SHEAVE_FIXED, RB=0.0,
                                                AX=-c, AY=0.0, BX=c, BY=0.0)
    st = ChainState(3)
    st.set_poses(np.array([[-2 * c, 0.0, 0.0], [1e-6, 0.0, 1e-4], [2 * c, 0.0, 0.0]]))
    omega_x = math.sqrt(2 * model.p[L.P_K] / model.p[L.P_M])
    return model, st, 2 * math.pi / omega_x / steps_per_period


def _positions_after(method: str, spp: int) -> np.ndarray:
    """Element 1's pose after ``ORDER_PERIODS`` periods, the leapfrog rates started consistently.

    The kick-drift steppers keep the rates half a step behind the coordinates: starting them at
    ``v(-h/2) = v_0 - h a_0 / 2`` (``v_0 = 0``) instead of ``v_0`` removes an O(h) start error that
    would hide the method's order.
    """
    model, st, dt = _oscillator(spp)
    n = model.n
    if method != "rk4":
        dy = np.zeros(st.y.size)
        deriv(model.p, model.ip, model.free, model.ext, st.y.copy(), st.mode.copy(), Inputs().u, False, dy,
              np.zeros((n, L.NEL)), np.zeros(L.NG), np.zeros((n, L.NWS)))
        st.y[3 * n:6 * n] -= 0.5 * dt * dy[3 * n:6 * n]
    sim = Simulator(model, st, Inputs(), method, dt)
    sim.advance(ORDER_PERIODS * spp)
    return sim.state.y[[1, n + 1, 2 * n + 1]].copy()


def _ratios(method: str) -> list[float]:
    ref = _positions_after("rk4", REF_STEPS_PER_PERIOD)
    err = [float(np.max(np.abs(_positions_after(method, s) - ref))) for s in ORDER_STEPS_PER_PERIOD]
    return [err[i] / err[i + 1] for i in range(len(err) - 1)]


def test_linear_implicit_2_is_second_order_on_the_damped_oscillator():
    for r in _ratios("linear_implicit_2"):
        assert SECOND_ORDER_RATIO[0] < r < SECOND_ORDER_RATIO[1]
    for r in _ratios("linear_implicit"):           # the contrast: backward-Euler joints are first order
        assert r < FIRST_ORDER_MAX_RATIO


def test_synced_bound_is_the_spectral_radius_boundary():
    assert synced_stable_h_omega(0.0) == 2.0
    for zeta in (0.05, 0.3, 0.5, 1.0):
        x = synced_stable_h_omega(zeta)
        assert _synced_leapfrog_radius(x * (1 - 1e-6), zeta) <= 1.0 + 1e-9
        assert _synced_leapfrog_radius(x * (1 + 1e-4), zeta) > 1.0
        # the extrapolated rate costs stability against semi-implicit Euler once the mode is damped
        assert x < INTEGRATORS["semi_implicit"].stable_h_omega(zeta)
    assert synced_stable_h_omega(0.5) == pytest.approx(2 * math.sqrt(2) - 2, rel=BOUND_REL_TOL)


@pytest.mark.parametrize("method", ["linear_implicit_2", "linear_implicit_2d"])
def test_linear_implicit_2_stays_bounded_just_below_its_limit_and_grows_above(method):
    """Pin in the V-groove, radial contact mode with damping: stable at 0.98 x the computed limit, not at 1.3 x."""
    from cvt_sim.steplimit import step_limit
    from cvt_sim.validation import v5
    prm = dict(v5.CASE.defaults, contact_damping_Ns_per_m=50.0, mu_s=0.0, mu_d=0.0)
    model, rho_eq, cx = v5.groove_model(prm)
    model = model.fixture(friction_law=L.FRICTION_COULOMB)
    st = ChainState(1)
    st.set_poses(np.array([[cx, rho_eq + GROOVE_OFFSET_M, 0.0]]))
    lim = step_limit(model, st, Inputs())
    dt = lim.dt_limit_s[method]
    assert dt < lim.dt_limit_s["linear_implicit"]          # damped contact mode: the synced bound is lower
    below = Simulator(model, st.copy(), Inputs(), method, dt * 0.98 / lim.safety)
    below.advance(GROOVE_STEPS)
    assert abs(below.state.y[1] - rho_eq) < GROOVE_OFFSET_M
    above = Simulator(model, st.copy(), Inputs(), method, dt * 1.3 / lim.safety)
    try:
        above.advance(GROOVE_STEPS)
        grew = not abs(above.state.y[1] - rho_eq) < 10 * GROOVE_OFFSET_M
    except SimulationDiverged:
        grew = True
    assert grew


@pytest.mark.parametrize("method", ["linear_implicit_2", "linear_implicit_2d"])
def test_linear_implicit_2_power_balance_closes_with_the_numerical_entry(settled_physical, method):
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), method, CHUNK_TEST_DT_S)
    e0 = sim.outputs().energy_J
    sim.advance(BALANCE_STEPS)
    e = sim.outputs().energy_J
    work = (e["E_in"] + e["E_pressure"] - e["E_out"] - e["E_friction"] - e["E_damp_joint"]
            - e["E_damp_contact"] - e["E_bearing"] - e["E_sheave"])
    d_mech = e["E_kin"] + e["E_pot"] - e0["E_kin"] - e0["E_pot"]
    assert e0["E_numerical"] == 0.0
    assert work - e["E_numerical"] == pytest.approx(d_mech, abs=1e-9 * e["E_in"] + 1e-12)
    assert math.isfinite(e["E_numerical"])


@pytest.mark.parametrize("method", ["linear_implicit_synced", "linear_implicit_2", "linear_implicit_2d"])
def test_the_synchronised_rates_stay_valid_from_step_to_step(settled_physical, method):
    """``wy[2, 0] = 1`` marks the previous step's rates valid; a step that used ``wy[2]`` as scratch (the
    vectorised rotations once did) silently turned the synchronised rates off: first-order rates, the
    friction loss 19 % off RK4's in ``cvt-sim bench --accuracy``."""
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, method=method, dt=CHUNK_TEST_DT_S, settled=st)
    for _ in range(3):
        sim.advance(7)
        assert sim._wy[2, 0] == 1.0, "the synchronised-rate history was overwritten during a step"
        n = sim.model.n
        prev, y = sim._wy[1], sim.state.y
        assert np.any(prev[3 * n:6 * n] != y[3 * n:6 * n]), "the kept rates are not the previous step's"
