"""Assembly of the equations of motion: ``dy/dt = f(model, y, u)`` (thesis "Formulation of Equations").

:func:`deriv` is the pipeline of ``stages``, in order::

    kinematics -> joints -> (applied pulley torques) -> contact -> friction
               -> bodies -> pulleys -> actuators -> sheaves -> energy

on the model struct (``kmodel.KernelModel``, unpacked from the packed arrays once per call) and the
workspace ``ws``.  One pass per stage, no allocation; every output of model-spec §9 is written into
``el`` (per element) and ``gl`` (global) as a by-product.  Friction comes after the normal forces
because ``leine``/``karnopp`` need every non-friction force; the applied pulley torques come before
it for the same reason.

Sign conventions (model-spec §1): everything here is z-up; the drive is clockwise
(``omega_z < 0``); inputs ``u`` are drive-positive and converted in the stages.
"""
from __future__ import annotations

from numba import njit

from .kmodel import unpack_model
from .stages import (actuators, applied_pulley_torque, bodies, contact, energy, friction, joints, kinematics,  # noqa: F401
                     piston_forces, pulley_drive, pulley_rates, pulleys, sheave_motion, sheaves, stick_frame_accel, stop_force)
from .util import FASTMATH


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def deriv(p, ip, free, ext, y, mode, u, decide, dy, el, gl, ws, trig_ready=False, outputs=True):
    """Evaluate ``dy = f(y)`` and every per-step output.

    Parameters
    ----------
    p, ip, free, ext : packed model arrays (see ``kernel.layout``).
    y : float64[NY] state; ``mode`` : int64[N] friction mode per contact (updated when ``decide``).
    u : float64[NU] inputs.  ``decide`` : bool, decide the ``leine`` mode from this state.
    dy : float64[NY] output derivative.  ``el`` : float64[N, NEL], ``gl`` : float64[NG] outputs.
    ws : float64[N, NWS] workspace (columns ``layout.W_*``: cos, sin, force x, force y, moment z, the
         joint lever arms ``R_i b`` and ``R_{i+1} a`` of joint ``i`` -- used by the linearly implicit
         step -- and the stick laws' pin-point terms).
    trig_ready : bool, ``ws[:, W_COS/W_SIN]`` already hold the rotations of ``y`` (the steppers' exact
         anchor drift leaves them there); the default computes them.
    outputs : bool, write every per-element output.  The steppers pass ``False``: then ``el`` gets only what
         the step itself reads (the contact flags ``E_INC`` and, for the pins in contact, the contact frame,
         slip, normal force and pulley), and the columns only published (tension, joint force, approach,
         slip speed, friction forces, stick flag) keep stale values.  ``advance`` ends with a full
         evaluation at the state it returns, which is what the outputs are taken from.
    """
    mk = unpack_model(p, ip, free, ext)
    kinematics(mk, y, ws, el, trig_ready, outputs)
    e_pot, p_damp_j = joints(mk, y, ws, el, outputs)
    om_p0, om_p1 = pulley_rates(mk, y)
    t_app0, e0, t_app1, e1 = pulley_drive(mk, y, u, om_p0, om_p1)
    zs0, zs1, zd0, zd1 = sheave_motion(mk, y)
    clamp0, clamp1, nc0, nc1, p_damp_c, e_pot = contact(mk, y, mode, ws, el, dy, om_p0, om_p1, zs0, zs1, zd0, zd1,
                                                        e_pot, outputs)
    omd0, omd1, z0dd0, z0dd1 = stick_frame_accel(mk, y, u, mode, decide, ws, el, om_p0, om_p1, zs0, zs1, zd0, zd1,
                                                 clamp0, clamp1, t_app0, t_app1)
    tq0, tq1, clamp0, clamp1, p_fric, p_stick = friction(mk, y, mode, decide, ws, el, dy, omd0, omd1, z0dd0,
                                                         z0dd1, clamp0, clamp1, outputs)
    e_kin, vgradv, vsum = bodies(mk, y, ws, dy)
    e_kin, vgradv = pulleys(mk, y, dy, om_p0, om_p1, t_app0, e0, t_app1, e1, tq0, tq1, e_kin, vgradv)
    fp0, fp1 = actuators(mk, y, u, dy, gl, zs0, zs1, zd0, zd1)   # the actuator stage: the clamp force's one source
    e_kin, e_pot, p_press, p_sheave, vgradv = sheaves(mk, y, dy, zs0, zs1, zd0, zd1, clamp0, clamp1, fp0, fp1,
                                                      e_kin, e_pot, vgradv)
    energy(mk, y, dy, gl, om_p0, om_p1, t_app0, t_app1, tq0, tq1, clamp0, clamp1, nc0, nc1, e_kin, e_pot, vgradv, vsum,
           p_press, p_fric, p_damp_j, p_damp_c, p_sheave, p_stick)


@njit(cache=True, nogil=True)
def deriv_jacobian(p, ip, free, ext, y0, mode, u, idx, step, jac, dy_p, dy_m, el, gl, ws):
    """Central-difference Jacobian ``jac[:, c] = d f[idx] / d y[idx[c]]`` of :func:`deriv` at ``y0`` with the
    friction modes ``mode`` frozen, perturbing ``y[idx[c]]`` by ``step[idx[c]]``.  Compiled and without the GIL:
    the plant computes it on a worker thread beside its stepping loop (``steplimit``)."""
    y = y0.copy()
    m = mode.copy()
    ny = idx.size
    for c in range(ny):
        a = idx[c]
        h = step[a]
        y[a] = y0[a] + h
        m[:] = mode
        deriv(p, ip, free, ext, y, m, u, False, dy_p, el, gl, ws)
        y[a] = y0[a] - h
        m[:] = mode
        deriv(p, ip, free, ext, y, m, u, False, dy_m, el, gl, ws)
        y[a] = y0[a]
        for r in range(ny):
            jac[r, c] = (dy_p[idx[r]] - dy_m[idx[r]]) / (2.0 * h)
