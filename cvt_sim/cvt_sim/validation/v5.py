"""V5: an element slides to a stop on a pulley of infinite radius (thesis Figs. 26-27).

Set-up (validation-targets.md V5): one element (``ChainModel.fixture(n=1)``),
2-DOF in effect -- its pulley-contact point is its CG (``A_bc = (0, 0)``), so no
force has a moment -- resting in the V-groove of the primary at the free-contact
radius ``rho* = 1000 m`` ("infinite radius"), above the pulley centre, pressed
into the groove by gravity ``ext = (0, -M g)``.  The pulley is held at rest
(``kinematic_pulleys``).  ``linear`` contact law; the element starts at the
static equilibrium depth, ``2 F_n sin(beta) = M g``, so the total normal force of
the two faces is ``N = M g / sin(beta)`` from the first step, and slides along
the groove at ``v0``.  The centre distance is large (10 m) only so that the
element stays in the primary's half-plane however far it slides.

The same set-up runs with each friction law (``coulomb``, ``karnopp``,
``leine``, ``elastoplastic`` with its tangential stiffness and damping -- in slip
``k_t z + c_t u`` exceeds the cap, which must then be ``mu_d N``) through the same
kernel (``kernel.friction``), RK4.

Closed form (from ``params``): Coulomb deceleration ``a = mu_d N / M = mu_d g / sin(beta)``,
``v(t) = v0 - a t`` until ``|v|`` enters the stick band ``DV``; there Leine's
stick force drives the slip to zero (time constant ``tau_s``) and Karnopp's
holds the velocity at which the element entered the band, within one step of
deceleration ``a dt`` below ``DV``.

Checks: for each law the largest ``|v(t) - (v0 - a t)|`` over the steps that
end before the band (analytic ``v >= DV + a dt``, so no step is affected by the
band), relative to ``v0``; Leine's final slip speed; Karnopp's final speed
against ``DV``.
"""
from __future__ import annotations

import math

import numpy as np

from ..kernel import layout as L
from ..model import ChainModel, ChainState, Inputs
from ..simulate import Simulator
from .base import Case, CaseParamError, Check
from .v1 import base_model, record, with_laws

# --- tolerances (validation-targets.md V5) -----------------------------------
# Slip phase: "identical in slip" in the thesis; V5 asks <= 0.5 % of v0 off the Coulomb line.
COULOMB_LINE_TOL = 5e-3
# Leine converges to zero under its stick force: V5 asks a final |v| <= 1e-6 m/s.
LEINE_FINAL_SPEED_TOL_M_PER_S = 1e-6
# Karnopp keeps the velocity with which it entered the band: DV minus at most one
# step of Coulomb deceleration (the step that crossed DV), so |v - DV| <= 1 x a dt.
KARNOPP_BAND_STEPS = 1.0

LAWS = (("coulomb", L.FRICTION_COULOMB), ("karnopp", L.FRICTION_KARNOPP), ("leine", L.FRICTION_LEINE),
        ("elastoplastic", L.FRICTION_ELASTOPLASTIC))


def groove_model(params: dict[str, float], n: int = 1, free: np.ndarray | None = None,
                 ext: np.ndarray | None = None, **overrides: float) -> tuple[ChainModel, float, float]:
    """V-groove fixture of V5/V6: pulley of radius ``contact_radius_m``, linear contact, gravity.

    Returns ``(model, rho_eq, cx)``: the radius of the element's static equilibrium
    depth (``2 F_n sin(beta) = M g``) and the primary centre's x.
    """
    m, g, beta = params["mass_kg"], params["gravity_m_per_s2"], params["half_angle_rad"]
    klin, r0, w = params["contact_stiffness_N_per_m"], params["contact_radius_m"], params["pin_half_length_m"]
    if min(m, g, klin, r0, w) <= 0.0 or not 0.0 < beta < 0.5 * math.pi:
        raise CaseParamError("mass, gravity, contact stiffness, radius, w must be positive and 0 < beta < 90 deg")
    if params["mu_s"] < params["mu_d"] or params["mu_d"] < 0.0:
        raise CaseParamError("need 0 <= mu_d <= mu_s")
    sb = math.sin(beta)
    f_face = m * g / (2.0 * sb)
    rho_eq = r0 - (f_face / klin) / sb            # approach per face delta = (rho* - rho) sin(beta)
    cd = params["centre_distance_m"]
    if ext is None:
        ext = np.zeros((n, 3))
        ext[:, 1] = -m * g
    model = base_model().fixture(n=n, open_chain=True, contact=True, kinematic_pulleys=True, free=free, ext=ext,
                                 M=m, I=params["inertia_kgm2"], CX=0.0, CY=0.0, KLIN=klin,
                                 CN=params["contact_damping_Ns_per_m"], MUS=params["mu_s"], MUD=params["mu_d"],
                                 DV=params["stick_band_m_per_s"], TAUS=params["stick_time_constant_s"],
                                 BETA=beta, W=w, Z0REF=w - r0 * math.tan(beta), CD=cd, **overrides)
    return with_laws(model, contact_law=L.CONTACT_LINEAR, sheave_mode=L.SHEAVE_FIXED), rho_eq, -0.5 * cd


