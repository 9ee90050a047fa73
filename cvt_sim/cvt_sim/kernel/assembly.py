"""Assembly of the equations of motion: ``dy/dt = f(model, y, u)`` (thesis "Formulation of Equations").

Stages, in order: element kinematics -> joint forces (joints.py) -> contact
detection and normal forces (contact.py) -> friction (friction.py, needs the
non-friction forces for ``leine``/``karnopp``) -> pulleys, sheaves, energy
rates.  One pass per stage, no allocation; every output of model-spec §9 is
written into ``el`` (per element) and ``gl`` (global) as a by-product.

Sign conventions (model-spec §1): everything here is z-up; the drive is clockwise
(``omega_z < 0``); inputs ``u`` are drive-positive and converted here.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .util import FASTMATH
from .util import norm2 as _norm2

from .contact import face_normal_force, groove_approach
from .friction import friction_force
from .joints import joint_force, joint_levers
from .layout import (
    DRIVE_SPEED, E_DELTA, E_ETX, E_ETY, E_FCIRC, E_FN, E_FRAD, E_FTC, E_FTG, E_INC, E_JFX, E_JFY,
    E_LX, E_LY, E_PULLEY, E_RHO, E_SLIP, E_STICK, E_TENSION, E_UC, E_UG, FRICTION_KARNOPP,
    FRICTION_LEINE, G_CLAMP_P, G_CLAMP_S, G_E_KIN, G_E_POT, G_N_CONTACT_P, G_N_CONTACT_S, G_P_BEARING,
    G_P_DAMP_CONTACT, G_P_DAMP_JOINT, G_P_FRICTION, G_P_IN, G_P_OUT, G_P_PRESSURE, G_P_SHEAVE, G_P_STICK,
    G_TQ_APPLIED_P, G_TQ_APPLIED_S, G_TQ_CHAIN_P, G_TQ_CHAIN_S, G_V_CHAIN, G_VGRADV, I_CONTACT,
    I_CONTACT_ON, I_FRICTION, I_OPEN, I_PULLEY_KINEMATIC, I_SHEAVE, I_SHEAVE_HOLD, MODE_FREE, MODE_STICK, MODE_TRANSITION, NEL, P_AP, P_AS,
    P_AX, P_AY, P_BETA, P_BP, P_BX, P_BY, P_C, P_CD, P_CN, P_CS, P_CT, P_CX, P_CY, P_DV, P_I, P_JP,
    P_K, P_KH, P_KI, P_KLIN, P_KPIN, P_KSTOP, P_KT, P_KW, P_M, P_MS, P_MUD, P_MUS, P_RB, P_TAUS, P_W,
    P_Z0REF, P_ZMAX, P_ZMIN, SHEAVE_PRESSURE, U_MODE_PRIMARY, U_MODE_SECONDARY, U_P_PRIMARY,
    U_P_SECONDARY, U_T_IN, U_T_LOAD, U_W_PRIMARY, U_W_SECONDARY,
)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def applied_pulley_torque(k, omega_z, pi_int, u, kw, ki):
    """z-up torque applied to pulley ``k`` (0 primary, 1 secondary) and the speed error (speed mode).

    Torque mode: primary ``T_z = -T_in``, secondary ``T_z = +T_load``.  Speed mode: a PI
    loop on the drive-positive speed ``-omega_z`` applies ``T_drive = kw e + ki int(e)``
    in the drive direction (``T_z = -T_drive``).
    """
    if k == 0:
        mode = u[U_MODE_PRIMARY]
        w_set = u[U_W_PRIMARY]
        t_cmd = -u[U_T_IN]
    else:
        mode = u[U_MODE_SECONDARY]
        w_set = u[U_W_SECONDARY]
        t_cmd = u[U_T_LOAD]
    if mode == DRIVE_SPEED:
        e = w_set + omega_z
        return -(kw * e + ki * pi_int), e
    return t_cmd, 0.0


@njit(cache=True, fastmath=FASTMATH, inline="always")
def stop_force(z, zmin, zmax, kstop):
    """End-stop force on the sheave travel and its stored energy."""
    if z < zmin:
        d = zmin - z
        return kstop * d, 0.5 * kstop * d * d
    if z > zmax:
        d = z - zmax
        return -kstop * d, 0.5 * kstop * d * d
    return 0.0, 0.0


@njit(cache=True, fastmath=FASTMATH)
def _pulley_accel_with_stuck_pins(ws, el, mode, decide, law_f, n, sin_b, z0dd0, z0dd1, tnet0, tnet1, jp,
                                  mus, mud, dv, taus):
    """Angular accelerations of the two pulleys with the pins that stick to them (``leine``/``karnopp``).

    A stuck pin's friction force is ``F = F0 + omega_dot rho G^-1 e_c`` (``F0`` the force that stops its
    slip on a pulley that does not accelerate, ``e_c`` the circumferential direction), so the pulley
    and its stuck pins accelerate together:
    ``omega_dot = (T_net - sum_stuck rho F0_c - sum_other rho F_c) / (J + sum_stuck rho^2 (G^-1)_cc)``.
    Pins in the stick band count as stuck; the others carry their slip (or frozen transition) force.
    A stuck candidate that then exceeds its cap makes this an estimate (its force is capped in pass 2).
    """
    num0 = tnet0
    num1 = tnet1
    den0 = jp
    den1 = jp
    for i in range(n):
        if el[i, E_INC] == 0.0:
            continue
        k = int(el[i, E_PULLEY]) - 1
        n_tot = el[i, E_FN]
        uc = el[i, E_UC]
        ug = el[i, E_UG]
        rho = el[i, E_RHO]
        g11 = ws[i, 11]
        g12 = ws[i, 12]
        g22 = ws[i, 13]
        det = g11 * g22 - g12 * g12
        if det <= 0.0 or n_tot <= 0.0:
            continue
        ac = ws[i, 9]
        ag = ws[i, 10] - (z0dd1 if k == 1 else z0dd0) * sin_b
        f0c = (g22 * (-ac) - g12 * (-ag)) / det
        f0g = (g11 * (-ag) - g12 * (-ac)) / det
        v = _norm2(uc, ug)
        if law_f == FRICTION_LEINE and not decide and mode[i] != MODE_FREE:
            cand = mode[i] == MODE_STICK
            if mode[i] == MODE_TRANSITION:
                m0 = _norm2(f0c, f0g)
                fc = mus * n_tot * f0c / m0 if m0 > 0.0 else 0.0
            else:
                fc = -mud * n_tot * uc / v if v > 0.0 else 0.0
        else:
            cand = v < dv if law_f == FRICTION_KARNOPP else v <= dv
            fc = -mud * n_tot * uc / v if v > 0.0 else 0.0
        if cand:
            if law_f == FRICTION_LEINE:
                f0c -= (g22 * uc - g12 * ug) / (det * taus)
            fc = f0c
            s = rho * rho * g22 / det
            if k == 0:
                den0 += s
            else:
                den1 += s
        if k == 0:
            num0 -= rho * fc
        else:
            num1 -= rho * fc
    return num0 / den0, num1 / den1


@njit(cache=True, fastmath=FASTMATH)
def deriv(p, ip, free, ext, y, mode, u, decide, dy, el, gl, ws):
    """Evaluate ``dy = f(y)`` and every per-step output.

    Parameters
    ----------
    p, ip, free, ext : packed model arrays (see ``kernel.layout``).
    y : float64[NY] state; ``mode`` : int64[N] friction mode per contact (updated when ``decide``).
    u : float64[NU] inputs.  ``decide`` : bool, decide the ``leine`` mode from this state.
    dy : float64[NY] output derivative.  ``el`` : float64[N, NEL], ``gl`` : float64[NG] outputs.
    ws : float64[N, NWS] workspace (cos, sin, force x, force y, moment z, then the joint lever arms
         ``R_i b`` and ``R_{i+1} a`` of joint ``i`` -- used by the linearly implicit step).
    """
    n = free.shape[0]
    oth = 2 * n
    ovx = 3 * n
    ovy = 4 * n
    oom = 5 * n
    b = 6 * n
    oanc = b + 10
    oacc = oanc + 2 * n

    m = p[P_M]
    inertia = p[P_I]
    k_j = p[P_K]
    c_j = p[P_C]
    rb = p[P_RB]
    ax0 = p[P_AX]
    ay0 = p[P_AY]
    bx0 = p[P_BX]
    by0 = p[P_BY]

    for i in range(n):
        th = y[oth + i]
        ws[i, 0] = math.cos(th)
        ws[i, 1] = math.sin(th)
        ws[i, 2] = ext[i, 0]
        ws[i, 3] = ext[i, 1]
        ws[i, 4] = ext[i, 2]
        for f in range(NEL):
            el[i, f] = 0.0

    # ---- joints ---------------------------------------------------------------
    nj = n - 1 if ip[I_OPEN] != 0 else n
    e_pot = 0.0
    p_damp_j = 0.0
    for i in range(nj):
        j = i + 1
        if j == n:
            j = 0
        bwx, bwy, awx, awy, phi = joint_levers(y[oth + i], ws[i, 0], ws[i, 1], y[oth + j], ws[j, 0], ws[j, 1],
                                               ax0, ay0, bx0, by0, rb)
        fx, fy, sx, sy, sdx, sdy = joint_force(y[i], y[n + i], y[ovx + i], y[ovy + i], y[oom + i],
                                               y[j], y[n + j], y[ovx + j], y[ovy + j], y[oom + j],
                                               bwx, bwy, awx, awy, k_j, c_j)
        ws[i, 2] += fx
        ws[i, 3] += fy
        ws[i, 4] += bwx * fy - bwy * fx
        ws[j, 2] -= fx
        ws[j, 3] -= fy
        ws[j, 4] -= awx * fy - awy * fx
        ws[i, 5] = bwx
        ws[i, 6] = bwy
        ws[i, 7] = awx
        ws[i, 8] = awy
        e_pot += 0.5 * k_j * (sx * sx + sy * sy)
        p_damp_j += c_j * (sdx * sdx + sdy * sdy)
        dcx = y[j] - y[i]
        dcy = y[n + j] - y[n + i]
        lc = _norm2(dcx, dcy)
        el[i, E_JFX] = fx
        el[i, E_JFY] = fy
        if lc > 0.0:
            el[i, E_TENSION] = (fx * dcx + fy * dcy) / lc

    # ---- pulleys: applied torques (needed by the friction laws) ---------------
    kw = p[P_KW]
    ki = p[P_KI]
    jp = p[P_JP]
    bp = p[P_BP]
    kinematic = ip[I_PULLEY_KINEMATIC] != 0
    om_p0 = y[b + 2]
    om_p1 = y[b + 3]
    t_app0, e0 = applied_pulley_torque(0, om_p0, y[b + 8], u, kw, ki)
    t_app1, e1 = applied_pulley_torque(1, om_p1, y[b + 9], u, kw, ki)

    # ---- pin-sheave contact and friction --------------------------------------
    beta = p[P_BETA]
    sin_b = math.sin(beta)
    cos_b = math.cos(beta)
    tan_b = sin_b / cos_b
    w = p[P_W]
    half_cd = 0.5 * p[P_CD]
    law_c = ip[I_CONTACT]
    law_f = ip[I_FRICTION]
    k_lin = p[P_KLIN]
    kappa = p[P_KH]
    k_pin = p[P_KPIN]
    c_n = p[P_CN]
    mus = p[P_MUS]
    mud = p[P_MUD]
    dv = p[P_DV]
    taus = p[P_TAUS]
    kt = p[P_KT]
    ct = p[P_CT]
    cx0 = p[P_CX]
    cy0 = p[P_CY]
    z0ref = p[P_Z0REF]
    pressure_mode = ip[I_SHEAVE] == SHEAVE_PRESSURE
    zs0 = y[b + 4]
    zs1 = y[b + 5]
    zd0 = y[b + 6] if pressure_mode else 0.0
    zd1 = y[b + 7] if pressure_mode else 0.0
    need_g = law_f == FRICTION_LEINE or law_f == FRICTION_KARNOPP
    k13 = np.cbrt(kappa)
    k23 = k13 * k13

    tq0 = 0.0
    tq1 = 0.0
    clamp0 = 0.0
    clamp1 = 0.0
    nc0 = 0.0
    nc1 = 0.0
    p_fric = 0.0
    p_stick = 0.0
    p_damp_c = 0.0
    contact_on = ip[I_CONTACT_ON] != 0
    # pass 1: contact geometry, normal forces and the wedge push; for the stick laws the pin
    # point's relative acceleration under every non-friction force (``ws[:, 9:11]``) and its
    # effective inverse mass without the pulley (``ws[:, 11:14]``)
    for i in range(n):
        dy[oanc + 2 * i] = 0.0
        dy[oanc + 2 * i + 1] = 0.0
        if not contact_on:
            continue
        c = ws[i, 0]
        s = ws[i, 1]
        lx = c * cx0 - s * cy0
        ly = s * cx0 + c * cy0
        px = y[i] + lx
        py = y[n + i] + ly
        if px >= 0.0:
            k = 1
            dx = px - half_cd
            om_k = om_p1
            z0 = z0ref + 0.5 * zs1
            z0d = 0.5 * zd1
        else:
            k = 0
            dx = px + half_cd
            om_k = om_p0
            z0 = z0ref + 0.5 * zs0
            z0d = 0.5 * zd0
        rho = _norm2(dx, py)
        if rho <= 0.0:
            mode[i] = MODE_FREE
            continue
        erx = dx / rho
        ery = py / rho
        etx = -ery
        ety = erx
        om = y[oom + i]
        vpx = y[ovx + i] - om * ly
        vpy = y[ovy + i] + om * lx
        rhod = erx * vpx + ery * vpy
        delta, drate = groove_approach(rho, rhod, z0, z0d, w, tan_b, sin_b, cos_b)
        if delta <= 0.0:
            mode[i] = MODE_FREE
            continue
        fn, fel, uel = face_normal_force(law_c, delta, drate, k_lin, kappa, k_pin, c_n, k13, k23)
        n_tot = 2.0 * fn
        vt = etx * vpx + ety * vpy
        uc = vt - om_k * rho
        ug = rhod * cos_b - z0d * sin_b
        fr_n = n_tot * sin_b        # in-plane push of the wedge, along +e_r
        if need_g:
            fxn = ws[i, 2] + fr_n * erx
            fyn = ws[i, 3] + fr_n * ery
            tzn = ws[i, 4] + lx * fr_n * ery - ly * fr_n * erx
            alpha = tzn / inertia
            apx = fxn / m - alpha * ly - om * om * lx
            apy = fyn / m + alpha * lx - om * om * ly
            # time derivative of the slip (uc, ug) in the frame turning with the pin about the
            # pulley axis: centripetal term in the generatrix, Coriolis terms in the circumferential
            # component; the pulley's and the sheave's accelerations enter in pass 2
            ws[i, 9] = etx * apx + ety * apy - vt * rhod / rho - om_k * rhod
            ws[i, 10] = cos_b * (erx * apx + ery * apy + vt * vt / rho)
            lt = -ly * etx + lx * ety
            lr = -ly * erx + lx * ery
            ws[i, 11] = 1.0 / m + lt * lt / inertia
            ws[i, 12] = cos_b * lt * lr / inertia
            ws[i, 13] = cos_b * cos_b * (1.0 / m + lr * lr / inertia)
        ws[i, 2] += fr_n * erx
        ws[i, 3] += fr_n * ery
        ws[i, 4] += lx * fr_n * ery - ly * fr_n * erx
        if k == 0:
            clamp0 += fn * cos_b
            nc0 += 1.0
        else:
            clamp1 += fn * cos_b
            nc1 += 1.0
        p_damp_c += 2.0 * (fn - fel) * drate
        e_pot += 2.0 * uel
        el[i, E_FN] = n_tot
        el[i, E_PULLEY] = k + 1
        el[i, E_UC] = uc
        el[i, E_UG] = ug
        el[i, E_ETX] = etx
        el[i, E_ETY] = ety
        el[i, E_LX] = lx
        el[i, E_LY] = ly
        el[i, E_RHO] = rho
        el[i, E_DELTA] = delta
        el[i, E_SLIP] = _norm2(uc, ug)
        el[i, E_INC] = 1.0

    # accelerations of the pulleys and half-gaps seen by the stick laws (their frame moves with both)
    omd0 = 0.0
    omd1 = 0.0
    z0dd0 = 0.0
    z0dd1 = 0.0
    if need_g and contact_on:
        if pressure_mode:
            # sheave acceleration from the normal clamp forces (the generatrix friction's share,
            # -fg sin(beta)/2 per face on a 1.5 kg sheave, is left out: < 1e-3 of the pin's own term)
            hold = ip[I_SHEAVE_HOLD]
            if not hold & 1:
                fs0, _ = stop_force(zs0, p[P_ZMIN], p[P_ZMAX], p[P_KSTOP])
                z0dd0 = 0.5 * (clamp0 - u[U_P_PRIMARY] * p[P_AP] - p[P_CS] * zd0 + fs0) / p[P_MS]
            if not hold & 2:
                fs1, _ = stop_force(zs1, p[P_ZMIN], p[P_ZMAX], p[P_KSTOP])
                z0dd1 = 0.5 * (clamp1 - u[U_P_SECONDARY] * p[P_AS] - p[P_CS] * zd1 + fs1) / p[P_MS]
        if not kinematic:
            omd0, omd1 = _pulley_accel_with_stuck_pins(ws, el, mode, decide, law_f, n, sin_b, z0dd0, z0dd1,
                                                       t_app0 - bp * om_p0, t_app1 - bp * om_p1, jp,
                                                       mus, mud, dv, taus)

    # pass 2: friction, and the forces and torques it adds
    for i in range(n):
        if el[i, E_INC] == 0.0:
            continue
        k = int(el[i, E_PULLEY]) - 1
        n_tot = el[i, E_FN]
        uc = el[i, E_UC]
        ug = el[i, E_UG]
        rho = el[i, E_RHO]
        etx = el[i, E_ETX]
        ety = el[i, E_ETY]
        erx = ety
        ery = -etx
        lx = el[i, E_LX]
        ly = el[i, E_LY]
        ac = 0.0
        ag = 0.0
        g11 = 0.0
        g12 = 0.0
        g22 = 0.0
        if need_g:
            ac = ws[i, 9] - (omd1 if k == 1 else omd0) * rho
            ag = ws[i, 10] - (z0dd1 if k == 1 else z0dd0) * sin_b
            g11 = ws[i, 11]
            g12 = ws[i, 12]
            g22 = ws[i, 13]
        fc, fg, md = friction_force(law_f, mode[i], decide, uc, ug, n_tot, ac, ag, g11, g12, g22,
                                    y[oanc + 2 * i], y[oanc + 2 * i + 1], mus, mud, dv, taus, kt, ct)
        mode[i] = md
        fgr = fg * cos_b
        fx = fgr * erx + fc * etx
        fy = fgr * ery + fc * ety
        ws[i, 2] += fx
        ws[i, 3] += fy
        ws[i, 4] += lx * fy - ly * fx
        if k == 0:
            tq0 -= rho * fc
            clamp0 -= 0.5 * fg * sin_b
        else:
            tq1 -= rho * fc
            clamp1 -= 0.5 * fg * sin_b
        p_fric -= fc * uc + fg * ug
        if md == MODE_STICK:
            p_stick -= fc * uc + fg * ug
        dy[oanc + 2 * i] = uc
        dy[oanc + 2 * i + 1] = ug
        el[i, E_FCIRC] = fc
        el[i, E_FRAD] = n_tot * sin_b + fgr
        el[i, E_STICK] = md
        el[i, E_FTC] = fc
        el[i, E_FTG] = fg

    # ---- element accelerations -------------------------------------------------
    e_kin = 0.0
    vgradv = 0.0
    vsum = 0.0
    for i in range(n):
        vx = y[ovx + i]
        vy = y[ovy + i]
        om = y[oom + i]
        vsum += _norm2(vx, vy)
        if free[i] != 0:
            dy[i] = vx
            dy[n + i] = vy
            dy[oth + i] = om
            dy[ovx + i] = ws[i, 2] / m
            dy[ovy + i] = ws[i, 3] / m
            dy[oom + i] = ws[i, 4] / inertia
            e_kin += 0.5 * (m * (vx * vx + vy * vy) + inertia * om * om)
            vgradv -= ws[i, 2] * vx + ws[i, 3] * vy + ws[i, 4] * om
        else:
            dy[i] = 0.0
            dy[n + i] = 0.0
            dy[oth + i] = 0.0
            dy[ovx + i] = 0.0
            dy[ovy + i] = 0.0
            dy[oom + i] = 0.0

    # ---- pulleys ---------------------------------------------------------------
    dy[b] = om_p0
    dy[b + 1] = om_p1
    if kinematic:
        dy[b + 2] = 0.0
        dy[b + 3] = 0.0
    else:
        dy[b + 2] = (t_app0 + tq0 - bp * om_p0) / jp
        dy[b + 3] = (t_app1 + tq1 - bp * om_p1) / jp
        e_kin += 0.5 * jp * (om_p0 * om_p0 + om_p1 * om_p1)
        vgradv -= tq0 * om_p0 + tq1 * om_p1
    dy[b + 8] = e0
    dy[b + 9] = e1

    # ---- sheaves ---------------------------------------------------------------
    p_press = 0.0
    p_sheave = 0.0
    if pressure_mode:
        ms = p[P_MS]
        cs = p[P_CS]
        fs0, us0 = stop_force(zs0, p[P_ZMIN], p[P_ZMAX], p[P_KSTOP])
        fs1, us1 = stop_force(zs1, p[P_ZMIN], p[P_ZMAX], p[P_KSTOP])
        fp0 = u[U_P_PRIMARY] * p[P_AP]
        fp1 = u[U_P_SECONDARY] * p[P_AS]
        dy[b + 4] = zd0
        dy[b + 5] = zd1
        dy[b + 6] = (clamp0 - fp0 - cs * zd0 + fs0) / ms
        dy[b + 7] = (clamp1 - fp1 - cs * zd1 + fs1) / ms
        hold = ip[I_SHEAVE_HOLD]
        if hold & 1:
            dy[b + 4] = 0.0
            dy[b + 6] = 0.0
        if hold & 2:
            dy[b + 5] = 0.0
            dy[b + 7] = 0.0
        e_kin += 0.5 * ms * (zd0 * zd0 + zd1 * zd1)
        e_pot += us0 + us1
        p_press = -(fp0 * zd0 + fp1 * zd1)
        p_sheave = cs * (zd0 * zd0 + zd1 * zd1)
        vgradv -= (clamp0 + fs0) * zd0 + (clamp1 + fs1) * zd1
    else:
        dy[b + 4] = 0.0
        dy[b + 5] = 0.0
        dy[b + 6] = 0.0
        dy[b + 7] = 0.0

    # ---- energy rates (integrated in the state) --------------------------------
    p_in = t_app0 * om_p0
    p_out = -t_app1 * om_p1
    p_bear = 0.0 if kinematic else bp * (om_p0 * om_p0 + om_p1 * om_p1)
    dy[oacc + 0] = p_in
    dy[oacc + 1] = p_out
    dy[oacc + 2] = p_press
    dy[oacc + 3] = p_fric
    dy[oacc + 4] = p_damp_j
    dy[oacc + 5] = p_damp_c
    dy[oacc + 6] = p_bear
    dy[oacc + 7] = p_sheave
    dy[oacc + 8] = p_stick

    gl[G_TQ_CHAIN_P] = tq0
    gl[G_TQ_CHAIN_S] = tq1
    gl[G_TQ_APPLIED_P] = t_app0
    gl[G_TQ_APPLIED_S] = t_app1
    gl[G_CLAMP_P] = clamp0
    gl[G_CLAMP_S] = clamp1
    gl[G_P_IN] = p_in
    gl[G_P_OUT] = p_out
    gl[G_P_PRESSURE] = p_press
    gl[G_P_FRICTION] = p_fric
    gl[G_P_DAMP_JOINT] = p_damp_j
    gl[G_P_DAMP_CONTACT] = p_damp_c
    gl[G_P_BEARING] = p_bear
    gl[G_P_SHEAVE] = p_sheave
    gl[G_P_STICK] = p_stick
    gl[G_E_KIN] = e_kin
    gl[G_E_POT] = e_pot
    gl[G_N_CONTACT_P] = nc0
    gl[G_N_CONTACT_S] = nc1
    gl[G_V_CHAIN] = vsum / n
    gl[G_VGRADV] = vgradv
