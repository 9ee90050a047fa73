"""Pin-to-sheave normal contact on the two faces of a V-groove (model-spec §4)."""
from __future__ import annotations

import math

from numba import njit

from .layout import CONTACT_HERTZ, CONTACT_HERTZ_SERIES, CONTACT_LINEAR

HERTZ_SERIES_NEWTON_ITERATIONS = 8   # monotone Newton from above converges to round-off in <= 6


@njit(cache=True, inline="always")
def hertz_series_force(delta, kappa, k_pin):
    """Force of a Hertz contact ``delta_h = (F/kappa)^(2/3)`` in series with a linear pin ``F/k_pin``.

    Solves ``x^2 / kappa^(2/3) + x^3 / k_pin = delta`` for ``x = F^(1/3)`` by Newton's
    method started from an upper bound (the function is convex and increasing, so
    the iteration decreases monotonically to the root).  Returns ``(F, U)`` with the
    stored energy ``U = 2/5 F^(5/3) / kappa^(2/3) + F^2 / (2 k_pin)``.
    """
    if delta <= 0.0:
        return 0.0, 0.0
    k23 = kappa ** (2.0 / 3.0)
    x = min(kappa ** (1.0 / 3.0) * math.sqrt(delta), (k_pin * delta) ** (1.0 / 3.0))
    for _ in range(HERTZ_SERIES_NEWTON_ITERATIONS):
        h = x * x / k23 + x * x * x / k_pin - delta
        dh = 2.0 * x / k23 + 3.0 * x * x / k_pin
        if dh <= 0.0:
            break
        x -= h / dh
    f = x * x * x
    return f, 0.4 * f * x * x / k23 + 0.5 * f * f / k_pin


@njit(cache=True, inline="always")
def elastic_face_force(law, delta, k_lin, kappa, k_pin):
    """Elastic normal force per face and its stored energy for approach ``delta`` [m]."""
    if delta <= 0.0:
        return 0.0, 0.0
    if law == CONTACT_LINEAR:
        return k_lin * delta, 0.5 * k_lin * delta * delta
    if law == CONTACT_HERTZ:
        f = kappa * delta * math.sqrt(delta)
        return f, 0.4 * f * delta
    if law == CONTACT_HERTZ_SERIES:
        return hertz_series_force(delta, kappa, k_pin)
    return 0.0, 0.0


@njit(cache=True, inline="always")
def face_normal_force(law, delta, delta_rate, k_lin, kappa, k_pin, c_n):
    """Unilateral normal force per face ``F_n = max(0, F_el(delta) + c_n delta')`` (never pulls).

    Returns ``(F_n, F_el, U_el)``.
    """
    f_el, u_el = elastic_face_force(law, delta, k_lin, kappa, k_pin)
    fn = f_el + c_n * delta_rate
    if fn < 0.0:
        fn = 0.0
    return fn, f_el, u_el


@njit(cache=True, inline="always")
def groove_approach(rho, rho_rate, z0, z0_rate, w, tan_b, sin_b, cos_b):
    """Normal approach per face ``delta = (w - g(rho)) cos(beta)``, ``g = z0 + rho tan(beta)``, and its rate."""
    delta = (w - (z0 + rho * tan_b)) * cos_b
    rate = -(rho_rate * sin_b + z0_rate * cos_b)
    return delta, rate
