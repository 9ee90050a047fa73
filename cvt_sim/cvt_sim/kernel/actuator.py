"""Clamp actuation of a movable sheave: ideal pressure source or proportional valve + cylinder (model-spec §11).

``ideal`` (model-spec §6): the piston force is the commanded pressure times the piston area.

``valve``, per pulley, state ``(p_v, p_c)``:

* valve pressure, first-order lag of bandwidth ``f_v``:  ``p_v' = 2 pi f_v (p_cmd - p_v)``;
* flow through the metering orifice, ``Q = C_d A_v sqrt(2 |dp| / rho)`` signed, from the upstream
  side -- filling (``p_v > p_c``) from ``min(p_v, p_s)``, the supply caps what the valve can pass
  on, draining (``p_v < p_c``) towards ``p_v`` -- limited to ``+-Q_max`` (the valve's rated flow).
  The square root is linearised below ``dp_lam`` (``dp / sqrt(|dp| + dp_lam)``): the flow law's
  slope is finite at ``dp = 0`` (numerically: the orifice mode stays a slow, real pole) and within
  ``dp_lam / (2 |dp|)`` of the orifice law above it;
* compressible cylinder, ``V p_c' / beta_e = Q + A z_s'``, ``V = V_0 + A (z_max - z_s)`` (the
  chamber fills as the sheave closes the groove, ``z_s`` falling); the piston force is
  ``A max(p_c, 0)`` (no tension in the oil).

With a stiff oil the sheave speed is capped at ``Q_max / A``.  Pure functions of numbers:
the assembly calls :func:`piston_force` for each pulley; the kick-drift integrators advance
``p_c`` with the new sheave rate (:func:`cylinder_rate_gain`), so the oil spring is stepped
like a coordinate.
"""
from __future__ import annotations

import math

from numba import njit

from .util import FASTMATH


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def orifice_flow(p_up, p_down, cd_av, rho, q_max, dp_lam):
    """Signed flow [m^3/s] from ``p_up`` to ``p_down`` through the metering orifice, rate-limited."""
    dp = p_up - p_down
    q = cd_av * math.sqrt(2.0 / rho) * dp / math.sqrt(abs(dp) + dp_lam)
    if q > q_max:
        return q_max
    if q < -q_max:
        return -q_max
    return q


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def cylinder_volume(v0, zmax, area, zs):
    """Oil volume of the cylinder [m^3] at sheave travel ``zs`` (``v0`` at the open stop ``zmax``)."""
    v = v0 + area * (zmax - zs)
    return v if v > 0.1 * v0 else 0.1 * v0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def valve_flow(p_v, p_c, p_s, cd_av, rho, q_max, dp_lam):
    """Flow into the cylinder [m^3/s]: filling from ``min(p_v, p_s)``, draining towards ``p_v``."""
    if p_v > p_c:
        up = p_v if p_v < p_s else p_s
        return orifice_flow(up, p_c, cd_av, rho, q_max, dp_lam) if up > p_c else 0.0
    return orifice_flow(p_v, p_c, cd_av, rho, q_max, dp_lam)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def valve_cylinder(p_cmd, area, zs, zd, p_v, p_c, two_pi_fv, p_s, cd_av, rho, q_max, dp_lam, bulk, v0, zmax):
    """Piston force [N] (closing the groove), the rates ``(p_v', p_c')`` and the flow ``Q`` of one pulley."""
    dpv = two_pi_fv * (p_cmd - p_v)
    q = valve_flow(p_v, p_c, p_s, cd_av, rho, q_max, dp_lam)
    dpc = bulk / cylinder_volume(v0, zmax, area, zs) * (q + area * zd)
    f = area * p_c if p_c > 0.0 else 0.0
    return f, dpv, dpc, q
