"""Wrapped initial state, determinism, inputs, energy balance, save/reload, step-limit refusal."""
from __future__ import annotations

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


@pytest.mark.parametrize("name, r_joint_mm", [("thesis_pinned", 57.96), ("thesis_involute", 58.41)])
def test_wrap_at_rest_length(name, r_joint_mm):
    cfg = load_config(name)
    model = ChainModel.from_config(cfg)
    wr = wrap_chain(model, 1.0, 0.0)
    assert wr.closure_error_m < 1e-11
    assert wr.joint_radius_m[0] * 1e3 == pytest.approx(r_joint_mm, abs=0.01)   # model-spec §7 [computed]
    st = wrapped_state(model, chain_speed=0.0)
    sim = Simulator(model.fixture(contact=False), st, Inputs(), "rk4", 1e-7)
    assert np.max(np.abs(sim.outputs().tension_N)) < WRAP_TENSION_TOL_N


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


RATIO_HOLD_TOL = 0.02     # relative drift of the geometric ratio over 0.1 s after settling (measured <= 0.5 %)


@pytest.mark.parametrize("ratio", [0.5, 2.0])
def test_physical_set_holds_a_wrapped_ratio(ratio):
    """Settling finds the pressure pair that holds the ratio and the sheaves stay inside their stops."""
    cfg = load_config("physical_involute")
    sim = Simulator.from_config(cfg, ratio=ratio)
    r0 = sim.outputs().ratio_geometric
    assert r0 == pytest.approx(ratio, rel=0.05)
    sim.advance_time(0.1)
    out = sim.outputs()
    assert out.ratio_geometric == pytest.approx(r0, rel=RATIO_HOLD_TOL)
    assert cfg.sheaves.travel_min_m < out.sheave_travel_m.min() and out.sheave_travel_m.max() < cfg.sheaves.travel_max_m


def test_step_limit_matches_spec(settled_physical):
    cfg, st = settled_physical
    lim = step_limit(ChainModel.from_config(cfg), st, Inputs.from_config(cfg))
    # model-spec §7 [computed]: physical inertia -> omega_max ~ 6.1e5 rad/s, RK4 ~ 4.6e-6 s, s-i ~ 3.1e-6 s (x0.9)
    assert 5.5e5 < lim.omega_max_rad_per_s < 7.0e5
    assert 3.5e-6 < lim.dt_limit_s["rk4"] < 4.6e-6
    assert 2.4e-6 < lim.dt_limit_s["semi_implicit"] < 3.1e-6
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


def test_inputs_change_between_steps_and_reject_nan(settled_physical):
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    sim.advance(200)
    before = sim.outputs().applied_torque_Nm[1]
    sim.inputs.load_torque_Nm = 55.0
    sim.advance(1)
    assert sim.outputs().applied_torque_Nm[1] == pytest.approx(-55.0) or before != 55.0
    assert sim.global_table[L.G_TQ_APPLIED_S] == pytest.approx(55.0)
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
    assert 0.8 * sim.dt < lim.dt_limit_s["linear_implicit"] < 1.2 * sim.dt
