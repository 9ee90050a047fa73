"""Wrapped initial state, determinism, inputs, energy balance, save/reload, step-limit refusal."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.initial import wrap_chain, wrapped_state
from cvt_sim.kernel import layout as L
from cvt_sim.model import ChainModel, ChainState, Inputs
from cvt_sim.params import ConfigError, load_config
from cvt_sim.simulate import Simulator, simulate
from cvt_sim.steplimit import StepTooLargeError, step_limit

WRAP_TENSION_TOL_N = 1e-3       # joints at rest length: only round-off of 1e-13 m x 2e9 N/m remains
ENERGY_BALANCE_REL_TOL = 2e-3   # RK4 integrates the power terms with the state; the residual is the
                                # friction-mode switching inside steps (leine), small against E_in


# Joint-line radius at 1:1 (75 x 9.33 mm, c = 167.99 mm), the exact rest-length closure:
# pinned 57.959 mm (every chord is the pitch: the uniform-arc count gives the same 57.9585);
# involute 58.407 mm.  model-spec §7 quotes 58.45 mm "[computed]": that is the uniform-arc
# estimate -- every arc joint at the full angular pitch gamma = 2 pi / (N - 2c/p), chord
# p + Rb (sin g - g cos g) = 9.4082 mm, radius chord / (2 sin(g/2)) = 58.444 mm -- which
# ignores that the involute chain's joint angle tapers from gamma to 0 over ~8 joints at each
# arc end (their chords are shorter), so the loop closes 0.037 mm further in.  The closure
# below is checked independently of the wrap code (test_wrap_joints_at_rest_length_by_the_spec).
JOINT_RADIUS_TOL_MM = 1e-3        # the figures to the micrometre; the closure is exact to 1e-11 m


@pytest.mark.parametrize("name, r_joint_mm", [("thesis_pinned", 57.959), ("thesis_involute", 58.407)])
def test_wrap_at_rest_length(name, r_joint_mm):
    cfg = load_config(name)
    model = ChainModel.from_config(cfg)
    wr = wrap_chain(model, 1.0, 0.0)
    assert wr.closure_error_m < 1e-11
    assert wr.joint_radius_m[0] * 1e3 == pytest.approx(r_joint_mm, abs=JOINT_RADIUS_TOL_MM)
    st = wrapped_state(model, chain_speed=0.0)
    sim = Simulator(model.fixture(contact=False), st, Inputs(), "rk4", 1e-7)
    assert np.max(np.abs(sim.outputs().tension_N)) < WRAP_TENSION_TOL_N


def _spec_offsets(phi, rb):
    """model-spec §2 involute offsets (a - A_b, b - B_b) for phi > 0."""
    if phi <= 0:
        return 0.0, 0.0, 0.0
    return -rb * (math.sin(phi) - phi * math.cos(phi)), rb * (math.cos(phi) + phi * math.sin(phi) - 1), 0.5 * rb * phi ** 2


def test_wrap_joints_at_rest_length_by_the_spec():
    """Every joint separation of the involute wrap, evaluated here from model-spec §2, is zero; arc joints on the circle."""
    cfg = load_config("thesis_involute")
    ch = cfg.chain
    wr = wrap_chain(ChainModel.from_config(cfg), 1.0, 0.0)
    (ax, ay), (bx, by), rb = ch.rear_contact_m, ch.front_contact_m, ch.base_radius_m
    pose, n, half_c = wr.poses, ch.n_elements, 0.5 * cfg.pulleys.centre_distance_m
    r_arc = []
    for i in range(n):
        l = (i + 1) % n
        phi = math.remainder(pose[i, 2] - pose[l, 2], 2 * math.pi)
        dax, day, dby = _spec_offsets(phi, rb)
        ci, si, cl, sl = math.cos(pose[i, 2]), math.sin(pose[i, 2]), math.cos(pose[l, 2]), math.sin(pose[l, 2])
        b = np.array([pose[i, 0] + ci * bx - si * (by + dby), pose[i, 1] + si * bx + ci * (by + dby)])
        a = np.array([pose[l, 0] + cl * (ax + dax) - sl * (ay + day), pose[l, 1] + sl * (ax + dax) + cl * (ay + day)])
        assert np.linalg.norm(a - b) < 1e-13, (i, a - b)
        centre = np.array([half_c if b[0] >= 0 else -half_c, 0.0])
        if abs(b[0]) >= half_c:                             # beyond the axis: on the arc
            r_arc.append(np.linalg.norm(b - centre))
    assert np.ptp(r_arc) < 1e-12 and r_arc[0] == pytest.approx(wr.joint_radius_m[0], abs=1e-12)
    # the joint angle tapers at the arc ends (what the uniform-arc estimate of model-spec §7 ignores)
    gamma = 2 * math.pi / (n - 2 * cfg.pulleys.centre_distance_m / ch.pitch_m)
    phis = np.sort(wr.phis)[::-1]
    assert phis[0] == pytest.approx(gamma, rel=1e-3) and np.sum((phis > 0.01 * gamma) & (phis < 0.9 * gamma)) >= 8
    chord = ch.pitch_m + rb * (math.sin(gamma) - gamma * math.cos(gamma))
    uniform = math.hypot(chord, rb * gamma ** 4 / 8) / (2 * math.sin(gamma / 2))
    assert uniform * 1e3 == pytest.approx(58.444, abs=1e-3) and wr.joint_radius_m[0] < uniform - 3e-5


@pytest.mark.parametrize("name", ["thesis_involute", "thesis_pinned"])
@pytest.mark.parametrize("ratio", [0.45, 0.7, 1.6, 2.2])
def test_wrap_over_the_ratio_range(name, ratio):
    """Pin radii 34.9-78 mm, the thesis's range, wrap and close to round-off."""
    cfg = load_config(name)
    model = ChainModel.from_config(cfg)
    wr = wrap_chain(model, ratio, 2.0)
    assert wr.closure_error_m < 1e-11
    off = cfg.chain.pulley_contact_m[1] - cfg.chain.rear_contact_m[1]
    assert (wr.joint_radius_m[1] + off) / (wr.joint_radius_m[0] + off) == pytest.approx(ratio, rel=1e-12)


