"""Discrete static chain model of the pulley entrance (thesis "Discrete Static Chain Model", Figs. 8-15).

Frame (thesis Fig. 9)
---------------------
The pulley centre is the origin; ``x_e`` points in the direction of travel of
the chain along the top of the pulley (left to right), ``y_e`` up, so the
pulley turns clockwise (``omega_z < 0``, model-spec §1).  The pin-to-pulley
contact points of the elements in contact lie on the contact circle of radius
``R`` (the equilibrium radius); the *tangent line* is ``y_e = R``.  Angles of
points on the circle are polar angles ``alpha`` measured counter-clockwise from
``+y_e``: a pin at ``alpha`` sits at ``R (-sin alpha, cos alpha)``, so
``alpha > 0`` is upstream of the top and the rotation of the pulley decreases
``alpha``.

Elements
--------
Six elements are modelled and numbered as in the thesis, *against* the
direction of travel: element 1 is the furthest downstream; elements 1 and 2
are in contact with the pulley; 3-6 form the free span, 6 the furthest
upstream.  (The dynamic model numbers along the direction of travel; only the
static model uses the thesis numbering.)  Every element has the body frame of
model-spec §1 (``x_b`` in the direction of travel) and the points of
model-spec §2: ``A_b`` (rear inter-element contact), ``B_b`` (front), ``A_bc``
(pin-to-pulley contact).  Element ``k`` is located by its pin-to-pulley contact
point ``Q_k = r_k + T(theta_k) A_bc`` and its angle ``theta_k``; ``r_k`` (body
origin) is reported as well.

Joint ``k`` (``k = 1..5``) couples the rear contact (pin, involute) of element
``k`` to the front contact (strip) of element ``k+1`` behind it; its rotation is
``phi_k = wrap(theta_{k+1} - theta_k)``, positive when the chain bends onto the
pulley.  Its contact points are::

    P_k^pin   = Q_k     + T(theta_k)     (A_b - A_bc + a(phi_k))
    P_k^strip = Q_{k+1} + T(theta_{k+1}) (B_b - A_bc + b(phi_k))

with the involute offsets ``a``, ``b`` of :func:`cvt_sim.geometry.involute_offsets`.

Unknowns and equations
----------------------
At a pulley position (``alpha_2``, the polar angle of element 2's pin) the 16
unknowns are the thesis's ``x_output = [(Q_3..Q_6)^T, theta_1..theta_6, gamma, epsilon]``:
``gamma`` is the angular pitch of the pins on the pulley (``Q_1`` at
``alpha_2 - gamma``) and ``epsilon`` -- written ``h`` here -- the ``y_e`` height of
the line of action.  The 16 equations:

* ``E1-E2`` -- thesis eq. (2) for joint 1 (both elements on the pulley): the contact
  surfaces are contiguous, ``P_1^pin = P_1^strip``.
* ``E3`` -- no creep or slip on the pulley: both elements in contact keep the pose
  they had relative to the pulley when they landed, the same for each element
  (the chain is periodic), so ``theta_2 - theta_1 = gamma`` (thesis listing ``Z(1)``).
* ``E4-E11`` -- eq. (2) for joints 2-5: ``P_k^pin = P_k^strip``.
* ``E12-E15`` -- eq. (1) for joints 2-5: the free-span elements 3-6 carry only the
  two joint forces (two-force members, no exit effects from upstream), so all
  free-span joint contacts lie on one line, the line of action, parallel to the
  upstream span: ``y_e(P_k^pin) = h``.
* ``E16`` -- initialisation condition: the 6th element is tangential to the
  contact circle, ``theta_6 = 0``.  (It replaces eq. (1) for the unmodelled joint
  behind element 6.)

The angle equations E3 and E16 are multiplied by the pitch so that every
residual is a length [m]; the residual norm reported by each solve is the
Euclidean norm of this vector.  The square system is solved by nonlinear least
squares (``scipy.optimize.least_squares``, Levenberg-Marquardt) with its
analytic Jacobian, starting from the previous rotation step.

The system is the thesis's; its listing (Appendix 1) is truncated after the 11th
equation and contains hand-tuned constants (``t(1) = ... - 0.04438``), so it was
formulated from the text and assumptions, not translated (model-spec §10).

Entrance events
---------------
Elements 1 and 2 always sit in the periodic wrap pose (:func:`wrap_pose`).  As
the pulley turns, element 3's pin approaches the circle and *impacts* when
``|Q_3| = R`` (found by root finding on ``alpha_2``).  At that moment joint 2 has
turned by exactly ``gamma`` and element 3 has the wrap pose, so the model is
consistent: element 3 becomes the new element 2.  One period of the entrance is
therefore one angular pitch ``gamma`` of pulley rotation, from
``alpha_2 = alpha_2* + gamma`` (element 2 has just landed) to ``alpha_2*`` (element 3
lands), which is the sweep solved by :func:`entrance_sweep`.

Outputs (thesis Fig. 9):

* impact point ``Q_3(alpha_2*)`` and ``dh = R - y_e(impact)`` -- the ``y_e`` distance of
  the pin-to-pulley impact below the tangent line (>= 0 on the circle);
* angle of incidence -- the angle between the pin's path and the contact
  circle's tangent at the impact point (0 = tangential entry, conjugate action),
  from the path derivative ``dQ_3/dpsi`` by implicit differentiation of the system;
* the peak-to-peak ``y_e`` displacement of element 5 over the period (Fig. 15), taken at
  its rear inter-element contact point -- the quantity the listing records per
  element as ``tomout(k)``; for a free element it rides on the line of action, so it
  measures the transverse motion of the span.  The same amplitude of element 5's
  pin-to-pulley point ``Q_5`` (which adds the element's rotation times the lever
  ``A_bc - A_b``) is reported alongside.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
from scipy.optimize import brentq, least_squares

from .. import geometry as _geometry
from ..geometry import involute_offset_derivatives, involute_offsets

# ``geometry.wrap_angle`` is compiled for the kernels; the static model calls it
# from plain Python on scalars, where the interpreted original is faster and
# does not depend on numba's support for math.fmod.
_wrap_angle = getattr(_geometry.wrap_angle, "py_func", _geometry.wrap_angle)

N_ELEMENTS = 6
"""Elements in the entrance region (thesis: six, five of which are off the pulley)."""
N_UNKNOWNS = 16
"""Unknowns of the discrete model (thesis: 16 simultaneous nonlinear equations)."""

# Convergence: every residual is a length; machine precision on the 10-100 mm
# scale of the problem is ~1e-17 m and the solutions reach ~1e-17-1e-16 m.  1e-10 m
# is still 1e-4 of the smallest dh the study resolves (~1 um), so a solve above
# it is not trusted.
CONVERGED_RESIDUAL_M = 1e-10
# Root finding on alpha_2 for the impact: 1e-13 rad moves a pin on a 78 mm circle
# by < 1e-14 m, far below any reported quantity.
IMPACT_ANGLE_XTOL_RAD = 1e-13
# Scan for the first impact: from alpha_2 = +gamma (element 2 upstream of the top,
# element 3 clear of the circle) down to -IMPACT_SCAN_PITCHES * gamma, in steps of
# gamma / IMPACT_SCAN_STEPS_PER_PITCH.  The thesis impacts lie within
# alpha_2* in [-1.2, -0.5] gamma; the step is fine enough that the clearance of
# element 3 (a smooth function varying on the scale of gamma) is sampled on
# both sides of its first zero.
IMPACT_SCAN_PITCHES = 2.5
IMPACT_SCAN_STEPS_PER_PITCH = 8
# A pin "penetrates" the circle before its impact if its clearance is below this
# (1 nm: well above the solver residual, well below any dh of interest).
CLEARANCE_TOL_M = 1e-9
# Joint rotations on the pulley beyond 90 deg leave the range where the pin
# flank of a real element exists; such a radius cannot be wrapped.
MAX_WRAP_JOINT_ROTATION_RAD = 0.5 * math.pi


class StaticArgumentError(ValueError):
    """A static-model argument that cannot be used (radius, base radius, step count, ...).

    The message names the argument, so that the CLI can print it as it is.
    """


@dataclass(frozen=True)
class ElementGeometry:
    """Element points used by the static model (body frame, model-spec §2) [m].

    Attributes
    ----------
    rear_contact_m : tuple of float
        ``A_b``, rear inter-element contact (start of the involute on the pin).
    front_contact_m : tuple of float
        ``B_b``, front inter-element contact (strip).
    pulley_contact_m : tuple of float
        ``A_bc``, pin-to-pulley contact point.
    base_radius_m : float
        Involute base radius ``Rb`` (0 = pinned chain).
    label : str
        Human-readable name for reports and legends.
    """

    rear_contact_m: tuple[float, float]
    front_contact_m: tuple[float, float]
    pulley_contact_m: tuple[float, float]
    base_radius_m: float
    label: str = ""

    @property
    def pitch_m(self) -> float:
        """Distance ``|B_b - A_b|`` of the straight chain [m]."""
        return float(math.hypot(self.front_contact_m[0] - self.rear_contact_m[0],
                                self.front_contact_m[1] - self.rear_contact_m[1]))

    @property
    def is_pinned(self) -> bool:
        return self.base_radius_m == 0.0


def pinned_static_geometry(pitch_m: float) -> ElementGeometry:
    """The thesis's static pinned chain: ``A_b = A_bc = (-p/2, 0)``, ``B_b = (p/2, 0)``, ``Rb = 0``.

    Model-spec §2 (last column) and the ``if Rb == 0`` branch of the Appendix 1
    listing; 9.33 mm pitch gives (+-4.665, 0) mm.
    """
    if not (math.isfinite(pitch_m) and pitch_m > 0.0):
        raise StaticArgumentError(f"pitch: must be a positive length in metres, got {pitch_m!r}")
    half = 0.5 * pitch_m
    return ElementGeometry((-half, 0.0), (half, 0.0), (-half, 0.0), 0.0, label="pinned")


def element_geometry(cfg, rb_m: float, pinned: str = "static") -> ElementGeometry:
    """Element geometry of a chain with base radius ``rb_m`` built from a :class:`~cvt_sim.params.Config`.

    Parameters
    ----------
    cfg : cvt_sim.params.Config
        Parameter set; its ``chain`` section supplies ``A_b``, ``B_b``, ``A_bc`` and the pitch.
    rb_m : float
        Involute base radius [m]; 0 is the pinned chain.
    pinned : {"static", "config"}
        Geometry of the pinned chain: ``"static"`` (default) is the thesis's static
        pinned geometry (:func:`pinned_static_geometry`, used for V7); ``"config"``
        keeps the configuration's points with ``Rb = 0`` (the dynamic model's
        pinned chain, thesis footnote 2).
    """
    rb = check_base_radius(rb_m)
    if rb == 0.0 and pinned == "static":
        return pinned_static_geometry(cfg.chain.pitch_m)
    if pinned not in ("static", "config"):
        raise StaticArgumentError(f"pinned: expected 'static' or 'config', got {pinned!r}")
    ch = cfg.chain
    label = "pinned" if rb == 0.0 else f"involute Rb = {rb * 1e3:.4g} mm"
    return ElementGeometry(tuple(map(float, ch.rear_contact_m)), tuple(map(float, ch.front_contact_m)),
                           tuple(map(float, ch.pulley_contact_m)), rb, label=label)


def check_base_radius(rb_m: float) -> float:
    """Return ``rb_m`` as a float or raise :class:`StaticArgumentError` (negative, non-finite)."""
    try:
        rb = float(rb_m)
    except (TypeError, ValueError):
        raise StaticArgumentError(f"--rb: {rb_m!r} is not a number (base radius in metres)") from None
    if not math.isfinite(rb) or rb < 0.0:
        raise StaticArgumentError(f"--rb: base radius must be a finite length >= 0 m (0 = pinned), got {rb_m!r}")
    return rb


def max_wrap_radius_m(n_elements: int, pitch_m: float, centre_distance_m: float) -> float:
    """Largest contact radius the chain can wrap on one pulley of the variator [m].

    The chain of ``n_elements * pitch_m`` must reach around this pulley and the
    other one at ``centre_distance_m``; even with the other pulley shrunk to a
    point the open-belt length ``2 sqrt(c^2 - R^2) + pi R + 2 R asin(R / c)``,
    which grows with ``R``, may not exceed the chain length, and ``R < c``.  (Pitch
    line approximation; the static model itself looks at one pulley only.)
    """
    length = n_elements * pitch_m
    c = centre_distance_m

    def excess(r: float) -> float:
        return 2.0 * math.sqrt(max(c * c - r * r, 0.0)) + math.pi * r + 2.0 * r * math.asin(min(r / c, 1.0)) - length

    if excess(c) <= 0.0:
        return c
    if excess(0.0) > 0.0:
        return 0.0
    return float(brentq(excess, 0.0, c, xtol=1e-12))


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

    sol = least_squares(fun, np.array([-1.5 * g0, -0.5 * g0, g0]), method="lm",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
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
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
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
        guess = np.zeros(13)
        for i in range(4):
            guess[2 * i] = q2[0] - (i + 1) * p * math.cos(t2)
            guess[2 * i + 1] = q2[1]
        guess[12] = q2[1]
    sol = least_squares(fun, guess, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=4000)
    q, th = unpack(sol.x)
    res = float(np.linalg.norm(sol.fun))
    joints = np.array([_joint(q[k], th[k], q[k + 1], th[k + 1], geom).pin for k in range(4)])
    return SpanSolve(np.array(q), np.array(th), joints, float(sol.x[12]), res,
                     bool(sol.status > 0 and res <= CONVERGED_RESIDUAL_M))


# ---------------------------------------------------------------------------
# impact, one period of the entrance, sweeps


@dataclass(frozen=True)
class EntranceSweep:
    """One period of the pulley entrance for one chain at one radius.

    Attributes
    ----------
    radius_m, base_radius_m : float
        [m].
    geometry : ElementGeometry
    wrap : WrapPose
    solves : tuple of EntranceSolve
        ``n_rotation_steps`` solves evenly spaced over one angular pitch; the first
        right after element 2 landed, the last at the impact of element 3.
    rotation_rad : ndarray, shape (n,)
        Pulley rotation since the first solve (clockwise positive) [rad].
    impact_m : ndarray, shape (2,)
        Pin-to-pulley impact point [m] (NaN if not found).
    impact_polar_rad : float
        Polar angle of the impact point (> 0 upstream of the top) [rad].
    dh_m : float
        ``R - y_e(impact)``, distance of the impact below the tangent line [m].
    incidence_rad : float
        Angle between the pin path and the circle's tangent at the impact [rad].
    element5_amplitude_m : float
        Peak-to-peak ``y_e`` displacement of element 5's rear inter-element contact
        point (listing ``tomout(5)``) over the period [m] (thesis Fig. 15).
    element5_pin_amplitude_m : float
        The same for element 5's pin-to-pulley point ``Q_5`` [m].
    min_clearance_m : float
        Smallest ``|Q_k| - R`` of the free pins over the period, excluding element
        3's impact itself [m]; negative means a pin passed through the circle.
    converged : bool
        Every solve converged, the impact was found and no free pin passed
        inside the contact circle before it.
    max_residual_m : float
        Largest residual norm of all solves, impact search included [m].
    n_solves : int
        Solves done, impact search included.
    message : str
        Empty, or why the sweep is not trustworthy.
    """

    radius_m: float
    base_radius_m: float
    geometry: ElementGeometry
    wrap: WrapPose
    solves: tuple
    rotation_rad: np.ndarray
    impact_m: np.ndarray
    impact_polar_rad: float
    dh_m: float
    incidence_rad: float
    element5_amplitude_m: float
    element5_pin_amplitude_m: float
    min_clearance_m: float
    converged: bool
    max_residual_m: float
    n_solves: int
    message: str = ""


class _SolveFailed(RuntimeError):
    """A solve inside the impact search did not converge (carries ``alpha_2``)."""


class _Tracker:
    """Continuation bookkeeping: the latest converged solution and the worst residual seen."""

    def __init__(self, radius_m, geom, wrap):
        self.radius_m, self.geom, self.wrap = radius_m, geom, wrap
        self.last: np.ndarray | None = None
        self.max_res = 0.0
        self.n = 0
        self.failed: list[float] = []

    def solve(self, alpha2: float, guess: np.ndarray | None = None) -> EntranceSolve:
        g = guess if guess is not None else (self.last if self.last is not None else
                                             initial_guess(alpha2, self.wrap, self.geom))
        s = solve_entrance(self.radius_m, self.geom, alpha2, guess=g)
        if not s.converged:
            # a step too far for continuation: retry from the straight-span guess
            s2 = solve_entrance(self.radius_m, self.geom, alpha2, wrap=self.wrap)
            self.n += 1
            if s2.residual_norm_m < s.residual_norm_m:
                s = s2
        self.n += 1
        self.max_res = max(self.max_res, s.residual_norm_m)
        if s.converged:
            self.last = s.unknowns
        else:
            self.failed.append(alpha2)
        return s


def _clearance(s: EntranceSolve, k: int) -> float:
    return float(math.hypot(*s.pin_m[k - 1]) - s.radius_m)


def incidence_angle(s: EntranceSolve, geom: ElementGeometry) -> tuple[float, np.ndarray]:
    """Angle of incidence of element 3's pin at the configuration ``s`` [rad] and its path direction.

    The path derivative follows from the implicit-function theorem on the 16
    equations, ``du/dalpha_2 = -(dF/du)^-1 dF/dalpha_2``; the pulley rotation is
    ``psi = -alpha_2``.  The angle is ``atan2(-v.e_r, v.t)`` with ``e_r`` the outward
    normal and ``t`` the clockwise tangent of the circle at ``Q_3``: positive when
    the pin moves into the circle, 0 for tangential (conjugate) entry.
    """
    _, J, Fa = entrance_residuals(s.unknowns, s.pulley_angle_rad, s.radius_m, geom, jacobian=True)
    du = -np.linalg.solve(J, Fa)
    v = -du[_IQ[3]:_IQ[3] + 2]        # dQ3/dpsi
    q = s.pin_m[2]
    er = q / np.linalg.norm(q)
    t = np.array([er[1], -er[0]])
    return float(math.atan2(-float(v @ er), float(v @ t))), v


def entrance_sweep(radius_m: float, geom: ElementGeometry, n_rotation_steps: int = 21,
                   wrap: WrapPose | None = None) -> EntranceSweep:
    """Solve one period of the entrance: find the impact of element 3, then sweep one pitch.

    Parameters
    ----------
    radius_m : float
        Contact circle radius ``R`` [m].
    geom : ElementGeometry
    n_rotation_steps : int
        Solves over the period (>= 2), both ends included.
    wrap : WrapPose, optional
        Precomputed :func:`wrap_pose`.

    Returns
    -------
    EntranceSweep
        ``converged`` is False (with a ``message``) if any solve failed or no impact
        was found; the numbers are then not to be used.
    """
    n = int(n_rotation_steps)
    if n < 2 or n != n_rotation_steps:
        raise StaticArgumentError(f"--steps: need an integer >= 2 rotation steps per pitch, got {n_rotation_steps!r}")
    wrap = wrap or wrap_pose(radius_m, geom)
    gam = wrap.pitch_angle_rad
    tr = _Tracker(radius_m, geom, wrap)
    msgs: list[str] = []

    # -- impact of element 3: first zero of its clearance as the pulley turns
    n_scan = int(round((1.0 + IMPACT_SCAN_PITCHES) * IMPACT_SCAN_STEPS_PER_PITCH))
    alphas = gam - np.arange(n_scan + 1) * (gam / IMPACT_SCAN_STEPS_PER_PITCH)
    prev = None
    bracket = None
    guesses: dict[float, np.ndarray] = {}
    for a in alphas:
        s = tr.solve(float(a))
        if not s.converged:
            break
        c = _clearance(s, 3)
        guesses[float(a)] = s.unknowns
        if prev is not None and prev[1] > 0.0 >= c:
            bracket = (float(a), prev[0])
            break
        if prev is None and c <= 0.0:
            msgs.append(f"element 3 already touches the circle at the scan start alpha_2 = {a:.4g} rad")
            break
        prev = (float(a), c)

    alpha_star = math.nan
    impact_solve = None
    if bracket is None:
        if not msgs:
            msgs.append("no impact of element 3 found over the scanned pulley rotation"
                        if not tr.failed else f"solve failed at alpha_2 = {tr.failed[0]:.4g} rad")
    else:
        lo, hi = bracket
        tr.last = guesses[hi]

        def clearance(a: float) -> float:
            s_ = tr.solve(a)
            if not s_.converged:
                raise _SolveFailed(a)
            return _clearance(s_, 3)

        try:
            alpha_star = float(brentq(clearance, lo, hi, xtol=IMPACT_ANGLE_XTOL_RAD, rtol=4 * np.finfo(float).eps))
            impact_solve = tr.solve(alpha_star)
        except _SolveFailed as exc:
            msgs.append(f"solve failed at alpha_2 = {exc.args[0]:.6g} rad during the impact search")

    solves: list[EntranceSolve] = []
    if impact_solve is not None and impact_solve.converged:
        # -- one period: from element 2's landing (alpha* + gamma) to element 3's (alpha*),
        #    solved backwards from the impact by continuation
        steps = alpha_star + gam * (1.0 - np.arange(n) / (n - 1))
        tr.last = impact_solve.unknowns
        back = [impact_solve]
        for a in steps[-2::-1]:
            back.append(tr.solve(float(a)))
        solves = back[::-1]
        bad = [s.pulley_angle_rad for s in solves if not s.converged]
        if bad:
            msgs.append(f"{len(bad)} of {n} rotation steps did not converge (first at alpha_2 = {bad[0]:.6g} rad)")

    ok = bool(solves) and not msgs
    nan = math.nan
    if solves:
        imp = impact_solve.pin_m[2].copy()
        polar = float(math.atan2(-imp[0], imp[1]))
        dh = float(radius_m - imp[1])
        inc = incidence_angle(impact_solve, geom)[0]
        amp5 = float(np.ptp([s.joint_m[4, 1] for s in solves]))     # joint 5 = element 5's rear contact
        amp5_pin = float(np.ptp([s.pin_m[4, 1] for s in solves]))
        clear = [_clearance(s, k) for i, s in enumerate(solves) for k in (3, 4, 5, 6)
                 if not (k == 3 and i == len(solves) - 1)]
        min_clear = float(min(clear))
        if min_clear < -CLEARANCE_TOL_M:
            msgs.append(f"a free pin passes {-min_clear:.3g} m inside the contact circle before its impact")
    else:
        imp, polar, dh, inc, amp5, amp5_pin, min_clear = np.full(2, nan), nan, nan, nan, nan, nan, nan
    rot = np.array([s.pulley_angle_rad for s in solves])
    rot = (rot[0] - rot) if solves else rot
    return EntranceSweep(radius_m, geom.base_radius_m, geom, wrap, tuple(solves), rot, imp, polar, dh, inc,
                         amp5, amp5_pin, min_clear, ok and not msgs, tr.max_res, tr.n, "; ".join(msgs))


def radius_range(start_m: float, stop_m: float, step_m: float) -> np.ndarray:
    """Radii ``start, start + step, ...`` up to and including ``stop`` (within 1e-9 of a step) [m].

    Raises
    ------
    StaticArgumentError
        For a non-positive step or ``stop < start`` (an empty range).
    """
    vals = [start_m, stop_m, step_m]
    if not all(math.isfinite(v) for v in vals):
        raise StaticArgumentError(f"--radius: start, stop and step must be finite numbers, got {vals}")
    if step_m <= 0.0:
        raise StaticArgumentError(f"--radius: step must be positive, got {step_m!r}")
    if stop_m < start_m:
        raise StaticArgumentError(f"--radius: empty range, stop {stop_m!r} < start {start_m!r}")
    n = int(math.floor((stop_m - start_m) / step_m + 1e-9)) + 1
    return start_m + step_m * np.arange(n)


def check_radii(radii_m: Iterable[float], cfg) -> np.ndarray:
    """Validate contact radii against the chain of ``cfg`` and return them as an array [m].

    A radius must be positive, above half the pitch, and no larger than
    :func:`max_wrap_radius_m` for the configuration's element count, pitch and
    centre distance.  (Whether a wrap pose exists for a given ``Rb`` is checked by
    :func:`wrap_pose`.)
    """
    r = np.asarray(list(radii_m), dtype=float)
    if r.size == 0:
        raise StaticArgumentError("--radius: no radii given")
    p = cfg.chain.pitch_m
    rmax = max_wrap_radius_m(cfg.chain.n_elements, p, cfg.pulleys.centre_distance_m)
    for v in r:
        if not math.isfinite(v) or v <= 0.0:
            raise StaticArgumentError(f"--radius: {v!r} is not a positive length in metres")
        if v <= 0.5 * p:
            raise StaticArgumentError(f"--radius: {v:.6g} m cannot be wrapped: it must exceed half the "
                                      f"element pitch ({0.5 * p:.6g} m)")
        if v > rmax:
            raise StaticArgumentError(
                f"--radius: {v:.6g} m cannot be wrapped: {cfg.chain.n_elements} elements x {p:.6g} m "
                f"reach around at most R = {rmax:.6g} m at the centre distance "
                f"{cfg.pulleys.centre_distance_m:.6g} m")
    return r


def design_sweep(cfg, rb_list_m: Iterable[float], radii_m: Iterable[float], n_rotation_steps: int = 21,
                 pinned: str = "static") -> list[EntranceSweep]:
    """Entrance periods for every base radius and contact radius (thesis Figs. 11-15).

    Parameters
    ----------
    cfg : cvt_sim.params.Config
        Supplies the element geometry, pitch, element count and centre distance.
    rb_list_m : iterable of float
        Base radii [m]; 0 = pinned chain (static pinned geometry by default).
    radii_m : iterable of float
        Contact radii [m].
    n_rotation_steps : int
        Solves per period.
    pinned : {"static", "config"}
        See :func:`element_geometry`.

    Returns
    -------
    list of EntranceSweep
        Ordered by base radius, then by radius.
    """
    rbs = [check_base_radius(v) for v in rb_list_m]
    if not rbs:
        raise StaticArgumentError("--rb: no base radii given")
    radii = check_radii(radii_m, cfg)
    # every wrap pose first: an unwrappable radius is an argument error, found before any long solve
    cases = []
    for rb in rbs:
        geom = element_geometry(cfg, rb, pinned=pinned)
        cases += [(float(r), geom, wrap_pose(float(r), geom)) for r in radii]
    return [entrance_sweep(r, geom, n_rotation_steps, wrap=w) for r, geom, w in cases]


def pin_path(sweep: EntranceSweep) -> np.ndarray:
    """Path of one pin through the entrance, from element 6's position to its landing [m], shape (m, 2).

    Over one period, elements 6, 5, 4 and 3 cover consecutive stretches of the
    path that one pin follows (at the end of the period element ``k`` is where
    ``k-1`` was at its start), so their trajectories are joined upstream to
    downstream.  The joins are not exact: the six-element model sees three free
    elements at the end of a period and four at the start.
    """
    if not sweep.solves:
        return np.empty((0, 2))
    seg = [np.array([s.pin_m[k - 1] for s in sweep.solves]) for k in (6, 5, 4, 3)]
    return np.vstack(seg)
