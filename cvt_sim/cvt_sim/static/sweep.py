"""The entrance over one pitch of pulley rotation (impact, dh, incidence, element-5 amplitude) and design sweeps.

Part of :mod:`cvt_sim.static.discrete` (the entrance events are described there).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np
from scipy.optimize import brentq

from .equations import _IQ, entrance_residuals
from .geometry import ElementGeometry, StaticArgumentError, check_base_radius, element_geometry, max_wrap_radius_m
from .solver import EntranceSolve, WrapPose, initial_guess, solve_entrance, wrap_pose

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
DEFAULT_ROTATION_STEPS = 21
"""Pulley positions solved over one pitch (20 intervals: the element-5 amplitude to well under 1 %)."""
# radius_range: the stop radius is included when it lies within 1e-9 of a step of the grid (round-off of
# start + k step in floating point)
RADIUS_RANGE_REL_TOL = 1e-9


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


def entrance_sweep(radius_m: float, geom: ElementGeometry, n_rotation_steps: int = DEFAULT_ROTATION_STEPS,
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
    """Radii ``start, start + step, ...`` up to and including ``stop`` (within ``RADIUS_RANGE_REL_TOL`` of a step) [m].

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
    n = int(math.floor((stop_m - start_m) / step_m + RADIUS_RANGE_REL_TOL)) + 1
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


def design_sweep(cfg, rb_list_m: Iterable[float], radii_m: Iterable[float], n_rotation_steps: int = DEFAULT_ROTATION_STEPS,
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
