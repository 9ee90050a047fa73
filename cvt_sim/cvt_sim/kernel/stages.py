"""The stages of one force evaluation, in pipeline order (``assembly.deriv`` runs them).

kinematics -> joints -> contact -> friction -> bodies -> pulleys -> actuators -> sheaves -> energy

Every stage reads the model struct ``mk`` (:class:`kmodel.KernelModel`) and the state ``y``, and
writes into the workspace ``ws`` (float64[N, NWS], columns ``layout.W_*``: the force accumulators and
what later stages reuse), the per-element outputs ``el`` (``layout.E_*``) and its share of the
derivative ``dy``.  Scalars that several stages add to (potential energy, clamp forces, powers) pass
from stage to stage as arguments and return values, in one fixed order: the sums are the same
operations in the same order wherever a stage is called from.  Each stage is compiled inline into
``deriv`` (``inline="always"``: no call, no allocation) and can be called alone from Python on a
hand-made state (``tests/unit/test_kernel_stages.py``).

The point laws (joint spring-damper, groove approach, normal force, friction laws) live in
``joints``, ``contact`` and ``friction``; the stages loop them over the elements and assemble.
Sign conventions (model-spec §1): z-up; the drive is clockwise (``omega_z < 0``); inputs ``u`` are
drive-positive and converted here.
"""
from __future__ import annotations

import math

from numba import njit

from .contact import face_normal_force, groove_approach
from .friction import friction_force
from .joints import joint_force, joint_levers
from .layout import (
    B_OM, B_TH, B_VX, B_VY, B_Y, DRIVE_SPEED, E_DELTA, E_ETX, E_ETY, E_FCIRC, E_FN, E_FRAD, E_FTC, E_FTG,
    E_INC, E_JFX, E_JFY, E_LX, E_LY, E_PULLEY, E_RHO, E_SLIP, E_STICK, E_TENSION, E_UC, E_UG,
    FRICTION_KARNOPP, FRICTION_LEINE, G_CLAMP_P, G_CLAMP_S, G_E_KIN, G_E_POT, G_N_CONTACT_P,
    G_N_CONTACT_S, G_P_BEARING, G_P_DAMP_CONTACT, G_P_DAMP_JOINT, G_P_FRICTION, G_P_IN, G_P_OUT,
    G_P_PRESSURE, G_P_SHEAVE, G_P_STICK, G_TQ_APPLIED_P, G_TQ_APPLIED_S, G_TQ_CHAIN_P, G_TQ_CHAIN_S,
    G_V_CHAIN, G_VGRADV, MODE_FREE, MODE_STICK, MODE_TRANSITION, NEL, S_PI_INT, S_PULLEY_ANGLE,
    S_PULLEY_RATE, S_SHEAVE, S_SHEAVE_RATE, U_MODE_PRIMARY, U_MODE_SECONDARY, U_P_PRIMARY, U_P_SECONDARY,
    U_T_IN, U_T_LOAD, U_W_PRIMARY, U_W_SECONDARY, W_AC, W_AG, W_AWX, W_AWY, W_BWX, W_BWY, W_COS, W_FX,
    W_FY, W_G11, W_G12, W_G22, W_SIN, W_TZ, o_acc, o_anchor, o_glob,
    G_PC_P, G_PC_S, G_Q_P, G_Q_S, H_CYL, H_VALVE, HYD_IDEAL, NHYD, o_hyd,
)
from .actuator import valve_cylinder
from .util import FASTMATH, rotations_strided
from .util import norm2 as _norm2


