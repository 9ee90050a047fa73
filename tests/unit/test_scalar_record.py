"""The compiled scalar record (``Simulator.fill_record``) equals the numpy definition bit for bit."""
from __future__ import annotations

import numpy as np

from cvt_sim.kernel import gather as R
from cvt_sim.kernel import layout as L
from cvt_sim.model import ChainModel, Inputs
from cvt_sim.simulate import SCALAR_RECORD_FIELDS, SCALAR_RECORD_INDEX, Simulator

RANDOM_STATES = 300          # random (y, el, gl) tables: every branch (no pins on a pulley, standing pulleys, E_in = 0)
SUM_LENGTHS = (*range(0, 400), 1000, 4099, 20000)  # numpy switches summation scheme at 8 and 128 values, halves above


def _bits(x: float) -> bytes:
    return np.float64(x).tobytes()


def _record_matches(sim: Simulator, same) -> None:
    """Record, the dict path and the numpy definition agree, field by field, bit for bit."""
    ref = sim._scalar_fields_reference()
    rec = sim.scalar_record()
    assert same(sim._scalar_fields(), ref)
    out = sim.outputs()
    for name, v in ref.items():
        assert same(getattr(out, name), v), name
    flat = {"t": ref["t"], "ratio_geometric": ref["ratio_geometric"], "ratio_speed": ref["ratio_speed"],
            "chain_speed_m_per_s": ref["chain_speed_m_per_s"], "efficiency": ref["efficiency"]}
    for stem, unit in (("pulley_angle", "rad"), ("pulley_speed", "rad_per_s"), ("chain_torque", "Nm"),
                       ("applied_torque", "Nm"), ("sheave_travel", "m"), ("clamp_force", "N"),
                       ("running_radius", "m"), ("contact_radius", "m")):
        arr = ref[f"{stem}_{unit}"]
        flat[f"{stem}_primary_{unit}"], flat[f"{stem}_secondary_{unit}"] = arr[0], arr[1]
    flat.update({f"P_{k}_W": v for k, v in ref["power_W"].items()})
    flat.update({f"{k}_J": v for k, v in ref["energy_J"].items()})
    stick = out.stick
    pul = out.pulley
    flat.update(pins_stick=np.count_nonzero(stick == 2), pins_slip=np.count_nonzero(stick == 1),
                pins_in_contact=np.count_nonzero(pul))
    flat["chain_slip_m_per_s"] = float(np.mean(out.slip_m_per_s[pul > 0])) if np.any(pul > 0) else 0.0
    flat["pressure_primary_Pa"] = sim.inputs.primary_pressure_Pa
    flat["pressure_secondary_Pa"] = sim.inputs.secondary_pressure_Pa
    flat["cylinder_pressure_primary_Pa"], flat["cylinder_pressure_secondary_Pa"] = ref["cylinder_pressure_Pa"]
    assert set(flat) == set(SCALAR_RECORD_FIELDS)
    for name, v in flat.items():
        assert _bits(rec[SCALAR_RECORD_INDEX[name]]) == _bits(v), name
    sc = sim.scalar_outputs()
    assert (sc["pins_stick"], sc["pins_slip"], sc["pins_in_contact"]) == \
        (flat["pins_stick"], flat["pins_slip"], flat["pins_in_contact"])


def test_np_sum_is_numpys_summation():
    rng = np.random.default_rng(3)
    for n in SUM_LENGTHS:
        a = rng.standard_normal(n) * 10.0 ** rng.integers(-4, 5, n)
        assert _bits(R.np_sum(a, n)) == _bits(a.sum()), n
        if n:
            assert _bits(R.np_sum(a, n) / n) == _bits(a.mean()), n


def test_record_of_a_running_chain_is_bit_identical(settled_physical, bit_equal):
    cfg, st = settled_physical
    inp = Inputs.from_config(cfg)
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), inp, "semi_implicit", 2.5e-6)
    _record_matches(sim, bit_equal)                          # the settled state: no input work yet (efficiency NaN)
    sim.inputs.primary_torque_Nm, sim.inputs.load_torque_Nm = 20.0, 20.0
    for _ in range(4):
        sim.advance(150)
        _record_matches(sim, bit_equal)
    assert sim.fill_record(np.empty(len(SCALAR_RECORD_FIELDS)))


def test_record_of_random_tables_is_bit_identical(settled_physical, bit_equal):
    """Random outputs tables hit every branch: no pin on a pulley, standing pulleys, E_in <= 0, codes 0..3."""
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    rng = np.random.default_rng(7)
    n = sim.model.n
    for trial in range(RANDOM_STATES):
        sim.state.y[:] = rng.standard_normal(sim.state.y.size) * 10.0 ** rng.integers(-3, 4, sim.state.y.size)
        sim._el[:] = rng.standard_normal(sim._el.shape)
        sim._gl[:] = rng.standard_normal(sim._gl.shape) * 1e3
        p_on = rng.uniform(0.0, 1.0)
        sim._el[:, L.E_PULLEY] = np.where(rng.uniform(size=n) < p_on, rng.integers(1, 3, n), 0)
        sim._el[:, L.E_STICK] = rng.integers(0, 4, n)
        o = sim.model.offsets
        if trial % 5 == 0:
            sim.state.y[o["pulley_rate"] + rng.integers(0, 2)] = 0.0      # a standing pulley
        if trial % 7 == 0:
            sim._el[:, L.E_PULLEY] = 0                                     # no pin in contact at all
        if trial % 3 == 0:
            sim.state.y[o["acc"]] = -abs(sim.state.y[o["acc"]])            # no input work
        sim.state.steps = int(rng.integers(0, 10**6))
        sim.state.t = sim.state.steps * sim.dt
        _record_matches(sim, bit_equal)


def test_record_flags_a_non_finite_state(settled_physical):
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    buf = np.empty(len(SCALAR_RECORD_FIELDS))
    assert sim.fill_record(buf)
    sim.state.y[3 * sim.model.n + 5] = np.nan       # one element velocity
    assert not sim.fill_record(buf)
    sim.state.y[3 * sim.model.n + 5] = 0.0
    sim._gl[L.G_TQ_CHAIN_S] = np.inf
    assert not sim.fill_record(buf)


def test_element_record_equals_outputs(settled_physical):
    from cvt_sim.simulate import ELEMENT_RECORD_COLUMNS
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    sim.inputs.primary_torque_Nm, sim.inputs.load_torque_Nm = 20.0, 20.0
    sim.advance(200)
    out, tab = sim.outputs(), sim.element_record()
    want = np.column_stack([out.poses, out.velocities, out.tension_N, out.joint_force_N, out.normal_force_N,
                            out.friction_circ_N, out.force_radial_N, out.slip_m_per_s,
                            out.stick.astype(np.float64), out.pulley.astype(np.float64)])
    assert tab.shape == (sim.model.n, len(ELEMENT_RECORD_COLUMNS)) == want.shape
    assert tab.tobytes() == want.tobytes()
    assert sim.fill_elements(tab)
    sim.state.y[4] = np.inf
    assert not sim.fill_elements(tab)
