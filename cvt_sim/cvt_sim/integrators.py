"""Integrators as small objects declaring their order and stability limit (model-spec §7).

The compiled steppers live in ``kernel.step``; these objects are the front door
that names them, gives their linear stability bound and is what ``simulate`` takes.
"""
from __future__ import annotations

import math

import numpy as np
from dataclasses import dataclass
from functools import lru_cache

from .kernel.step import (LI2_RHO_INF, LI2D_RHO_INF, METHOD_LINEAR_IMPLICIT, METHOD_LINEAR_IMPLICIT_2,
                          METHOD_LINEAR_IMPLICIT_2D, METHOD_LINEAR_IMPLICIT_STICK, METHOD_LINEAR_IMPLICIT_SYNCED,
                          METHOD_RK4, METHOD_SEMI_IMPLICIT)

RK4_IMAGINARY_AXIS_BOUND = 2.8284271247461903   # RK4 stability interval on the imaginary axis: 2 sqrt(2)
RK4_ZETA_DIGITS = 4          # damping ratios rounded for the cache: the bound moves < 1e-4 per 1e-4 of zeta
RK4_SCAN_STEP = 1e-3         # scan of h omega for the first exit from the stability region, then bisection
RK4_BISECTION_TOL = 1e-12    # h omega of RK4's boundary to 1e-12: round-off level, far inside the 0.9 safety factor
SYNCED_RADIUS_TOL = 1e-12    # round-off of the 3x3 eigenvalues: a radius of 1 + 1e-12 still counts as stable
SYNCED_BISECTION_TOL = 1e-9  # each bisection step is a 3x3 eigenvalue problem; 1e-9 of h omega is far inside the
                             # 0.9 safety factor and the bound is cached per damping ratio anyway
KICK_DRIFT_UNDAMPED_BOUND = 2.0   # h omega < 2: kick-drift (leapfrog) stability interval of an undamped mode
ZETA_RANGE = (0.0, 1.0)      # the bounds are taken for underdamped rays; overdamped modes use zeta = 1


def _rk4_amplification(z: complex) -> float:
    return abs(1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24)


@lru_cache(maxsize=4096)
def rk4_stable_h_omega(zeta: float) -> float:
    """Largest ``h omega`` with ``|R(h lambda)| <= 1`` for ``lambda = omega (-zeta + i sqrt(1 - zeta^2))``.

    ``R`` is RK4's amplification polynomial; the first exit along the ray is found by a scan
    and refined by bisection to ``RK4_BISECTION_TOL``.  On the imaginary axis it is ``2 sqrt 2`` exactly.
    """
    if zeta <= 0.0:
        return RK4_IMAGINARY_AXIS_BOUND
    d = complex(-zeta, math.sqrt(max(0.0, 1.0 - zeta * zeta)))
    x = RK4_SCAN_STEP
    while _rk4_amplification(x * d) <= 1.0:
        x += RK4_SCAN_STEP
    lo, hi = x - RK4_SCAN_STEP, x
    while hi - lo > RK4_BISECTION_TOL:
        mid = 0.5 * (lo + hi)
        if _rk4_amplification(mid * d) <= 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def _synced_leapfrog_radius(x: float, zeta: float) -> float:
    """Spectral radius of kick-drift on ``q'' = -w^2 q - 2 zeta w q'`` with the damping at the
    synchronised rate ``1.5 v_n - 0.5 v_{n-1}`` (state ``q, v_n, v_{n-1}``; ``x = h w``)."""
    return float(_synced_leapfrog_radii(np.array([float(x)]), zeta)[0])


def _synced_leapfrog_radii(xs: np.ndarray, zeta: float) -> np.ndarray:
    """:func:`_synced_leapfrog_radius` at every ``x`` of ``xs``: the amplification matrix of the state
    ``(q, v_n, v_{n-1})`` with ``v' = (-x^2, 1 - 3 zeta x, zeta x)`` (rates), ``q' = q + v'``, ``v_{n-1}' = v_n``."""
    amp = np.zeros((xs.size, 3, 3))
    amp[:, 0, 0] = 1.0 - xs * xs
    amp[:, 0, 1] = amp[:, 1, 1] = 1.0 - 3.0 * zeta * xs
    amp[:, 0, 2] = amp[:, 1, 2] = zeta * xs
    amp[:, 1, 0] = -xs * xs
    amp[:, 2, 1] = 1.0
    return np.max(np.abs(np.linalg.eigvals(amp)), axis=1)