# ---- kinematics ------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def kinematics(mk, y, ws, el, trig_ready=False, outputs=True):
    """Element rotations (``ws[:, W_COS/W_SIN]``, kept if ``trig_ready``), force accumulators set to the
    external loads, ``el`` cleared (without ``outputs``, only its contact flags ``E_INC``: see :func:`deriv
    <cvt_sim.kernel.assembly.deriv>`)."""
    n = mk.n
    oth = B_TH * n
    if not trig_ready:          # the same bits as the steppers' vectorised rotations (util.rotations)
        rotations_strided(y, oth, n, ws, W_COS, W_SIN)
    for i in range(n):
        ws[i, W_FX] = mk.ext[i, 0]
        ws[i, W_FY] = mk.ext[i, 1]
        ws[i, W_TZ] = mk.ext[i, 2]
        if outputs:
            for f in range(NEL):
                el[i, f] = 0.0
        else:
            el[i, E_INC] = 0.0


# ---- joints ----------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def joints(mk, y, ws, el, outputs=True):
    """Joint spring-dampers (model-spec §3): forces and moments on both elements of every joint.

    Adds to the force accumulators, stores the lever arms (``W_BWX..W_AWY``) for the implicit step,
    writes tension and joint force to ``el`` (if ``outputs``).  Returns ``(e_pot, p_damp_joint)``: the joints' stored
    energy and damping power.
    """
    n = mk.n
    oth = B_TH * n
    ovx = B_VX * n
    ovy = B_VY * n
    oom = B_OM * n
    k_j = mk.k_joint
    c_j = mk.c_joint
    e_pot = 0.0
    p_damp_j = 0.0
    for i in range(mk.n_joints):
        j = i + 1
        if j == n:
            j = 0
        bwx, bwy, awx, awy, phi = joint_levers(y[oth + i], ws[i, W_COS], ws[i, W_SIN], y[oth + j], ws[j, W_COS],
                                               ws[j, W_SIN], mk.ax0, mk.ay0, mk.bx0, mk.by0, mk.rb)
        fx, fy, sx, sy, sdx, sdy = joint_force(y[i], y[B_Y * n + i], y[ovx + i], y[ovy + i], y[oom + i],
                                               y[j], y[B_Y * n + j], y[ovx + j], y[ovy + j], y[oom + j],
                                               bwx, bwy, awx, awy, k_j, c_j)
        ws[i, W_FX] += fx
        ws[i, W_FY] += fy
        ws[i, W_TZ] += bwx * fy - bwy * fx
        ws[j, W_FX] -= fx
        ws[j, W_FY] -= fy
        ws[j, W_TZ] -= awx * fy - awy * fx
        ws[i, W_BWX] = bwx
        ws[i, W_BWY] = bwy
        ws[i, W_AWX] = awx
        ws[i, W_AWY] = awy
        e_pot += 0.5 * k_j * (sx * sx + sy * sy)
        p_damp_j += c_j * (sdx * sdx + sdy * sdy)
        if not outputs:
            continue
        dcx = y[j] - y[i]
        dcy = y[B_Y * n + j] - y[B_Y * n + i]
        lc = _norm2(dcx, dcy)
        el[i, E_JFX] = fx
        el[i, E_JFY] = fy
        if lc > 0.0:
            el[i, E_TENSION] = (fx * dcx + fy * dcy) / lc
    return e_pot, p_damp_j


# ---- pulleys: applied torques ------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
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


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def pulley_drive(mk, y, u, om_p0, om_p1):
    """Applied torques of both pulleys at rates ``om_p0/1`` and their speed errors: ``(t_app0, e0, t_app1, e1)``."""
    b = o_glob(mk.n)
    t_app0, e0 = applied_pulley_torque(0, om_p0, y[b + S_PI_INT], u, mk.kw, mk.ki)
    t_app1, e1 = applied_pulley_torque(1, om_p1, y[b + S_PI_INT + 1], u, mk.kw, mk.ki)
    return t_app0, e0, t_app1, e1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def pulley_rates(mk, y):
    """Angular rates of both pulleys ``(om_p0, om_p1)`` [rad/s, z-up]."""
    b = o_glob(mk.n)
    return y[b + S_PULLEY_RATE], y[b + S_PULLEY_RATE + 1]


