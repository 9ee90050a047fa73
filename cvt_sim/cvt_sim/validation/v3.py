"""V3: central Hertz impact of a pin on a fixed sheave (thesis Table 2, Fig. 24).

Built from the V-groove contact kernel (validation-targets.md V3): one element
(``ChainModel.fixture(n=1)``, no joints) whose pulley-contact point is its CG
(``A_bc = (0, 0)``, so the wedge force passes through the CG and nothing rotates),
``hertz`` law, contact damping 0, friction 0 (``coulomb`` with ``mu = 0``), the
primary pulley held at zero speed (``kinematic_pulleys``).  ``Z0REF`` puts the
free-contact radius -- where the half-gap equals the pin half-length,
``g(rho*) = w`` -- at ``contact_radius_m``.  The element starts just outside it,
above the primary centre, moving radially inward at ``v0``.

Mapping to the 1-DOF Hertz problem.  Radial approach ``d = rho* - rho``; each face
sees ``delta = d sin(beta)`` and pushes ``kappa_face delta^{3/2}`` along its normal;
the in-plane resultant of both faces is ``2 F_n sin(beta)`` along ``+e_r``, so the
radial law is ``F = kappa_eff d^{3/2}`` with
``kappa_eff = 2 kappa_face sin^{5/2}(beta)``, i.e. the case sets
``kappa_face = kappa_eff / (2 sin^{5/2} beta)``.  ``kappa_eff`` is the thesis's
2.123e10 N/m^1.5 (implied by its Table 2 with m = 1 kg, v0 = 1 m/s).

Closed form: ``d_max = (5 m v0^2 / (4 kappa_eff))^{2/5}``, ``F_max = kappa_eff d_max^{3/2}``,
``t_c = c d_max / v0`` with ``c = 2 int_0^1 (1 - x^{5/2})^{-1/2} dx = (4/5) B(2/5, 1/2)
= 2.94325...`` (the thesis's 2.943), restitution 1.

Measured: ``d(t)`` from the state (pin point radius), contact start and end as the
zero crossings of ``d`` interpolated between steps, ``d_max`` and ``F_max``
(``E_FRAD``, the kernel's in-plane radial force) refined by a parabola through
the three largest samples, restitution ``-v_r,out / v_r,in`` from the free
flight before and after.  RK4 with ``dt = t_c / steps_per_contact``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import beta as beta_fn

from ..kernel import layout as L
from ..model import ChainState, Inputs
from ..simulate import Simulator
from .base import Case, CaseParamError, Check
from .v1 import base_model, crossing_times, parabolic_peak, record, with_laws

# --- tolerances (validation-targets.md V3) -----------------------------------
# Thesis: COR 0.999, d_max 0.5 %, F_max 0.8 %, t_c 0.2 % off; V3 asks each <= 0.2 %.
COR_TOL = 2e-3
DMAX_TOL = 2e-3
FMAX_TOL = 2e-3
TC_TOL = 2e-3
# V3: dt <= t_c / 200 (the case refuses fewer steps per contact).
MIN_STEPS_PER_CONTACT = 200
# Free flight before contact, in steps (starts off contact so the incoming velocity is clean).
APPROACH_STEPS = 20

# contact-duration constant 2 int_0^1 dx / sqrt(1 - x^{5/2}) = (4/5) B(2/5, 1/2)
HERTZ_TC_CONSTANT = 0.8 * float(beta_fn(0.4, 0.5))


def expected(params: dict[str, float]) -> dict[str, float]:
    m, v0, keff = params["mass_kg"], params["v0_m_per_s"], params["kappa_eff_N_per_m15"]
    dmax = (5.0 * m * v0 * v0 / (4.0 * keff)) ** 0.4
    return {"d_max": dmax, "f_max": keff * dmax ** 1.5, "t_c": HERTZ_TC_CONSTANT * dmax / v0}


def run(params: dict[str, float]) -> list[Check]:
    """Run V3 with ``params`` (SI) and return its checks."""
    m, v0, keff = params["mass_kg"], params["v0_m_per_s"], params["kappa_eff_N_per_m15"]
    beta, w, r0 = params["half_angle_rad"], params["pin_half_length_m"], params["contact_radius_m"]
    if min(m, v0, keff, w, r0) <= 0.0 or not 0.0 < beta < 0.5 * math.pi:
        raise CaseParamError("V3: mass, v0, kappa_eff, w, contact radius must be positive and 0 < beta < 90 deg")
    spc = params["steps_per_contact"]
    if spc < MIN_STEPS_PER_CONTACT:
        raise CaseParamError(f"V3: steps_per_contact must be >= {MIN_STEPS_PER_CONTACT} (dt <= t_c / 200)")
    ex = expected(params)
    dt = ex["t_c"] / spc
    sb = math.sin(beta)
    kappa_face = keff / (2.0 * sb ** 2.5)
    cd = params["centre_distance_m"]
    model = base_model().fixture(n=1, open_chain=True, contact=True, kinematic_pulleys=True,
                                 M=m, I=params["inertia_kgm2"], CX=0.0, CY=0.0, KH=kappa_face, CN=0.0,
                                 MUS=0.0, MUD=0.0, BETA=beta, W=w, Z0REF=w - r0 * math.tan(beta), CD=cd)
    model = with_laws(model, contact_law=L.CONTACT_HERTZ, friction_law=L.FRICTION_COULOMB,
                      sheave_mode=L.SHEAVE_FIXED)
    cx = -0.5 * cd                               # primary centre (-CD/2, 0); e_r = +y above it
    st = ChainState(1)
    st.set_poses(np.array([[cx, r0 + APPROACH_STEPS * v0 * dt, 0.0]]), np.array([[0.0, -v0, 0.0]]))
    sim = Simulator(model, st, Inputs(), "rk4", dt)
    n_steps = int(math.ceil(2 * APPROACH_STEPS + 1.5 * spc))

    def grab(s: Simulator) -> tuple:
        y = s.state.y
        return r0 - math.hypot(y[0] - cx, y[1]), s.element_table[0, L.E_FRAD], y[4]

    t, rows = record(sim, n_steps, grab)
    d, frad, vr = rows.T
    tc = crossing_times(t, d)
    checks = []
    if tc.size >= 2:
        t_contact = float(tc[1] - tc[0])
    else:
        t_contact = math.nan
    _, dmax = parabolic_peak(t, d)
    _, fmax = parabolic_peak(t, frad)
    v_in, v_out = -vr[0], vr[-1]
    cor = v_out / v_in if d[-1] < 0.0 else math.nan
    note = (f"kappa_face = kappa_eff / (2 sin^2.5 beta) = {kappa_face:.5g} N/m^1.5; dt = {dt:.4g} s "
            f"(t_c / {spc:g})")
    checks.append(Check("restitution", cor, 1.0, COR_TOL, note=note))
    checks.append(Check("max_approach_m", dmax, ex["d_max"], DMAX_TOL, note="radial approach rho* - rho"))
    checks.append(Check("max_force_N", fmax, ex["f_max"], FMAX_TOL, note="in-plane radial force 2 F_n sin(beta)"))
    checks.append(Check("contact_time_s", t_contact, ex["t_c"], TC_TOL,
                        note=f"start/end interpolated; constant {HERTZ_TC_CONSTANT:.6f}"))
    return checks


CASE = Case(
    id="V3",
    title="Central frictionless Hertz impact through the V-groove contact (thesis Table 2)",
    defaults={
        "mass_kg": 1.0,                     # thesis Table 2 implies m = 1 kg
        "v0_m_per_s": 1.0,                  # and v0 = 1 m/s
        "kappa_eff_N_per_m15": 2.123e10,    # radial Hertz coefficient implied by Table 2
        "inertia_kgm2": 1.0e-3,             # irrelevant (no moment); any positive value
        "half_angle_rad": math.radians(11.0),   # sheave half-angle beta (Table 4)
        "pin_half_length_m": 15e-3,         # w (model-spec §4)
        "contact_radius_m": 0.06,           # rho* where the pin just touches
        "centre_distance_m": 0.16799,       # pulley centres (only places the primary)
        "steps_per_contact": 400.0,         # dt = t_c / 400 (V3 needs >= 200)
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run", "expected", "HERTZ_TC_CONSTANT"]