# Relative drift of the geometric ratio over 0.1 s after settling, open loop under the 20 N m load:
# measured 1.23 % at ratio 0.5 and 0.10 % at 2.0 (the open-loop creep, README "Speed"); +30 %.
RATIO_HOLD_TOL = 0.016
# Settled ratio against the wrapped one: settling under load moves the contact radii (pins pressed
# into the groove, chain stretch); measured -2.95 % at 0.5 and +3.17 % at 2.0; +25 %.
RATIO_SETTLE_TOL = 0.04


@pytest.mark.parametrize("ratio", [0.5, 2.0])
def test_physical_set_holds_a_wrapped_ratio(ratio):
    """Settling finds the pressure pair that holds the ratio and the sheaves stay inside their stops."""
    cfg = load_config("physical_involute")
    sim = Simulator.from_config(cfg, ratio=ratio)
    r0 = sim.outputs().ratio_geometric
    assert r0 == pytest.approx(ratio, rel=RATIO_SETTLE_TOL)
    sim.advance_time(0.1)
    out = sim.outputs()
    assert out.ratio_geometric == pytest.approx(r0, rel=RATIO_HOLD_TOL)
    assert cfg.sheaves.travel_min_m < out.sheave_travel_m.min() and out.sheave_travel_m.max() < cfg.sheaves.travel_max_m


# model-spec §7 [computed]: omega_max ~ 6.1e5 rad/s for the physical inertia; measured 6.26e5 (2.6 %
# above: the settled chain's contacts and tension); 5 % is the spec's two quoted digits plus that.
# The spec's step figures (RK4 4.6e-6 s, semi-implicit 3.3e-6 / 3.1e-6 s) are 2.83/omega and
# 2/omega *without* the 0.9 safety factor its own formula applies; the kernel's limits are
# checked exactly against safety x bound / omega here and in tests/unit/test_physics_fixtures.py.
SPEC_OMEGA_MAX_RAD_PER_S = 6.1e5
SPEC_OMEGA_MAX_REL_TOL = 0.05


