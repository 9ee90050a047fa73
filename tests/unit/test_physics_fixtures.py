"""Small fixtures whose answer follows from Newton's laws, checked against the kernel.

Each test states the physics it checks; the expected value is derived here from the
parameters (never from a kernel output), so a wrong force law, a wrong packed
parameter or a wrong implicit matrix moves the measured value away from it.

* damped element oscillator: decay rate and damped frequency of the V1 element
  between two fixed neighbours with the configuration's joint damping, every integrator;
* heavily overdamped joint under the linearly implicit step: the slow creep rate k/c;
* Karnopp / Leine stick with a non-zero applied tangential force on a flat surface;
* elastoplastic friction in slip with tangential damping: the force is mu_d N;
* the V-groove wedge with friction and a pressure-driven sheave: the terminal opening
  speed follows from the friction angle (sign of friction in the axial sheave force);
* step limit: dt = safety * bound(omega, zeta) for fixtures whose omega and zeta are closed forms;
* closed ring: one stretched joint, the force on element 0 and its neighbours; the ring's
  energy never grows under the linearly implicit step far above the explicit limit.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.initial import wrapped_state
from cvt_sim.integrators import INTEGRATORS, RK4_IMAGINARY_AXIS_BOUND
from cvt_sim.kernel import layout as L
from cvt_sim.model import ChainModel, ChainState, Inputs
from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator
from cvt_sim.steplimit import step_limit
from cvt_sim.validation import v5
from cvt_sim.validation.v1 import parabolic_peak, record

CFG = load_config("physical_pinned")
HALF_PITCH_M = 4.665e-3          # V1 geometry: A_b = (-C, 0), B_b = (C, 0)


# ============================================================================
# damped element oscillator (joint damping; force law, packed parameter, implicit matrix)
# ============================================================================
# Measured decay rate (log of successive refined peaks against time) and damped angular
# frequency, extrapolated to h -> 0 from h and h/2 (Richardson, first order: the
# semi-implicit and linearly implicit steps have O(h) errors in the decay rate, e.g.
# backward Euler adds omega^2 h / 2; RK4 is already exact to ~1e-9 at these steps).
# After extrapolation the remaining error is O(h^2) ~ (omega h)^2 ~ 1e-5 and the peak
# refinement ~1e-6; 2e-3 leaves an order of magnitude of margin.  A halved damping
# moves the decay rate by 50 %.
DECAY_RATE_REL_TOL = 2e-3
DAMPED_FREQ_REL_TOL = 2e-3
OSC_STEPS_PER_PERIOD = {"rk4": 200, "semi_implicit": 1000, "linear_implicit": 2000}
OSC_PERIODS = 8


def _oscillator(method_steps: int, method: str, x0=(1e-6, 0.0, 1e-4), **over):
    """The V1 element (elements 0 and 2 fixed) with the configuration's M, k, c unless overridden."""
    base = ChainModel.from_config(CFG)
    c = HALF_PITCH_M
    model = base.fixture(n=3, open_chain=True, contact=False, kinematic_pulleys=True, free=np.array([0, 1, 0]),
                         sheave_mode=L.SHEAVE_FIXED, RB=0.0, AX=-c, AY=0.0, BX=c, BY=0.0, **over)
    st = ChainState(3)
    st.set_poses(np.array([[-2 * c, 0.0, 0.0], [x0[0], x0[1], x0[2]], [2 * c, 0.0, 0.0]]))
    p = model.p
    omega_x = math.sqrt(2 * p[L.P_K] / p[L.P_M])
    dt = 2 * math.pi / omega_x / method_steps
    return model, st, dt


