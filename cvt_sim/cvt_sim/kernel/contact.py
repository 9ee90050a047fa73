"""Pin-to-sheave normal contact on the two faces of a V-groove (model-spec §4)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .util import FASTMATH

from .layout import CONTACT_HERTZ, CONTACT_HERTZ_SERIES, CONTACT_LINEAR

# Halley's method from the upper bound reaches round-off (< 4e-16 relative) in 3 iterations for
# delta in [1e-9, 1e-4] m (tests/unit/test_contact_friction.py); fixed count keeps the kernel branch-free.
HERTZ_SERIES_HALLEY_ITERATIONS = 3


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def hertz_series_force(delta, kappa, k_pin, k13=-1.0, k23=-1.0):
    """Force of a Hertz contact ``delta_h = (F/kappa)^(2/3)`` in series with a linear pin ``F/k_pin``.

    Solves ``x^2 / kappa^(2/3) + x^3 / k_pin = delta`` for ``x = F^(1/3)`` by Halley's
    method started from an upper bound (each law alone over-predicts the force).  ``k13, k23`` = ``kappa^(1/3), kappa^(2/3)``
    may be passed precomputed (the kernel does, once per evaluation).  Returns ``(F, U)`` with the
    stored energy ``U = 2/5 F^(5/3) / kappa^(2/3) + F^2 / (2 k_pin)``.
    """
    if delta <= 0.0:
        return 0.0, 0.0
    if k13 < 0.0:
        k13 = np.cbrt(kappa)
        k23 = k13 * k13
    # the smaller of the two bounds; the pin's needs a cube root, taken only where it is the smaller
    # (x_H^3 > k_pin delta), which on the physical sets it never is (3/4 of the approach there is Hertzian)
    x = k13 * math.sqrt(delta)
    if x * x * x > k_pin * delta:
        x = np.cbrt(k_pin * delta)
    for _ in range(HERTZ_SERIES_HALLEY_ITERATIONS):
        h = x * x / k23 + x * x * x / k_pin - delta
        d1 = 2.0 * x / k23 + 3.0 * x * x / k_pin
        d2 = 2.0 / k23 + 6.0 * x / k_pin
        x -= 2.0 * h * d1 / (2.0 * d1 * d1 - h * d2)
    f = x * x * x
    return f, 0.4 * f * x * x / k23 + 0.5 * f * f / k_pin


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def elastic_face_force(law, delta, k_lin, kappa, k_pin, k13=-1.0, k23=-1.0):
    """Elastic normal force per face and its stored energy for approach ``delta`` [m]."""
    if delta <= 0.0:
        return 0.0, 0.0
    if law == CONTACT_LINEAR:
        return k_lin * delta, 0.5 * k_lin * delta * delta
    if law == CONTACT_HERTZ:
        f = kappa * delta * math.sqrt(delta)
        return f, 0.4 * f * delta
    if law == CONTACT_HERTZ_SERIES:
        return hertz_series_force(delta, kappa, k_pin, k13, k23)
    return 0.0, 0.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def face_normal_force(law, delta, delta_rate, k_lin, kappa, k_pin, c_n, k13=-1.0, k23=-1.0):
    """Unilateral normal force per face ``F_n = max(0, F_el(delta) + c_n delta')`` (never pulls).

    Returns ``(F_n, F_el, U_el)``; no approach, no force (damping cannot act across a gap).
    """
    if delta <= 0.0:
        return 0.0, 0.0, 0.0
    f_el, u_el = elastic_face_force(law, delta, k_lin, kappa, k_pin, k13, k23)
    fn = f_el + c_n * delta_rate
    if fn < 0.0:
        fn = 0.0
    return fn, f_el, u_el


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def groove_approach(rho, rho_rate, z0, z0_rate, w, tan_b, sin_b, cos_b):
    """Normal approach per face ``delta = (w - g(rho)) cos(beta)``, ``g = z0 + rho tan(beta)``, and its rate."""
    delta = (w - (z0 + rho * tan_b)) * cos_b
    rate = -(rho_rate * sin_b + z0_rate * cos_b)
    return delta, rate