# ---- sheaves: travel, actuators ------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def stop_force(z, zmin, zmax, kstop):
    """End-stop force on the sheave travel and its stored energy."""
    if z < zmin:
        d = zmin - z
        return kstop * d, 0.5 * kstop * d * d
    if z > zmax:
        d = z - zmax
        return -kstop * d, 0.5 * kstop * d * d
    return 0.0, 0.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def sheave_motion(mk, y):
    """Travel and rate of both movable sheaves ``(zs0, zs1, zd0, zd1)``; the rates are 0 unless pressure-driven."""
    b = o_glob(mk.n)
    zs0 = y[b + S_SHEAVE]
    zs1 = y[b + S_SHEAVE + 1]
    zd0 = y[b + S_SHEAVE_RATE] if mk.pressure_mode else 0.0
    zd1 = y[b + S_SHEAVE_RATE + 1] if mk.pressure_mode else 0.0
    return zs0, zs1, zd0, zd1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def piston_forces(mk, y, u):
    """Axial force of each actuator on its movable sheave, pushing the halves together ``(fp0, fp1)`` [N].

    The one place the sheave stage (and the stick laws' sheave acceleration) take the clamping
    actuators' force from: the commanded pressure times the piston area (ideal source), or the
    cylinder pressure times it (valve mode, model-spec §11; no tension in the oil).
    """
    if mk.hyd == HYD_IDEAL:
        return u[U_P_PRIMARY] * mk.area_p, u[U_P_SECONDARY] * mk.area_s
    oh = o_hyd(mk.n) + H_CYL
    pc0 = y[oh]
    pc1 = y[oh + 1]
    return (mk.area_p * pc0 if pc0 > 0.0 else 0.0), (mk.area_s * pc1 if pc1 > 0.0 else 0.0)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def actuators(mk, y, u, dy, gl, zs0, zs1, zd0, zd1):
    """The actuator stage: piston forces ``(fp0, fp1)`` and the rates of the valve and cylinder pressures.

    Ideal source: the pressures are the commands (rates 0).  Valve mode (``kernel.actuator``): first-order
    valve, orifice-fed flow-limited filling, compressible cylinder; the flows go to ``gl[G_Q_P/S]``.
    """
    oh = o_hyd(mk.n)
    if mk.hyd == HYD_IDEAL or not mk.pressure_mode:
        for k in range(NHYD):
            dy[oh + k] = 0.0
        gl[G_Q_P] = 0.0
        gl[G_Q_S] = 0.0
        gl[G_PC_P] = u[U_P_PRIMARY]
        gl[G_PC_S] = u[U_P_SECONDARY]
        return piston_forces(mk, y, u)
    f0, dpv0, dpc0, q0 = valve_cylinder(u[U_P_PRIMARY], mk.area_p, zs0, zd0, y[oh + H_VALVE], y[oh + H_CYL],
                                        mk.two_pi_fv, mk.p_supply, mk.cd_av, mk.rho, mk.q_max, mk.dp_lam, mk.bulk,
                                        mk.v0, mk.zmax)
    f1, dpv1, dpc1, q1 = valve_cylinder(u[U_P_SECONDARY], mk.area_s, zs1, zd1, y[oh + H_VALVE + 1],
                                        y[oh + H_CYL + 1], mk.two_pi_fv, mk.p_supply, mk.cd_av, mk.rho, mk.q_max,
                                        mk.dp_lam, mk.bulk, mk.v0, mk.zmax)
    dy[oh + H_VALVE] = dpv0
    dy[oh + H_VALVE + 1] = dpv1
    dy[oh + H_CYL] = dpc0
    dy[oh + H_CYL + 1] = dpc1
    gl[G_Q_P] = q0
    gl[G_Q_S] = q1
    gl[G_PC_P] = y[oh + H_CYL]
    gl[G_PC_S] = y[oh + H_CYL + 1]
    return f0, f1


