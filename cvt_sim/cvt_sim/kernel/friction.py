"""Friction laws at the pin-sheave contact, in the face plane (model-spec §5).

Every law returns the total tangential force of both faces on the pin as
``(f_c, f_g)``: circumferential and generatrix components (face-plane
coordinates), given the slip velocity ``u = (u_c, u_g)`` of the pin point
relative to the sheave surface and the total normal force ``N = sum F_n``.

``leine`` and ``karnopp`` need the pin point's effective inverse mass ``G``
(2x2, symmetric: ``g11, g12, g22``) and the relative tangential acceleration
``a_free`` caused by every non-friction force; the force that would make the
relative acceleration vanish is ``F_app = -G^-1 a_free``.
"""
from __future__ import annotations

import math

from numba import njit

from .util import FASTMATH
from .util import norm2 as _norm2

from .layout import (FRICTION_COULOMB, FRICTION_ELASTOPLASTIC, FRICTION_KARNOPP, FRICTION_LEINE,
                     MODE_FREE, MODE_SLIP, MODE_STICK, MODE_TRANSITION)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _solve2(g11, g12, g22, rx, ry):
    det = g11 * g22 - g12 * g12
    if det <= 0.0:
        return 0.0, 0.0
    return (g22 * rx - g12 * ry) / det, (g11 * ry - g12 * rx) / det


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _cap(fx, fy, fmax):
    m = _norm2(fx, fy)
    if m > fmax and m > 0.0:
        s = fmax / m
        return fx * s, fy * s
    return fx, fy


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _slip(uc, ug, mu_n):
    v = _norm2(uc, ug)
    if v > 0.0:
        return -mu_n * uc / v, -mu_n * ug / v
    return 0.0, 0.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def leine_mode(uc, ug, n_total, fapp_c, fapp_g, mus, dv):
    """Mode of the Leine switch model: slip outside the band, stick if ``|F_app| <= mu_s N``, else transition."""
    if _norm2(uc, ug) > dv:
        return MODE_SLIP
    if _norm2(fapp_c, fapp_g) <= mus * n_total:
        return MODE_STICK
    return MODE_TRANSITION


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def friction_force(law, mode, decide, uc, ug, n_total, ac, ag, g11, g12, g22,
                   zc, zg, mus, mud, dv, taus, kt, ct):
    """Tangential force ``(f_c, f_g)`` of both faces and the friction mode.

    ``mode`` is the mode frozen for this step (``leine``); when ``decide`` is true it
    is recomputed here from the current state (first stage of a step).
    ``zc, zg`` are the elastoplastic anchor displacements (contact spring extension).
    """
    if n_total <= 0.0:
        return 0.0, 0.0, mode
    if law == FRICTION_COULOMB:
        fc, fg = _slip(uc, ug, mud * n_total)
        return fc, fg, MODE_SLIP
    if law == FRICTION_ELASTOPLASTIC:
        fc = -(kt * zc + ct * uc)
        fg = -(kt * zg + ct * ug)
        cap = mud * n_total if mode == MODE_SLIP else mus * n_total
        fc, fg = _cap(fc, fg, cap)
        return fc, fg, mode
    # force that would stop the relative tangential acceleration
    fapp_c, fapp_g = _solve2(g11, g12, g22, -ac, -ag)
    if law == FRICTION_KARNOPP:
        if _norm2(uc, ug) >= dv:
            fc, fg = _slip(uc, ug, mud * n_total)
            return fc, fg, MODE_SLIP
        m = _norm2(fapp_c, fapp_g)
        if m <= mus * n_total:
            return fapp_c, fapp_g, MODE_STICK
        s = mus * n_total / m
        return fapp_c * s, fapp_g * s, MODE_TRANSITION
    if law == FRICTION_LEINE:
        if decide or mode == MODE_FREE:
            mode = leine_mode(uc, ug, n_total, fapp_c, fapp_g, mus, dv)
        if mode == MODE_SLIP:
            fc, fg = _slip(uc, ug, mud * n_total)
            return fc, fg, mode
        if mode == MODE_STICK:
            # drive the residual slip to zero with time constant tau_s
            dc, dg = _solve2(g11, g12, g22, uc / taus, ug / taus)
            fc, fg = _cap(fapp_c - dc, fapp_g - dg, mus * n_total)
            return fc, fg, mode
        m = _norm2(fapp_c, fapp_g)
        if m > 0.0:
            return mus * n_total * fapp_c / m, mus * n_total * fapp_g / m, mode
        return 0.0, 0.0, mode
    return 0.0, 0.0, mode


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def elastoplastic_project(zc, zg, n_total, mode, mus, mud, kt):
    """End-of-step Cundall-Strack update: the anchor slides when the spring exceeds the cap.

    Returns ``(zc, zg, mode)``: stuck anchors keep their extension up to ``mu_s N``;
    past it the anchor slides so that the spring carries ``mu_d N`` (mode slip).
    """
    cap = mud * n_total if mode == MODE_SLIP else mus * n_total
    m2 = kt * kt * (zc * zc + zg * zg)          # squared: the square root only for an anchor that slides
    if m2 > cap * cap:
        s = mud * n_total / (kt * _norm2(zc, zg))
        return zc * s, zg * s, MODE_SLIP
    return zc, zg, MODE_STICK