def _synced_leapfrog_within(xs, zeta: float, r: float):
    """Whether every eigenvalue of :func:`_synced_leapfrog_radii`'s amplification matrix lies strictly inside
    radius ``r``, at every ``x`` of ``xs`` (an array, or one float), without an eigenvalue solve: its characteristic polynomial is
    ``z^3 - (2 - x^2 - 3 zeta x) z^2 + (1 - 4 zeta x) z + zeta x``; scaled to ``z = r w`` it goes through
    the Jury (Schur-Cohn) test of a cubic ``w^3 + b2 w^2 + b1 w + b0``: ``P(1) > 0``, ``-P(-1) > 0``,
    ``|b0| < 1`` and ``|b0^2 - 1| > |b0 b2 - b1|`` (tested against the eigenvalues)."""
    zx = zeta * xs
    b2 = -(2.0 - xs * xs - 3.0 * zx) / r
    b1 = (1.0 - 4.0 * zx) / (r * r)
    b0 = zx / (r * r * r)
    return ((1.0 + b2 + b1 + b0 > 0.0) & (1.0 - b2 + b1 - b0 > 0.0) & (np.abs(b0) < 1.0)
            & (np.abs(b0 * b0 - 1.0) > np.abs(b0 * b2 - b1)))


@lru_cache(maxsize=4096)
def synced_stable_h_omega(zeta: float) -> float:
    """Largest ``h omega`` at which the synchronised-rate kick-drift step is stable for a mode of damping
    ratio ``zeta``: 2 undamped as semi-implicit Euler, but lower with damping (0.83 at zeta = 0.5 against
    1.24), because the extrapolated rate amplifies the damping force's phase error."""
    if zeta <= 0.0:
        return KICK_DRIFT_UNDAMPED_BOUND
    # the scan x = STEP, 2 STEP, ... (accumulated as a loop would) up to the undamped bound, then bisection;
    # stability within 1 + SYNCED_RADIUS_TOL by the Jury test (no 3x3 eigenvalue solves: ~100x faster)
    r = 1.0 + SYNCED_RADIUS_TOL

    def stable(x: float) -> bool:           # the same formula on one float (no array per bisection step)
        return bool(_synced_leapfrog_within(x, zeta, r))

    xs = np.add.accumulate(np.full(int(KICK_DRIFT_UNDAMPED_BOUND / RK4_SCAN_STEP) + 2, RK4_SCAN_STEP))
    out = np.flatnonzero(~_synced_leapfrog_within(xs, zeta, r))
    if out.size:
        x = float(xs[out[0]])
    else:                                   # not left within the undamped bound: scan on, one x at a time
        x = float(xs[-1])
        while stable(x):
            x += RK4_SCAN_STEP
    lo, hi = x - RK4_SCAN_STEP, x
    while hi - lo > SYNCED_BISECTION_TOL:
        mid = 0.5 * (lo + hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class Integrator:
    name: str
    code: int
    order: int
    stages: int
    implicit_joints: bool = False       # joint forces solved implicitly: they do not limit the step
    implicit_stick: bool = False        # stick springs of stuck elastoplastic contacts solved implicitly too

    def stable_h_omega(self, zeta: float) -> float:
        """Largest ``h * omega`` that is linearly stable for a mode of damping ratio ``zeta``."""
        raise NotImplementedError


@dataclass(frozen=True)
class RK4(Integrator):
    name: str = "rk4"
    code: int = METHOD_RK4
    order: int = 4
    stages: int = 4

    def stable_h_omega(self, zeta: float) -> float:
        # exact boundary of the RK4 stability region along the mode's ray: 2.83 at zeta = 0 (the
        # spec's imaginary-axis bound), 2.62 at zeta = 0.5, 2.79 on the real axis
        return rk4_stable_h_omega(round(min(max(zeta, ZETA_RANGE[0]), ZETA_RANGE[1]), RK4_ZETA_DIGITS))


@dataclass(frozen=True)
class SemiImplicitEuler(Integrator):
    name: str = "semi_implicit"
    code: int = METHOD_SEMI_IMPLICIT
    order: int = 1
    stages: int = 1

    def stable_h_omega(self, zeta: float) -> float:
        # kick-drift with explicit velocity damping: h omega <= 2 (sqrt(1 + zeta^2) - zeta)
        z = min(max(zeta, ZETA_RANGE[0]), ZETA_RANGE[1])
        return KICK_DRIFT_UNDAMPED_BOUND * (math.sqrt(1.0 + z * z) - z)


@dataclass(frozen=True)
class LinearImplicitEuler(SemiImplicitEuler):
    """Semi-implicit Euler with the joint spring-dampers linearly implicit (``kernel.step``).

    The joint modes are unconditionally stable, so the step limit comes from the
    explicit part only (contact, friction, sheaves, pulleys): ``implicit_joints`` tells
    ``steplimit`` to leave the joint forces out of the Jacobian.
    """

    name: str = "linear_implicit"
    code: int = METHOD_LINEAR_IMPLICIT
    implicit_joints: bool = True


@dataclass(frozen=True)
class LinearImplicitStick(LinearImplicitEuler):
    """``linear_implicit`` with the tangential stick springs of stuck elastoplastic contacts implicit too.

    Each stuck contact adds ``(h c_t + h^2 k_t) J_p^T J_p`` to its element's diagonal block (the
    same banded solve); its step limit leaves the stick springs out of the Jacobian as well.
    """

    name: str = "linear_implicit_stick"
    code: int = METHOD_LINEAR_IMPLICIT_STICK
    implicit_stick: bool = True


@dataclass(frozen=True)
class LinearImplicitSynced(LinearImplicitEuler):
    """``linear_implicit`` with the rate-dependent forces evaluated at rates synchronised with the
    coordinates (``v_n + (v_n - v_{n-1})/2``): removes the half-step lag of kick-drift stepping
    from friction, damping and the stick/slip decisions.  Same cost per step; step limit from the
    synchronised-rate bound (``synced_stable_h_omega``), lower than semi-implicit Euler's when damped.
    """

    name: str = "linear_implicit_synced"
    code: int = METHOD_LINEAR_IMPLICIT_SYNCED

    def stable_h_omega(self, zeta: float) -> float:
        # the synchronised (extrapolated) rates lower the damped modes' bound below semi-implicit Euler's
        return synced_stable_h_omega(round(min(max(zeta, ZETA_RANGE[0]), ZETA_RANGE[1]), RK4_ZETA_DIGITS))


@dataclass(frozen=True)
class LinearImplicit2(LinearImplicitEuler):
    """Second-order IMEX leapfrog: joints by Newmark average acceleration, explicit forces kick-drift.

    The joint spring-dampers are trapezoidal (stiffness at ``(q_{n+1} + 2 q_n + q_{n-1}) / 4``,
    damping at the mean of the two half-step rates: energy conserving, ``rho_inf = 1``), every other
    force explicit at ``q_n`` with rates synchronised to ``q_n`` (as ``linear_implicit_synced``),
    the friction anchors drifted by the pin point's motion from ``q_n`` to ``q_{n+1}`` (not by the
    mid-step rates projected on the frame of ``q_n``); one banded solve per step.  Second order on
    smooth problems.  The joint modes are unconditionally stable; the explicit modes' bound is
    that of kick-drift with synchronised rates (``synced_stable_h_omega``: lower than semi-implicit
    Euler's once a mode is damped).
    """

    name: str = "linear_implicit_2"
    code: int = METHOD_LINEAR_IMPLICIT_2
    order: int = 2
    rho_inf: float = LI2_RHO_INF

    def stable_h_omega(self, zeta: float) -> float:
        # the explicit modes see kick-drift with synchronised (extrapolated) rates
        return synced_stable_h_omega(round(min(max(zeta, ZETA_RANGE[0]), ZETA_RANGE[1]), RK4_ZETA_DIGITS))


@dataclass(frozen=True)
class LinearImplicit2Damped(LinearImplicit2):
    """``linear_implicit_2`` with ``rho_inf = 0.5``: unresolved joint modes lose 3/4 of their energy per
    step (stiffness at ``q_n + a h v_n + b h dv``, ``b = 1/(1+rho)^2``, ``a = b (1 - rho^2)``).  The ``a h v_n``
    shift makes it first order (error constant a third of backward Euler's on the joints).
    """

    name: str = "linear_implicit_2d"
    code: int = METHOD_LINEAR_IMPLICIT_2D
    order: int = 1
    rho_inf: float = LI2D_RHO_INF


INTEGRATORS = {"rk4": RK4(), "semi_implicit": SemiImplicitEuler(), "linear_implicit": LinearImplicitEuler(),
               "linear_implicit_stick": LinearImplicitStick(), "linear_implicit_synced": LinearImplicitSynced(),
               "linear_implicit_2": LinearImplicit2(), "linear_implicit_2d": LinearImplicit2Damped()}


def get_integrator(name: str) -> Integrator:
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; choose one of {', '.join(INTEGRATORS)}") from None