# ---- contact -----------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def contact(mk, y, mode, ws, el, dy, om_p0, om_p1, zs0, zs1, zd0, zd1, e_pot, outputs=True):
    """Pin-sheave contact (model-spec §4): detection, approach, normal force and the wedge's in-plane push.

    Adds the push to the force accumulators; for the stick laws stores the pin point's relative
    acceleration under every non-friction force (``W_AC, W_AG``) and its effective inverse mass
    without the pulley (``W_G11..W_G22``); writes the contact outputs to ``el`` (``E_INC = 1`` marks a
    contact; the approach and the slip speed only if ``outputs``) and zero anchor rates to ``dy``; frees (``MODE_FREE``) pins out of contact.  Returns
    ``(clamp0, clamp1, nc0, nc1, p_damp_contact, e_pot)``: the normal share of the clamp forces, the
    pins in contact per pulley, the contact damping power and ``e_pot`` plus the contacts' energy.
    """
    n = mk.n
    ovx = B_VX * n
    ovy = B_VY * n
    oom = B_OM * n
    b = o_glob(n)
    oanc = o_anchor(n)
    sin_b = mk.sin_b
    cos_b = mk.cos_b
    m = mk.m
    inertia = mk.inertia
    clamp0 = 0.0
    clamp1 = 0.0
    nc0 = 0.0
    nc1 = 0.0
    p_damp_c = 0.0
    for i in range(n):
        dy[oanc + 2 * i] = 0.0
        dy[oanc + 2 * i + 1] = 0.0
        if not mk.contact_on:
            continue
        c = ws[i, W_COS]
        s = ws[i, W_SIN]
        lx = c * mk.cx0 - s * mk.cy0
        ly = s * mk.cx0 + c * mk.cy0
        px = y[i] + lx
        py = y[B_Y * n + i] + ly
        if px >= 0.0:
            k = 1
            dx = px - mk.half_cd
            om_k = om_p1
            z0 = mk.z0ref + 0.5 * zs1
            z0d = 0.5 * zd1
        else:
            k = 0
            dx = px + mk.half_cd
            om_k = om_p0
            z0 = mk.z0ref + 0.5 * zs0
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
        delta, drate = groove_approach(rho, rhod, z0, z0d, mk.w, mk.tan_b, sin_b, cos_b)
        if delta <= 0.0:
            mode[i] = MODE_FREE
            continue
        fn, fel, uel = face_normal_force(mk.law_contact, delta, drate, mk.k_lin, mk.kappa, mk.k_pin, mk.c_n,
                                         mk.k13, mk.k23)
        n_tot = 2.0 * fn
        vt = etx * vpx + ety * vpy
        uc = vt - om_k * rho
        ug = rhod * cos_b - z0d * sin_b
        fr_n = n_tot * sin_b        # in-plane push of the wedge, along +e_r
        if mk.need_g:
            fxn = ws[i, W_FX] + fr_n * erx
            fyn = ws[i, W_FY] + fr_n * ery
            tzn = ws[i, W_TZ] + lx * fr_n * ery - ly * fr_n * erx
            alpha = tzn / inertia
            apx = fxn / m - alpha * ly - om * om * lx
            apy = fyn / m + alpha * lx - om * om * ly
            # time derivative of the slip (uc, ug) in the frame turning with the pin about the
            # pulley axis: centripetal term in the generatrix, Coriolis terms in the circumferential
            # component; the pulley's and the sheave's accelerations enter in the friction stage
            ws[i, W_AC] = etx * apx + ety * apy - vt * rhod / rho - om_k * rhod
            ws[i, W_AG] = cos_b * (erx * apx + ery * apy + vt * vt / rho)
            lt = -ly * etx + lx * ety
            lr = -ly * erx + lx * ery
            ws[i, W_G11] = 1.0 / m + lt * lt / inertia
            ws[i, W_G12] = cos_b * lt * lr / inertia
            ws[i, W_G22] = cos_b * cos_b * (1.0 / m + lr * lr / inertia)
        ws[i, W_FX] += fr_n * erx
        ws[i, W_FY] += fr_n * ery
        ws[i, W_TZ] += lx * fr_n * ery - ly * fr_n * erx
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
        el[i, E_INC] = 1.0
        if outputs:
            el[i, E_DELTA] = delta
            el[i, E_SLIP] = _norm2(uc, ug)
    return clamp0, clamp1, nc0, nc1, p_damp_c, e_pot


