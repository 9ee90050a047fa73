"""Cost of each stage of a step, measured on compiled code (used by ``cvt-sim bench``).

Method: each stage is called ``n_calls`` times in a compiled loop (``_loop_*``) on the arrays of a
representative state -- the simulator's own, after it has stepped, so that the contacts, the
friction modes and the synchronised rates are those of a running chain.  The caller times the loop
from Python (CPU time of the calling thread) and divides by ``n_calls``.  Stages that change their inputs (the ring solve overwrites
its right-hand side, the update moves the state) restore them from a copy first, and the copy's
own loop is timed alone and subtracted (``_loop_copy``); the loop and call overhead is measured on
a loop that does nothing but keep one value alive (``_loop_empty``) and subtracted from every
figure.  Stages run alone keep their data in the L1/L2 caches more than a full step does, so their
sum may fall a little short of the measured step: the bench prints both.

Each force stage runs as the steppers run it, without the outputs that only the published records need
(``deriv(..., outputs=False)``).

The stages of a step of the linear-implicit family (``kernel.step._linear_implicit_step``):
``synced`` (rates extrapolated to the coordinates), ``deriv`` (force evaluation, itself
``kinematics``, ``joints``, ``contact``, ``friction``, ``bodies..energy``), ``assemble`` (blocks and
right-hand side of the implicit joint system), ``solve`` (the bordered block-tridiagonal ring
solve, with the joint-space solve's back-projection to the element rates), ``update`` (new rates, kick, drift, post-step anchor bookkeeping).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from . import stages as S
from .assembly import deriv
from .kmodel import unpack_model
from .layout import FRICTION_ELASTOPLASTIC, I_FRICTION
from .step import (_implicit_assemble, _implicit_update, _joint_assemble, _joint_rates, _n_joints, _post_step,
                   _solve_joint_ring, _solve_ring, _synced_rates, joint_views)
from .util import FASTMATH


@njit(cache=True)
def _loop_empty(x, n_calls):
    s = 0.0
    for k in range(n_calls):
        s += x[k & 7]
        x[k & 7] = s * 0.5
    return s


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_copy(dst, src, n_calls):
    for _ in range(n_calls):
        dst[:] = src


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_deriv(p, ip, free, ext, y, mode, u, dy, el, gl, ws, trig_ready, n_calls):
    for _ in range(n_calls):
        deriv(p, ip, free, ext, y, mode, u, True, dy, el, gl, ws, trig_ready, False)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_kinematics(p, ip, free, ext, y, ws, el, trig_ready, n_calls):
    mk = unpack_model(p, ip, free, ext)
    for _ in range(n_calls):
        S.kinematics(mk, y, ws, el, trig_ready, False)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_joints(p, ip, free, ext, y, ws, el, n_calls):
    mk = unpack_model(p, ip, free, ext)
    e = 0.0
    for _ in range(n_calls):
        e_pot, p_d = S.joints(mk, y, ws, el, False)
        e += e_pot + p_d
    return e


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_contact(p, ip, free, ext, y, mode, ws, el, dy, n_calls):
    mk = unpack_model(p, ip, free, ext)
    om_p0, om_p1 = S.pulley_rates(mk, y)
    zs0, zs1, zd0, zd1 = S.sheave_motion(mk, y)
    e = 0.0
    for _ in range(n_calls):
        c0, c1, nc0, nc1, pdc, ep = S.contact(mk, y, mode, ws, el, dy, om_p0, om_p1, zs0, zs1, zd0, zd1, 0.0, False)
        e += c0 + c1 + ep
    return e


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_friction(p, ip, free, ext, y, mode, u, ws, el, dy, clamp0, clamp1, n_calls):
    mk = unpack_model(p, ip, free, ext)
    om_p0, om_p1 = S.pulley_rates(mk, y)
    zs0, zs1, zd0, zd1 = S.sheave_motion(mk, y)
    t_app0, e0, t_app1, e1 = S.pulley_drive(mk, y, u, om_p0, om_p1)
    e = 0.0
    for _ in range(n_calls):
        omd0, omd1, z0dd0, z0dd1 = S.stick_frame_accel(mk, y, u, mode, True, ws, el, om_p0, om_p1, zs0, zs1, zd0,
                                                       zd1, clamp0, clamp1, t_app0, t_app1)
        tq0, tq1, c0, c1, pf, ps = S.friction(mk, y, mode, True, ws, el, dy, omd0, omd1, z0dd0, z0dd1, clamp0,
                                              clamp1, False)
        e += tq0 + tq1 + pf
    return e


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_bodies_to_energy(p, ip, free, ext, y, u, ws, dy, gl, n_calls):
    mk = unpack_model(p, ip, free, ext)
    om_p0, om_p1 = S.pulley_rates(mk, y)
    zs0, zs1, zd0, zd1 = S.sheave_motion(mk, y)
    t_app0, e0, t_app1, e1 = S.pulley_drive(mk, y, u, om_p0, om_p1)
    for _ in range(n_calls):
        e_kin, vgradv, vsum = S.bodies(mk, y, ws, dy)
        e_kin, vgradv = S.pulleys(mk, y, dy, om_p0, om_p1, t_app0, e0, t_app1, e1, gl[0], gl[1], e_kin, vgradv)
        fp0, fp1 = S.piston_forces(mk, y, u)
        e_kin, e_pot, pp, psh, vgradv = S.sheaves(mk, y, dy, zs0, zs1, zd0, zd1, gl[4], gl[5], fp0, fp1, e_kin,
                                                  0.0, vgradv)
        S.energy(mk, y, dy, gl, om_p0, om_p1, t_app0, t_app1, gl[0], gl[1], gl[4], gl[5], 1.0, 1.0, e_kin, e_pot,
                 vgradv, vsum, pp, 0.0, 0.0, 0.0, psh, 0.0)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_synced(ip, y, wy, n, n_calls):
    for _ in range(n_calls):
        _synced_rates(ip, y, wy, n)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_assemble(p, ip, free, y, mode, dt, el, ws, wy, wb, wr, stick, rho_inf, n_calls):
    for _ in range(n_calls):
        _implicit_assemble(p, ip, free, y, mode, dt, el, ws, wy, wb, wr, stick, rho_inf)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_solve(wb, wr, wr0, wk, n_calls):
    n = wr.shape[0]
    for _ in range(n_calls):
        wr[:] = wr0
        _solve_ring(wb[0], wb[1], wb[2], wb[3], wr, n, wk)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_joint_assemble(p, ip, free, y, dt, ws, wy, wj, wrj, rho_inf, n_calls):
    for _ in range(n_calls):
        _joint_assemble(p, ip, free, y, dt, ws, wy, wj, wrj, rho_inf)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_joint_solve(p, ip, free, dt, ws, wy, wj, wrj, wrj0, n_calls):
    nj = _n_joints(ip, free.shape[0])
    for _ in range(n_calls):
        wrj[:] = wrj0
        _solve_joint_ring(wj, wrj, nj)
        _joint_rates(p, ip, free, dt, ws, wy, wj, wrj)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _loop_update(p, ip, free, y, y0, mode, u, dt, el, gl, ws, wy, wr, trap, n_calls):
    n = free.shape[0]
    for _ in range(n_calls):
        y[:] = y0
        _implicit_update(p, ip, free, y, u, dt, el, gl, ws, wy, wr, trap)
        _post_step(p, ip, y, mode, el, n)


def _per_call(fn, n_calls, repeats, *args) -> float:
    """Median over ``repeats`` of the CPU time of this thread in ``fn(*args, n_calls)``, per call [s].

    CPU time (``time.thread_time``), not wall time: on a shared machine the wall time also counts
    the other processes' turns on the core; a quiet core gives the same figure for both.
    """
    import time
    fn(*args, 2)                       # compiled and warm
    t = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fn(*args, n_calls)
        t.append(time.thread_time() - t0)
    return float(np.median(t)) / n_calls


def stage_costs(sim, n_calls: int = 20000, repeats: int = 5) -> dict[str, float]:
    """µs per call of each stage of ``sim``'s step at its current state (see the module docstring).

    Works on copies of the simulator's arrays: the simulator itself is left as it was.  Keys:
    ``deriv`` and its parts ``kinematics``, ``joints``, ``contact``, ``friction``, ``bodies_to_energy``;
    for the linear-implicit family also ``synced``, ``assemble``, ``solve``, ``update``.
    """
    m = sim.model
    p, ip, free, ext = m.p, m.ip, m.free, m.ext
    y = sim.state.y.copy()
    mode = sim.state.mode.copy()
    u = sim.inputs.u.copy()
    el, gl, ws = sim._el.copy(), sim._gl.copy(), sim._ws.copy()
    wy, wb, wr, wk = sim._wy.copy(), sim._wb.copy(), sim._wr.copy(), sim._wk.copy()
    dy = np.zeros_like(y)
    scratch = np.ones(8)
    over = _per_call(_loop_empty, n_calls, repeats, scratch)
    us = {}
    integ = sim.integrator

    def t(name, fn, *args, extra=0.0):
        us[name] = 1e6 * max(0.0, _per_call(fn, n_calls, repeats, *args) - over - extra)

    trig = integ.name in ("linear_implicit_2", "linear_implicit_2d")     # rotations left by the drift
    t("deriv", _loop_deriv, p, ip, free, ext, y, mode, u, dy, el, gl, ws, trig)
    # the parts, on the outputs of that evaluation (contact before friction, as in deriv)
    t("kinematics", _loop_kinematics, p, ip, free, ext, y, ws.copy(), el.copy(), trig)
    if trig:             # for comparison: with the rotations computed here
        t("kinematics_with_trig", _loop_kinematics, p, ip, free, ext, y, ws.copy(), el.copy(), False)
    t("joints", _loop_joints, p, ip, free, ext, y, ws.copy(), el.copy())
    t("contact", _loop_contact, p, ip, free, ext, y, mode.copy(), ws.copy(), el.copy(), dy.copy())
    t("friction", _loop_friction, p, ip, free, ext, y, mode.copy(), u, ws.copy(), el.copy(), dy.copy(),
      gl[4], gl[5])
    t("bodies_to_energy", _loop_bodies_to_energy, p, ip, free, ext, y, u, ws.copy(), dy.copy(), gl.copy())
    if integ.implicit_joints:
        rho_inf = float(getattr(integ, "rho_inf", -1.0))
        synced = integ.name in ("linear_implicit_synced", "linear_implicit_2", "linear_implicit_2d")
        if synced:
            t("synced", _loop_synced, ip, y.copy(), wy.copy(), m.n)
        # assemble at the state the step starts from (wy[0] = its explicit rates, wy[4] its synced state)
        deriv(p, ip, free, ext, wy[4] if synced else y, mode, u, True, wy[0], el, gl, ws)
        stick = bool(integ.implicit_stick) and ip[I_FRICTION] == FRICTION_ELASTOPLASTIC
        if stick:            # element space: 3x3 blocks (kernel.step._solve_ring)
            t("assemble", _loop_assemble, p, ip, free, y, mode, sim.dt, el, ws, wy, wb, wr, stick, rho_inf)
        else:                # joint space: 2x2 blocks (kernel.step._solve_joint_ring)
            wj, wrj = joint_views(wb, wr)          # advance's views of the same arrays
            t("assemble", _loop_joint_assemble, p, ip, free, y, sim.dt, ws, wy, wj, wrj, rho_inf)
        wr0 = wr.copy()
        t_copy_r = _per_call(_loop_copy, n_calls, repeats, wr.reshape(-1), wr0.reshape(-1)) - over
        if stick:
            t("solve", _loop_solve, wb, wr, wr0, wk, extra=t_copy_r)
        else:
            t("solve", _loop_joint_solve, p, ip, free, sim.dt, ws, wy, wj, wrj, wr0.reshape(wrj.shape),
              extra=t_copy_r)
            # for comparison, on the same state: the element-space assembly and 3x3-block ring solve (what
            # the joint-space solve replaced for every integrator but linear_implicit_stick)
            wb_e, wr_e = wb.copy(), wr.copy()
            t("assemble_element_space", _loop_assemble, p, ip, free, y, mode, sim.dt, el, ws, wy, wb_e, wr_e, False,
              rho_inf)
            t("solve_element_space", _loop_solve, wb_e, wr_e, wr_e.copy(), wk, extra=t_copy_r)
        t_copy_y = _per_call(_loop_copy, n_calls, repeats, y.copy(), y) - over
        t("update", _loop_update, p, ip, free, y.copy(), y, mode.copy(), u, sim.dt, el, gl.copy(), ws.copy(), wy, wr,
          rho_inf >= 0.0,
          extra=t_copy_y)
    return us
