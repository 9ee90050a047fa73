"""V4: eccentric frictionless impact of one element end (thesis Table 3, Fig. 25).

Set-up (validation-targets.md V4; geometry and values chosen here): one
element (``ChainModel.fixture(n=1)``) with the physical element's mass and
inertia (0.031 kg, 4.832e-7 kg m^2) and its pulley-contact point at the rear pin,
``A_bc = (-a, 0)`` with ``a = 5.5269 mm`` (model-spec §2) -- as in the chain,
only that point can touch.  The surface is the V-groove of the primary at a
radius ``rho* = 1000 m`` ("infinite radius": flat over the impact); the element
sits *below* the primary centre, so ``e_r = -y``, at body angle ``theta0 = -60 deg``:
its rear end is the highest point and strikes first.  It moves straight
toward the pulley axis (``+y``) at ``v0`` without rotation, ``hertz`` law
(``kappa_face = kappa_eff / (2 sin^{5/2} beta)`` as in V3), contact damping 0,
friction 0, pulley held at rest.

Stiff, slow impact.  The lever ``r x n`` at the moment of first contact is only
constant if the element barely turns during the impact; the rotation in contact
is about ``dOmega t_c / 2``.  The default ``kappa_eff = 2.123e12 N/m^1.5`` (100 x V3)
and ``v0 = 0.5 m/s`` give ``t_c ~ 9 us`` and a rotation of ~5e-4 rad, so the
lever changes by < 0.1 %, well inside the 0.5 % tolerance.

Closed form (frictionless impulse ``P n`` along the normal ``n = e_r`` at first
contact, lever ``r = R(theta0) A_bc``, ``(r x n)`` the z-component):
``dP = 2 v_n / (1/M + (r x n)^2 / I)`` with ``v_n`` the incoming normal speed of
the contact point, restitution 1.

Measured (free flight before and after the impact): ``M dv . n`` (linear),
``I dOmega / (r x n)`` (angular), and Poisson's restitution (the thesis's
measure) ``P_r / P_c``: the impulse of the kernel's radial contact force
``E_FRAD`` after / before the maximum approach (where the contact point's
normal velocity vanishes), the split time interpolated.  Newton's restitution
of the contact point and the kinetic-energy ratio are reported in the note
(Newton's drifts with the turn of the lever during a soft impact).
RK4, ``dt = t_c / steps_per_contact`` with ``t_c`` the Hertz contact time of the
effective mass ``1 / (1/M + (r x n)^2 / I)``.
"""
from __future__ import annotations

import math

import numpy as np

from ..kernel import layout as L
from ..model import ChainState, Inputs
from ..simulate import Simulator
from .base import Case, CaseParamError, Check
from .v1 import base_model, crossing_times, parabolic_peak, record, with_laws
from .v3 import HERTZ_TC_CONSTANT, MIN_STEPS_PER_CONTACT

# --- tolerances (validation-targets.md V4) -----------------------------------
# Thesis: COR 1.01, impulses 0.75 % apart; V4 asks COR within 0.5 % and each impulse within 0.5 %.
COR_TOL = 5e-3
IMPULSE_TOL = 5e-3
APPROACH_STEPS = 20            # free flight before the first contact, in steps
CONTACT_WINDOW = 3.0           # run for this many Hertz contact times after the approach


def split_impulse(t: np.ndarray, f: np.ndarray, t_split: float) -> tuple[float, float]:
    """Trapezoid integrals of ``f`` over ``t <= t_split`` and ``t >= t_split`` (linear in the split interval)."""
    k = int(np.searchsorted(t, t_split))
    f_s = float(np.interp(t_split, t, f))
    ta = np.append(t[:k], t_split)
    fa = np.append(f[:k], f_s)
    tb = np.insert(t[k:], 0, t_split)
    fb = np.insert(f[k:], 0, f_s)
    return float(np.trapezoid(fa, ta)), float(np.trapezoid(fb, tb))


def _setup(params: dict[str, float]):
    m, inertia, a = params["mass_kg"], params["inertia_kgm2"], params["pin_offset_m"]
    v0, keff = params["v0_m_per_s"], params["kappa_eff_N_per_m15"]
    if min(m, inertia, a, v0, keff, params["contact_radius_m"]) <= 0.0:
        raise CaseParamError("V4: mass, inertia, pin offset, v0, kappa_eff, contact radius must be positive")
    th0 = params["theta0_rad"]
    # lever from the CG to the contact point at first contact, world frame
    rx = math.cos(th0) * (-a)
    ry = math.sin(th0) * (-a)
    nx, ny = 0.0, -1.0                      # e_r below the pulley centre
    rxn = rx * ny - ry * nx
    m_eff = 1.0 / (1.0 / m + rxn * rxn / inertia)
    vn = v0                                  # incoming normal speed of the contact point (no spin)
    dmax = (5.0 * m_eff * vn * vn / (4.0 * keff)) ** 0.4
    t_c = HERTZ_TC_CONSTANT * dmax / vn
    return m, inertia, a, v0, keff, th0, (rx, ry), (nx, ny), rxn, m_eff, t_c


