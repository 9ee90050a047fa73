"""V6: slip-stick oscillator on a moving pulley of infinite radius (thesis Table 4, Figs. 28-29).

Set-up (validation-targets.md V6): the V5 groove (``v5.groove_model``: pulley
radius ``rho* = 1000 m``, ``linear`` contact, gravity pressing the element in, so
``N = M g / sin(beta)``; pulley-contact point at the CG) with the pulley turning at
the kinematic rate ``-V_pul / rho`` (clockwise, ``kinematic_pulleys``): the
groove surface moves along ``+x`` at ``V_pul``.  The spring ``K`` to a fixed point
is one of the kernel's own joints: a two-element open chain whose element 0
is held fixed (``free = [0, 1]``), 1 m outside the groove (out of contact),
with its front contact point ``B_b = (0, -1 m)`` at the height of the free
element's CG, and the free element's rear contact ``A_b = (0, 0)`` at its CG;
``P_K = K``, ``P_C = 0``.  The joint is zero-free-length, so the spring is relaxed
when the element is under the anchor and its force is ``-K s`` along the groove
for a displacement ``s``.  The element starts there, moving with the surface
(stuck); ``leine`` friction, RK4.

Closed form (from ``params``): stuck, the spring stretches until ``K s = mu_s N``:
breakaway at ``s_s = (M g / sin beta)(mu_s / K)``; in slip the acceleration
``(-K s + mu_d N) / M`` vanishes at ``s_d = (M g / sin beta)(mu_d / K)``.

Measured: ``s`` at the state where the Leine mode switches from stick to
not-stick (decided at the start of the step, so the resolution is ``V_pul dt``);
``s`` where the acceleration (central difference of the velocity) changes sign
inside a slip phase, interpolated.  Each over every event in ``duration_s``.
"""
from __future__ import annotations

import math

import numpy as np

from ..kernel import layout as L
from ..model import ChainState, Inputs
from ..simulate import Simulator
from .base import Case, CaseParamError, Check
from .v1 import record, with_laws
from .v5 import check_band, groove_model

# --- tolerances (validation-targets.md V6) -----------------------------------
# Thesis: breakaway at 0.188 m vs 0.185 m (1.6 %), zero acceleration at 0.154 m;
# V6 asks each <= 0.5 %.
BREAKAWAY_TOL = 5e-3
ZERO_ACCEL_TOL = 5e-3
ANCHOR_OFFSET_M = 1.0          # the fixed spring anchor element sits this far outside the groove


def run(params: dict[str, float]) -> list[Check]:
    """Run V6 with ``params`` (SI) and return its checks."""
    m, g, beta, k = params["mass_kg"], params["gravity_m_per_s2"], params["half_angle_rad"], params["spring_N_per_m"]
    vp, dt = params["v_pulley_m_per_s"], params["dt_s"]
    if k <= 0.0 or vp <= params["stick_band_m_per_s"] or dt <= 0.0:
        raise CaseParamError("V6: need K > 0, V_pul > DV and dt > 0")
    check_band(params, dt)
    n_tot = m * g / math.sin(beta)
    s_slip = n_tot * params["mu_s"] / k
    s_zero = n_tot * params["mu_d"] / k
    ext = np.zeros((2, 3))
    ext[1, 1] = -m * g
    model, rho_eq, cx = groove_model(params, n=2, free=np.array([0, 1]), ext=ext,
                                     K=k, C=0.0, RB=0.0, AX=0.0, AY=0.0, BX=0.0, BY=-ANCHOR_OFFSET_M)
    model = with_laws(model, friction_law=L.FRICTION_LEINE)
    st = ChainState(2)
    st.set_poses(np.array([[cx, rho_eq + ANCHOR_OFFSET_M, 0.0], [cx, rho_eq, 0.0]]),
                 np.array([[0.0, 0.0, 0.0], [vp, 0.0, 0.0]]))
    o = model.offsets
    st.y[o["pulley_rate"]] = -vp / rho_eq            # surface moves along +x above the primary centre
    sim = Simulator(model, st, Inputs(), "rk4", dt)
    n_steps = int(math.ceil(params["duration_s"] / dt))

    def grab(s: Simulator) -> tuple:
        y = s.state.y
        return y[1] - cx, y[6 + 1], s.element_table[1, L.E_STICK]

    t, rows = record(sim, n_steps, grab)
    s, v, md = rows.T
    # md[k] is the mode used in the step that ended at t[k], decided at the state t[k-1]
    stick = md == L.MODE_STICK
    brk = [s[k - 1] for k in range(2, md.size) if stick[k - 1] and not stick[k]]
    acc = (v[2:] - v[:-2]) / (2.0 * dt)
    ta, sa = t[1:-1], s[1:-1]
    slip = (md[1:-1] == L.MODE_SLIP) & (md[2:] == L.MODE_SLIP) & (md[:-2] == L.MODE_SLIP)
    zeros = []
    for j in range(acc.size - 1):
        if slip[j] and slip[j + 1] and (acc[j] < 0.0) != (acc[j + 1] < 0.0):
            f = acc[j] / (acc[j] - acc[j + 1])
            zeros.append(sa[j] + f * (sa[j + 1] - sa[j]))
    s_brk = float(np.mean(brk)) if brk else math.nan
    s_acc = float(np.mean(zeros)) if zeros else math.nan
    spread_b = float(np.ptp(brk)) if brk else math.nan
    spread_z = float(np.ptp(zeros)) if zeros else math.nan
    return [
        Check("breakaway_position_m", s_brk, s_slip, BREAKAWAY_TOL,
              note=f"mean of {len(brk)} stick->slip switches (spread {spread_b:.3g} m), N = {n_tot:.5g} N, "
                   f"resolution V_pul dt = {vp * dt:.2g} m"),
        Check("zero_acceleration_position_m", s_acc, s_zero, ZERO_ACCEL_TOL,
              note=f"mean of {len(zeros)} sign changes of the acceleration in slip (spread {spread_z:.3g} m)"),
    ]


CASE = Case(
    id="V6",
    title="Slip-stick oscillator on a moving pulley of infinite radius (thesis Table 4, Figs. 28-29)",
    defaults={
        "mass_kg": 1.0,                       # Table 4
        "mu_s": 0.18,                         # Table 4
        "mu_d": 0.15,                         # Table 4
        "spring_N_per_m": 50.0,               # Table 4 K_spring
        "v_pulley_m_per_s": 0.51,             # Table 4 V_pul
        "half_angle_rad": math.radians(11.0),  # Table 4 beta
        "gravity_m_per_s2": 9.81,             # N = M g / sin(beta) (validation-targets.md V6)
        "stick_band_m_per_s": 0.01,           # DV well below V_pul ("lower than any velocity of interest")
        "stick_time_constant_s": 1e-3,        # Leine tau_s (>= 4 dt)
        "contact_stiffness_N_per_m": 5.0e5,   # linear law, thesis listing K_link
        "contact_damping_Ns_per_m": 0.0,
        "inertia_kgm2": 1.0e-3,               # irrelevant (no moment)
        "pin_half_length_m": 15e-3,
        "contact_radius_m": 1.0e3,            # "zero curvature" pulley
        "centre_distance_m": 10.0,
        "dt_s": 1e-4,
        "duration_s": 2.0,                    # about two slip-stick cycles
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run"]
