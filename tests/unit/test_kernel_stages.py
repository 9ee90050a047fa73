"""The force evaluation's stages (``cvt_sim.kernel.stages``), each alone, and their composition into ``deriv``.

Each stage is called from Python on a hand-made state and checked against a closed form of its
physics; the stages run in ``deriv``'s order reproduce ``deriv``'s outputs.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.geometry import involute_offsets
from cvt_sim.kernel import layout as L
from cvt_sim.kernel import stages as S
from cvt_sim.kernel.assembly import deriv
from cvt_sim.kernel.kmodel import unpack_model
from cvt_sim.model import ChainModel
from cvt_sim.params import load_config

# The stages compiled alone and inlined into deriv are the same IEEE operations, but fast-math
# (contraction, reassociation) may fuse or regroup them differently across a stage boundary: a few ulp
# of the largest term.  An element's acceleration is the small sum of joint forces ~1e3 times larger,
# so the tolerance is relative to the largest entry of each block of an array, not to each entry.
COMPOSITION_REL_TOL = 1e-10
CLOSED_FORM_REL_TOL = 1e-12      # a stage against its formula evaluated here in double precision


@pytest.fixture(scope="module")
def physical():
    return ChainModel.from_config(load_config("physical_involute"))


def _arrays(model):
    n = model.n
    return (np.zeros(model.state_size), np.zeros((n, L.NEL)), np.zeros(L.NG), np.zeros((n, L.NWS)))


def _run_stages(model, y, mode, u, decide):
    """The pipeline of ``assembly.deriv``, one compiled stage call at a time from Python."""
    dy, el, gl, ws = _arrays(model)
    mk = unpack_model(model.p, model.ip, model.free, model.ext)
    S.kinematics(mk, y, ws, el)
    e_pot, p_damp_j = S.joints(mk, y, ws, el)
    om_p0, om_p1 = S.pulley_rates(mk, y)
    t_app0, e0, t_app1, e1 = S.pulley_drive(mk, y, u, om_p0, om_p1)
    zs0, zs1, zd0, zd1 = S.sheave_motion(mk, y)
    clamp0, clamp1, nc0, nc1, p_damp_c, e_pot = S.contact(mk, y, mode, ws, el, dy, om_p0, om_p1, zs0, zs1, zd0,
                                                          zd1, e_pot)
    omd0, omd1, z0dd0, z0dd1 = S.stick_frame_accel(mk, y, u, mode, decide, ws, el, om_p0, om_p1, zs0, zs1, zd0, zd1,
                                                   clamp0, clamp1, t_app0, t_app1)
    tq0, tq1, clamp0, clamp1, p_fric, p_stick = S.friction(mk, y, mode, decide, ws, el, dy, omd0, omd1, z0dd0,
                                                           z0dd1, clamp0, clamp1)
    e_kin, vgradv, vsum = S.bodies(mk, y, ws, dy)
    e_kin, vgradv = S.pulleys(mk, y, dy, om_p0, om_p1, t_app0, e0, t_app1, e1, tq0, tq1, e_kin, vgradv)
    fp0, fp1 = S.actuators(mk, y, u, dy, gl, zs0, zs1, zd0, zd1)
    e_kin, e_pot, p_press, p_sheave, vgradv = S.sheaves(mk, y, dy, zs0, zs1, zd0, zd1, clamp0, clamp1, fp0, fp1,
                                                        e_kin, e_pot, vgradv)
    S.energy(mk, y, dy, gl, om_p0, om_p1, t_app0, t_app1, tq0, tq1, clamp0, clamp1, nc0, nc1, e_kin, e_pot, vgradv,
             vsum, p_press, p_fric, p_damp_j, p_damp_c, p_sheave, p_stick)
    return dy, el, gl, ws


@pytest.mark.parametrize("friction_law", [L.FRICTION_COULOMB, L.FRICTION_KARNOPP, L.FRICTION_LEINE,
                                          L.FRICTION_ELASTOPLASTIC])
def test_stages_in_order_reproduce_deriv(settled_physical, physical, friction_law):
    _, state = settled_physical
    # ideal clamp source: with the valve the piston force nearly cancels the pins' (the sheave's net
    # force is ~1e-4 of either), and this block-relative tolerance is not about that cancellation
    model = physical.fixture(friction_law=friction_law, hydraulics=L.HYD_IDEAL)
    u = np.zeros(L.NU)
    u[L.U_T_IN], u[L.U_T_LOAD] = 20.0, 20.0
    u[L.U_P_PRIMARY], u[L.U_P_SECONDARY] = 2e6, 1.5e6
    y = state.y.copy()
    y[3 * model.n:6 * model.n] += 1e-3 * np.sin(np.arange(3 * model.n))    # slip and joint damping everywhere
    mode_a = state.mode.copy()
    mode_b = state.mode.copy()
    got = _run_stages(model, y, mode_a, u, True)
    want = _arrays(model)
    deriv(model.p, model.ip, model.free, model.ext, y, mode_b, u, True, *want)
    assert np.array_equal(mode_a, mode_b)
    n = model.n
    dy_blocks = [slice(b * n, (b + 1) * n) for b in range(L.NB)] + [
        slice(L.o_glob(n) + k, L.o_glob(n) + k + 2) for k in range(0, L.NS, 2)] + [
        slice(L.o_anchor(n), L.o_acc(n)), slice(L.o_acc(n), L.state_size(n))]
    for blk in dy_blocks:
        _close_in_block(got[0][blk], want[0][blk], f"dy[{blk.start}:{blk.stop}]")
    for name, g, w in zip(("el", "ws"), got[1::2], want[1::2]):
        for col in range(w.shape[1]):
            _close_in_block(g[:, col], w[:, col], f"{name}[:, {col}]")
    for k in range(L.NG):
        _close_in_block(got[2][k:k + 1], want[2][k:k + 1], f"gl[{k}]")
    # the composition is exercised: contacts on both pulleys, slipping and sticking pins
    el = want[1]
    assert {1, 2} <= set(el[:, L.E_PULLEY].astype(int))


# the per-element outputs a step reads back from its own force evaluation (drift, post-step, stick springs,
# the stick laws' pulley acceleration); the others are only published
EL_READ_BY_THE_STEP = (L.E_FN, L.E_PULLEY, L.E_UC, L.E_UG, L.E_ETX, L.E_ETY, L.E_LX, L.E_LY, L.E_RHO)


@pytest.mark.parametrize("friction_law", [L.FRICTION_LEINE, L.FRICTION_ELASTOPLASTIC])
def test_deriv_without_outputs_changes_nothing_the_step_reads(settled_physical, physical, friction_law):
    """``deriv(..., outputs=False)`` (the steppers' call) skips only published columns of ``el``: the
    derivative, the workspace, the globals, the modes and what the step reads of ``el`` are the same bits."""
    _, state = settled_physical
    model = physical.fixture(friction_law=friction_law)
    u = np.zeros(L.NU)
    u[L.U_T_IN], u[L.U_T_LOAD] = 20.0, 20.0
    u[L.U_P_PRIMARY], u[L.U_P_SECONDARY] = 2e6, 1.5e6
    y = state.y.copy()
    y[3 * model.n:6 * model.n] += 1e-3 * np.sin(np.arange(3 * model.n))
    full, lean = _arrays(model), _arrays(model)
    lean[1][:] = 7.0                          # stale values from an earlier evaluation
    mode_f, mode_l = state.mode.copy(), state.mode.copy()
    deriv(model.p, model.ip, model.free, model.ext, y, mode_f, u, True, *full, False, True)
    deriv(model.p, model.ip, model.free, model.ext, y, mode_l, u, True, *lean, False, False)
    for what, a, b in (("dy", full[0], lean[0]), ("gl", full[2], lean[2]), ("ws", full[3], lean[3]),
                       ("mode", mode_f, mode_l)):
        assert np.array_equal(a, b), f"{what} differs without the outputs"
    assert np.array_equal(full[1][:, L.E_INC], lean[1][:, L.E_INC]), "contact flags differ without the outputs"
    inc = full[1][:, L.E_INC] == 1.0
    assert inc.sum() > 10
    for col in EL_READ_BY_THE_STEP:
        assert np.array_equal(full[1][inc, col], lean[1][inc, col]), f"el column {col} differs without the outputs"


def _close_in_block(got, want, what):
    scale = float(np.max(np.abs(want))) if want.size else 0.0
    np.testing.assert_allclose(got, want, rtol=0.0, atol=COMPOSITION_REL_TOL * scale, err_msg=what)


def _two_element_model(physical, **kw):
    return physical.fixture(n=2, open_chain=True, contact=False, **kw)


def test_joint_stage_is_the_spring_damper_between_contact_points(physical):
    model = _two_element_model(physical)
    mk = unpack_model(model.p, model.ip, model.free, model.ext)
    n = 2
    y = np.zeros(model.state_size)
    th0, th1 = 0.02, -0.03
    y[[0, 1]] = 0.0, 8.2e-3               # x
    y[[n, n + 1]] = 0.0, 1e-4             # y
    y[[2 * n, 2 * n + 1]] = th0, th1
    y[3 * n:6 * n] = 0.1, -0.2, 0.05, 0.3, 2.0, -1.0   # vx0 vx1 vy0 vy1 om0 om1
    dy, el, gl, ws = _arrays(model)
    S.kinematics(mk, y, ws, el)
    e_pot, p_damp = S.joints(mk, y, ws, el)

    def rot(t, x, yy):
        return np.array([math.cos(t) * x - math.sin(t) * yy, math.sin(t) * x + math.cos(t) * yy])
    p = model.p
    dax, day, dby = involute_offsets(th0 - th1, p[L.P_RB])
    bw = rot(th0, p[L.P_BX], p[L.P_BY] + dby)              # front contact of 0
    aw = rot(th1, p[L.P_AX] + dax, p[L.P_AY] + day)        # rear contact of 1
    s = (y[[1, n + 1]] + aw) - (y[[0, n]] + bw)
    v0, v1 = np.array([0.1, 0.05]), np.array([-0.2, 0.3])
    om0, om1 = 2.0, -1.0
    sd = (v1 + om1 * np.array([-aw[1], aw[0]])) - (v0 + om0 * np.array([-bw[1], bw[0]]))    # v + omega x r
    f = p[L.P_K] * s + p[L.P_C] * sd
    np.testing.assert_allclose(ws[0, [L.W_FX, L.W_FY]], f, rtol=CLOSED_FORM_REL_TOL)
    np.testing.assert_allclose(ws[1, [L.W_FX, L.W_FY]], -f, rtol=CLOSED_FORM_REL_TOL)
    assert ws[0, L.W_TZ] == pytest.approx(bw[0] * f[1] - bw[1] * f[0], rel=CLOSED_FORM_REL_TOL)
    assert ws[1, L.W_TZ] == pytest.approx(-(aw[0] * f[1] - aw[1] * f[0]), rel=CLOSED_FORM_REL_TOL)
    assert e_pot == pytest.approx(0.5 * p[L.P_K] * s @ s, rel=CLOSED_FORM_REL_TOL)
    assert p_damp == pytest.approx(p[L.P_C] * sd @ sd, rel=CLOSED_FORM_REL_TOL)
    chord = y[[1, n + 1]] - y[[0, n]]
    assert el[0, L.E_TENSION] == pytest.approx(f @ chord / np.linalg.norm(chord), rel=CLOSED_FORM_REL_TOL)
    assert el[1, L.E_TENSION] == 0.0     # open chain: element 1 has no front joint


def _pin_at(model, rho, k=0, z0_offset=0.0):
    """One-element state whose pin point sits at radius ``rho`` from pulley ``k``'s axis, on the x axis."""
    p = model.p
    y = np.zeros(model.state_size)
    axis = -0.5 * p[L.P_CD] if k == 0 else 0.5 * p[L.P_CD]
    side = -1.0 if k == 0 else 1.0
    y[0] = axis + side * rho - p[L.P_CX]        # theta = 0: the pin offset is (cx, cy)
    y[1] = -p[L.P_CY]
    return y


def test_contact_stage_gives_the_wedge_force_of_the_hertz_law(physical):
    model = physical.fixture(n=1, open_chain=True, contact_law=L.CONTACT_HERTZ, friction_law=L.FRICTION_COULOMB)
    mk = unpack_model(model.p, model.ip, model.free, model.ext)
    p = model.p
    b = p[L.P_BETA]
    rho0 = (p[L.P_W] - p[L.P_Z0REF]) / math.tan(b)     # first touch at zero sheave travel
    rho = rho0 - 2e-5                                  # 2e-5 m deeper: approach 2e-5 sin(beta)
    y = _pin_at(model, rho, k=0)
    dy, el, gl, ws = _arrays(model)
    mode = np.zeros(1, dtype=np.int64)
    S.kinematics(mk, y, ws, el)
    out = S.contact(mk, y, mode, ws, el, dy, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    clamp0, clamp1, nc0, nc1, p_damp_c, e_pot = out
    delta = 2e-5 * math.sin(b)
    f_face = p[L.P_KH] * delta ** 1.5
    assert el[0, L.E_INC] == 1.0 and el[0, L.E_PULLEY] == 1
    assert el[0, L.E_DELTA] == pytest.approx(delta, rel=1e-9)
    assert el[0, L.E_FN] == pytest.approx(2 * f_face, rel=1e-8)
    # the in-plane push 2 F sin(beta) acts outwards (+e_r = -x for a pin left of the primary axis)
    assert ws[0, L.W_FX] == pytest.approx(-2 * f_face * math.sin(b), rel=1e-8)
    assert abs(ws[0, L.W_FY]) < 1e-9 * f_face
    assert (clamp0, clamp1, nc0, nc1) == (pytest.approx(f_face * math.cos(b), rel=1e-8), 0.0, 1.0, 0.0)
    assert e_pot == pytest.approx(2 * 0.4 * f_face * delta, rel=1e-8)
    assert p_damp_c == 0.0                # at rest: no approach rate
    # out of the groove: no contact, the pin is freed
    y = _pin_at(model, rho0 + 1e-4, k=0)
    mode[0] = L.MODE_STICK
    S.kinematics(mk, y, ws, el)
    assert S.contact(mk, y, mode, ws, el, dy, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[2] == 0.0
    assert mode[0] == L.MODE_FREE and el[0, L.E_INC] == 0.0


def test_friction_stage_coulomb_opposes_slip_and_loads_the_pulley(physical):
    model = physical.fixture(n=1, open_chain=True, contact_law=L.CONTACT_HERTZ, friction_law=L.FRICTION_COULOMB)
    mk = unpack_model(model.p, model.ip, model.free, model.ext)
    p = model.p
    b = p[L.P_BETA]
    rho = (p[L.P_W] - p[L.P_Z0REF]) / math.tan(b) - 2e-5
    y = _pin_at(model, rho, k=1)
    y[4] = 0.5                            # vy: the pin slides along e_t (+y on the right of the secondary)
    om_p1 = 10.0                          # the pulley surface moves at om * rho along e_t
    dy, el, gl, ws = _arrays(model)
    mode = np.zeros(1, dtype=np.int64)
    S.kinematics(mk, y, ws, el)
    clamp0, clamp1, *_ = S.contact(mk, y, mode, ws, el, dy, 0.0, om_p1, 0.0, 0.0, 0.0, 0.0, 0.0)
    fx0, fy0 = ws[0, L.W_FX], ws[0, L.W_FY]
    n_tot = el[0, L.E_FN]
    tq0, tq1, c0, c1, p_fric, p_stick = S.friction(mk, y, mode, True, ws, el, dy, 0.0, 0.0, 0.0, 0.0, clamp0, clamp1)
    uc = 0.5 - om_p1 * rho
    fc = -p[L.P_MUD] * n_tot * math.copysign(1.0, uc)
    assert el[0, L.E_FCIRC] == pytest.approx(fc, rel=CLOSED_FORM_REL_TOL)
    assert mode[0] == L.MODE_SLIP
    assert ws[0, L.W_FY] - fy0 == pytest.approx(fc, rel=1e-9)      # e_t = +y here
    assert ws[0, L.W_FX] == pytest.approx(fx0, rel=1e-12)
    assert (tq0, tq1) == (0.0, pytest.approx(-rho * fc, rel=CLOSED_FORM_REL_TOL))
    assert p_fric == pytest.approx(-fc * uc, rel=CLOSED_FORM_REL_TOL) and p_fric > 0.0     # dissipated
    assert dy[L.o_anchor(1)] == pytest.approx(uc, rel=CLOSED_FORM_REL_TOL)
    assert c1 == clamp1                   # no generatrix slip, no generatrix friction


def test_bodies_pulleys_sheaves_and_energy_stages(physical):
    model = physical.fixture(n=2, open_chain=True, contact=False, sheave_mode=L.SHEAVE_PRESSURE,
                             free=np.array([1, 0]), hydraulics=L.HYD_IDEAL)     # the valve: test_hydraulics
    mk = unpack_model(model.p, model.ip, model.free, model.ext)
    p = model.p
    n = 2
    y = np.zeros(model.state_size)
    y[3 * n:6 * n] = 1.0, 2.0, 3.0, 4.0, 5.0, 6.0
    dy, el, gl, ws = _arrays(model)
    ws[:, L.W_FX], ws[:, L.W_FY], ws[:, L.W_TZ] = (10.0, 20.0), (30.0, 40.0), (0.5, 0.6)
    e_kin, vgradv, vsum = S.bodies(mk, y, ws, dy)
    assert dy[3 * n] == pytest.approx(10.0 / p[L.P_M]) and dy[5 * n] == pytest.approx(0.5 / p[L.P_I])
    assert dy[0] == 1.0 and dy[1] == 0.0 and dy[3 * n + 1] == 0.0     # element 1 is held
    assert e_kin == pytest.approx(0.5 * (p[L.P_M] * (1 + 9) + p[L.P_I] * 25))
    assert vsum == pytest.approx(math.hypot(1, 3) + math.hypot(2, 4))
    b = L.o_glob(n)
    y[b + L.S_PULLEY_RATE:b + L.S_PULLEY_RATE + 2] = -100.0, -80.0
    y[b + L.S_SHEAVE:b + L.S_SHEAVE + 2] = 1e-3, 2e-3
    y[b + L.S_SHEAVE_RATE:b + L.S_SHEAVE_RATE + 2] = 0.01, -0.02
    om0, om1 = S.pulley_rates(mk, y)
    u = np.zeros(L.NU)
    u[L.U_T_IN], u[L.U_T_LOAD], u[L.U_P_PRIMARY], u[L.U_P_SECONDARY] = 50.0, 40.0, 3e6, 2e6
    t0, e0, t1, e1 = S.pulley_drive(mk, y, u, om0, om1)
    assert (t0, t1) == (-50.0, 40.0)      # z-up: the drive is clockwise
    ek, vg = S.pulleys(mk, y, dy, om0, om1, t0, e0, t1, e1, 7.0, -9.0, 0.0, 0.0)
    assert dy[b + L.S_PULLEY_RATE] == pytest.approx((t0 + 7.0 - p[L.P_BP] * om0) / p[L.P_JP])
    assert dy[b + L.S_PULLEY_RATE + 1] == pytest.approx((t1 - 9.0 - p[L.P_BP] * om1) / p[L.P_JP])
    assert dy[b + L.S_PULLEY_ANGLE] == om0
    assert ek == pytest.approx(0.5 * p[L.P_JP] * (om0 ** 2 + om1 ** 2))
    fp0, fp1 = S.piston_forces(mk, y, u)
    assert (fp0, fp1) == (3e6 * p[L.P_AP], 2e6 * p[L.P_AS])
    zs0, zs1, zd0, zd1 = S.sheave_motion(mk, y)
    ek, ep, p_press, p_sheave, vg = S.sheaves(mk, y, dy, zs0, zs1, zd0, zd1, 5e4, 4e4, fp0, fp1, 0.0, 0.0, 0.0)
    fs0, _ = S.stop_force(zs0, p[L.P_ZMIN], p[L.P_ZMAX], p[L.P_KSTOP])
    assert dy[b + L.S_SHEAVE_RATE] == pytest.approx((5e4 - fp0 - p[L.P_CS] * zd0 + fs0) / p[L.P_MS])
    assert dy[b + L.S_SHEAVE] == zd0
    assert p_press == pytest.approx(-(fp0 * zd0 + fp1 * zd1))
    assert p_sheave == pytest.approx(p[L.P_CS] * (zd0 ** 2 + zd1 ** 2))
    S.energy(mk, y, dy, gl, om0, om1, t0, t1, 7.0, -9.0, 5e4, 4e4, 3.0, 4.0, 1.0, 2.0, 0.5, 6.0,
             p_press, -1.0, 2.0, 3.0, p_sheave, -0.5)
    assert gl[L.G_P_IN] == t0 * om0 and gl[L.G_P_OUT] == -t1 * om1
    assert dy[L.o_acc(n):L.o_acc(n) + L.NACC].tolist() == [t0 * om0, -t1 * om1, p_press, -1.0, 2.0, 3.0,
                                                          gl[L.G_P_BEARING], p_sheave, -0.5]
    assert gl[L.G_V_CHAIN] == 6.0 / n


def test_layout_offsets_are_one_definition():
    for n in (1, 2, 75):
        o = L.state_offsets(n)
        assert o["pulley_angle"] == L.o_glob(n) and o["anchor"] == L.o_anchor(n) and o["acc"] == L.o_acc(n)
        assert o["hyd"] == L.o_hyd(n) == L.o_acc(n) + L.NACC
        assert o["size"] == L.state_size(n) == L.o_hyd(n) + L.NHYD


# The joint-space solve (Woodbury: 2 unknowns per joint) and the element-space one (3 per element)
# solve the same linear system; they differ by round-off amplified by its condition number (~1e3).
JOINT_SPACE_REL_TOL = 1e-10


@pytest.mark.parametrize("variant", ["closed", "open", "held", "trap"])
def test_joint_space_solve_equals_the_element_space_solve(settled_physical, physical, variant):
    from cvt_sim.kernel import step as K
    _, state = settled_physical
    n = physical.n
    kw = {}
    if variant == "open":
        kw = dict(open_chain=True)
    elif variant == "held":
        fr = np.ones(n, dtype=np.int64)
        fr[[0, 5, 6, 40]] = 0
        kw = dict(free=fr)
    model = physical.fixture(**kw)
    rho_inf = 0.5 if variant == "trap" else -1.0
    y = state.y.copy()
    y[3 * n:6 * n] += 1e-2 * np.cos(np.arange(3 * n))
    u = np.zeros(L.NU)
    dt = 2.4e-5
    dy, el, gl, ws = _arrays(model)
    wy = np.zeros((6, model.state_size))
    deriv(model.p, model.ip, model.free, model.ext, y, state.mode.copy(), u, True, wy[0], el, gl, ws)
    wy[4] = y
    wy[4, 3 * n:6 * n] += 1e-3                     # synchronised rates differ from v_n (trap only)
    wb_e, wr_e, wk = np.zeros((4, n, 3, 3)), np.zeros((n, 3, 4)), np.zeros((5, 3, 3))
    K._implicit_assemble(model.p, model.ip, model.free, y, state.mode, dt, el, ws, wy, wb_e, wr_e, False, rho_inf)
    K._solve_ring(wb_e[0], wb_e[1], wb_e[2], wb_e[3], wr_e, n, wk)
    wb_j, wr_j = np.zeros((4, n, 3, 3)), np.zeros((n, 3, 4))
    wj, wrj = K.joint_views(wb_j, wr_j)                          # advance's views of the same arrays
    K._joint_assemble(model.p, model.ip, model.free, y, dt, ws, wy, wj, wrj, rho_inf)
    K._solve_joint_ring(wj, wrj, K._n_joints(model.ip, n))
    K._joint_rates(model.p, model.ip, model.free, dt, ws, wy, wj, wrj)
    want = wr_e[:, :, 0]
    got = wr_j[:, :, 0]
    for r in range(3):
        scale = np.max(np.abs(want[:, r]))
        np.testing.assert_allclose(got[:, r], want[:, r], rtol=0.0, atol=JOINT_SPACE_REL_TOL * scale)
    if variant == "held":
        assert np.all(got[[0, 5, 6, 40]] == 0.0)


# The ring solve against numpy's dense LU on the same well-conditioned ring (condition ~10-100):
# both are backward stable, so they agree to a few hundred ulp of the solution's scale.
RING_DENSE_REL_TOL = 1e-12


def _random_joint_ring(n, nj, rng):
    """``_joint_assemble``'s arrays for a random symmetric positive definite ring of ``nj`` 2x2 blocks
    (diagonally dominant) in an ``n``-element workspace, and the same matrix dense."""
    from cvt_sim.kernel import step as K
    wb, wr = K.joint_views(np.zeros((4, n, 3, 3)), np.zeros((n, 3, 4)))   # advance's views of its workspaces
    sd, se, rr = wb[0], wb[1], wr
    dense = np.zeros((2 * nj, 2 * nj))
    for j in range(nj):
        e = rng.uniform(-1.0, 1.0, (2, 2)) if (j + 1 < nj or nj == n) else np.zeros((2, 2))
        se[j, :4] = e.ravel()
        jn = (j + 1) % nj
        if nj > 1:
            dense[2 * j:2 * j + 2, 2 * jn:2 * jn + 2] += e
            dense[2 * jn:2 * jn + 2, 2 * j:2 * j + 2] += e.T
    for j in range(nj):
        a = rng.uniform(-0.5, 0.5)
        d = np.array([[5.0 + rng.uniform(), a], [a, 5.0 + rng.uniform()]])
        sd[j, :3] = d[0, 0], d[0, 1], d[1, 1]
        dense[2 * j:2 * j + 2, 2 * j:2 * j + 2] += d
    rr[:nj, :2] = rng.normal(size=(nj, 2))
    return wb, wr, dense


@pytest.mark.parametrize("nj,n", [(1, 1), (2, 2), (3, 3), (5, 5), (6, 6), (7, 7), (8, 8), (9, 10), (74, 75),
                                  (75, 75), (150, 150)])
def test_joint_ring_solve_equals_a_dense_solve(nj, n):
    """Both ring solvers (two chains from TWO_CHAIN_MIN_JOINTS on, one bordered chain below), closed rings and
    an open chain (``nj = n - 1``: no block between the last joint and the first), odd and even lengths."""
    from cvt_sim.kernel import step as K
    rng = np.random.default_rng(nj)
    wb, wr, dense = _random_joint_ring(n, nj, rng)
    c = wr[:nj, :2].ravel().copy()
    want = np.linalg.solve(dense, c).reshape(nj, 2)
    for solve in (K._solve_joint_ring, K._solve_joint_ring_bordered):
        w, r = wb.copy(), wr.copy()
        solve(w, r, nj)
        got = r[:nj, :2]
        np.testing.assert_allclose(got, want, rtol=0.0, atol=RING_DENSE_REL_TOL * np.abs(want).max(),
                                   err_msg=f"{solve.__name__}, {nj} joints of {n} elements")