def test_step_limit_matches_spec(settled_physical, rk4_bound):
    cfg, st = settled_physical
    lim = step_limit(ChainModel.from_config(cfg), st, Inputs.from_config(cfg))
    om, safety = lim.omega_max_rad_per_s, cfg.integrator.step_safety
    assert om == pytest.approx(SPEC_OMEGA_MAX_RAD_PER_S, rel=SPEC_OMEGA_MAX_REL_TOL)
    # exact RK4 boundary at the stiffest mode's damping ratio; 1e-4: the kernel rounds zeta to 4 digits
    assert lim.dt_limit_s["rk4"] == pytest.approx(safety * rk4_bound(lim.zeta_at_max) / om, rel=1e-4)
    z = lim.zeta_at_max
    assert lim.dt_limit_s["semi_implicit"] <= safety * 2 * (math.sqrt(1 + z * z) - z) / om * (1 + 1e-12)
    with pytest.raises(StepTooLargeError, match="exceeds the semi_implicit stability limit"):
        Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit",
                  1.01 * lim.dt_limit_s["semi_implicit"], lim)


def _run(cfg, st, method, steps, chunks):
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), method, 2.5e-6)
    for c in chunks:
        sim.advance(c)
    assert sim.state.steps == steps
    return sim


@pytest.mark.parametrize("method", ["rk4", "semi_implicit"])
def test_bit_identical_and_chunking_invariant(settled_physical, method):
    cfg, st = settled_physical
    a = _run(cfg, st, method, 600, [600])
    b = _run(cfg, st, method, 600, [600])
    c = _run(cfg, st, method, 600, [1, 99, 250, 250])
    assert np.array_equal(a.state.y, b.state.y) and np.array_equal(a.state.mode, b.state.mode)
    assert np.array_equal(a.state.y, c.state.y) and np.array_equal(a.element_table, c.element_table)
    assert a.state.t == c.state.t


@pytest.mark.parametrize("method", ["linear_implicit_2d", "rk4"])
def test_loading_the_compiled_code_changes_nothing(settled_physical, method):
    """``load_compiled`` (zero steps, at the plant's start) leaves state, records and the run after it the bits
    of a simulator that never called it."""
    cfg, st = settled_physical
    a = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), method, 2.5e-6)
    b = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), method, 2.5e-6)
    rec0 = a.scalar_record().copy()
    b.load_compiled()
    assert np.array_equal(a.state.y, b.state.y) and np.array_equal(a.state.mode, b.state.mode)
    assert np.array_equal(rec0, b.scalar_record(), equal_nan=True)          # the efficiency at rest is NaN
    assert np.array_equal(a.element_table, b.element_table) and np.array_equal(a.global_table, b.global_table)
    a.advance(200)
    b.advance(200)
    assert np.array_equal(a.state.y, b.state.y) and np.array_equal(a.element_table, b.element_table)
    assert np.array_equal(a.scalar_record(), b.scalar_record(), equal_nan=True)


def test_inputs_change_between_steps_and_reject_nan(settled_physical):
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    sim.advance(200)
    # drive-positive outputs (model-spec §1): the load torque resists the secondary, so the applied
    # torque on it reads -T_load; z-up internally it is +T_load
    assert sim.outputs().applied_torque_Nm[1] == -cfg.drive.load_torque_Nm
    assert cfg.drive.load_torque_Nm != 55.0
    sim.inputs.load_torque_Nm = 55.0
    sim.advance(1)
    assert sim.outputs().applied_torque_Nm[1] == -55.0
    assert sim.global_table[L.G_TQ_APPLIED_S] == 55.0
    with pytest.raises(ValueError, match="must be finite"):
        sim.inputs.primary_pressure_Pa = float("nan")
    assert np.isfinite(sim.inputs.u).all()


def test_energy_balance_rk4(settled_thesis):
    cfg, st = settled_thesis
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "rk4", 4.5e-6)
    e0 = sim.outputs().energy_J
    sim.advance(4000)
    e = sim.outputs().energy_J
    d_mech = (e["E_kin"] + e["E_pot"]) - (e0["E_kin"] + e0["E_pot"])
    net = e["E_in"] - e["E_out"] + e["E_pressure"] - sum(
        e[k] for k in ("E_friction", "E_damp_joint", "E_damp_contact", "E_bearing", "E_sheave"))
    assert e["E_in"] > 1.0
    assert abs(d_mech - net) < ENERGY_BALANCE_REL_TOL * e["E_in"], (d_mech, net)


