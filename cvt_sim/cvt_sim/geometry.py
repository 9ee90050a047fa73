"""Element geometry: the involute inter-element contact and angle wrapping (model-spec §2).

All functions are compiled with numba so that the chain kernel, the validation
cases and the static models share one implementation; they are callable from
plain Python as well.

Joint ``j`` couples the front contact ``B_b`` of element ``i`` to the rear contact
``A_b`` of element ``i+1``; ``phi = wrap(theta_i - theta_{i+1})`` is positive when
the chain bends onto a pulley.  For ``phi > 0`` the contact point on the pin of
element ``i+1`` runs along the involute of base radius ``Rb`` and the point on the
strip of element ``i`` moves by the rolled arc length::

    a(phi) = A_b + Rb * ( -(sin phi - phi cos phi), (cos phi + phi sin phi) - 1 )
    b(phi) = B_b + ( 0, Rb phi^2 / 2 )

(thesis eqs. 1-2 and Fig. 8; the listing's defect of adding ``Rb t^2/2`` to both
components of ``B_b`` without gating on the sign, model-spec §10, is not copied).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel.util import FASTMATH

TWO_PI = 2.0 * math.pi
INVOLUTE_SERIES_MAX_PHI = 0.5     # rad; joints bend by ~0.16 rad on a 58 mm pulley


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def wrap_angle(a: float) -> float:
    """Wrap an angle into (-pi, pi]."""
    if -math.pi < a <= math.pi:
        return a
    r = a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
    if r <= -math.pi:
        r += TWO_PI
    return r


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def involute_offsets(phi: float, rb: float) -> tuple[float, float, float]:
    """Offsets of the joint contact points for relative rotation ``phi`` [rad].

    Returns ``(ax, ay, by)``: ``a(phi) - A_b = (ax, ay)`` (body frame of the rear
    element ``i+1``) and ``b(phi) - B_b = (0, by)`` (body frame of the front element ``i``).
    Zero for ``phi <= 0`` or ``rb == 0`` (pinned chain).
    """
    if phi <= 0.0 or rb == 0.0:
        return 0.0, 0.0, 0.0
    p2 = phi * phi
    if phi < INVOLUTE_SERIES_MAX_PHI:
        # sin t - t cos t = sum_k (-1)^(k+1) 2k t^(2k+1) / (2k+1)!;  cos t + t sin t - 1 = sum_k (-1)^(k+1) (2k-1) t^(2k) / (2k)!
        # (Horner form, 8 terms: truncation < 1e-17 relative for t < 0.5; no cancellation, unlike the trig form)
        sx = phi * p2 * (1.0 / 3.0 + p2 * (-1.0 / 30.0 + p2 * (1.0 / 840.0 + p2 * (-1.0 / 45360.0 + p2 * (
            1.0 / 3991680.0 + p2 * (-1.0 / 518918400.0 + p2 * (1.0 / 93405312000.0 + p2 * (
                -1.0 / 22230464256000.0))))))))
        sy = p2 * (0.5 + p2 * (-1.0 / 8.0 + p2 * (1.0 / 144.0 + p2 * (-1.0 / 5760.0 + p2 * (1.0 / 403200.0 + p2 * (
            -1.0 / 43545600.0 + p2 * (1.0 / 6706022400.0 + p2 * (-1.0 / 1394852659200.0))))))))
        return -rb * sx, rb * sy, 0.5 * rb * p2
    s = math.sin(phi)
    c = math.cos(phi)
    return -rb * (s - phi * c), rb * (c + phi * s - 1.0), 0.5 * rb * p2


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def involute_offset_derivatives(phi: float, rb: float) -> tuple[float, float, float]:
    """``d/dphi`` of :func:`involute_offsets`: ``a'(phi) = Rb phi (-sin phi, cos phi)``, ``b'(phi) = (0, Rb phi)``."""
    if phi <= 0.0 or rb == 0.0:
        return 0.0, 0.0, 0.0
    return -rb * phi * math.sin(phi), rb * phi * math.cos(phi), rb * phi


def involute_profile(theta: np.ndarray, rb: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous involute contact surface ``x(theta), y(theta)`` (thesis "Involute Contact Surface Derivation").

    ``y`` is measured from the start of the involute, ``y = Rb (cos t + t sin t - 1)``,
    so that both conditions of conjugate action hold (see :func:`conjugate_action_residuals`).
    """
    t = np.asarray(theta, dtype=float)
    return rb * (np.sin(t) - t * np.cos(t)), rb * (np.cos(t) + t * np.sin(t) - 1.0)


def conjugate_action_residuals(theta: np.ndarray, rb: float) -> tuple[np.ndarray, np.ndarray]:
    """Residuals of the thesis's two conditions of conjugate action for the profile above.

    Colinearity along the line of action: ``Rb = (Rb + y) cos t + x sin t``;
    constant chain speed: ``Rb t = (Rb + y) sin t - x cos t``.
    """
    t = np.asarray(theta, dtype=float)
    x, y = involute_profile(t, rb)
    return (rb + y) * np.cos(t) + x * np.sin(t) - rb, (rb + y) * np.sin(t) - x * np.cos(t) - rb * t


def rot(theta: float) -> np.ndarray:
    """2x2 rotation matrix R(theta), body -> earth."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


__all__ = ["wrap_angle", "involute_offsets", "involute_offset_derivatives", "involute_profile",
           "conjugate_action_residuals", "rot", "TWO_PI"]
