"""Fixed-step integrators, compiled: classical RK4 and semi-implicit (symplectic) Euler (model-spec §7).

``advance`` runs ``n_steps`` steps in compiled code with no allocation; the
``leine`` friction mode is decided once per step (first stage) and frozen
through the RK4 stages; the elastoplastic anchors are projected at the end of
each step (Cundall-Strack).  After the last step the outputs ``el``/``gl`` are
refreshed at the final state, so they always describe the returned state.
Same inputs -> bit-identical outputs, however the steps are chunked.
"""
from __future__ import annotations

import math

from numba import njit

from .assembly import applied_pulley_torque, deriv
from .friction import elastoplastic_project
from .layout import (E_ETX, E_ETY, E_FN, E_INC, E_LX, E_LY, E_PULLEY, E_RHO, FRICTION_ELASTOPLASTIC,
                     G_E_KIN, G_E_POT, I_FRICTION, I_SHEAVE, MODE_FREE, P_BETA, P_KI, P_KT, P_KW, P_MUD, P_MUS,
                     SHEAVE_PRESSURE)

METHOD_RK4 = 0
METHOD_SEMI_IMPLICIT = 1


@njit(cache=True)
def _post_step(p, ip, y, mode, el, n):
    """Anchor bookkeeping after a step: reset free contacts, project elastoplastic anchors."""
    oanc = 6 * n + 10
    ep = ip[I_FRICTION] == FRICTION_ELASTOPLASTIC
    for i in range(n):
        if el[i, E_INC] == 0.0:
            y[oanc + 2 * i] = 0.0
            y[oanc + 2 * i + 1] = 0.0
            mode[i] = MODE_FREE
        elif ep:
            zc, zg, md = elastoplastic_project(y[oanc + 2 * i], y[oanc + 2 * i + 1], el[i, E_FN], mode[i],
                                               p[P_MUS], p[P_MUD], p[P_KT])
            y[oanc + 2 * i] = zc
            y[oanc + 2 * i + 1] = zg
            mode[i] = md


@njit(cache=True)
def _rk4_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, el_s, gl_s):
    ny = y.shape[0]
    k1 = wy[0]
    k2 = wy[1]
    k3 = wy[2]
    k4 = wy[3]
    yt = wy[4]
    deriv(p, ip, free, ext, y, mode, u, True, k1, el, gl, ws)
    h2 = 0.5 * dt
    for a in range(ny):
        yt[a] = y[a] + h2 * k1[a]
    deriv(p, ip, free, ext, yt, mode, u, False, k2, el_s, gl_s, ws)
    for a in range(ny):
        yt[a] = y[a] + h2 * k2[a]
    deriv(p, ip, free, ext, yt, mode, u, False, k3, el_s, gl_s, ws)
    for a in range(ny):
        yt[a] = y[a] + dt * k3[a]
    deriv(p, ip, free, ext, yt, mode, u, False, k4, el_s, gl_s, ws)
    h6 = dt / 6.0
    for a in range(ny):
        y[a] += h6 * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a])


@njit(cache=True)
def _semi_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy):
    """Kick (all rates with the forces at ``q_n``) then drift (all coordinates with the new rates)."""
    n = free.shape[0]
    b = 6 * n
    oanc = b + 10
    oacc = oanc + 2 * n
    k1 = wy[0]
    deriv(p, ip, free, ext, y, mode, u, True, k1, el, gl, ws)
    # kick: element rates, pulley rates, sheave rates
    for a in range(3 * n, 6 * n):
        y[a] += dt * k1[a]
    for a in range(b + 2, b + 4):
        y[a] += dt * k1[a]
    pressure = ip[I_SHEAVE] == SHEAVE_PRESSURE
    if pressure:
        for a in range(b + 6, b + 8):
            y[a] += dt * k1[a]
    # drift: coordinates with the new rates
    for i in range(n):
        if free[i] != 0:
            for blk in range(0, 3 * n, n):
                y[blk + i] += dt * y[3 * n + blk + i]
    y[b] += dt * y[b + 2]
    y[b + 1] += dt * y[b + 3]
    if pressure:
        y[b + 4] += dt * y[b + 6]
        y[b + 5] += dt * y[b + 7]
    _, e0 = applied_pulley_torque(0, y[b + 2], y[b + 8], u, p[P_KW], p[P_KI])
    _, e1 = applied_pulley_torque(1, y[b + 3], y[b + 9], u, p[P_KW], p[P_KI])
    y[b + 8] += dt * e0
    y[b + 9] += dt * e1
    # anchors drift with the slip velocity of the new rates (contact frames of q_n):
    # updating them with the old rates would make the stick spring an explicit-Euler
    # oscillator, which gains energy every step.
    sin_b = math.sin(p[P_BETA])
    cos_b = math.cos(p[P_BETA])
    for i in range(n):
        if el[i, E_INC] == 0.0:
            continue
        lx = el[i, E_LX]
        ly = el[i, E_LY]
        etx = el[i, E_ETX]
        ety = el[i, E_ETY]
        om = y[5 * n + i]
        vpx = y[3 * n + i] - om * ly
        vpy = y[4 * n + i] + om * lx
        k = int(el[i, E_PULLEY]) - 1
        om_k = y[b + 2 + k]
        z0d = 0.5 * y[b + 6 + k] if pressure else 0.0
        rho = el[i, E_RHO]
        uc = etx * vpx + ety * vpy - om_k * rho
        ug = (ety * vpx - etx * vpy) * cos_b - z0d * sin_b
        y[oanc + 2 * i] += dt * uc
        y[oanc + 2 * i + 1] += dt * ug
    for a in range(oacc, y.shape[0]):
        y[a] += dt * k1[a]


@njit(cache=True)
def advance(p, ip, free, ext, y, mode, u, method, dt, n_steps, el, gl, ws, wy, el_s, gl_s):
    """Advance the state ``(y, mode)`` in place by ``n_steps`` fixed steps of size ``dt``.

    Returns the number of steps taken: fewer than ``n_steps`` if the state stopped
    being finite (the caller reports it as a divergence).
    """
    n = free.shape[0]
    done = 0
    for _ in range(n_steps):
        if method == METHOD_RK4:
            _rk4_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, el_s, gl_s)
        else:
            _semi_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy)
        _post_step(p, ip, y, mode, el, n)
        # energies sum every coordinate and rate of the step's start state: a NaN anywhere shows here
        if not (math.isfinite(gl[G_E_KIN]) and math.isfinite(gl[G_E_POT])):
            break
        done += 1
    deriv(p, ip, free, ext, y, mode, u, False, wy[5], el, gl, ws)
    return done

