"""The physical parameter set as a whole: its power balance and its stiffest mode.

* Power balance.  Over a run of the settled 75-element ``physical_involute`` chain under its
  load, with the secondary clamp pressure raised 30 % so that both sheaves move (pressure
  work, sheave damping), the change of mechanical energy ``E_kin + E_pot`` (elements,
  pulleys, sheaves, joint springs, Hertz-series contacts, travel stops) must equal the net
  work of everything else: input - output + pressure work - friction (incl. stick work on the
  elastoplastic anchors) - joint damping - contact damping - bearings - sheave damping.
  RK4 integrates the power terms with the state (the accumulators are state components),
  so the balance holds to the integration error; no numerical-dissipation term is needed
  for an explicit method.  Semi-implicit Euler's accounting is first order (the power terms
  are integrated with the rates at the start of each step): its residual, 4e-4 of the gross
  flow at its step limit, must halve with h -- discretisation, not a missing term.
* Sheave axial force balance.  Over a run at the clamp pressures, each movable sheave obeys
  ``m_s dz'/dt = F_ax - p A - c_s z'`` (inside its stops), so its momentum change equals the
  impulse ``int (F_ax - p A) dt - c_s (z_end - z_0)``.  ``F_ax`` is rebuilt here from the pins'
  published normal and radial forces by the face geometry (model-spec §4): per pin
  ``F_ax = (N/2) cos b - (F_g/2) sin b`` with the generatrix friction recovered from
  ``F_rad = N sin b + F_g cos b`` -- the pins' own forces, not the kernel's clamp sum.
* Stiffest mode.  ``omega_max`` of the kernel's finite-difference Jacobian against the
  joint stiffness ``K = k sum J^T J`` assembled here from the element poses and the
  model-spec §2 offsets, with the element mass matrix: the joints set the top of the
  spectrum; contact, friction and tension add to it only at the per-cent level.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from cvt_sim.kernel import layout as L
from cvt_sim.model import ChainModel, Inputs
from cvt_sim.simulate import Simulator
from cvt_sim.steplimit import step_limit

DISSIPATIONS = ("E_friction", "E_damp_joint", "E_damp_contact", "E_bearing", "E_sheave")
# Balance residual relative to the gross energy flow (sum of |every term|): RK4 at its step
# limit, 5000 steps; measured 3e-9 (the non-smooth events -- contact onset, anchor
# projection -- are where RK4 loses its order).  1e-7 leaves a factor 30.  The joint
# damping alone is ~1e-6 of the gross flow, contact damping ~3e-5: halving either force
# without its power term, or dropping a friction or pressure term, breaks the balance.
POWER_BALANCE_REL_TOL = 1e-7
BALANCE_STEPS = 5000
SECONDARY_PRESSURE_FACTOR = 1.3
# Every term is exercised: at least this share of the gross flow (measured: joint damping
# 1.2e-6, sheave damping 7.7e-5, contact damping 2.6e-5, pressure 4.5e-3).
TERM_MIN_SHARE = 1e-7
# omega_max against the joints alone: measured 6.256e5 vs 6.243e5 rad/s (0.2 %: contact and
# tension stiffen the top mode slightly); 1 % leaves a factor 5.
OMEGA_MAX_REL_TOL = 0.01
STEP_LIMIT_REL_TOL = 1e-4         # the kernel rounds zeta to 4 digits for its bound cache (bound moves < 1e-4)
# Sheave impulse balance, residual relative to p A x T: Simpson's rule on every RK4 step's
# forces; measured 1.2e-6 (primary) and 1.6e-7 (secondary).  1e-4 is far below the generatrix
# friction's share of the axial force (4-6 %, asserted >= SHEAVE_FRICTION_SHARE_MIN).
SHEAVE_IMPULSE_REL_TOL = 1e-4
SHEAVE_FRICTION_SHARE_MIN = 0.01
SHEAVE_STEPS = 2000


@pytest.fixture(scope="module")
def balance_run(settled_physical):
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, settled=st, method="rk4")
    sim.inputs.secondary_pressure_Pa *= SECONDARY_PRESSURE_FACTOR
    e0 = sim.outputs().energy_J
    sim.advance(BALANCE_STEPS)
    e1 = sim.outputs().energy_J
    return e0, e1


def test_power_balance_of_the_physical_set(balance_run):
    """dE_mech = E_in - E_out + E_pressure - sum(dissipations), to the integration error (RK4)."""
    e0, e1 = balance_run
    d = {k: e1[k] - e0[k] for k in L.ACC_NAMES}
    d_mech = (e1["E_kin"] + e1["E_pot"]) - (e0["E_kin"] + e0["E_pot"])
    net = d["E_in"] - d["E_out"] + d["E_pressure"] - sum(d[k] for k in DISSIPATIONS)
    gross = sum(abs(v) for v in d.values()) + abs(d_mech)
    terms = ", ".join(f"{k} {v:.6g}" for k, v in d.items())
    assert abs(d_mech - net) <= POWER_BALANCE_REL_TOL * gross, (
        f"residual {d_mech - net:.3g} J of a gross flow {gross:.4g} J; dE_mech {d_mech:.6g} J; {terms}")


# Semi-implicit: residual(h) / residual(h/2) for first-order accounting is 2 (measured 1.96, 1.97
# for h, h/2, h/4 at its limit); 0.2 covers the O(h^2) part.  The extrapolated residual
# 2 r(h/2) - r(h) (measured 9e-6 of the gross flow) must be below 5e-5: a term missing from the
# balance at >= 1e-4 of the gross flow (pressure work, friction, bearings) would not scale with h.
SI_RESIDUAL_ORDER_RATIO = 2.0
SI_RESIDUAL_RATIO_TOL = 0.2
SI_EXTRAPOLATED_REL_TOL = 5e-5
SI_BALANCE_STEPS = 8000


def _balance_residual(sim: Simulator, steps: int) -> tuple[float, float]:
    e0 = sim.outputs().energy_J
    sim.advance(steps)
    e1 = sim.outputs().energy_J
    d = {k: e1[k] - e0[k] for k in L.ACC_NAMES}
    d_mech = (e1["E_kin"] + e1["E_pot"]) - (e0["E_kin"] + e0["E_pot"])
    net = d["E_in"] - d["E_out"] + d["E_pressure"] - sum(d[k] for k in DISSIPATIONS)
    return d_mech - net, sum(abs(v) for v in d.values()) + abs(d_mech)


def test_semi_implicit_balance_residual_is_first_order(settled_physical):
    cfg, st = settled_physical
    ref = Simulator.from_config(cfg, settled=st, method="semi_implicit")
    res = []
    for div in (1, 2):
        sim = Simulator(ref.model, st.copy(), ref.inputs.copy(), "semi_implicit", ref.dt / div, ref.limit)
        sim.inputs.secondary_pressure_Pa *= SECONDARY_PRESSURE_FACTOR
        res.append(_balance_residual(sim, SI_BALANCE_STEPS * div))
    (r1, g1), (r2, _) = res
    assert r1 / r2 == pytest.approx(SI_RESIDUAL_ORDER_RATIO, abs=SI_RESIDUAL_RATIO_TOL), (r1, r2)
    assert abs(2 * r2 - r1) <= SI_EXTRAPOLATED_REL_TOL * g1, (r1, r2, g1)


def test_power_balance_exercises_every_term(balance_run):
    """Input, output, pressure work and every dissipation are present and dissipations are >= 0."""
    e0, e1 = balance_run
    d = {k: e1[k] - e0[k] for k in L.ACC_NAMES}
    gross = sum(abs(v) for v in d.values())
    for k in ("E_in", "E_out") + DISSIPATIONS:
        assert d[k] > TERM_MIN_SHARE * gross, f"{k} = {d[k]:.3g} J is not exercised (gross {gross:.3g} J)"
    assert abs(d["E_pressure"]) > TERM_MIN_SHARE * gross


def test_sheave_axial_force_balance_against_the_clamp_pressure(settled_physical):
    """Impulse of (pins' axial force - p_c A - c_s z') on each sheave = its momentum change (RK4 run).

    ``p_c`` is the pressure acting on the piston (the cylinder's with the valve, the command with the
    ideal source; ``Outputs.cylinder_pressure_Pa``), recorded at every step."""
    from scipy.integrate import simpson
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, settled=st, method="rk4")
    sh, beta = cfg.sheaves, cfg.pulleys.half_angle_rad
    areas = np.array([sh.piston_area_primary_m2, sh.piston_area_secondary_m2])
    t, f_ax, f_fric, z, zd, f_p = [], [], [], [], [], []
    for _ in range(SHEAVE_STEPS + 1):
        o = sim.outputs()
        row, fr_row = [], []
        for pulley in (1, 2):
            m = o.pulley == pulley
            n_tot, f_rad = o.normal_force_N[m], o.force_radial_N[m]
            f_g = (f_rad - n_tot * math.sin(beta)) / math.cos(beta)
            row.append(np.sum(0.5 * n_tot * math.cos(beta) - 0.5 * f_g * math.sin(beta)))
            fr_row.append(abs(np.sum(f_g)) * math.sin(beta))
        t.append(o.t)
        f_ax.append(row)
        f_fric.append(fr_row)
        z.append(o.sheave_travel_m.copy())
        zd.append(sim.state.sheave_rate_m_per_s.copy())
        f_p.append(o.cylinder_pressure_Pa * areas)
        assert np.all((sh.travel_min_m < o.sheave_travel_m) & (o.sheave_travel_m < sh.travel_max_m))
        sim.advance(1)
    t, f_ax, f_fric, z, zd, f_p = map(np.asarray, (t, f_ax, f_fric, z, zd, f_p))
    span = t[-1] - t[0]
    p_area = f_p.mean(axis=0)
    for k, name in enumerate(("primary", "secondary")):
        impulse = simpson(f_ax[:, k] - f_p[:, k], x=t) - sh.damping_Ns_per_m * (z[-1, k] - z[0, k])
        momentum = sh.mass_kg * (zd[-1, k] - zd[0, k])
        assert abs(impulse - momentum) <= SHEAVE_IMPULSE_REL_TOL * p_area[k] * span, (
            f"{name}: impulse {impulse:.6g} N s vs momentum change {momentum:.6g} N s (p A T = {p_area[k] * span:.4g})")
        assert np.mean(f_fric[:, k]) >= SHEAVE_FRICTION_SHARE_MIN * p_area[k]      # friction's share is tested


def _spec_offsets(phi: float, rb: float) -> tuple[float, float, float]:
    """model-spec §2: a(phi) - A_b and b(phi) - B_b for phi > 0, zero otherwise."""
    if phi <= 0.0:
        return 0.0, 0.0, 0.0
    return -rb * (math.sin(phi) - phi * math.cos(phi)), rb * (math.cos(phi) + phi * math.sin(phi) - 1.0), \
        0.5 * rb * phi * phi


def joint_stiffness_matrix(poses: np.ndarray, cfg) -> np.ndarray:
    """``k sum_j J_j^T J_j`` over the ring's joints, J_j = d s_j / d(x, y, theta) of its two elements."""
    ch = cfg.chain
    n = poses.shape[0]
    kmat = np.zeros((3 * n, 3 * n))
    (ax, ay), (bx, by) = ch.rear_contact_m, ch.front_contact_m
    for i in range(n):
        l = (i + 1) % n
        phi = math.remainder(poses[i, 2] - poses[l, 2], 2 * math.pi)
        dax, day, dby = _spec_offsets(phi, ch.base_radius_m)
        ci, si = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        cl, sl = math.cos(poses[l, 2]), math.sin(poses[l, 2])
        bw = (ci * bx - si * (by + dby), si * bx + ci * (by + dby))
        aw = (cl * (ax + dax) - sl * (ay + day), sl * (ax + dax) + cl * (ay + day))
        jac = np.zeros((2, 3 * n))
        jac[:, [i, n + i, 2 * n + i]] = [[-1.0, 0.0, bw[1]], [0.0, -1.0, -bw[0]]]
        jac[:, [l, n + l, 2 * n + l]] += [[1.0, 0.0, -aw[1]], [0.0, 1.0, aw[0]]]
        kmat += ch.joint_stiffness_N_per_m * jac.T @ jac
    return kmat