def check_band(params: dict[str, float], dt: float) -> None:
    """Refuse a stick band below one slip step's velocity jump, or ``tau_s < 4 dt`` (model-spec §5)."""
    n_tot = params["mass_kg"] * params["gravity_m_per_s2"] / math.sin(params["half_angle_rad"])
    jump = params["mu_d"] * n_tot * dt / params["mass_kg"]
    if params["stick_band_m_per_s"] < jump:
        raise CaseParamError(f"stick band DV = {params['stick_band_m_per_s']:.3g} m/s is below the velocity jump "
                             f"of one slip step mu_d N dt / M = {jump:.3g} m/s")
    if params["stick_time_constant_s"] < 4.0 * dt:
        raise CaseParamError(f"tau_s = {params['stick_time_constant_s']:.3g} s must be >= 4 dt = {4 * dt:.3g} s")


def run(params: dict[str, float]) -> list[Check]:
    """Run V5 with ``params`` (SI) and return its checks."""
    m, g, beta = params["mass_kg"], params["gravity_m_per_s2"], params["half_angle_rad"]
    v0, dv, dt = params["v0_m_per_s"], params["stick_band_m_per_s"], params["dt_s"]
    if v0 <= dv or dt <= 0.0:
        raise CaseParamError("V5: need v0 > DV and dt > 0")
    check_band(params, dt)
    a = params["mu_d"] * g / math.sin(beta)       # mu_d N / M with N = M g / sin(beta)
    if a <= 0.0:
        raise CaseParamError("V5: mu_d must be positive")
    t_band = (v0 - dv) / a
    n_steps = int(math.ceil((v0 / a + params["settle_time_s"]) / dt))
    checks = []
    for name, code in LAWS:
        model, rho_eq, cx = groove_model(params, KT=params["tangential_stiffness_N_per_m"],
                                         CT=params["tangential_damping_Ns_per_m"])
        model = with_laws(model, friction_law=code)
        st = ChainState(1)
        st.set_poses(np.array([[cx, rho_eq, 0.0]]), np.array([[v0, 0.0, 0.0]]))
        sim = Simulator(model, st, Inputs(), "rk4", dt)

        def grab(s: Simulator) -> tuple:
            return s.state.y[3], s.element_table[0, L.E_SLIP]

        t, rows = record(sim, n_steps, grab)
        v, slip = rows.T
        window = t <= (v0 - dv - a * dt) / a          # analytic v >= DV + a dt
        dev = float(np.max(np.abs(v[window] - (v0 - a * t[window]))) / v0)
        checks.append(Check(f"{name}_slip_dev_from_coulomb", dev, 0.0, COULOMB_LINE_TOL, relative=False,
                            note=f"max |v - (v0 - a t)| / v0 for t <= {t_band - dt:.4g} s, a = {a:.5g} m/s^2"))
        if name == "leine":
            checks.append(Check("leine_final_slip_speed_m_per_s", float(slip[-1]), 0.0,
                                LEINE_FINAL_SPEED_TOL_M_PER_S, relative=False,
                                note=f"{params['settle_time_s']:g} s after the Coulomb stop, tau_s = "
                                     f"{params['stick_time_constant_s']:g} s"))
        elif name == "karnopp":
            checks.append(Check("karnopp_final_speed_m_per_s", float(slip[-1]), dv, KARNOPP_BAND_STEPS * a * dt,
                                relative=False, note="stays at the band edge: |v - DV| <= a dt"))
    return checks


CASE = Case(
    id="V5",
    title="Slide to a stop on a pulley of infinite radius: Coulomb, Karnopp, Leine, elastoplastic (thesis Figs. 26-27)",
    defaults={
        "mass_kg": 1.0,                       # as the thesis's friction oscillator (Table 4)
        "gravity_m_per_s2": 9.81,
        "half_angle_rad": math.radians(11.0),  # beta (Table 4)
        "mu_s": 0.18,                         # Table 4
        "mu_d": 0.15,                         # Table 4
        "v0_m_per_s": 1.0,                    # initial sliding speed
        "stick_band_m_per_s": 0.1,            # DV = 0.1 m/s (thesis Fig. 26)
        "stick_time_constant_s": 1e-3,        # Leine tau_s (>= 4 dt)
        "contact_stiffness_N_per_m": 5.0e5,   # linear law, thesis listing K_link
        "contact_damping_Ns_per_m": 0.0,
        "tangential_stiffness_N_per_m": 2.0e7,  # elastoplastic k_t, c_t: the physical set's values
        "tangential_damping_Ns_per_m": 200.0,
        "inertia_kgm2": 1.0e-3,               # irrelevant (no moment); any positive value
        "pin_half_length_m": 15e-3,
        "contact_radius_m": 1.0e3,            # "infinite" radius
        "centre_distance_m": 10.0,            # keeps the element in the primary's half-plane
        "dt_s": 1e-4,                         # RK4 (normal mode ~190 rad/s: w dt ~ 0.02)
        "settle_time_s": 0.05,                # run on after the Coulomb stop time v0 / a
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run", "groove_model", "check_band"]
