"""The 16 equations of the discrete static model (thesis eqs. 1-2) and the joint kinematics they use.

Part of :mod:`cvt_sim.static.discrete` (unknowns and equations are described there).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .. import geometry as _geometry
from ..geometry import involute_offset_derivatives, involute_offsets
from .geometry import ElementGeometry

# ``geometry.wrap_angle`` is compiled for the kernels; the static model calls it
# from plain Python on scalars, where the interpreted original is faster and
# does not depend on numba's support for math.fmod.
_wrap_angle = getattr(_geometry.wrap_angle, "py_func", _geometry.wrap_angle)

N_ELEMENTS = 6
"""Elements in the entrance region (thesis: six, five of which are off the pulley)."""
N_UNKNOWNS = 16
"""Unknowns of the discrete model (thesis: 16 simultaneous nonlinear equations)."""


# ---------------------------------------------------------------------------
# joint kinematics


def _apply(t: float, vx: float, vy: float) -> tuple[float, float]:
    c, s = math.cos(t), math.sin(t)
    return c * vx - s * vy, s * vx + c * vy


def _apply_d(t: float, vx: float, vy: float) -> tuple[float, float]:
    """``dT/dtheta v``."""
    c, s = math.cos(t), math.sin(t)
    return -s * vx - c * vy, c * vx - s * vy


@dataclass(frozen=True)
class _Joint:
    """Contact points of one joint and their partial derivatives (see :func:`_joint`)."""

    pin: tuple[float, float]       # P^pin, on the element ahead
    strip: tuple[float, float]     # P^strip, on the element behind
    ds_dta: tuple[float, float]    # d(P^pin - P^strip)/d theta_ahead
    ds_dtb: tuple[float, float]    # d(P^pin - P^strip)/d theta_behind
    dpy_dta: float                 # d y(P^pin)/d theta_ahead
    dpy_dtb: float                 # d y(P^pin)/d theta_behind
    phi: float


def _joint(qa: Sequence[float], ta: float, qb: Sequence[float], tb: float, g: ElementGeometry) -> _Joint:
    """Contact points of the joint between element ``a`` (ahead, pin) and ``b`` (behind, strip).

    Derivatives use ``T(theta_a) a'(phi) = T(theta_b) b'(phi)`` (model-spec §2
    identity ``R(-phi) a' = b'``): the terms from the motion of the contact point
    along the surfaces cancel in the separation, so ``d s / d theta`` is the plain
    lever arm of each point.  They do not cancel in the height of ``P^pin`` alone.
    """
    phi = _wrap_angle(tb - ta)
    ax, ay, by = involute_offsets(phi, g.base_radius_m)
    dax, day, _ = involute_offset_derivatives(phi, g.base_radius_m)
    abx, aby = g.rear_contact_m
    bbx, bby = g.front_contact_m
    cx, cy = g.pulley_contact_m
    va = (abx - cx + ax, aby - cy + ay)
    vb = (bbx - cx, bby - cy + by)
    pa = _apply(ta, *va)
    pb = _apply(tb, *vb)
    pin = (qa[0] + pa[0], qa[1] + pa[1])
    strip = (qb[0] + pb[0], qb[1] + pb[1])
    dpa = _apply_d(ta, *va)
    dpb = _apply_d(tb, *vb)
    ta_ap = _apply(ta, dax, day)   # T(theta_a) a'(phi)
    return _Joint(pin, strip, dpa, (-dpb[0], -dpb[1]),
                  dpa[1] - ta_ap[1], ta_ap[1], phi)


def _circle_point(radius_m: float, alpha: float) -> tuple[float, float]:
    return -radius_m * math.sin(alpha), radius_m * math.cos(alpha)


def _circle_tangent(radius_m: float, alpha: float) -> tuple[float, float]:
    """``d/dalpha`` of :func:`_circle_point`."""
    return -radius_m * math.cos(alpha), -radius_m * math.sin(alpha)


# ---------------------------------------------------------------------------
# the 16-equation system

_IQ = {3: 0, 4: 2, 5: 4, 6: 6}       # column of Q_k (x; y at +1)
_IT = {k: 7 + k for k in range(1, 7)}  # column of theta_k (8..13)
_IG = 14                             # gamma
_IH = 15                             # h (thesis epsilon)


def _unpack(u: np.ndarray, alpha2: float, radius_m: float) -> tuple[list, list]:
    gam = u[_IG]
    q = [None,
         _circle_point(radius_m, alpha2 - gam),
         _circle_point(radius_m, alpha2)]
    q += [(u[_IQ[k]], u[_IQ[k] + 1]) for k in range(3, 7)]
    th = [None] + [u[_IT[k]] for k in range(1, 7)]
    return q, th


def entrance_residuals(u: np.ndarray, alpha2_rad: float, radius_m: float, geom: ElementGeometry,
                       jacobian: bool = False):
    """Residuals (and optionally the Jacobian) of the 16 equations of the discrete model.

    Parameters
    ----------
    u : ndarray, shape (16,)
        ``[Q3x, Q3y, Q4x, Q4y, Q5x, Q5y, Q6x, Q6y, theta_1..theta_6, gamma, h]``
        (m, m, ..., rad, ..., rad, m).
    alpha2_rad : float
        Polar angle of element 2's pin on the contact circle [rad].
    radius_m : float
        Contact circle radius ``R`` [m].
    geom : ElementGeometry
        Element points and base radius.
    jacobian : bool
        Also return ``dF/du`` (16, 16) and ``dF/dalpha2`` (16,).

    Returns
    -------
    F : ndarray, shape (16,)
        Residuals [m], ordered E1..E16 as in the module docstring.
    J, F_alpha : ndarray
        Only with ``jacobian=True``.
    """
    q, th = _unpack(u, alpha2_rad, radius_m)
    lever = geom.pitch_m  # scales the two angle equations to metres
    F = np.empty(N_UNKNOWNS)
    joints = [None] + [_joint(q[k], th[k], q[k + 1], th[k + 1], geom) for k in range(1, 6)]
    # E1-E2: eq. (2), joint 1 on the pulley
    j1 = joints[1]
    F[0] = j1.pin[0] - j1.strip[0]
    F[1] = j1.pin[1] - j1.strip[1]
    # E3: both pulley elements in the same pose relative to the pulley (no creep)
    F[2] = lever * (th[2] - th[1] - u[_IG])
    # E4-E11: eq. (2), joints 2..5;  E12-E15: eq. (1), joint contacts on the line of action
    for k in range(2, 6):
        jk = joints[k]
        F[3 + 2 * (k - 2)] = jk.pin[0] - jk.strip[0]
        F[4 + 2 * (k - 2)] = jk.pin[1] - jk.strip[1]
        F[11 + (k - 2)] = jk.pin[1] - u[_IH]
    # E16: initialisation condition, the 6th element is tangential
    F[15] = lever * th[6]
    if not jacobian:
        return F

    J = np.zeros((N_UNKNOWNS, N_UNKNOWNS))
    Fa = np.zeros(N_UNKNOWNS)
    gam = u[_IG]
    dq1_dgam = tuple(-v for v in _circle_tangent(radius_m, alpha2_rad - gam))
    dq1_da = _circle_tangent(radius_m, alpha2_rad - gam)
    dq2_da = _circle_tangent(radius_m, alpha2_rad)
    # joint 1: Q1(gamma, alpha2) ahead, Q2(alpha2) behind
    for r in range(2):
        J[r, _IT[1]] = j1.ds_dta[r]
        J[r, _IT[2]] = j1.ds_dtb[r]
        J[r, _IG] = dq1_dgam[r]
        Fa[r] = dq1_da[r] - dq2_da[r]
    J[2, _IT[2]] = lever
    J[2, _IT[1]] = -lever
    J[2, _IG] = -lever
    for k in range(2, 6):
        jk = joints[k]
        rc = 3 + 2 * (k - 2)   # closure rows
        rh = 11 + (k - 2)      # height row
        for r in range(2):
            if k >= 3:
                J[rc + r, _IQ[k] + r] += 1.0
            else:
                Fa[rc + r] += dq2_da[r]
            J[rc + r, _IQ[k + 1] + r] -= 1.0
            J[rc + r, _IT[k]] = jk.ds_dta[r]
            J[rc + r, _IT[k + 1]] = jk.ds_dtb[r]
        if k >= 3:
            J[rh, _IQ[k] + 1] = 1.0
        else:
            Fa[rh] = dq2_da[1]
        J[rh, _IT[k]] = jk.dpy_dta
        J[rh, _IT[k + 1]] = jk.dpy_dtb
        J[rh, _IH] = -1.0
    J[15, _IT[6]] = lever
    return F, J, Fa