# ---- friction --------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _pulley_accel_with_stuck_pins(ws, el, mode, decide, law_f, n, sin_b, z0dd0, z0dd1, tnet0, tnet1, jp,
                                  mus, mud, dv, taus):
    """Angular accelerations of the two pulleys with the pins that stick to them (``leine``/``karnopp``).

    A stuck pin's friction force is ``F = F0 + omega_dot rho G^-1 e_c`` (``F0`` the force that stops its
    slip on a pulley that does not accelerate, ``e_c`` the circumferential direction), so the pulley
    and its stuck pins accelerate together:
    ``omega_dot = (T_net - sum_stuck rho F0_c - sum_other rho F_c) / (J + sum_stuck rho^2 (G^-1)_cc)``.
    Pins in the stick band count as stuck; the others carry their slip (or frozen transition) force.
    A stuck candidate that then exceeds its cap makes this an estimate (its force is capped afterwards).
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
        g11 = ws[i, W_G11]
        g12 = ws[i, W_G12]
        g22 = ws[i, W_G22]
        det = g11 * g22 - g12 * g12
        if det <= 0.0 or n_tot <= 0.0:
            continue
        ac = ws[i, W_AC]
        ag = ws[i, W_AG] - (z0dd1 if k == 1 else z0dd0) * sin_b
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


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def stick_frame_accel(mk, y, u, mode, decide, ws, el, om_p0, om_p1, zs0, zs1, zd0, zd1, clamp0, clamp1, t_app0,
                      t_app1):
    """Accelerations of the pulleys and half-gaps seen by the stick laws (their frame moves with both).

    Returns ``(omd0, omd1, z0dd0, z0dd1)``; zeros unless the friction law is ``leine`` or ``karnopp``.
    The sheave acceleration comes from the normal clamp forces (the generatrix friction's share,
    ``-fg sin(beta)/2`` per face on a 1.5 kg sheave, is left out: < 1e-3 of the pin's own term).
    """
    omd0 = 0.0
    omd1 = 0.0
    z0dd0 = 0.0
    z0dd1 = 0.0
    if mk.need_g and mk.contact_on:
        if mk.pressure_mode:
            fp0, fp1 = piston_forces(mk, y, u)
            if not mk.sheave_hold & 1:
                fs0, _ = stop_force(zs0, mk.zmin, mk.zmax, mk.kstop)
                z0dd0 = 0.5 * (clamp0 - fp0 - mk.cs * zd0 + fs0) / mk.ms
            if not mk.sheave_hold & 2:
                fs1, _ = stop_force(zs1, mk.zmin, mk.zmax, mk.kstop)
                z0dd1 = 0.5 * (clamp1 - fp1 - mk.cs * zd1 + fs1) / mk.ms
        if not mk.kinematic:
            omd0, omd1 = _pulley_accel_with_stuck_pins(ws, el, mode, decide, mk.law_friction, mk.n, mk.sin_b,
                                                       z0dd0, z0dd1, t_app0 - mk.bp * om_p0,
                                                       t_app1 - mk.bp * om_p1, mk.jp, mk.mus, mk.mud, mk.dv,
                                                       mk.taus)
    return omd0, omd1, z0dd0, z0dd1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def friction(mk, y, mode, decide, ws, el, dy, omd0, omd1, z0dd0, z0dd1, clamp0, clamp1, outputs=True):
    """Friction at every contact (model-spec §5) and the forces and torques it adds.

    ``mode`` is the friction mode frozen for the step, decided anew when ``decide``.  Adds the
    friction forces to the accumulators, writes the anchor rates (the slip) to ``dy`` and, if ``outputs``, the
    friction outputs to ``el``.  Returns
    ``(tq0, tq1, clamp0, clamp1, p_friction, p_stick)``: the chain torques on the pulleys, the clamp
    forces with the generatrix friction's share added, the friction power and its stuck part.
    """
    n = mk.n
    oanc = o_anchor(n)
    sin_b = mk.sin_b
    cos_b = mk.cos_b
    tq0 = 0.0
    tq1 = 0.0
    p_fric = 0.0
    p_stick = 0.0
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
        if mk.need_g:
            ac = ws[i, W_AC] - (omd1 if k == 1 else omd0) * rho
            ag = ws[i, W_AG] - (z0dd1 if k == 1 else z0dd0) * sin_b
            g11 = ws[i, W_G11]
            g12 = ws[i, W_G12]
            g22 = ws[i, W_G22]
        fc, fg, md = friction_force(mk.law_friction, mode[i], decide, uc, ug, n_tot, ac, ag, g11, g12, g22,
                                    y[oanc + 2 * i], y[oanc + 2 * i + 1], mk.mus, mk.mud, mk.dv, mk.taus,
                                    mk.kt, mk.ct)
        mode[i] = md
        fgr = fg * cos_b
        fx = fgr * erx + fc * etx
        fy = fgr * ery + fc * ety
        ws[i, W_FX] += fx
        ws[i, W_FY] += fy
        ws[i, W_TZ] += lx * fy - ly * fx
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
        if not outputs:
            continue
        el[i, E_FCIRC] = fc
        el[i, E_FRAD] = n_tot * sin_b + fgr
        el[i, E_STICK] = md
        el[i, E_FTC] = fc
        el[i, E_FTG] = fg
    return tq0, tq1, clamp0, clamp1, p_fric, p_stick


# ---- bodies ----------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def bodies(mk, y, ws, dy):
    """Newton-Euler of every element: ``dy`` of poses and rates from the accumulated forces (held ones: 0).

    Returns ``(e_kin, vgradv, vsum)``: the elements' kinetic energy, minus their force power, and the
    sum of their speeds.
    """
    n = mk.n
    m = mk.m
    inertia = mk.inertia
    ovx = B_VX * n
    ovy = B_VY * n
    oom = B_OM * n
    e_kin = 0.0
    vgradv = 0.0
    vsum = 0.0
    for i in range(n):
        vx = y[ovx + i]
        vy = y[ovy + i]
        om = y[oom + i]
        vsum += _norm2(vx, vy)
        if mk.free[i] != 0:
            dy[i] = vx
            dy[B_Y * n + i] = vy
            dy[B_TH * n + i] = om
            dy[ovx + i] = ws[i, W_FX] / m
            dy[ovy + i] = ws[i, W_FY] / m
            dy[oom + i] = ws[i, W_TZ] / inertia
            e_kin += 0.5 * (m * (vx * vx + vy * vy) + inertia * om * om)
            vgradv -= ws[i, W_FX] * vx + ws[i, W_FY] * vy + ws[i, W_TZ] * om
        else:
            dy[i] = 0.0
            dy[B_Y * n + i] = 0.0
            dy[B_TH * n + i] = 0.0
            dy[ovx + i] = 0.0
            dy[ovy + i] = 0.0
            dy[oom + i] = 0.0
    return e_kin, vgradv, vsum


# ---- pulleys ---------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def pulleys(mk, y, dy, om_p0, om_p1, t_app0, e0, t_app1, e1, tq0, tq1, e_kin, vgradv):
    """Pulley rotation: ``J omega' = T_applied + T_chain - b omega`` (none if kinematic); speed-loop integrals.

    Returns ``(e_kin, vgradv)`` with the pulleys' shares added.
    """
    b = o_glob(mk.n)
    jp = mk.jp
    bp = mk.bp
    dy[b + S_PULLEY_ANGLE] = om_p0
    dy[b + S_PULLEY_ANGLE + 1] = om_p1
    if mk.kinematic:
        dy[b + S_PULLEY_RATE] = 0.0
        dy[b + S_PULLEY_RATE + 1] = 0.0
    else:
        dy[b + S_PULLEY_RATE] = (t_app0 + tq0 - bp * om_p0) / jp
        dy[b + S_PULLEY_RATE + 1] = (t_app1 + tq1 - bp * om_p1) / jp
        e_kin += 0.5 * jp * (om_p0 * om_p0 + om_p1 * om_p1)
        vgradv -= tq0 * om_p0 + tq1 * om_p1
    dy[b + S_PI_INT] = e0
    dy[b + S_PI_INT + 1] = e1
    return e_kin, vgradv


# ---- sheaves ---------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def sheaves(mk, y, dy, zs0, zs1, zd0, zd1, clamp0, clamp1, fp0, fp1, e_kin, e_pot, vgradv):
    """Movable sheaves (model-spec §6): ``m_s z'' = F_clamp - F_piston - c_s z' + F_stop`` in pressure mode.

    ``clamp0/1`` are the pins' axial forces on each sheave, ``fp0/1`` the actuators' (:func:`piston_forces`).
    A held sheave (``sheave_hold`` bit) or fixed sheaves do not move.  Returns
    ``(e_kin, e_pot, p_pressure, p_sheave, vgradv)`` with the sheaves' shares added.
    """
    b = o_glob(mk.n)
    p_press = 0.0
    p_sheave = 0.0
    if mk.pressure_mode:
        ms = mk.ms
        cs = mk.cs
        fs0, us0 = stop_force(zs0, mk.zmin, mk.zmax, mk.kstop)
        fs1, us1 = stop_force(zs1, mk.zmin, mk.zmax, mk.kstop)
        dy[b + S_SHEAVE] = zd0
        dy[b + S_SHEAVE + 1] = zd1
        dy[b + S_SHEAVE_RATE] = (clamp0 - fp0 - cs * zd0 + fs0) / ms
        dy[b + S_SHEAVE_RATE + 1] = (clamp1 - fp1 - cs * zd1 + fs1) / ms
        hold = mk.sheave_hold
        if hold & 1:
            dy[b + S_SHEAVE] = 0.0
            dy[b + S_SHEAVE_RATE] = 0.0
        if hold & 2:
            dy[b + S_SHEAVE + 1] = 0.0
            dy[b + S_SHEAVE_RATE + 1] = 0.0
        e_kin += 0.5 * ms * (zd0 * zd0 + zd1 * zd1)
        e_pot += us0 + us1
        p_press = -(fp0 * zd0 + fp1 * zd1)
        p_sheave = cs * (zd0 * zd0 + zd1 * zd1)
        vgradv -= (clamp0 + fs0) * zd0 + (clamp1 + fs1) * zd1
    else:
        dy[b + S_SHEAVE] = 0.0
        dy[b + S_SHEAVE + 1] = 0.0
        dy[b + S_SHEAVE_RATE] = 0.0
        dy[b + S_SHEAVE_RATE + 1] = 0.0
    return e_kin, e_pot, p_press, p_sheave, vgradv


# ---- energy ----------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def energy(mk, y, dy, gl, om_p0, om_p1, t_app0, t_app1, tq0, tq1, clamp0, clamp1, nc0, nc1, e_kin, e_pot, vgradv, vsum,
           p_press, p_fric, p_damp_j, p_damp_c, p_sheave, p_stick):
    """Energy rates (integrated in the state, ``ACC_NAMES`` order) and every global output into ``gl``."""
    n = mk.n
    b = o_glob(n)
    oacc = o_acc(n)
    p_in = t_app0 * om_p0
    p_out = -t_app1 * om_p1
    p_bear = 0.0 if mk.kinematic else mk.bp * (om_p0 * om_p0 + om_p1 * om_p1)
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
