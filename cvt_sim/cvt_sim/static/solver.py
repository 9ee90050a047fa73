"""Solving the discrete static model: the wrap pose, one entrance position, the free span alone.

Part of :mod:`cvt_sim.static.discrete`.  Every solve is Levenberg-Marquardt least squares
(``scipy.optimize.least_squares``) with the analytic Jacobian, driven to round-off; a solve counts as
converged only below ``CONVERGED_RESIDUAL_M``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from ..geometry import involute_offsets
from .equations import (N_ELEMENTS, N_UNKNOWNS, _IG, _IH, _IQ, _IT, _apply, _circle_point, _joint, _unpack,
                        entrance_residuals)
from .geometry import ElementGeometry, StaticArgumentError

# Convergence: every residual is a length; machine precision on the 10-100 mm
# scale of the problem is ~1e-17 m and the solutions reach ~1e-17-1e-16 m.  1e-10 m
# is still 1e-4 of the smallest dh the study resolves (~1 um), so a solve above
# it is not trusted.
CONVERGED_RESIDUAL_M = 1e-10
# Joint rotations on the pulley beyond 90 deg leave the range where the pin
# flank of a real element exists; such a radius cannot be wrapped.
MAX_WRAP_JOINT_ROTATION_RAD = 0.5 * math.pi
# Levenberg-Marquardt stopping tolerances: run to round-off (the residual is then checked against
# CONVERGED_RESIDUAL_M, which is what decides whether a solve is trusted)
LSQ_TOL = 1e-15
# evaluation budgets: the wrap pose (3 unknowns, from the chord guess) and the free span (13 unknowns, from
# zero) converge in a few dozen; an entrance step starts from the previous step's solution and needs fewer
WRAP_MAX_NFEV = 2000
ENTRANCE_MAX_NFEV = 400
SPAN_MAX_NFEV = 4000
# initial guess of the wrap pose: body angles of elements 1 and 2 at -1.5 and -0.5 chord angles (the two
# elements straddle the top of the circle) and the angular pitch at one chord angle, 2 asin(p / 2R)
WRAP_GUESS_PITCHES = (-1.5, -0.5, 1.0)
N_SPAN_UNKNOWNS = 13
"""Unknowns of the free span alone: ``Q_3..Q_6``, ``theta_3..theta_6`` and ``h``."""


# ---------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class WrapPose:
    """Periodic pose of the elements in contact with the pulley.

    Attributes
    ----------
    radius_m : float
        Contact circle radius ``R`` [m].
    pitch_angle_rad : float
        Angular pitch ``gamma`` of consecutive pins on the circle = joint rotation on the pulley [rad].
    angle_offset_rad : float
        ``theta - alpha`` of every element in contact (body angle minus polar angle of its pin) [rad].
    residual_norm_m : float
        Norm of the closure residual of the wrap solve [m].
    converged : bool
    """

    radius_m: float
    pitch_angle_rad: float
    angle_offset_rad: float
    residual_norm_m: float
    converged: bool

    def pose(self, alpha_rad: float, geom: ElementGeometry) -> tuple[np.ndarray, float]:
        """Pin point ``Q`` [m] and body angle [rad] of the element whose pin is at polar angle ``alpha_rad``."""
        return np.array(_circle_point(self.radius_m, alpha_rad)), alpha_rad + self.angle_offset_rad


@dataclass(frozen=True)
class EntranceSolve:
    """One solve of the discrete model at one pulley position.

    Attributes
    ----------
    radius_m, base_radius_m : float
        Contact radius ``R`` and involute base radius ``Rb`` [m].
    pulley_angle_rad : float
        ``alpha_2``, polar angle of element 2's pin [rad] (decreases as the pulley turns).
    pin_m : ndarray, shape (6, 2)
        Pin-to-pulley contact points ``Q_1..Q_6`` [m].
    centre_m : ndarray, shape (6, 2)
        Body origins ``r_k = Q_k - T(theta_k) A_bc`` [m].
    theta_rad : ndarray, shape (6,)
        Body angles [rad].
    joint_m : ndarray, shape (5, 2)
        Joint contact points ``P_1..P_5`` (on the pin side) [m].
    pitch_angle_rad : float
        ``gamma`` [rad].
    line_of_action_m : float
        ``h`` (thesis ``epsilon``), ``y_e`` of the line of action [m].
    residual_norm_m : float
        Euclidean norm of the 16 residuals [m].
    converged : bool
        Solver success and ``residual_norm_m <= CONVERGED_RESIDUAL_M``.
    nfev : int
        Residual evaluations used.
    unknowns : ndarray, shape (16,)
        The solution vector (thesis ``x_output``).
    """

    radius_m: float
    base_radius_m: float
    pulley_angle_rad: float
    pin_m: np.ndarray
    centre_m: np.ndarray
    theta_rad: np.ndarray
    joint_m: np.ndarray
    pitch_angle_rad: float
    line_of_action_m: float
    residual_norm_m: float
    converged: bool
    nfev: int
    unknowns: np.ndarray = field(repr=False)


def _bare(u: np.ndarray, alpha2: float, radius_m: float, geom: ElementGeometry, res_norm: float,
          ok: bool, nfev: int) -> EntranceSolve:
    q, th = _unpack(u, alpha2, radius_m)
    pins = np.array(q[1:], dtype=float)
    thetas = np.array(th[1:], dtype=float)
    cx, cy = geom.pulley_contact_m
    centres = np.array([[p[0] - v[0], p[1] - v[1]] for p, v in
                        ((pins[i], _apply(thetas[i], cx, cy)) for i in range(N_ELEMENTS))])
    joints = np.array([_joint(q[k], th[k], q[k + 1], th[k + 1], geom).pin for k in range(1, 6)])
    return EntranceSolve(radius_m, geom.base_radius_m, alpha2, pins, centres, thetas, joints,
                         float(u[_IG]), float(u[_IH]), res_norm, ok, nfev, u.copy())


def wrap_pose(radius_m: float, geom: ElementGeometry) -> WrapPose:
    """Solve the periodic wrap pose on a contact circle (equations E1-E3 alone).

    Two elements with pins on the circle ``gamma`` apart and body angles
    ``gamma`` apart close joint 1 (eq. 2).  For the pinned chain the answer is
    ``gamma = 2 asin(p / 2R)``, ``theta - alpha = -gamma / 2`` (the chord).

    Raises
    ------
    StaticArgumentError
        If the radius is not positive or no wrap pose exists (radius too small).
    """
    if not (math.isfinite(radius_m) and radius_m > 0.0):
        raise StaticArgumentError(f"--radius: must be a positive length in metres, got {radius_m!r}")
    p = geom.pitch_m
    if radius_m <= 0.5 * p:
        raise StaticArgumentError(f"--radius: {radius_m:.6g} m cannot be wrapped: it must exceed half the "
                                  f"element pitch ({0.5 * p:.6g} m)")
    g0 = 2.0 * math.asin(0.5 * p / radius_m)

    def fun(v: np.ndarray) -> np.ndarray:
        th1, th2, gam = v
        j = _joint(_circle_point(radius_m, -gam), th1, _circle_point(radius_m, 0.0), th2, geom)
        return np.array([j.pin[0] - j.strip[0], j.pin[1] - j.strip[1], p * (th2 - th1 - gam)])

    sol = least_squares(fun, np.array(WRAP_GUESS_PITCHES) * g0, method="lm",
                        xtol=LSQ_TOL, ftol=LSQ_TOL, gtol=LSQ_TOL, max_nfev=WRAP_MAX_NFEV)
    th1, th2, gam = sol.x
    res = float(np.linalg.norm(sol.fun))
    ok = bool(sol.status > 0 and res <= CONVERGED_RESIDUAL_M and 0.0 < gam < MAX_WRAP_JOINT_ROTATION_RAD)
    if not ok:
        raise StaticArgumentError(
            f"--radius: {radius_m:.6g} m cannot be wrapped by this chain (Rb = {geom.base_radius_m:.6g} m): "
            f"no wrap pose with a joint rotation below {math.degrees(MAX_WRAP_JOINT_ROTATION_RAD):.0f} deg "
            f"(residual {res:.3g} m)")
    return WrapPose(radius_m, float(gam), float(th2), res, ok)


def initial_guess(alpha2_rad: float, wrap: WrapPose, geom: ElementGeometry) -> np.ndarray:
    """Starting point: elements 1-2 in the wrap pose, elements 3-6 straight (``theta = 0``) behind element 2.

    The free elements are chained by eq. (2) from element 2, so only eq. (1)
    is violated by the guess.
    """
    R, gam, c = wrap.radius_m, wrap.pitch_angle_rad, wrap.angle_offset_rad
    u = np.zeros(N_UNKNOWNS)
    th = [None, alpha2_rad - gam + c, alpha2_rad + c, 0.0, 0.0, 0.0, 0.0]
    q = [None, _circle_point(R, alpha2_rad - gam), _circle_point(R, alpha2_rad)]
    bbx, bby = geom.front_contact_m
    cx, cy = geom.pulley_contact_m
    for k in range(2, 6):
        j = _joint(q[k], th[k], (0.0, 0.0), th[k + 1], geom)
        phi = j.phi
        _, _, by = involute_offsets(phi, geom.base_radius_m)
        vb = _apply(th[k + 1], bbx - cx, bby - cy + by)
        q.append((j.pin[0] - vb[0], j.pin[1] - vb[1]))
    for k in range(3, 7):
        u[_IQ[k]], u[_IQ[k] + 1] = q[k]
    for k in range(1, 7):
        u[_IT[k]] = th[k]
    u[_IG] = gam
    u[_IH] = _joint(q[2], th[2], q[3], th[3], geom).pin[1]
    return u


def solve_entrance(radius_m: float, geom: ElementGeometry, alpha2_rad: float,
                   guess: np.ndarray | None = None, wrap: WrapPose | None = None) -> EntranceSolve:
    """Solve the 16 equations at one pulley position.

    Parameters
    ----------
    radius_m : float
        Contact circle radius ``R`` [m].
    geom : ElementGeometry
    alpha2_rad : float
        Polar angle of element 2's pin [rad].
    guess : ndarray, shape (16,), optional
        Starting point (e.g. the previous rotation step); default :func:`initial_guess`.
    wrap : WrapPose, optional
        Precomputed wrap pose for the default guess.

    Returns
    -------
    EntranceSolve
        Always returned; check ``converged`` before using it.
    """
    if guess is None:
        guess = initial_guess(alpha2_rad, wrap or wrap_pose(radius_m, geom), geom)

    def fun(v):
        return entrance_residuals(v, alpha2_rad, radius_m, geom)

    def jac(v):
        return entrance_residuals(v, alpha2_rad, radius_m, geom, jacobian=True)[1]

    sol = least_squares(fun, np.asarray(guess, dtype=float), jac=jac, method="lm",
                        xtol=LSQ_TOL, ftol=LSQ_TOL, gtol=LSQ_TOL, max_nfev=ENTRANCE_MAX_NFEV)
    res = float(np.linalg.norm(sol.fun))
    ok = bool(sol.status > 0 and math.isfinite(res) and res <= CONVERGED_RESIDUAL_M)
    return _bare(sol.x, alpha2_rad, radius_m, geom, res, ok, int(sol.nfev))


# ---------------------------------------------------------------------------
# free span alone (used by the model-consistency tests and available to designers)


@dataclass(frozen=True)
class SpanSolve:
    """Free span (elements 3-6) hinged to a prescribed element 2.

    Attributes
    ----------
    pin_m : ndarray, shape (5, 2)
        ``Q_2..Q_6`` [m] (``Q_2`` as prescribed).
    theta_rad : ndarray, shape (5,)
        ``theta_2..theta_6`` [rad].
    joint_m : ndarray, shape (4, 2)
        Joint contact points ``P_2..P_5`` [m].
    line_of_action_m : float
        ``h`` [m].
    residual_norm_m : float
    converged : bool
    """

    pin_m: np.ndarray
    theta_rad: np.ndarray
    joint_m: np.ndarray
    line_of_action_m: float
    residual_norm_m: float
    converged: bool


def solve_free_span(lead_pin_m: Sequence[float], lead_angle_rad: float, geom: ElementGeometry,
                    guess: np.ndarray | None = None) -> SpanSolve:
    """Solve equations E4-E16 (eqs. 1-2 for joints 2-5 and ``theta_6 = 0``) for a given element 2.

    The 13 unknowns are ``Q_3..Q_6``, ``theta_3..theta_6`` and ``h``.  This is the free-span
    block of :func:`entrance_residuals` with element 2 prescribed instead of placed
    on the pulley; with a straight element 2 (``theta_2 = 0``) it must return the
    continuous model's rigid straight span.
    """
    q2 = (float(lead_pin_m[0]), float(lead_pin_m[1]))
    t2 = float(lead_angle_rad)
    p = geom.pitch_m

    def unpack(v):
        q = [q2] + [(v[2 * i], v[2 * i + 1]) for i in range(4)]
        th = [t2] + list(v[8:12])
        return q, th

    def fun(v):
        q, th = unpack(v)
        out = []
        for k in range(4):
            j = _joint(q[k], th[k], q[k + 1], th[k + 1], geom)
            out += [j.pin[0] - j.strip[0], j.pin[1] - j.strip[1]]
        for k in range(4):
            out.append(_joint(q[k], th[k], q[k + 1], th[k + 1], geom).pin[1] - v[12])
        out.append(p * th[4])
        return np.array(out)

    if guess is None:
        guess = np.zeros(N_SPAN_UNKNOWNS)
        for i in range(4):
            guess[2 * i] = q2[0] - (i + 1) * p * math.cos(t2)
            guess[2 * i + 1] = q2[1]
        guess[12] = q2[1]
    sol = least_squares(fun, guess, method="lm", xtol=LSQ_TOL, ftol=LSQ_TOL, gtol=LSQ_TOL, max_nfev=SPAN_MAX_NFEV)
    q, th = unpack(sol.x)
    res = float(np.linalg.norm(sol.fun))
    joints = np.array([_joint(q[k], th[k], q[k + 1], th[k + 1], geom).pin for k in range(4)])
    return SpanSolve(np.array(q), np.array(th), joints, float(sol.x[12]), res,
                     bool(sol.status > 0 and res <= CONVERGED_RESIDUAL_M))