def _decay_and_frequency(t: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """Decay rate and angular frequency from the refined local maxima of a damped oscillation."""
    idx = np.nonzero((f[1:-1] > f[:-2]) & (f[1:-1] >= f[2:]))[0] + 1
    tp, fp = [], []
    for i in idx:
        a, b = parabolic_peak(t[i - 1:i + 2], f[i - 1:i + 2])
        tp.append(a)
        fp.append(b)
    tp, fp = np.array(tp), np.array(fp)
    slope = np.polyfit(tp, np.log(fp), 1)[0]
    period = np.polyfit(np.arange(tp.size), tp, 1)[0]
    return -float(slope), 2 * math.pi / float(period)


def _measure(method: str, spp: int, **over) -> dict[str, tuple[float, float]]:
    model, st, dt = _oscillator(spp, method, **over)
    sim = Simulator(model, st, Inputs(), method, dt)
    n_steps = OSC_PERIODS * spp
    t, rows = record(sim, n_steps, lambda s: (s.state.y[1], s.state.y[2 * 3 + 1]))
    return {"x": _decay_and_frequency(t, rows[:, 0]), "theta": _decay_and_frequency(t, rows[:, 1])}


def _expected_oscillator() -> dict[str, tuple[float, float]]:
    """Two joints: M x'' + 2c x' + 2k x = 0 and I th'' + 2c C^2 th' + 2k C^2 th = 0 (small th).

    Decay rate sigma = c_eff / (2 m_eff), damped frequency sqrt(w0^2 - sigma^2); the damping
    ratio is zeta = c / sqrt(2 k M) for the translation (c_eff = 2c, k_eff = 2k).
    """
    m, inertia = CFG.chain.mass_kg, CFG.chain.inertia_kgm2
    k, c = CFG.chain.joint_stiffness_N_per_m, CFG.chain.joint_damping_Ns_per_m
    h2 = HALF_PITCH_M ** 2
    out = {}
    for name, m_eff, k_eff, c_eff in (("x", m, 2 * k, 2 * c), ("theta", inertia, 2 * k * h2, 2 * c * h2)):
        sigma = c_eff / (2 * m_eff)
        out[name] = (sigma, math.sqrt(k_eff / m_eff - sigma ** 2))
    return out


@pytest.mark.parametrize("method", list(OSC_STEPS_PER_PERIOD))
def test_damped_element_oscillator_decay_rate(method):
    """Physics: a mass between two spring-dampers decays at sigma = c/M (zeta = c / sqrt(2kM)), every integrator."""
    assert CFG.chain.joint_damping_Ns_per_m > 0
    spp = OSC_STEPS_PER_PERIOD[method]
    coarse, fine = _measure(method, spp), _measure(method, 2 * spp)
    want = _expected_oscillator()
    for dof in ("x", "theta"):
        sigma = 2 * fine[dof][0] - coarse[dof][0]
        omega = 2 * fine[dof][1] - coarse[dof][1]
        assert sigma == pytest.approx(want[dof][0], rel=DECAY_RATE_REL_TOL), (
            f"{method} {dof}: decay rate {sigma:.6g} 1/s (h: {coarse[dof][0]:.6g}, h/2: {fine[dof][0]:.6g}), "
            f"physics c_eff / 2 m_eff = {want[dof][0]:.6g} 1/s")
        assert omega == pytest.approx(want[dof][1], rel=DAMPED_FREQ_REL_TOL), (
            f"{method} {dof}: damped frequency {omega:.6g} rad/s, physics {want[dof][1]:.6g} rad/s")


# Overdamped joint (zeta ~ 20): the slow root s = (-c + sqrt(c^2 - 2kM)) / M ~ -k/c, the fast
# one ~ -2c/M.  The linearly implicit step with h c / M >> 1 (the fast mode unresolved) and
# |s| h = 1e-2 must still creep at the slow root: backward Euler's error there is |s| h / 2
# = 0.5 % per step size, removed to O((s h)^2) ~ 1e-4 by the h, h/2 extrapolation; 2e-3 margin.
OVERDAMPED_C_NS_PER_M = 1.0e7
OVERDAMPED_SH = 1e-2
OVERDAMPED_RATE_REL_TOL = 2e-3


def _creep(dt: float) -> tuple[float, np.ndarray]:
    """Creep rate from log x(t), and v / x at every step after the first few."""
    model, st, _ = _oscillator(100, "linear_implicit", x0=(1e-6, 0.0, 0.0), C=OVERDAMPED_C_NS_PER_M)
    sim = Simulator(model, st, Inputs(), "linear_implicit", dt)
    t, rows = record(sim, int(round(2.0 / OVERDAMPED_SH)), lambda s: (s.state.y[1], s.state.y[3 * 3 + 1]))
    keep = slice(5, None)                 # the fast mode is gone after the first step
    rate = -float(np.polyfit(t[keep], np.log(rows[keep, 0]), 1)[0])
    return rate, rows[keep, 1] / rows[keep, 0]


# On the slow manifold the velocity is locked to the position, v = s x: backward Euler gives
# v_{n+1} = -s' x_{n+1} with s' = s (1 + O(s h)), so v / x is within 2 s h of -s at every step.
# A scheme that leaves the fast mode undamped (e.g. the damping only half implicit) shows a
# step-to-step sawtooth of v about the manifold instead.
SLOW_MANIFOLD_REL_TOL = 2 * OVERDAMPED_SH


def test_overdamped_joint_creeps_at_the_slow_root_under_linear_implicit():
    """Physics: a heavily overdamped oscillator relaxes at s = (c - sqrt(c^2 - 2kM)) / M, even with h >> M/c."""
    m, k, c = CFG.chain.mass_kg, CFG.chain.joint_stiffness_N_per_m, OVERDAMPED_C_NS_PER_M
    s_slow = (c - math.sqrt(c * c - 2 * k * m)) / m
    dt = OVERDAMPED_SH / s_slow
    assert dt * c / m > 100                      # the fast mode is far from resolved
    (r1, vx1), (r2, _) = _creep(dt), _creep(dt / 2)
    rate = 2 * r2 - r1
    assert rate == pytest.approx(s_slow, rel=OVERDAMPED_RATE_REL_TOL), (
        f"creep rate {rate:.6g} 1/s (h: {r1:.6g}, h/2: {r2:.6g}), physics {s_slow:.6g} 1/s")
    dev = np.max(np.abs(vx1 / -s_slow - 1.0))
    assert dev <= SLOW_MANIFOLD_REL_TOL, f"v / x leaves the slow manifold v = -s x by {dev:.3g} (relative)"


# ============================================================================
# friction on a flat surface (V5 groove, infinite radius, pulley at rest)
# ============================================================================
# rho* = 1e5 m: the curvature corrections (v^2 / rho* in N, the tilt x / rho* of gravity) stay below
# 1e-5 of the slip acceleration over the 0.2 s runs (at V5's 1000 m they are ~7e-4).
FLAT = dict(v5.CASE.defaults, mu_s=0.3, mu_d=0.2, stick_band_m_per_s=0.01, dt_s=1e-4, contact_radius_m=1e5)
# Stuck under a steady applied force: the residual speed after 0.2 s.  Karnopp's exact
# stick force leaves only round-off; Leine's adds -G^-1 v / tau_s, which drives any
# residual to zero.  Without a stick force the element would reach F t / M ~ 0.8 m/s.
STUCK_SPEED_TOL_M_PER_S = 1e-9
# Stick force equals the applied force (Newton's third law at rest), to round-off.
STICK_FORCE_REL_TOL = 1e-9
# Accelerating past breakaway: (F - mu_d N) / M after the band, RK4 with constant forces: exact
# up to round-off and the curvature of rho* (< 1e-5, see FLAT).
SLIP_ACCEL_REL_TOL = 2e-5


def _flat(law: int, f_tangential: float, v0: float = 0.0, **over):
    prm = dict(FLAT, **over)
    m, g = prm["mass_kg"], prm["gravity_m_per_s2"]
    ext = np.array([[f_tangential, -m * g, 0.0]])
    model, rho_eq, cx = v5.groove_model(prm, ext=ext)
    model = model.fixture(friction_law=law)
    st = ChainState(1)
    st.set_poses(np.array([[cx, rho_eq, 0.0]]), np.array([[v0, 0.0, 0.0]]))
    n_tot = m * g / math.sin(prm["half_angle_rad"])
    return Simulator(model, st, Inputs(), "rk4", prm["dt_s"]), n_tot, prm


@pytest.mark.parametrize("law", [L.FRICTION_KARNOPP, L.FRICTION_LEINE])
def test_stick_holds_an_applied_force_below_mu_s_n(law):
    """Physics: a block at rest with an applied tangential force F < mu_s N stays at rest; friction = -F."""
    sim, n_tot, prm = _flat(law, 0.0)
    f_app = 0.6 * prm["mu_s"] * n_tot
    sim, _, _ = _flat(law, f_app)
    sim.advance(2000)
    out = sim.outputs()
    assert abs(out.velocities[0, 0]) <= STUCK_SPEED_TOL_M_PER_S, f"stuck element moves at {out.velocities[0, 0]:.3g} m/s"
    assert out.stick[0] == L.MODE_STICK
    # e_t = (-1, 0) above the pulley centre: the friction force along +x is -f_circ
    assert -out.friction_circ_N[0] == pytest.approx(-f_app, rel=STICK_FORCE_REL_TOL)


LEVER_M = 5e-3


@pytest.mark.parametrize("law", [L.FRICTION_KARNOPP, L.FRICTION_LEINE])
def test_stick_force_through_a_lever_is_the_pivoting_reaction(law):
    """Physics: contact point h below the CG, force F at the CG; sticking, the element pivots about the
    contact point, and the friction force is f = -F I / (I + M h^2) (here -F/2): -G^-1 a_free with the lever."""
    m = FLAT["mass_kg"]
    inertia = m * LEVER_M ** 2                     # I = M h^2 -> f = -F / 2
    sim0, n_tot, prm = _flat(law, 0.0)
    f_app = 0.6 * prm["mu_s"] * n_tot
    sim, _, _ = _flat(law, f_app, inertia_kgm2=inertia)
    model = sim.model.fixture(CY=-LEVER_M)
    st = sim.state.copy()
    st.y[model.n] += LEVER_M                       # the contact point (not the CG) at the equilibrium depth
    sim = Simulator(model, st, Inputs(), "rk4", prm["dt_s"])
    out = sim.outputs()
    want = -f_app * inertia / (inertia + m * LEVER_M ** 2)
    assert out.stick[0] == L.MODE_STICK
    assert -out.friction_circ_N[0] == pytest.approx(want, rel=STICK_FORCE_REL_TOL)   # e_t = (-1, 0)


@pytest.mark.parametrize("law", [L.FRICTION_KARNOPP, L.FRICTION_LEINE])
def test_applied_force_above_mu_s_n_accelerates_at_newtons_rate(law):
    """Physics: past breakaway the block accelerates at (F - mu_d N) / M once it slips."""
    sim, n_tot, prm = _flat(law, 0.0)
    f_app = 1.5 * prm["mu_s"] * n_tot
    sim, _, _ = _flat(law, f_app)
    sim.advance(1000)                                 # well past the band (a ~ 1 m/s^2 x 0.1 s)
    v1 = sim.outputs().velocities[0, 0]
    sim.advance(1000)
    v2 = sim.outputs().velocities[0, 0]
    assert v1 > prm["stick_band_m_per_s"]
    acc = (v2 - v1) / (1000 * prm["dt_s"])
    want = (f_app - prm["mu_d"] * n_tot) / prm["mass_kg"]
    assert acc == pytest.approx(want, rel=SLIP_ACCEL_REL_TOL)


# Elastoplastic in slip with tangential damping: k_t z at the cap plus c_t u exceeds the cap, so
# the force must be capped at mu_d N (not mu_s N).  The element then decelerates on the
# Coulomb line mu_d N / M; RK4 with constant force: round-off and the curvature of rho* (< 1e-5).
EP_DECEL_REL_TOL = 2e-5


def test_elastoplastic_slip_with_tangential_damping_is_mu_d_n():
    """Physics: a sliding block decelerates at mu_d N / M, whatever the contact's tangential damping."""
    kt, ct = 2e7, 200.0
    sim, n_tot, prm = _flat(L.FRICTION_ELASTOPLASTIC, 0.0, v0=3.0)
    sim = Simulator(sim.model.fixture(KT=kt, CT=ct), sim.state, Inputs(), "rk4", prm["dt_s"])
    assert ct * 0.5 > (prm["mu_s"] - prm["mu_d"]) * n_tot      # the damping term alone would exceed the cap
    sim.advance(100)
    v1 = sim.outputs().velocities[0, 0]
    sim.advance(1000)
    out = sim.outputs()
    v2 = out.velocities[0, 0]
    assert out.stick[0] == L.MODE_SLIP and v2 > 1.0
    decel = (v1 - v2) / (1000 * prm["dt_s"])
    assert decel == pytest.approx(prm["mu_d"] * n_tot / prm["mass_kg"], rel=EP_DECEL_REL_TOL)
    assert abs(out.friction_circ_N[0]) == pytest.approx(prm["mu_d"] * n_tot, rel=EP_DECEL_REL_TOL)


# ============================================================================
# wedge with friction and a pressure-driven sheave (axial force of friction)
# ============================================================================
# A pin pulled radially inward by F in a V-groove (half-angle beta) whose movable sheave is
# held by p A and damped by c_s.  In steady inward sliding (friction mu_d opposing it along the
# generatrix, normal force F_n per face):
#   radial:  F = 2 F_n (sin b + mu cos b)
#   axial, per face on the sheave:  F_ax = F_n (cos b - mu sin b) = p A + c_s z_s'
# so the sheave opens at z_s' = (F_n (cos b - mu sin b) - p A) / c_s and the pin moves in at
# rho' = -z_s' / (2 tan b) (constant approach).  The wrong sign of friction in F_ax changes
# z_s' by 2 mu F_n sin b / c_s (here x2.3).  The transient (sheave m_s / c_s = 1e-4 s, the
# pin's radial contact mode near critical damping, ~4 ms) has decayed by e^-20 after 0.1 s;
# 1e-4: RK4 round-off and what is left of it.
WEDGE_RATE_REL_TOL = 1e-4
WEDGE = dict(mass=1.0, pull=100.0, mu=0.2, k_lin=1e6, c_n=7000.0, m_s=0.1, c_s=1000.0, p_frac=0.9, area=1e-3)


@pytest.mark.parametrize("law", [L.FRICTION_COULOMB, L.FRICTION_ELASTOPLASTIC])
def test_wedge_with_friction_opens_the_sheave_at_the_friction_angle_rate(law):
    """Physics: friction angle phi = atan(mu) in the wedge; the sheave's axial force carries -mu F_n sin b."""
    w = WEDGE
    beta = math.radians(11.0)
    sb, cb, tb = math.sin(beta), math.cos(beta), math.tan(beta)
    f_n = w["pull"] / (2 * (sb + w["mu"] * cb))
    f_ax = f_n * (cb - w["mu"] * sb)
    press_force = w["p_frac"] * f_n * cb                       # below F_n cos b: the sheave gives way
    zs_rate = (f_ax - press_force) / w["c_s"]
    rho_rate = -zs_rate / (2 * tb)
    prm = dict(v5.CASE.defaults, mass_kg=w["mass"], mu_s=0.3 if law == L.FRICTION_ELASTOPLASTIC else w["mu"],
               mu_d=w["mu"], contact_stiffness_N_per_m=w["k_lin"], contact_damping_Ns_per_m=w["c_n"])
    ext = np.array([[0.0, -w["pull"], 0.0]])
    model, _, cx = v5.groove_model(prm, ext=ext, MS=w["m_s"], CS=w["c_s"], AP=w["area"], ZMIN=-1.0, ZMAX=1.0,
                                   KT=2e7, CT=2000.0)
    model = model.fixture(friction_law=law, sheave_mode=L.SHEAVE_PRESSURE)
    rho0 = prm["contact_radius_m"] - (f_n / w["k_lin"]) / sb
    st = ChainState(1)
    st.set_poses(np.array([[cx, rho0, 0.0]]))
    u = Inputs()
    u.primary_pressure_Pa = press_force / w["area"]
    dt = 1e-5
    sim = Simulator(model, st, u, "rk4", dt)
    sim.advance(10000)
    z1, y1 = sim.outputs().sheave_travel_m[0], sim.state.y[1]
    n = 2000
    sim.advance(n)
    out = sim.outputs()
    z_rate = (out.sheave_travel_m[0] - z1) / (n * dt)
    y_rate = (sim.state.y[1] - y1) / (n * dt)
    assert out.stick[0] == L.MODE_SLIP
    assert z_rate == pytest.approx(zs_rate, rel=WEDGE_RATE_REL_TOL), (
        f"sheave opens at {z_rate:.6g} m/s, wedge with friction angle: {zs_rate:.6g} m/s "
        f"(wrong friction sign would give {(f_n * (cb + w['mu'] * sb) - press_force) / w['c_s']:.6g})")
    assert y_rate == pytest.approx(rho_rate, rel=WEDGE_RATE_REL_TOL)


# ============================================================================
# step limit: dt = safety * bound(omega, zeta) on fixtures with closed-form spectra
# ============================================================================
# The Jacobian is by central differences of a system that is linear in the displacement
# (translation) or whose nonlinearity is O(h^2) (rotation, contact is linear in delta):
# omega and zeta come out to ~1e-7; 1e-6 is "to round-off" for the bound.
STEP_LIMIT_REL_TOL = 1e-6
RK4_ZETA_ROUNDING_REL_TOL = 1e-4   # the kernel rounds zeta to 4 digits for its RK4 bound cache


def _si_bound(zeta: float) -> float:
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


def test_step_limit_of_the_damped_element_is_the_closed_form(rk4_bound):
    """omega_max = sqrt(2k/M) (or the rotation's), zeta from c; dt = safety x bound / omega for each integrator."""
    model, st, _ = _oscillator(100, "rk4", x0=(0.0, 0.0, 0.0))
    lim = step_limit(model, st, Inputs())
    safety = CFG.integrator.step_safety
    assert lim.safety == safety and 0 < safety < 1
    m, inertia = CFG.chain.mass_kg, CFG.chain.inertia_kgm2
    k, c = CFG.chain.joint_stiffness_N_per_m, CFG.chain.joint_damping_Ns_per_m
    h2 = HALF_PITCH_M ** 2
    modes = [(math.sqrt(2 * k / m), c / math.sqrt(2 * k * m)),
             (math.sqrt(2 * k * h2 / inertia), c * HALF_PITCH_M / math.sqrt(2 * k * inertia))]
    om_max = max(o for o, _ in modes)
    assert lim.omega_max_rad_per_s == pytest.approx(om_max, rel=STEP_LIMIT_REL_TOL)
    # RK4: its exact boundary at each mode's damping ratio (tests/conftest.py, an independent root finder)
    want_rk4 = safety * min(rk4_bound(z) / o for o, z in modes)
    assert want_rk4 > safety * RK4_IMAGINARY_AXIS_BOUND / om_max     # the exact bound, not the imaginary axis
    assert lim.dt_limit_s["rk4"] == pytest.approx(want_rk4, rel=RK4_ZETA_ROUNDING_REL_TOL)
    want_si = safety * min(_si_bound(z) / o for o, z in modes)
    assert lim.dt_limit_s["semi_implicit"] == pytest.approx(want_si, rel=STEP_LIMIT_REL_TOL)
    assert lim.dt_limit_s["linear_implicit"] == math.inf       # joints only, all implicit


def test_step_limit_of_a_pin_in_the_groove_is_the_contact_mode(rk4_bound):
    """Radial contact mode of a pin in a V-groove: k_r = 2 k_lin sin^2 b, c_r = 2 c_n sin^2 b."""
    prm = dict(v5.CASE.defaults, contact_damping_Ns_per_m=50.0, mu_s=0.0, mu_d=0.0)
    model, rho_eq, cx = v5.groove_model(prm)
    model = model.fixture(friction_law=L.FRICTION_COULOMB)
    st = ChainState(1)
    st.set_poses(np.array([[cx, rho_eq, 0.0]]))
    lim = step_limit(model, st, Inputs())
    s2 = math.sin(prm["half_angle_rad"]) ** 2
    k_r = 2 * prm["contact_stiffness_N_per_m"] * s2
    c_r = 2 * prm["contact_damping_Ns_per_m"] * s2
    om = math.sqrt(k_r / prm["mass_kg"])
    zeta = c_r / (2 * math.sqrt(k_r * prm["mass_kg"]))
    safety = model.config.integrator.step_safety
    assert lim.omega_max_rad_per_s == pytest.approx(om, rel=STEP_LIMIT_REL_TOL)
    assert lim.zeta_at_max == pytest.approx(zeta, rel=1e-4)
    for name in ("semi_implicit", "linear_implicit"):        # no joint here: both see the contact mode
        assert lim.dt_limit_s[name] == pytest.approx(safety * _si_bound(zeta) / om, rel=STEP_LIMIT_REL_TOL), name
    # RK4: the exact boundary of its region along the mode's ray (2.83 only on the imaginary axis)
    b = rk4_bound(zeta)
    assert b > RK4_IMAGINARY_AXIS_BOUND                          # lightly damped: the region bulges left
    assert lim.dt_limit_s["rk4"] == pytest.approx(safety * b / om, rel=RK4_ZETA_ROUNDING_REL_TOL)
    assert set(lim.dt_limit_s) == set(INTEGRATORS)


# ============================================================================
# closed ring: the closing joint N-1 -> 0
# ============================================================================
# Rest-length wrap: joint forces are round-off (~1e-3 N, tests/unit/test_simulation.py); a
# displacement d of element 0 stretches its two joints by +-d: force -2 k d on element 0 and
# +k d on elements 1 and N-1.  One semi-implicit kick of h = 1e-10 s from rest gives
# v = h F / M; the wrap residual adds ~1e-3 N against k d = 2e2 N -> 1e-5 relative.
RING_FORCE_REL_TOL = 1e-4
RING_DISPLACEMENT_M = np.array([1e-7, -0.6e-7])


@pytest.fixture(scope="module")
def ring():
    cfg = load_config("physical_involute")
    # the ring alone: no contact, and the ideal clamp source at the zero inputs (a valve's cylinders,
    # initialised at the configured pressures, would drive the free sheaves into their stops)
    model = ChainModel.from_config(cfg).fixture(contact=False, kinematic_pulleys=True, hydraulics=L.HYD_IDEAL)
    return model, wrapped_state(model, chain_speed=0.0)


@pytest.mark.parametrize("method", ["semi_implicit", "rk4", "linear_implicit"])
def test_one_stretched_joint_pair_pulls_element_0_back(ring, method):
    """Physics: zero-free-length springs on both sides of element 0: F_0 = -2 k d, F_1 = F_{N-1} = +k d."""
    model, st0 = ring
    st = st0.copy()
    n = model.n
    st.y[0] += RING_DISPLACEMENT_M[0]
    st.y[n] += RING_DISPLACEMENT_M[1]
    h = 1e-10
    sim = Simulator(model, st, Inputs(), method, h)
    sim.advance(1)
    vel = sim.outputs().velocities[:, :2]
    kd = model.p[L.P_K] * RING_DISPLACEMENT_M
    scale = h / model.p[L.P_M]
    tol = RING_FORCE_REL_TOL * np.linalg.norm(kd) * scale
    np.testing.assert_allclose(vel[0], -2 * kd * scale, rtol=0, atol=tol, err_msg="element 0")
    np.testing.assert_allclose(vel[1], kd * scale, rtol=0, atol=tol, err_msg="element 1 (joint 0)")
    np.testing.assert_allclose(vel[n - 1], kd * scale, rtol=0, atol=tol, err_msg="element N-1 (closing joint)")
    assert np.max(np.abs(vel[2:n - 1])) <= tol


# Backward Euler on the joints is unconditionally stable and dissipative: for the undamped ring
# (joint forces only) at omega_max h = 10 (five times the explicit bound 2) the energy can only
# fall.  If any joint (e.g. the closing one) were missing from the implicit matrix it would be
# explicit at omega h = 10 and grow by ~omega^2 h^2 per step.  The random rates also turn the
# ring rigidly (~0.1 rad/s): the levers of the implicit matrix lag that rotation by one step,
# worth ~1e-9 of E0 per step (measured); 1e-6 of E0 per record is far below any instability.
RING_ENERGY_GROWTH_TOL = 1e-6
RING_OMEGA_H = 10.0


def test_linear_implicit_ring_energy_never_grows_far_above_the_explicit_limit(ring):
    model, st0 = ring
    model = model.fixture(C=0.0)
    st = st0.copy()
    n = model.n
    rng = np.random.default_rng(7)
    st.y[3 * n:6 * n] = rng.normal(size=3 * n) * np.repeat([1e-3, 1e-3, 1e-3 / HALF_PITCH_M], n)
    lim = step_limit(model, st, Inputs())
    h = RING_OMEGA_H / lim.omega_max_rad_per_s
    sim = Simulator(model, st, Inputs(), "linear_implicit", h)
    e = [sum(sim.outputs().energy_J[k] for k in ("E_kin", "E_pot"))]
    for _ in range(50):
        sim.advance(4)
        e.append(sum(sim.outputs().energy_J[k] for k in ("E_kin", "E_pot")))
    e = np.array(e)
    assert np.all(np.diff(e) <= RING_ENERGY_GROWTH_TOL * e[0]), f"energy grew: max step {np.diff(e).max() / e[0]:.3g} E0"
    assert e[-1] < e[0]


# Newton's third law, translational and rotational: the free ring (joints only, involute offsets,
# circulating at 2 m/s plus random rates) keeps its linear momentum and its angular momentum
# about the origin, sum(M r x v + I omega).  Linear momentum: every joint force acts equal and
# opposite, so all integrators keep it to round-off.  Angular momentum: kick-drift Euler is a
# variational integrator (exact for the rotation-invariant joint potential, round-off ~3e-13
# measured); RK4 to O(h^4) (2e-12 measured); the linearly implicit step assembles its matrix with
# the levers of q_n (2.4e-10 measured).  Each bound is ~30x the measurement; a moment with a
# wrong lever would change L at O(1).
MOMENTUM_REL_TOL = {"semi_implicit": (1e-13, 1e-11), "rk4": (1e-13, 1e-10), "linear_implicit": (1e-13, 1e-8)}


@pytest.fixture(scope="module")
def spinning_ring(ring):
    model, _ = ring
    st = wrapped_state(model, chain_speed=2.0)
    n = model.n
    rng = np.random.default_rng(3)
    st.y[3 * n:6 * n] += rng.normal(size=3 * n) * np.repeat([1e-2, 1e-2, 2.0], n)
    return model, st, step_limit(model, st, Inputs())


@pytest.mark.parametrize("method", list(MOMENTUM_REL_TOL))
def test_free_ring_keeps_linear_and_angular_momentum(spinning_ring, method):
    model, st, lim = spinning_ring
    st = st.copy()
    n, m, inertia = model.n, model.p[L.P_M], model.p[L.P_I]
    dt = 0.5 * (lim.dt_limit_s[method] if method != "linear_implicit" else 10 * lim.dt_limit_s["semi_implicit"])

    def momenta(y):
        x, yy, vx, vy, om = (y[k * n:(k + 1) * n] for k in (0, 1, 3, 4, 5))
        lin = np.array([m * vx.sum(), m * vy.sum()])
        ang = np.sum(m * (x * vy - yy * vx) + inertia * om)
        scale_l = m * np.sum(np.hypot(vx, vy))
        scale_a = np.sum(np.abs(m * (x * vy - yy * vx)) + inertia * np.abs(om))
        return lin, ang, scale_l, scale_a

    p0, l0, sp, sa = momenta(st.y)
    sim = Simulator(model, st, Inputs(), method, dt)
    sim.advance(1000)
    p1, l1, _, _ = momenta(sim.state.y)
    tol_p, tol_l = MOMENTUM_REL_TOL[method]
    assert np.max(np.abs(p1 - p0)) <= tol_p * sp, f"linear momentum moved {(p1 - p0) / sp}"
    assert abs(l1 - l0) <= tol_l * sa, f"angular momentum moved {(l1 - l0) / sa:.3g} (relative)"
