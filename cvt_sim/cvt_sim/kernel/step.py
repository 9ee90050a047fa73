"""Fixed-step integrators, compiled: classical RK4, semi-implicit (symplectic) Euler, semi-implicit
Euler with linearly implicit joints (model-spec §7; the banded cyclic solve the issue allows), and
its Newmark-family variants ``linear_implicit_2`` / ``_2d`` (see ``_linear_implicit_step``).
A linear-implicit step is: forces (``deriv``, at synchronised rates for the second-order family),
implicit assembly, ring solve, update (rates, kick, drift, anchors); ``kernel.profile`` times each.

``advance`` runs ``n_steps`` steps in compiled code with no allocation; the
``leine`` friction mode is decided once per step (first stage) and frozen
through the RK4 stages; the elastoplastic anchors are projected at the end of
each step (Cundall-Strack).  After the last step the outputs ``el``/``gl`` are
refreshed at the final state, so they always describe the returned state.
Same inputs -> bit-identical outputs, however the steps are chunked.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .util import FASTMATH, rotations

from .assembly import deriv
from .friction import elastoplastic_project
from .stages import applied_pulley_torque
from .actuator import cylinder_volume
from .layout import G_Q_P, G_Q_S, H_CYL, HYD_VALVE, I_HYD, P_AP, P_AS, P_BULK, P_V0, P_ZMAX
from .layout import (G_P_BEARING, G_P_DAMP_CONTACT, G_P_DAMP_JOINT, G_P_FRICTION, G_P_IN, G_P_OUT,
                     G_P_PRESSURE, G_P_SHEAVE, G_P_STICK, NACC)
from .layout import (E_ETX, E_ETY, E_FN, E_INC, E_LX, E_LY, E_PULLEY, E_RHO, E_UC, E_UG, FRICTION_ELASTOPLASTIC,
                     G_E_KIN, G_E_POT, G_V_CHAIN, I_FRICTION, I_OPEN, I_SHEAVE, MODE_FREE, MODE_STICK, P_BETA, P_C,
                     P_CD, P_CT, P_CX, P_CY, P_I, P_K, P_KI, P_KT, P_KW, P_M, P_MUD, P_MUS, SHEAVE_PRESSURE,
                     B_OM, B_TH, B_VX, B_VY, S_PI_INT, S_PULLEY_ANGLE, S_PULLEY_RATE, S_SHEAVE, S_SHEAVE_RATE,
                     o_acc, o_anchor, o_glob, W_AWX, W_AWY, W_BWX, W_BWY, W_COS, W_SIN)

# accumulator k's power output (layout: powers and accumulators in the same order)
_G_POWER_OF_ACC = np.array([G_P_IN, G_P_OUT, G_P_PRESSURE, G_P_FRICTION, G_P_DAMP_JOINT, G_P_DAMP_CONTACT,
                            G_P_BEARING, G_P_SHEAVE, G_P_STICK], dtype=np.int64)

METHOD_RK4 = 0
METHOD_SEMI_IMPLICIT = 1
METHOD_LINEAR_IMPLICIT = 2
METHOD_LINEAR_IMPLICIT_STICK = 3
METHOD_LINEAR_IMPLICIT_SYNCED = 4
METHOD_LINEAR_IMPLICIT_2 = 5        # trapezoidal joints (rho_inf = 1) + synchronised explicit rates
METHOD_LINEAR_IMPLICIT_2D = 6       # the same family with rho_inf = 0.5 (damps unresolved joint modes)
LI2_RHO_INF = 1.0
LI2D_RHO_INF = 0.5
ATAN_SERIES_MAX = 0.1        # |t| below which the anchor drift's atan(t) is a series (t^14/15 < 1e-14 relative)
TWO_CHAIN_MIN_JOINTS = 6   # rings this long or longer are solved as two chains (_solve_joint_ring)
V_CHAIN_DIVERGED = 200.0     # m/s mean element speed: far above any CVT (chain speeds < 50 m/s)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _post_step(p, ip, y, mode, el, n):
    """Anchor bookkeeping after a step: reset free contacts, project elastoplastic anchors."""
    oanc = o_anchor(n)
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


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _rk4_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, el_s, gl_s):
    ny = y.shape[0]
    k1 = wy[0]
    k2 = wy[1]
    k3 = wy[2]
    k4 = wy[3]
    yt = wy[4]
    deriv(p, ip, free, ext, y, mode, u, True, k1, el, gl, ws, False, False)
    h2 = 0.5 * dt
    for a in range(ny):
        yt[a] = y[a] + h2 * k1[a]
    deriv(p, ip, free, ext, yt, mode, u, False, k2, el_s, gl_s, ws, False, False)
    for a in range(ny):
        yt[a] = y[a] + h2 * k2[a]
    deriv(p, ip, free, ext, yt, mode, u, False, k3, el_s, gl_s, ws, False, False)
    for a in range(ny):
        yt[a] = y[a] + dt * k3[a]
    deriv(p, ip, free, ext, yt, mode, u, False, k4, el_s, gl_s, ws, False, False)
    h6 = dt / 6.0
    for a in range(ny):
        y[a] += h6 * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a])


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _kick_others(ip, y, k1, dt, n):
    """Kick of the pulley and sheave rates with the rates of ``q_n``."""
    b = o_glob(n)
    for a in range(b + S_PULLEY_RATE, b + S_PULLEY_RATE + 2):
        y[a] += dt * k1[a]
    if ip[I_SHEAVE] == SHEAVE_PRESSURE:
        for a in range(b + S_SHEAVE_RATE, b + S_SHEAVE_RATE + 2):
            y[a] += dt * k1[a]


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _drift(p, ip, free, y, k1, u, dt, el, gl, ws, n, scratch, exact=False):
    """Drift: every coordinate (and the friction anchors) with the new rates.

    The clamp cylinders' pressures (valve mode) drift like coordinates too: their oil-spring term
    ``beta_e A z_s' / V`` takes the new sheave rate (the flow ``Q`` is the step's explicit one),
    so the sheave on its oil column is stepped as symplectic Euler steps a spring, not as explicit
    Euler (which gains energy every step).  ``scratch``: float64[>= 2 n], free between steps (the exact
    drift computes the new rotations in it).
    """
    b = o_glob(n)
    oanc = o_anchor(n)
    oacc = o_acc(n)
    pressure = ip[I_SHEAVE] == SHEAVE_PRESSURE
    for i in range(n):
        if free[i] != 0:
            for blk in range(0, B_VX * n, n):      # x, y, theta with vx, vy, omega
                y[blk + i] += dt * y[B_VX * n + blk + i]
    y[b + S_PULLEY_ANGLE] += dt * y[b + S_PULLEY_RATE]
    y[b + S_PULLEY_ANGLE + 1] += dt * y[b + S_PULLEY_RATE + 1]
    if pressure:
        y[b + S_SHEAVE] += dt * y[b + S_SHEAVE_RATE]
        y[b + S_SHEAVE + 1] += dt * y[b + S_SHEAVE_RATE + 1]
    _, e0 = applied_pulley_torque(0, y[b + S_PULLEY_RATE], y[b + S_PI_INT], u, p[P_KW], p[P_KI])
    _, e1 = applied_pulley_torque(1, y[b + S_PULLEY_RATE + 1], y[b + S_PI_INT + 1], u, p[P_KW], p[P_KI])
    y[b + S_PI_INT] += dt * e0
    y[b + S_PI_INT + 1] += dt * e1
    # anchors drift with the slip velocity of the new rates (contact frames of q_n):
    # updating them with the old rates would make the stick spring an explicit-Euler
    # oscillator, which gains energy every step.
    sin_b = math.sin(p[P_BETA])
    cos_b = math.cos(p[P_BETA])
    if exact:
        _drift_anchors_exact(p, y, el, ws, dt, n, b, oanc, pressure, sin_b, cos_b, scratch)
    for i in range(n):
        if exact or el[i, E_INC] == 0.0:
            continue
        lx = el[i, E_LX]
        ly = el[i, E_LY]
        etx = el[i, E_ETX]
        ety = el[i, E_ETY]
        om = y[B_OM * n + i]
        vpx = y[B_VX * n + i] - om * ly
        vpy = y[B_VY * n + i] + om * lx
        k = int(el[i, E_PULLEY]) - 1
        om_k = y[b + S_PULLEY_RATE + k]
        z0d = 0.5 * y[b + S_SHEAVE_RATE + k] if pressure else 0.0
        rho = el[i, E_RHO]
        uc = etx * vpx + ety * vpy - om_k * rho
        ug = (ety * vpx - etx * vpy) * cos_b - z0d * sin_b
        y[oanc + 2 * i] += dt * uc
        y[oanc + 2 * i + 1] += dt * ug
    oh = oacc + NACC
    for a in range(oacc, oh + H_CYL):          # accumulators, valve pressures
        y[a] += dt * k1[a]
    if pressure and ip[I_HYD] == HYD_VALVE:
        for k in range(2):
            area = p[P_AP] if k == 0 else p[P_AS]
            zs_old = y[b + S_SHEAVE + k] - dt * y[b + S_SHEAVE_RATE + k]
            v = cylinder_volume(p[P_V0], p[P_ZMAX], area, zs_old)
            q = gl[G_Q_P] if k == 0 else gl[G_Q_S]
            y[oh + H_CYL + k] += dt * p[P_BULK] / v * (q + area * y[b + S_SHEAVE_RATE + k])


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _small_angle(s, c):
    """``atan2(s, c)``; for ``|s| < ATAN_SERIES_MAX c`` (a pin turns by ~1e-3 rad a step) the series of
    ``atan(s / c)`` to ``t^13`` (truncation below ``ATAN_SERIES_MAX^14 / 15`` relative: round-off)."""
    if c > 0.0 and abs(s) < ATAN_SERIES_MAX * c:
        t = s / c
        t2 = t * t
        return t * (1.0 - t2 * (1.0 / 3.0 - t2 * (1.0 / 5.0 - t2 * (1.0 / 7.0 - t2 * (
            1.0 / 9.0 - t2 * (1.0 / 11.0 - t2 * (1.0 / 13.0)))))))
    return math.atan2(s, c)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _drift_anchors_exact(p, y, el, ws, dt, n, b, oanc, pressure, sin_b, cos_b, scratch):
    """Anchor drift from the pin point's motion over the step (``linear_implicit_2``).

    The slip integrates to ``int u_g dt = cos b (rho_{n+1} - rho_n) - sin b dz_0`` and
    ``int u_c dt = int rho (psi' - omega_k) dt ~ rho_mid (d psi - h omega_k)`` (``psi`` the pin's polar
    angle about its pulley axis): taken from the pin positions at ``q_n`` and ``q_{n+1}``, exact in
    the generatrix and second order in the circumference.  The frame-of-``q_n`` projection of the
    mid-step rates instead misses the frame's turn over half a step: a spurious generatrix slip
    ``~ v_t^2 h / (2 rho)`` per step (the centripetal term), first order.

    The rotations of ``q_{n+1}`` are computed here for every element and left in ``ws[:, W_COS/W_SIN]``,
    where the next step's force evaluation takes them (``deriv(..., trig_ready=True)``).
    """
    half_cd = 0.5 * p[P_CD]
    cx0 = p[P_CX]
    cy0 = p[P_CY]
    rotations(y, B_TH * n, n, ws, W_COS, W_SIN, scratch)
    for i in range(n):
        if el[i, E_INC] == 0.0:
            continue
        k = int(el[i, E_PULLEY]) - 1
        rho = el[i, E_RHO]
        erx = el[i, E_ETY]             # e_t = (-e_ry, e_rx)
        ery = -el[i, E_ETX]
        c = ws[i, W_COS]
        s = ws[i, W_SIN]
        px = y[i] + c * cx0 - s * cy0
        py = y[n + i] + s * cx0 + c * cy0
        dx = px - half_cd if k == 1 else px + half_cd
        rho1 = math.sqrt(dx * dx + py * py)
        if rho1 <= 0.0:
            continue
        # the turn of the pin's polar direction from e_r to (dx, py) / rho1: atan2 of the cross and dot products,
        # which does not need the new direction normalised
        dpsi = _small_angle(erx * py - ery * dx, erx * dx + ery * py)
        z0d = 0.5 * y[b + S_SHEAVE_RATE + k] if pressure else 0.0
        y[oanc + 2 * i] += 0.5 * (rho + rho1) * (dpsi - dt * y[b + S_PULLEY_RATE + k])
        y[oanc + 2 * i + 1] += cos_b * (rho1 - rho) - dt * z0d * sin_b


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _semi_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy):
    """Kick (all rates with the forces at ``q_n``) then drift (all coordinates with the new rates)."""
    n = free.shape[0]
    k1 = wy[0]
    deriv(p, ip, free, ext, y, mode, u, True, k1, el, gl, ws, False, False)
    for a in range(3 * n, 6 * n):
        y[a] += dt * k1[a]
    _kick_others(ip, y, k1, dt, n)
    _drift(p, ip, free, y, k1, u, dt, el, gl, ws, n, wy[3])


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _linear_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, wb, wr, wk, wj, wrj, stick, synced,
                         rho_inf=-1.0, trig_ready=False):
    """Semi-implicit Euler with the joint spring-dampers taken linearly implicit.

    With ``J_j`` the Jacobian of joint ``j``'s separation w.r.t. the element velocities
    (exact: the involute identity removes the ``phi`` terms), ``K = k sum J^T J`` and
    ``C = c sum J^T J``, the element rates solve

        (M + h C + h^2 K) dv = h F(q_n, v_n) - h^2 K v_n,   v_{n+1} = v_n + dv,
        q_{n+1} = q_n + h v_{n+1}

    -- backward Euler for the joint stiffness (unconditionally stable, damping only the
    unresolved joint modes), semi-implicit Euler for everything else.  ``K`` is block
    tridiagonal with two corner blocks (the ring).  The system is solved in joint space
    (``_joint_assemble``: 2 unknowns per joint, 2x2 blocks, ``M`` diagonal) -- or, with the
    stick springs of ``linear_implicit_stick`` on the element blocks, in element space
    (``_implicit_assemble``, 3x3 blocks) -- by block elimination with the last block as a
    border (Schur complement), O(N).

    ``rho_inf >= 0`` selects the second-order family (``linear_implicit_2``): the rate-dependent
    explicit forces at synchronised rates (as ``synced``) and the joint stiffness evaluated at
    ``q_n + a h v_n + b h dv`` with ``b = 1 / (1 + rho)^2``, ``a = b (1 - rho^2)`` (``rho = 1``:
    ``(q_{n+1} + 2 q_n + q_{n-1}) / 4``, Newmark average acceleration in leapfrog form, energy
    conserving, second order; ``rho = 0`` gives back backward Euler), the joint damping at
    ``(v_n + v_{n+1}) / 2`` (its synchronised explicit share is replaced, ``J`` exact).  ``rho``
    is the spectral radius of the step for ``h omega -> inf`` of the joint modes.
    """
    n = free.shape[0]
    trap = rho_inf >= 0.0
    k1 = wy[0]
    if synced or trap:
        _synced_forces(p, ip, free, ext, y, mode, u, el, gl, ws, wy, n, trig_ready)
    else:
        deriv(p, ip, free, ext, y, mode, u, True, k1, el, gl, ws, False, False)
    if stick and ip[I_FRICTION] == FRICTION_ELASTOPLASTIC:
        # stick springs make the element blocks full 3x3: the element-space ring solve
        _implicit_assemble(p, ip, free, y, mode, dt, el, ws, wy, wb, wr, stick, rho_inf)
        _solve_ring(wb[0], wb[1], wb[2], wb[3], wr, n, wk)
    else:
        _joint_assemble(p, ip, free, y, dt, ws, wy, wj, wrj, rho_inf)
        if p[P_K] > 0.0 or p[P_C] > 0.0:
            _solve_joint_ring(wj, wrj, _n_joints(ip, n))
        _joint_rates(p, ip, free, dt, ws, wy, wj, wrj)
    _implicit_update(p, ip, free, y, u, dt, el, gl, ws, wy, wr, trap)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _n_joints(ip, n):
    return n - 1 if ip[I_OPEN] != 0 else n


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _joint_coefficients(p, dt, rho_inf):
    """``(alpha, hk, hc)``: ``A = M + alpha J^T J``; the joint rate term ``hk J v_n + hc J (v_n - v_sync)``."""
    kj = p[P_K]
    alpha = dt * p[P_C] + dt * dt * kj
    hk = dt * dt * kj
    hc = 0.0
    if rho_inf >= 0.0:
        bj = 1.0 / ((1.0 + rho_inf) * (1.0 + rho_inf))
        alpha = 0.5 * dt * p[P_C] + bj * dt * dt * kj
        hk = bj * (1.0 - rho_inf * rho_inf) * dt * dt * kj
        hc = dt * p[P_C]
    return alpha, hk, hc


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _joint_assemble(p, ip, free, y, dt, ws, wy, wj, wrj, rho_inf):
    """The implicit joint system in joint space (2 unknowns per joint instead of 3 per element).

    ``(M + alpha J^T J) dv = h M a - J^T w`` (``a`` the explicit accelerations ``wy[0]``, ``w`` the
    scaled joint rate term) is, with the joint impulses ``lambda = alpha J dv + w``,

        (I / alpha + J M^-1 J^T) lambda = h J a + w / alpha,     dv = h a - M^-1 J^T lambda,

    (Woodbury's identity; ``M`` is diagonal).  ``S = I / alpha + J M^-1 J^T`` is a ring of 2x2 blocks:
    diagonal ``S_jj`` (symmetric, stored ``s00, s01, s11`` in ``wj[0]``) from the two elements of
    joint ``j``, off-diagonal ``S_{j,j+1}`` (``wj[1]``) through the element they share; a held
    element takes no part (its column of ``J`` is zero).  Right-hand side into ``wrj[:, 0:2]``.
    ``wj``, ``wrj``: the (4, n, 9) and (n, 12) views of the block workspaces ``wb``, ``wr`` (``advance``).
    """
    n = free.shape[0]
    nj = _n_joints(ip, n)
    trap = rho_inf >= 0.0
    alpha, hk, hc = _joint_coefficients(p, dt, rho_inf)
    k1 = wy[0]
    yt = wy[4]
    im = 1.0 / p[P_M]
    ii = 1.0 / p[P_I]
    ia = 1.0 / alpha if alpha > 0.0 else 0.0
    sd = wj[0]
    se = wj[1]
    rr = wrj
    ovx = B_VX * n
    ovy = B_VY * n
    oom = B_OM * n
    for j in range(nj):
        i = j
        l = j + 1 if j + 1 < n else 0
        bwx = ws[j, W_BWX]
        bwy = ws[j, W_BWY]
        awx = ws[j, W_AWX]
        awy = ws[j, W_AWY]
        fi = free[i] != 0
        fl = free[l] != 0
        # J_i = -[[1, 0, -bwy], [0, 1, bwx]],  J_l = [[1, 0, -awy], [0, 1, awx]]
        s00 = ia
        s01 = 0.0
        s11 = ia
        c0 = 0.0
        c1 = 0.0
        if fi:
            s00 += im + bwy * bwy * ii
            s01 -= bwy * bwx * ii
            s11 += im + bwx * bwx * ii
            c0 -= k1[ovx + i] - bwy * k1[oom + i]
            c1 -= k1[ovy + i] + bwx * k1[oom + i]
        if fl:
            s00 += im + awy * awy * ii
            s01 -= awy * awx * ii
            s11 += im + awx * awx * ii
            c0 += k1[ovx + l] - awy * k1[oom + l]
            c1 += k1[ovy + l] + awx * k1[oom + l]
        sd[j, 0] = s00
        sd[j, 1] = s01
        sd[j, 2] = s11
        # joint rate s' = J_i v_i + J_l v_l at v_n; trap: stiffness at q_n + a h v_n, damping moved
        # from the synchronised rates to v_n (as the element-space assembly)
        w0 = -y[ovx + i] + bwy * y[oom + i] + y[ovx + l] - awy * y[oom + l]
        w1 = -y[ovy + i] - bwx * y[oom + i] + y[ovy + l] + awx * y[oom + l]
        if trap:
            ws0 = -yt[ovx + i] + bwy * yt[oom + i] + yt[ovx + l] - awy * yt[oom + l]
            ws1 = -yt[ovy + i] - bwx * yt[oom + i] + yt[ovy + l] + awx * yt[oom + l]
            w0 = hk * w0 + hc * (w0 - ws0)
            w1 = hk * w1 + hc * (w1 - ws1)
        else:
            w0 = hk * w0
            w1 = hk * w1
        rr[j, 0] = dt * c0 + w0 * ia
        rr[j, 1] = dt * c1 + w1 * ia
        # S_{j, j+1} through element l, shared with joint j+1 (lever b of joint j+1); none past an open end
        jn = j + 1 if j + 1 < n else 0
        if fl and (j + 1 < nj or nj == n):
            bx = ws[jn, W_BWX]
            by = ws[jn, W_BWY]
            se[j, 0] = -(im + awy * by * ii)
            se[j, 1] = awy * bx * ii
            se[j, 2] = awx * by * ii
            se[j, 3] = -(im + awx * bx * ii)
        else:
            se[j, 0] = 0.0
            se[j, 1] = 0.0
            se[j, 2] = 0.0
            se[j, 3] = 0.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _inv2s(d0, d1, d2):
    """Inverse of the symmetric 2x2 ``[[d0, d1], [d1, d2]]`` as ``(i0, i1, i2)``."""
    r = 1.0 / (d0 * d2 - d1 * d1)
    return d2 * r, -d1 * r, d0 * r


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _chain_elim(s0, s1, s2, a00, a01, a10, a11, c0, c1, p0, p1, p2, z0, z1, g00, g01, g10, g11):
    """One row of a chain's forward elimination, on scalars (the caller loads the blocks and stores the results).

    ``s`` the row's diagonal block, ``A`` the block from the previous row, ``c`` its right-hand side,
    ``Dinv, z, g`` the previous row's.  Returns the row's ``L = A Dinv_prev``, ``Dinv``, ``z``, ``g``."""
    l00 = a00 * p0 + a01 * p1
    l01 = a00 * p1 + a01 * p2
    l10 = a10 * p0 + a11 * p1
    l11 = a10 * p1 + a11 * p2
    q0, q1, q2 = _inv2s(s0 - (l00 * a00 + l01 * a01), s1 - (l00 * a10 + l01 * a11), s2 - (l10 * a10 + l11 * a11))
    return (l00, l01, l10, l11, q0, q1, q2, c0 - (l00 * z0 + l01 * z1), c1 - (l10 * z0 + l11 * z1),
            -(l00 * g00 + l01 * g10), -(l00 * g01 + l01 * g11), -(l10 * g00 + l11 * g10), -(l10 * g01 + l11 * g11))


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _chain_store(rr, hg, r, p0, p1, p2, z0, z1, g00, g01, g10, g11):
    """A chain row's results for the border sums and the back substitution: ``w = Dinv z`` into
    ``rr[r, 2:4]``, ``h = Dinv g`` and ``g`` into ``hg[r, 0:8]``."""
    rr[r, 2] = p0 * z0 + p1 * z1
    rr[r, 3] = p1 * z0 + p2 * z1
    hg[r, 0] = p0 * g00 + p1 * g10
    hg[r, 1] = p0 * g01 + p1 * g11
    hg[r, 2] = p1 * g00 + p2 * g10
    hg[r, 3] = p1 * g01 + p2 * g11
    hg[r, 4] = g00
    hg[r, 5] = g01
    hg[r, 6] = g10
    hg[r, 7] = g11


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _solve_joint_ring(wj, wrj, nj):
    """Solve ``S lambda = c`` (``_joint_assemble``'s ring of 2x2 blocks) in place: ``lambda`` into ``wrj[:, 0:2]``.

    The ring is cut at two border joints, ``b = nj - 1`` and ``m = b // 2``, into two chains: A (joints
    ``0 .. m-1``, eliminated upward) and B (``nj-2 .. m+1``, downward).  Each chain is block-tridiagonal,
    coupled to ``b`` at its first row and to ``m`` at its last.  A chain's factor ``T = L D L^T`` goes with
    the fill ``g = L^-1 G`` of the border ``b`` (dense down the chain; ``m``'s fill is its last row only),
    ``w = D^-1 z`` and ``h = D^-1 g``; the borders' 4x4 Schur complement ``S_bb - sum g^T h`` then gives
    ``lambda_b, lambda_m``, and one back substitution per chain, ``x_i = w_i - h_i x_b - L_{i+1}^T x_{i+1}``
    (``- D^-1 G_m x_m`` on the last row), the rest.  The two chains' rows run in one loop: each row waits for
    the previous row's inverse (a division), so two independent chains keep the CPU twice as busy as the
    single chain did (``_solve_joint_ring_bordered``, still used below ``TWO_CHAIN_MIN_JOINTS``).
    """
    if nj < TWO_CHAIN_MIN_JOINTS:
        _solve_joint_ring_bordered(wj, wrj, nj)
        return
    n = wrj.shape[0]
    sd = wj[0]
    se = wj[1]
    hg = wj[2]
    lm = wj[3]
    rr = wrj
    b = nj - 1                     # border 1: couples to joint 0 (chain A's start) and nj-2 (chain B's start)
    m = b // 2                     # border 2: couples to m-1 (chain A's end) and m+1 (chain B's end)
    la = m                         # chain A: joints 0 .. m-1 upward
    lb = nj - 2 - m                # chain B: joints nj-2 .. m+1 downward
    # start fills: A: T[0, b] = E_b^T; B: T[nj-2, b] = E_{nj-2}
    pa0 = pa1 = pa2 = za0 = za1 = 0.0
    l00 = l01 = l10 = l11 = 0.0
    ga00 = se[b, 0]
    ga01 = se[b, 2]
    ga10 = se[b, 1]
    ga11 = se[b, 3]
    pb0 = pb1 = pb2 = zb0 = zb1 = 0.0
    gb00 = se[b - 1, 0]
    gb01 = se[b - 1, 1]
    gb10 = se[b - 1, 2]
    gb11 = se[b - 1, 3]
    # the two chains' rows in one loop: two independent elimination chains for the CPU to overlap
    for i in range(la):
        r = i
        if i == 0:
            pa0, pa1, pa2 = _inv2s(sd[0, 0], sd[0, 1], sd[0, 2])
            za0 = rr[0, 0]
            za1 = rr[0, 1]
        else:                     # A = T[r, r-1] = E_{r-1}^T
            (l00, l01, l10, l11, pa0, pa1, pa2, za0, za1, ga00, ga01, ga10, ga11) = _chain_elim(
                sd[r, 0], sd[r, 1], sd[r, 2], se[r - 1, 0], se[r - 1, 2], se[r - 1, 1], se[r - 1, 3],
                rr[r, 0], rr[r, 1], pa0, pa1, pa2, za0, za1, ga00, ga01, ga10, ga11)
            lm[r, 0] = l00
            lm[r, 1] = l01
            lm[r, 2] = l10
            lm[r, 3] = l11
        _chain_store(rr, hg, r, pa0, pa1, pa2, za0, za1, ga00, ga01, ga10, ga11)
        if i < lb:
            r = b - 1 - i
            if i == 0:
                pb0, pb1, pb2 = _inv2s(sd[r, 0], sd[r, 1], sd[r, 2])
                zb0 = rr[r, 0]
                zb1 = rr[r, 1]
            else:                 # A = T[r, r+1] = E_r
                (l00, l01, l10, l11, pb0, pb1, pb2, zb0, zb1, gb00, gb01, gb10, gb11) = _chain_elim(
                    sd[r, 0], sd[r, 1], sd[r, 2], se[r, 0], se[r, 1], se[r, 2], se[r, 3],
                    rr[r, 0], rr[r, 1], pb0, pb1, pb2, zb0, zb1, gb00, gb01, gb10, gb11)
                lm[r, 0] = l00
                lm[r, 1] = l01
                lm[r, 2] = l10
                lm[r, 3] = l11
            _chain_store(rr, hg, r, pb0, pb1, pb2, zb0, zb1, gb00, gb01, gb10, gb11)
    # border blocks: S_bb - sum g^T h, t_b - sum g^T w (over both chains; every row but the borders)
    f00 = sd[b, 0]
    f01 = sd[b, 1]
    f11 = sd[b, 2]
    tf0 = rr[b, 0]
    tf1 = rr[b, 1]
    for r in range(nj - 1):
        if r == m:
            continue
        h00 = hg[r, 0]
        h01 = hg[r, 1]
        h10 = hg[r, 2]
        h11 = hg[r, 3]
        g00 = hg[r, 4]
        g01 = hg[r, 5]
        g10 = hg[r, 6]
        g11 = hg[r, 7]
        f00 -= g00 * h00 + g10 * h10
        f01 -= g00 * h01 + g10 * h11
        f11 -= g01 * h01 + g11 * h11
        tf0 -= g00 * rr[r, 2] + g10 * rr[r, 3]
        tf1 -= g01 * rr[r, 2] + g11 * rr[r, 3]
    # border 2 couples to the chains' last rows only: A's row m-1 through G = E_{m-1}, B's row m+1 through E_m^T
    ra = m - 1
    rb = m + 1
    # G_A = E_{m-1}
    ea00 = se[m - 1, 0]
    ea01 = se[m - 1, 1]
    ea10 = se[m - 1, 2]
    ea11 = se[m - 1, 3]
    # G_B = E_m^T
    eb00 = se[m, 0]
    eb01 = se[m, 2]
    eb10 = se[m, 1]
    eb11 = se[m, 3]
    # hl = Dinv G (Dinv of the last rows: the loop's final pa, pb)
    ha00 = pa0 * ea00 + pa1 * ea10
    ha01 = pa0 * ea01 + pa1 * ea11
    ha10 = pa1 * ea00 + pa2 * ea10
    ha11 = pa1 * ea01 + pa2 * ea11
    hb00 = pb0 * eb00 + pb1 * eb10
    hb01 = pb0 * eb01 + pb1 * eb11
    hb10 = pb1 * eb00 + pb2 * eb10
    hb11 = pb1 * eb01 + pb2 * eb11
    s00 = sd[m, 0] - (ea00 * ha00 + ea10 * ha10) - (eb00 * hb00 + eb10 * hb10)
    s01 = sd[m, 1] - (ea00 * ha01 + ea10 * ha11) - (eb00 * hb01 + eb10 * hb11)
    s11 = sd[m, 2] - (ea01 * ha01 + ea11 * ha11) - (eb01 * hb01 + eb11 * hb11)
    tl0 = rr[m, 0] - (ea00 * rr[ra, 2] + ea10 * rr[ra, 3]) - (eb00 * rr[rb, 2] + eb10 * rr[rb, 3])
    tl1 = rr[m, 1] - (ea01 * rr[ra, 2] + ea11 * rr[ra, 3]) - (eb01 * rr[rb, 2] + eb11 * rr[rb, 3])
    # X = S_bm - sum g^T hl (S_bm = 0: b and m are not neighbours), from the two last rows
    x00 = -(hg[ra, 4] * ha00 + hg[ra, 6] * ha10) - (hg[rb, 4] * hb00 + hg[rb, 6] * hb10)
    x01 = -(hg[ra, 4] * ha01 + hg[ra, 6] * ha11) - (hg[rb, 4] * hb01 + hg[rb, 6] * hb11)
    x10 = -(hg[ra, 5] * ha00 + hg[ra, 7] * ha10) - (hg[rb, 5] * hb00 + hg[rb, 7] * hb10)
    x11 = -(hg[ra, 5] * ha01 + hg[ra, 7] * ha11) - (hg[rb, 5] * hb01 + hg[rb, 7] * hb11)
    # 4x4: [[F, X], [X^T, S]] [xf; xl] = [tf; tl]; eliminate xf
    i0, i1, i2 = _inv2s(f00, f01, f11)
    y00 = i0 * x00 + i1 * x10        # F^-1 X
    y01 = i0 * x01 + i1 * x11
    y10 = i1 * x00 + i2 * x10
    y11 = i1 * x01 + i2 * x11
    u0 = i0 * tf0 + i1 * tf1         # F^-1 tf
    u1 = i1 * tf0 + i2 * tf1
    k0, k1, k2 = _inv2s(s00 - (x00 * y00 + x10 * y10), s01 - (x00 * y01 + x10 * y11),
                        s11 - (x01 * y01 + x11 * y11))
    v0 = tl0 - (x00 * u0 + x10 * u1)
    v1 = tl1 - (x01 * u0 + x11 * u1)
    xl0 = k0 * v0 + k1 * v1
    xl1 = k1 * v0 + k2 * v1
    xf0 = u0 - (y00 * xl0 + y01 * xl1)
    xf1 = u1 - (y10 * xl0 + y11 * xl1)
    # back substitution: x_i = w_i - h_i xf - [last] hl xl - L_{i+1}^T x_{i+1}
    a0 = rr[ra, 2] - (hg[ra, 0] * xf0 + hg[ra, 1] * xf1) - (ha00 * xl0 + ha01 * xl1)
    a1 = rr[ra, 3] - (hg[ra, 2] * xf0 + hg[ra, 3] * xf1) - (ha10 * xl0 + ha11 * xl1)
    c0 = rr[rb, 2] - (hg[rb, 0] * xf0 + hg[rb, 1] * xf1) - (hb00 * xl0 + hb01 * xl1)
    c1 = rr[rb, 3] - (hg[rb, 2] * xf0 + hg[rb, 3] * xf1) - (hb10 * xl0 + hb11 * xl1)
    rr[ra, 0] = a0
    rr[ra, 1] = a1
    rr[rb, 0] = c0
    rr[rb, 1] = c1
    for i in range(la - 2, -1, -1):
        r = i
        ln = r + 1             # L of the next row up the chain
        t0 = rr[r, 2] - (hg[r, 0] * xf0 + hg[r, 1] * xf1) - (lm[ln, 0] * a0 + lm[ln, 2] * a1)
        t1 = rr[r, 3] - (hg[r, 2] * xf0 + hg[r, 3] * xf1) - (lm[ln, 1] * a0 + lm[ln, 3] * a1)
        a0 = t0
        a1 = t1
        rr[r, 0] = a0
        rr[r, 1] = a1
        if i < lb - 1:
            r = b - 1 - i
            ln = r - 1
            t0 = rr[r, 2] - (hg[r, 0] * xf0 + hg[r, 1] * xf1) - (lm[ln, 0] * c0 + lm[ln, 2] * c1)
            t1 = rr[r, 3] - (hg[r, 2] * xf0 + hg[r, 3] * xf1) - (lm[ln, 1] * c0 + lm[ln, 3] * c1)
            c0 = t0
            c1 = t1
            rr[r, 0] = c0
            rr[r, 1] = c1
    rr[b, 0] = xf0
    rr[b, 1] = xf1
    rr[m, 0] = xl0
    rr[m, 1] = xl1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _solve_joint_ring_bordered(wj, wrj, nj):
    """``_solve_joint_ring`` with one border joint (one elimination chain): for rings too short to cut in two.

    Joints ``0..nj-2`` form a block-tridiagonal ``T`` (off-diagonals ``E_k = S_{k,k+1}``); the last
    joint is the border, coupled through ``G_0 = E_{nj-1}^T`` and ``G_{nj-2} = E_{nj-2}`` (zero for an
    open chain).  ``T`` is factored once (``L_k``, ``Dinv_k``) and applied to the right-hand side and
    the two columns of ``G`` together; the border's 2x2 Schur complement closes the ring.
    """
    if nj <= 0:
        return
    n = wrj.shape[0]
    sd = wj[0]
    se = wj[1]
    di = wj[2]
    lm = wj[3]
    rr = wrj     # columns 0-1: right-hand side, 2-3 and 4-5: the two border columns
    nb = nj - 1
    if nb == 0:
        i0, i1, i2 = _inv2s(sd[0, 0], sd[0, 1], sd[0, 2])
        c0 = rr[0, 0]
        c1 = rr[0, 1]
        rr[0, 0] = i0 * c0 + i1 * c1
        rr[0, 1] = i1 * c0 + i2 * c1
        return
    # border columns: G_0 = E_{nj-1}^T (rows of joint 0), G_{nb-1} = E_{nb-1}
    for k in range(nb):
        rr[k, 2] = 0.0
        rr[k, 3] = 0.0
        rr[k, 4] = 0.0
        rr[k, 5] = 0.0
    b = nj - 1
    rr[0, 2] += se[b, 0]           # G[0][r][c] = E_b[c][r]; column c of G in rr[:, 2 + 2c : 4 + 2c]
    rr[0, 3] += se[b, 1]
    rr[0, 4] += se[b, 2]
    rr[0, 5] += se[b, 3]
    rr[nb - 1, 2] += se[nb - 1, 0]
    rr[nb - 1, 3] += se[nb - 1, 2]
    rr[nb - 1, 4] += se[nb - 1, 1]
    rr[nb - 1, 5] += se[nb - 1, 3]
    # factor T and forward-substitute the three columns
    i0, i1, i2 = _inv2s(sd[0, 0], sd[0, 1], sd[0, 2])
    di[0, 0] = i0
    di[0, 1] = i1
    di[0, 2] = i2
    for k in range(1, nb):
        # L_k = E_{k-1}^T Dinv_{k-1}
        e00 = se[k - 1, 0]
        e01 = se[k - 1, 1]
        e10 = se[k - 1, 2]
        e11 = se[k - 1, 3]
        p0 = di[k - 1, 0]
        p1 = di[k - 1, 1]
        p2 = di[k - 1, 2]
        l00 = e00 * p0 + e10 * p1
        l01 = e00 * p1 + e10 * p2
        l10 = e01 * p0 + e11 * p1
        l11 = e01 * p1 + e11 * p2
        lm[k, 0] = l00
        lm[k, 1] = l01
        lm[k, 2] = l10
        lm[k, 3] = l11
        i0, i1, i2 = _inv2s(sd[k, 0] - (l00 * e00 + l01 * e10), sd[k, 1] - (l00 * e01 + l01 * e11),
                            sd[k, 2] - (l10 * e01 + l11 * e11))
        di[k, 0] = i0
        di[k, 1] = i1
        di[k, 2] = i2
        for c in range(0, 6, 2):
            z0 = rr[k - 1, c]
            z1 = rr[k - 1, c + 1]
            rr[k, c] -= l00 * z0 + l01 * z1
            rr[k, c + 1] -= l10 * z0 + l11 * z1
    # back substitution X_k = Dinv_k (z_k - E_k X_{k+1})
    for k in range(nb - 1, -1, -1):
        p0 = di[k, 0]
        p1 = di[k, 1]
        p2 = di[k, 2]
        for c in range(0, 6, 2):
            t0 = rr[k, c]
            t1 = rr[k, c + 1]
            if k < nb - 1:
                x0 = rr[k + 1, c]
                x1 = rr[k + 1, c + 1]
                t0 -= se[k, 0] * x0 + se[k, 1] * x1
                t1 -= se[k, 2] * x0 + se[k, 3] * x1
            rr[k, c] = p0 * t0 + p1 * t1
            rr[k, c + 1] = p1 * t0 + p2 * t1
    # Schur complement of the border: S_b = D_b - G^T X_G, t = c_b - G^T X_c
    # G^T = E_b (rows of joint 0) + E_{nb-1}^T (rows of joint nb-1)
    g00 = se[b, 0] * rr[0, 2] + se[b, 1] * rr[0, 3] + se[nb - 1, 0] * rr[nb - 1, 2] + se[nb - 1, 2] * rr[nb - 1, 3]
    g01 = se[b, 0] * rr[0, 4] + se[b, 1] * rr[0, 5] + se[nb - 1, 0] * rr[nb - 1, 4] + se[nb - 1, 2] * rr[nb - 1, 5]
    g11 = se[b, 2] * rr[0, 4] + se[b, 3] * rr[0, 5] + se[nb - 1, 1] * rr[nb - 1, 4] + se[nb - 1, 3] * rr[nb - 1, 5]
    t0 = rr[b, 0] - (se[b, 0] * rr[0, 0] + se[b, 1] * rr[0, 1] + se[nb - 1, 0] * rr[nb - 1, 0]
                     + se[nb - 1, 2] * rr[nb - 1, 1])
    t1 = rr[b, 1] - (se[b, 2] * rr[0, 0] + se[b, 3] * rr[0, 1] + se[nb - 1, 1] * rr[nb - 1, 0]
                     + se[nb - 1, 3] * rr[nb - 1, 1])
    # G^T X_G is symmetric (X_G = T^-1 G): its (0, 1) entry stands for both
    i0, i1, i2 = _inv2s(sd[b, 0] - g00, sd[b, 1] - g01, sd[b, 2] - g11)
    xb0 = i0 * t0 + i1 * t1
    xb1 = i1 * t0 + i2 * t1
    for k in range(nb):
        rr[k, 0] -= rr[k, 2] * xb0 + rr[k, 4] * xb1
        rr[k, 1] -= rr[k, 3] * xb0 + rr[k, 5] * xb1
    rr[b, 0] = xb0
    rr[b, 1] = xb1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _joint_rates(p, ip, free, dt, ws, wy, wj, wrj):
    """``dv = h a - M^-1 J^T lambda`` into ``wr[:, r, 0]`` (the element-space solve's output slot; ``wrj`` is
    ``wr`` as (n, 12))."""
    n = free.shape[0]
    nj = _n_joints(ip, n)
    k1 = wy[0]
    im = 1.0 / p[P_M]
    ii = 1.0 / p[P_I]
    rr = wrj
    dv = wj[2]           # the factor's scratch is free again: dv per element in columns 4-6
    no_joints = not (p[P_K] > 0.0 or p[P_C] > 0.0)     # then alpha = 0 and the joint rate term too: lambda = 0
    ovx = B_VX * n
    ovy = B_VY * n
    oom = B_OM * n
    for i in range(n):
        dv[i, 4] = dt * k1[ovx + i]
        dv[i, 5] = dt * k1[ovy + i]
        dv[i, 6] = dt * k1[oom + i]
    for j in range(nj):
        i = j
        l = j + 1 if j + 1 < n else 0
        lam0 = 0.0 if no_joints else rr[j, 0]
        lam1 = 0.0 if no_joints else rr[j, 1]
        # J_i^T lambda = -(l0, l1, -bwy l0 + bwx l1);  J_l^T lambda = (l0, l1, -awy l0 + awx l1)
        if free[i] != 0:
            dv[i, 4] += lam0 * im
            dv[i, 5] += lam1 * im
            dv[i, 6] += (-ws[j, W_BWY] * lam0 + ws[j, W_BWX] * lam1) * ii
        if free[l] != 0:
            dv[l, 4] -= lam0 * im
            dv[l, 5] -= lam1 * im
            dv[l, 6] -= (-ws[j, W_AWY] * lam0 + ws[j, W_AWX] * lam1) * ii
    for i in range(n):
        wrj[i, 0] = dv[i, 4]          # wr[i, r, 0] in the (n, 12) view: column 4 r
        wrj[i, 4] = dv[i, 5]
        wrj[i, 8] = dv[i, 6]


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _implicit_assemble(p, ip, free, y, mode, dt, el, ws, wy, wb, wr, stick, rho_inf):
    """Blocks of ``A = M + a h C + b h^2 K`` (diagonal ``wb[0]``, upper ``wb[1]``) and the right-hand side
    ``wr[:, :, 0]`` of the implicit joint solve, from the explicit rates ``wy[0]`` and the lever arms in ``ws``."""
    n = free.shape[0]
    trap = rho_inf >= 0.0
    k1 = wy[0]
    m = p[P_M]
    inertia = p[P_I]
    kj = p[P_K]
    alpha = dt * p[P_C] + dt * dt * kj
    hk = dt * dt * kj
    hc = 0.0
    if trap:
        bj = 1.0 / ((1.0 + rho_inf) * (1.0 + rho_inf))
        alpha = 0.5 * dt * p[P_C] + bj * dt * dt * kj
        hk = bj * (1.0 - rho_inf * rho_inf) * dt * dt * kj
        hc = dt * p[P_C]
    yt = wy[4]
    D = wb[0]
    E = wb[1]
    R = wr
    for i in range(n):
        for r in range(3):
            for c in range(3):
                D[i, r, c] = 0.0
                E[i, r, c] = 0.0
            for c in range(4):
                R[i, r, c] = 0.0
        D[i, 0, 0] = m
        D[i, 1, 1] = m
        D[i, 2, 2] = inertia
        if free[i] != 0:
            R[i, 0, 0] = dt * m * k1[3 * n + i]
            R[i, 1, 0] = dt * m * k1[4 * n + i]
            R[i, 2, 0] = dt * inertia * k1[5 * n + i]
    nj = n - 1 if ip[I_OPEN] != 0 else n
    for j in range(nj):
        i = j
        l = j + 1 if j + 1 < n else 0
        # J_i = [[-1, 0, bwy], [0, -1, -bwx]],  J_l = [[1, 0, -awy], [0, 1, awx]]  (ds/dv_i, ds/dv_l)
        bwx = ws[j, 5]
        bwy = ws[j, 6]
        awx = ws[j, 7]
        awy = ws[j, 8]
        vxi = y[3 * n + i]
        vyi = y[4 * n + i]
        omi = y[5 * n + i]
        vxl = y[3 * n + l]
        vyl = y[4 * n + l]
        oml = y[5 * n + l]
        w0 = -vxi + bwy * omi + vxl - awy * oml       # s' = J_i v_i + J_l v_l
        w1 = -vyi - bwx * omi + vyl + awx * oml
        if trap:
            # stiffness at q_n + a h v_n (scaled into w), damping moved from the synchronised rates to v_n
            ws0 = -yt[3 * n + i] + bwy * yt[5 * n + i] + yt[3 * n + l] - awy * yt[5 * n + l]
            ws1 = -yt[4 * n + i] - bwx * yt[5 * n + i] + yt[4 * n + l] + awx * yt[5 * n + l]
            w0 = hk * w0 + hc * (w0 - ws0)
            w1 = hk * w1 + hc * (w1 - ws1)
            if free[i] != 0:
                _add_joint_side(D, R, i, -1.0, bwx, bwy, w0, w1, alpha, 1.0)
            if free[l] != 0:
                _add_joint_side(D, R, l, 1.0, awx, awy, w0, w1, alpha, 1.0)
        # R -= h^2 k J^T s';  D += alpha J^T J  -- J = sign [[1, 0, -ly], [0, 1, lx]] with the lever l
        if not trap and free[i] != 0:
            _add_joint_side(D, R, i, -1.0, bwx, bwy, w0, w1, alpha, hk)
        if not trap and free[l] != 0:
            _add_joint_side(D, R, l, 1.0, awx, awy, w0, w1, alpha, hk)
        if free[i] != 0 and free[l] != 0:
            # E[j] = alpha J_i^T J_l = A_{j, j+1}; for the closing joint E[n-1] = A_{n-1, 0}
            E[j, 0, 0] -= alpha
            E[j, 0, 2] += alpha * awy
            E[j, 1, 1] -= alpha
            E[j, 1, 2] -= alpha * awx
            E[j, 2, 0] += alpha * bwy
            E[j, 2, 1] -= alpha * bwx
            E[j, 2, 2] -= alpha * (bwy * awy + bwx * awx)
    if stick and ip[I_FRICTION] == FRICTION_ELASTOPLASTIC:
        _add_stick_springs(p, free, y, mode, el, D, R, dt, n)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _implicit_update(p, ip, free, y, u, dt, el, gl, ws, wy, wr, trap):
    """Element rates ``v + dv`` from the solution in ``wr[:, :, 0]``, the explicit kick of the pulley and
    sheave rates, then the drift of every coordinate."""
    n = free.shape[0]
    k1 = wy[0]
    R = wr
    for i in range(n):
        if free[i] != 0:
            y[3 * n + i] += R[i, 0, 0]
            y[4 * n + i] += R[i, 1, 0]
            y[5 * n + i] += R[i, 2, 0]
    _kick_others(ip, y, k1, dt, n)
    _drift(p, ip, free, y, k1, u, dt, el, gl, ws, n, wy[3], trap)   # wy[3]: RK4's alone (wy[2, 0] flags the synced rates)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _synced_forces(p, ip, free, ext, y, mode, u, el, gl, ws, wy, n, trig_ready=False):
    """Forces of the step at velocities synchronised with the positions (``linear_implicit_synced``).

    In kick-drift stepping the rates of ``y`` lag the coordinates by half a step (``q_{n+1} =
    q_n + h v_{n+1}``: ``v_{n+1}`` is the mid-step rate), so every rate-dependent force -- slip
    and stick-band decisions, friction and contact damping, the stick springs' damping, the
    joint damping -- is half a step late: a first-order error.  Here they are evaluated at
    ``v_n + (v_n - v_{n-1}) / 2`` (the rates of the previous step start are kept in ``wy[1]``;
    ``wy[2, 0] = 1`` marks them valid, the simulator clears it on reset), second-order accurate.
    """
    _synced_rates(ip, y, wy, n)
    deriv(p, ip, free, ext, wy[4], mode, u, True, wy[0], el, gl, ws, trig_ready, False)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _synced_rates(ip, y, wy, n):
    """``wy[4]`` = the state with rates synchronised to the coordinates; the step's start state kept in ``wy[1]``."""
    prev = wy[1]
    yt = wy[4]
    b = o_glob(n)
    ny = y.shape[0]
    for a in range(ny):
        yt[a] = y[a]
    if wy[2, 0] == 1.0:
        for a in range(B_VX * n, B_VX * n + 3 * n):        # vx, vy, omega
            yt[a] = y[a] + 0.5 * (y[a] - prev[a])
        for a in range(b + S_PULLEY_RATE, b + S_PULLEY_RATE + 2):
            yt[a] = y[a] + 0.5 * (y[a] - prev[a])
        if ip[I_SHEAVE] == SHEAVE_PRESSURE:
            for a in range(b + S_SHEAVE_RATE, b + S_SHEAVE_RATE + 2):
                yt[a] = y[a] + 0.5 * (y[a] - prev[a])
    for a in range(ny):
        prev[a] = y[a]
    wy[2, 0] = 1.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _add_stick_springs(p, free, y, mode, el, D, R, dt, n):
    """Tangential stick springs of the stuck elastoplastic contacts, linearly implicit (diagonal blocks).

    With ``J_p`` the 2x3 map from the element rates to the slip ``(u_c, u_g)`` and the stick
    force ``F_t = -k_t z - c_t u``, backward Euler on the spring (``z_{n+1} = z_n + h u_{n+1}``,
    the pulley and sheave rates explicit) adds ``(h c_t + h^2 k_t) J_p^T J_p`` to the element's
    block and ``-h^2 k_t J_p^T u_n`` to its right-hand side.  Slipping contacts carry a force of
    fixed size: no stiffness, nothing to add.
    """
    kt = p[P_KT]
    ct = p[P_CT]
    cb = math.cos(p[P_BETA])
    a = dt * ct + dt * dt * kt
    hk = dt * dt * kt
    for i in range(n):
        if free[i] == 0 or el[i, E_INC] == 0.0 or mode[i] != MODE_STICK:
            continue
        etx = el[i, E_ETX]
        ety = el[i, E_ETY]
        erx = ety
        ery = -etx
        lx = el[i, E_LX]
        ly = el[i, E_LY]
        j0 = (etx, ety, -ly * etx + lx * ety)
        j1 = (cb * erx, cb * ery, cb * (-ly * erx + lx * ery))
        uc = el[i, E_UC]
        ug = el[i, E_UG]
        for r in range(3):
            R[i, r, 0] -= hk * (j0[r] * uc + j1[r] * ug)
            for c in range(3):
                D[i, r, c] += a * (j0[r] * j0[c] + j1[r] * j1[c])


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _add_joint_side(D, R, k, sign, lx, ly, w0, w1, alpha, hk):
    """One element's share of a joint in the implicit system, ``J_k = sign [[1, 0, -ly], [0, 1, lx]]``."""
    R[k, 0, 0] -= hk * sign * w0
    R[k, 1, 0] -= hk * sign * w1
    R[k, 2, 0] -= hk * sign * (-ly * w0 + lx * w1)
    D[k, 0, 0] += alpha
    D[k, 1, 1] += alpha
    D[k, 0, 2] -= alpha * ly
    D[k, 2, 0] -= alpha * ly
    D[k, 1, 2] += alpha * lx
    D[k, 2, 1] += alpha * lx
    D[k, 2, 2] += alpha * (lx * lx + ly * ly)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _inv3(a, out):
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    r = 1.0 / det
    out[0, 0] = c00 * r
    out[1, 0] = c01 * r
    out[2, 0] = c02 * r
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * r
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * r
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * r
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * r
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * r
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * r


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _solve_ring(D, E, Dinv, Lm, R, n, wk):
    """Solve the symmetric block-tridiagonal ring system in place: the solution overwrites ``R[:, :, 0]``.

    Blocks 0..n-2 form a block-tridiagonal ``T`` (off-diagonals ``E[k] = A_{k,k+1}``);
    element ``n-1`` is the border, coupled through ``G_0 = E[n-1]^T`` and ``G_{n-2} = E[n-2]``.
    ``T`` is factored once and applied to the right-hand side and the three columns of ``G``.
    ``wk`` is a (>= 5, 3, 3) scratch array (no allocation per step).
    """
    nb = n - 1
    # border coupling columns G into R[:, :, 1:4]
    for r in range(3):
        for c in range(3):
            R[0, r, 1 + c] += E[n - 1, c, r]
            R[nb - 1, r, 1 + c] += E[nb - 1, r, c]
    tmp = wk[2]
    _inv3(D[0], Dinv[0])
    for k in range(1, nb):
        # L_k = E_{k-1}^T Dinv_{k-1};  Dt_k = D_k - L_k E_{k-1}
        for r in range(3):
            for c in range(3):
                s = 0.0
                for q in range(3):
                    s += E[k - 1, q, r] * Dinv[k - 1, q, c]
                Lm[k, r, c] = s
        for r in range(3):
            for c in range(3):
                s = D[k, r, c]
                for q in range(3):
                    s -= Lm[k, r, q] * E[k - 1, q, c]
                tmp[r, c] = s
        _inv3(tmp, Dinv[k])
    # forward substitution z_k = R_k - L_k z_{k-1}
    for k in range(1, nb):
        for c in range(4):
            z0 = R[k - 1, 0, c]
            z1 = R[k - 1, 1, c]
            z2 = R[k - 1, 2, c]
            for r in range(3):
                R[k, r, c] -= Lm[k, r, 0] * z0 + Lm[k, r, 1] * z1 + Lm[k, r, 2] * z2
    # back substitution X_k = Dinv_k (z_k - E_k X_{k+1})
    for k in range(nb - 1, -1, -1):
        for c in range(4):
            t0 = R[k, 0, c]
            t1 = R[k, 1, c]
            t2 = R[k, 2, c]
            if k < nb - 1:
                x0 = R[k + 1, 0, c]
                x1 = R[k + 1, 1, c]
                x2 = R[k + 1, 2, c]
                t0 -= E[k, 0, 0] * x0 + E[k, 0, 1] * x1 + E[k, 0, 2] * x2
                t1 -= E[k, 1, 0] * x0 + E[k, 1, 1] * x1 + E[k, 1, 2] * x2
                t2 -= E[k, 2, 0] * x0 + E[k, 2, 1] * x1 + E[k, 2, 2] * x2
            for r in range(3):
                R[k, r, c] = Dinv[k, r, 0] * t0 + Dinv[k, r, 1] * t1 + Dinv[k, r, 2] * t2
    # Schur complement of the border: S = D_b - G^T X_G, t = r_b - G^T X_r
    for r in range(3):
        for c in range(3):
            s = D[nb, r, c]
            for q in range(3):
                s -= E[n - 1, r, q] * R[0, q, 1 + c] + E[nb - 1, q, r] * R[nb - 1, q, 1 + c]
            tmp[r, c] = s
    tb = wk[3, 0]
    for r in range(3):
        s = R[nb, r, 0]
        for q in range(3):
            s -= E[n - 1, r, q] * R[0, q, 0] + E[nb - 1, q, r] * R[nb - 1, q, 0]
        tb[r] = s
    sinv = wk[4]
    _inv3(tmp, sinv)
    xb0 = sinv[0, 0] * tb[0] + sinv[0, 1] * tb[1] + sinv[0, 2] * tb[2]
    xb1 = sinv[1, 0] * tb[0] + sinv[1, 1] * tb[1] + sinv[1, 2] * tb[2]
    xb2 = sinv[2, 0] * tb[0] + sinv[2, 1] * tb[1] + sinv[2, 2] * tb[2]
    for k in range(nb):
        for r in range(3):
            R[k, r, 0] -= R[k, r, 1] * xb0 + R[k, r, 2] * xb1 + R[k, r, 3] * xb2
    R[nb, 0, 0] = xb0
    R[nb, 1, 0] = xb1
    R[nb, 2, 0] = xb2


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def joint_views(wb, wr):
    """The joint-space solve's views of the block workspaces ``wb`` (4, n, 3, 3) and ``wr`` (n, 3, 4): (4, n, 9) and
    (n, 12).  ``advance`` makes them once per call (a reshape is a call into numba's runtime, ~25 ns: ten a step
    were 2 % of it); ``kernel.profile`` gives the same views to the stages it times."""
    n = wr.shape[0]
    return wb.reshape(wb.shape[0], n, 9), wr.reshape(n, 12)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", nogil=True)
def advance(p, ip, free, ext, y, mode, u, method, dt, n_steps, el, gl, ws, wy, el_s, gl_s, wb, wr, wk):
    """Advance the state ``(y, mode)`` in place by ``n_steps`` fixed steps of size ``dt``.

    Returns the number of steps taken: fewer than ``n_steps`` if the state stopped
    being finite (the caller reports it as a divergence).  Runs without the GIL (it touches
    only its arrays), so another Python thread (the ROS node's publisher) runs meanwhile.
    """
    n = free.shape[0]
    oacc = o_acc(n)
    wj, wrj = joint_views(wb, wr)
    done = 0
    trig = False           # ws holds the rotations of y (left there by the exact anchor drift)
    for _ in range(n_steps):
        if method == METHOD_RK4:
            _rk4_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, el_s, gl_s)
        elif method == METHOD_LINEAR_IMPLICIT:
            _linear_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, wb, wr, wk, wj, wrj, False, False)
        elif method == METHOD_LINEAR_IMPLICIT_STICK:
            _linear_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, wb, wr, wk, wj, wrj, True, False)
        elif method == METHOD_LINEAR_IMPLICIT_SYNCED:
            _linear_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, wb, wr, wk, wj, wrj, False, True)
        elif method == METHOD_LINEAR_IMPLICIT_2:
            _linear_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, wb, wr, wk, wj, wrj, False, True,
                                  LI2_RHO_INF, trig)
            trig = True
        elif method == METHOD_LINEAR_IMPLICIT_2D:
            _linear_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy, wb, wr, wk, wj, wrj, False, True,
                                  LI2D_RHO_INF, trig)
            trig = True
        else:
            _semi_implicit_step(p, ip, free, ext, y, mode, u, dt, el, gl, ws, wy)
        _post_step(p, ip, y, mode, el, n)
        # energies sum every coordinate and rate of the step's start state: a NaN anywhere shows here;
        # a finite blow-up shows as a mean element speed no chain drive reaches
        if not (math.isfinite(gl[G_E_KIN]) and math.isfinite(gl[G_E_POT])) or gl[G_V_CHAIN] > V_CHAIN_DIVERGED:
            break
        done += 1
    # the power outputs are the rates the accumulators grew at over the last step (the forces the
    # step used: synchronised rates, RK4's stage mean), not a re-evaluation at the returned state
    if done > 0:
        step_power_rates(method, wy, oacc)
    deriv(p, ip, free, ext, y, mode, u, False, wy[5], el, gl, ws, trig)
    if done > 0:
        for k in range(NACC):
            gl[_G_POWER_OF_ACC[k]] = wy[4, oacc + k]
    return done


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def step_power_rates(method, wy, oacc):
    """Rate of each energy accumulator over the step just taken, into ``wy[4, oacc:oacc + NACC]``.

    RK4 adds ``h (k1 + 2 k2 + 2 k3 + k4) / 6``; every other method ``h k1`` (its force evaluation).
    ``wy[4]`` is scratch between steps (RK4's stage state, the synchronised rates).
    """
    for k in range(NACC):
        a = oacc + k
        if method == METHOD_RK4:
            wy[4, a] = (wy[0, a] + 2.0 * wy[1, a] + 2.0 * wy[2, a] + wy[3, a]) / 6.0
        else:
            wy[4, a] = wy[0, a]