def test_stiffest_mode_is_the_joint_stiffness_and_the_step_limit_follows(settled_physical, rk4_bound):
    cfg, st = settled_physical
    model = ChainModel.from_config(cfg)
    inputs = Inputs.from_config(cfg)
    lim = step_limit(model, st, inputs)
    n = model.n
    kmat = joint_stiffness_matrix(st.poses, cfg)
    mass = np.concatenate([np.full(2 * n, cfg.chain.mass_kg), np.full(n, cfg.chain.inertia_kgm2)])
    w2 = eigh(kmat, np.diag(mass), eigvals_only=True)
    om_joints = math.sqrt(w2.max())
    assert lim.omega_max_rad_per_s == pytest.approx(om_joints, rel=OMEGA_MAX_REL_TOL), (
        f"kernel omega_max {lim.omega_max_rad_per_s:.5g} rad/s, joint stiffness alone {om_joints:.5g} rad/s")
    safety = cfg.integrator.step_safety
    # the stiffest, lightly damped joint mode binds RK4: dt = safety x (RK4 boundary at its zeta) / omega_max
    assert lim.dt_limit_s["rk4"] == pytest.approx(
        safety * rk4_bound(lim.zeta_at_max) / lim.omega_max_rad_per_s, rel=STEP_LIMIT_REL_TOL)
    # the semi-implicit bound is at most the undamped one at omega_max
    assert lim.dt_limit_s["semi_implicit"] <= safety * 2.0 / lim.omega_max_rad_per_s * (1 + STEP_LIMIT_REL_TOL)