def test_simulate_records_series_with_units(settled_thesis):
    cfg, st = settled_thesis
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "rk4", 4.5e-6)
    res = simulate(sim, 100 * 4.5e-6, record_every=10)
    assert res.t.shape == (11,)
    assert res.series["poses"].shape == (11, 75, 3)
    assert set(res.series) <= set(res.units)
    assert res.units["tension_N"] == "N"


def test_save_and_reload_state(tmp_path, settled_thesis):
    cfg, st = settled_thesis
    model = ChainModel.from_config(cfg)
    p = tmp_path / "settled.npz"
    st.save(p, model)
    back = ChainState.load(p, model)
    assert np.array_equal(back.y, st.y) and np.array_equal(back.mode, st.mode)
    other = ChainModel.from_config(load_config("thesis_pinned"))
    with pytest.raises(ConfigError, match="saved for another model"):
        ChainState.load(p, other)


RATIO_SHIFT_MIN = 5e-4    # geometric-ratio change after 0.08 s at +/-30 % secondary clamp (measured ~2e-3)


def test_clamp_pressure_moves_the_ratio(settled_physical):
    """Raising the secondary clamp force against the primary's pulls the chain outward there."""
    cfg, st = settled_physical
    ratios = {}
    for fac in (0.7, 1.0, 1.3):
        sim = Simulator.from_config(cfg, settled=st, method="linear_implicit")
        sim.inputs.secondary_pressure_Pa = cfg.drive.secondary_pressure_Pa * fac
        sim.advance_time(0.08)
        ratios[fac] = sim.outputs().ratio_geometric
    assert ratios[1.3] > ratios[1.0] + RATIO_SHIFT_MIN
    assert ratios[0.7] < ratios[1.0] - RATIO_SHIFT_MIN


def test_divergence_is_reported_not_silently_integrated(settled_physical):
    """Past the computed limit the run blows up; that must raise, not return huge finite numbers."""
    from cvt_sim.simulate import SimulationDiverged
    cfg, st = settled_physical
    model = ChainModel.from_config(cfg)
    lim = step_limit(model, st, Inputs.from_config(cfg))
    sim = Simulator(model, st.copy(), Inputs.from_config(cfg), "linear_implicit", 4 * lim.dt_limit_s["linear_implicit"])
    with pytest.raises(SimulationDiverged, match="diverged"):
        sim.advance_time(0.2)


def test_step_limit_can_be_rechecked_under_new_loads(settled_physical):
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, settled=st)
    sim.inputs.primary_pressure_Pa *= 4
    sim.inputs.secondary_pressure_Pa *= 4
    sim.advance_time(0.05)
    lim = sim.current_step_limit()
    # stiffer contacts lower the limit a little; the run at the settled state's step stays stable
    assert 0.8 * sim.dt < lim.dt_limit_s[sim.integrator.name] < 1.2 * sim.dt


def test_scalar_outputs_equal_outputs_bit_for_bit(settled_physical, bit_equal):
    """The recorders' cheap accessor gives every non-element field of ``outputs()`` unchanged."""
    from dataclasses import fields
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    element = {"poses", "velocities", "tension_N", "joint_force_N", "normal_force_N", "friction_circ_N",
               "force_radial_N", "slip_m_per_s", "stick", "pulley"}
    for _ in range(3):
        sim.advance(150)
        out, sc = sim.outputs(), sim.scalar_outputs()
        names = [f.name for f in fields(out) if f.name not in element]
        assert set(sc) == set(names) | {"pins_stick", "pins_slip", "pins_in_contact"}
        for name in names:
            assert bit_equal(sc[name], getattr(out, name)), name
        assert sc["pins_stick"] == np.count_nonzero(out.stick == 2) > 0
        assert sc["pins_slip"] == np.count_nonzero(out.stick == 1)
        assert sc["pins_in_contact"] == np.count_nonzero(out.pulley) > 0