def run(params: dict[str, float]) -> list[Check]:
    """Run V4 with ``params`` (SI) and return its checks."""
    m, inertia, a, v0, keff, th0, (rx, ry), (nx, ny), rxn, m_eff, t_c = _setup(params)
    if abs(rxn) < 1e-6 * a:
        raise CaseParamError("V4: theta0 makes the impact central (r x n = 0); use V3")
    dp_exp = 2.0 * v0 * m_eff
    spc = params["steps_per_contact"]
    if spc < MIN_STEPS_PER_CONTACT:
        raise CaseParamError(f"V4: steps_per_contact must be >= {MIN_STEPS_PER_CONTACT}")
    dt = t_c / spc
    beta, w, r0, cd = (params["half_angle_rad"], params["pin_half_length_m"], params["contact_radius_m"],
                       params["centre_distance_m"])
    kappa_face = keff / (2.0 * math.sin(beta) ** 2.5)
    model = base_model().fixture(n=1, open_chain=True, contact=True, kinematic_pulleys=True,
                                 M=m, I=inertia, CX=-a, CY=0.0, KH=kappa_face, CN=0.0, MUS=0.0, MUD=0.0,
                                 BETA=beta, W=w, Z0REF=w - r0 * math.tan(beta), CD=cd)
    model = with_laws(model, contact_law=L.CONTACT_HERTZ, friction_law=L.FRICTION_COULOMB,
                      sheave_mode=L.SHEAVE_FIXED)
    cx = -0.5 * cd
    gap = APPROACH_STEPS * v0 * dt
    # contact point at (cx, -(r0 + gap)): CG = contact point - r
    st = ChainState(1)
    st.set_poses(np.array([[cx - rx, -(r0 + gap) - ry, th0]]), np.array([[0.0, v0, 0.0]]))
    sim = Simulator(model, st, Inputs(), "rk4", dt)
    n_steps = int(math.ceil(2 * APPROACH_STEPS + CONTACT_WINDOW * spc))

    def grab(s: Simulator) -> tuple:
        y = s.state.y
        th = y[2]
        px = y[0] + math.cos(th) * (-a)
        py = y[1] + math.sin(th) * (-a)
        return (r0 - math.hypot(px - cx, py), y[2], y[3], y[4], y[5], s.element_table[0, L.E_FRAD],
                s.global_table[L.G_E_KIN])

    t, rows = record(sim, n_steps, grab)
    d, th, vx, vy, om, fn, ekin = rows.T
    tc = crossing_times(t, d)
    t_contact = float(tc[1] - tc[0]) if tc.size >= 2 else math.nan
    separated = d[-1] < 0.0 and tc.size == 2
    dvn = (vx[-1] - vx[0]) * nx + (vy[-1] - vy[0]) * ny
    p_lin = m * dvn
    p_ang = inertia * (om[-1] - om[0]) / rxn
    # contact-point normal velocity before / after, each with the lever at that end of the contact
    vc_in = vx[0] * nx + vy[0] * ny + om[0] * rxn
    th_sep = float(np.interp(tc[-1], t, th)) if tc.size else math.nan
    rx1, ry1 = math.cos(th_sep) * (-a), math.sin(th_sep) * (-a)
    vc_out = (vx[-1] - om[-1] * ry1) * nx + (vy[-1] + om[-1] * rx1) * ny
    cor_newton = -vc_out / vc_in if separated else math.nan
    # Poisson: restitution / compression impulse, split at the maximum approach (d' = -v_c . n = 0)
    t_m, _ = parabolic_peak(t, d)
    p_c, p_r = split_impulse(t, fn, t_m)
    cor = p_r / p_c if separated else math.nan
    note = (f"Poisson (impulse ratio split at max approach); Newton {cor_newton:.6f}, "
            f"KE out/in {ekin[-1] / ekin[0]:.8f}; r x n = {rxn:.5g} m, m_eff = {m_eff:.5g} kg, "
            f"t_c = {t_contact:.4g} s (Hertz {t_c:.4g} s), rotation in contact ~ "
            f"{abs(om[-1]) * t_contact / 2:.3g} rad, dt = {dt:.4g} s")
    return [
        Check("restitution_poisson", cor, 1.0, COR_TOL, note=note),
        Check("impulse_linear_kgm_per_s", p_lin, dp_exp, IMPULSE_TOL, note="M dv . n"),
        Check("impulse_angular_kgm_per_s", p_ang, dp_exp, IMPULSE_TOL, note="I dOmega / (r x n), r at first contact"),
    ]


CASE = Case(
    id="V4",
    title="Eccentric frictionless impact of one element end at -60 deg (thesis Table 3)",
    defaults={
        "mass_kg": 0.031,                   # Table 5 element mass
        "inertia_kgm2": 4.832e-7,           # physical element inertia M (p^2 + h^2) / 12 (physical set)
        "pin_offset_m": 5.5269e-3,          # |A_bc| of the dynamic model (model-spec §2)
        "theta0_rad": math.radians(-60.0),  # thesis: initial angular displacement of -60 deg
        "v0_m_per_s": 0.5,                  # approach speed (slow: short rotation during contact)
        "kappa_eff_N_per_m15": 2.123e12,    # stiff radial Hertz coefficient (100 x V3): short impact
        "half_angle_rad": math.radians(11.0),
        "pin_half_length_m": 15e-3,
        "contact_radius_m": 1.0e3,          # pulley of "infinite" radius
        "centre_distance_m": 0.16799,
        "steps_per_contact": 400.0,
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run"]
