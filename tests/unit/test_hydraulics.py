"""Hydraulic clamp actuation (model-spec §11): valve lag, flow-limited filling, no runaway; bad input.

Physics checked, each against a closed form of the parameters (never a kernel output):

* the valve pressure follows a command step as a first-order lag of time constant
  ``1 / (2 pi f_v)``, and the cylinder pressure settles at the command;
* a sheave driven by a large pressure imbalance moves no faster than ``Q_max / A``, and
  reaches that speed (the cap is the flow limit, not something slower);
* on the full chain a thrust ratio of 3 (which ran into the travel stop within 0.12 s with
  the ideal pressure source) shifts at a bounded, flow-limited rate;
* ``ideal`` mode is the pressure source of model-spec §6: no valve parameter changes its run;
* a valve or actuator value out of range is one ``cvt-sim: error:`` line naming key and file.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.cli import main
from cvt_sim.control import ClampRule
from cvt_sim.kernel import layout as L
from cvt_sim.model import ChainModel, ChainState, Inputs
from cvt_sim.params import ConfigError, load_config
from cvt_sim.shifting import thrust_pressures
from cvt_sim.simulate import Simulator

VALVE_TAU_REL_TOL = 2e-3       # the lag is integrated by RK4 at tau / 4000: exact to ~1e-6; the 63 % time is
                               # read by linear interpolation between records 1e-5 s apart (1e-3 of tau)
FINAL_PRESSURE_REL_TOL = 1e-3  # after 10 time constants the residual is e^-10 = 5e-5
FLOW_CAP_REL_TOL = 0.01        # the volume rate A z' equals Q_max up to the oil's compression, (V / beta) p_c'
FLOW_CAP_REACHED = 0.9         # ... and gets within 10 % of it (the cap is what limits the speed)


def _valve_cfg(**over):
    cfg = load_config("physical_involute", {"hydraulics.mode": "valve", **over})
    return cfg


def _lone_sheave(cfg, *, hold: bool, p0: float):
    """One held element, no contact: the movable sheaves alone, their cylinders at ``p0``."""
    model = ChainModel.from_config(cfg).fixture(n=1, free=np.array([0]), contact=False, kinematic_pulleys=True,
                                                sheave_mode=L.SHEAVE_PRESSURE, sheave_hold=3 if hold else 0)
    st = ChainState(1)
    st.set_poses(np.array([[0.0, 0.2, 0.0]]))
    o = L.state_offsets(1)
    st.y[o["hyd"]:o["hyd"] + 4] = p0
    u = Inputs()
    u.primary_pressure_Pa = u.secondary_pressure_Pa = p0
    return model, st, u, o


def test_valve_pressure_step_is_a_first_order_lag():
    cfg = _valve_cfg()
    h = cfg.hydraulics
    tau = 1.0 / (2.0 * math.pi * h.valve_bandwidth_Hz)
    p0, p1 = 1.0e6, 3.0e6
    model, st, u, o = _lone_sheave(cfg, hold=True, p0=p0)
    sim = Simulator(model, st, u, "rk4", tau / 4000.0)
    sim.inputs.primary_pressure_Pa = p1
    every = 40
    n = int(10 * tau / (every * sim.dt))
    t, pv, pc = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        sim.advance(every)
        t[i] = sim.state.t
        pv[i], pc[i] = sim.state.y[o["hyd"]], sim.state.y[o["hyd"] + 2]
    frac = (pv - p0) / (p1 - p0)
    t63 = float(np.interp(1.0 - math.exp(-1.0), frac, t))
    assert t63 == pytest.approx(tau, rel=VALVE_TAU_REL_TOL), f"valve 63 % time {t63 * 1e3:.4f} ms, tau_v {tau * 1e3:.4f} ms"
    assert pc[-1] == pytest.approx(p1, rel=FINAL_PRESSURE_REL_TOL)
    t63c = float(np.interp(1.0 - math.exp(-1.0), (pc - p0) / (p1 - p0), t))
    assert tau <= t63c <= 1.5 * tau, f"cylinder 63 % time {t63c * 1e3:.3f} ms against the valve's {tau * 1e3:.3f} ms"
    out = sim.outputs()
    assert out.status_record()["cylinder_pressure_primary_Pa"] == pc[-1]


def test_sheave_speed_is_capped_by_the_valve_flow():
    """A free sheave under a pressure far above what resists it fills at Q_max: z' = -Q_max / A."""
    cfg = _valve_cfg()
    h, s = cfg.hydraulics, cfg.sheaves
    cap = h.max_flow_m3_per_s / s.piston_area_primary_m2
    model, st, u, o = _lone_sheave(cfg, hold=False, p0=0.0)
    st.y[o["sheave"]:o["sheave"] + 2] = s.travel_max_m - 1e-3
    sim = Simulator(model, st, u, "rk4", 2e-6)
    sim.inputs.primary_pressure_Pa = 4.0e6
    rates = []
    for _ in range(300):                  # 0.3 s: the 17 mm of travel at <= 28 mm/s takes > 0.6 s
        sim.advance(500)
        rates.append(sim.state.sheave_rate_m_per_s[0])
    rates = np.asarray(rates)
    assert np.min(rates) >= -cap * (1.0 + FLOW_CAP_REL_TOL), (
        f"sheave closes at {-np.min(rates) * 1e3:.3f} mm/s, the flow cap Q_max / A is {cap * 1e3:.3f} mm/s")
    assert np.min(rates) <= -FLOW_CAP_REACHED * cap
    assert sim.state.sheave_travel_m[0] > s.travel_min_m      # not at the stop yet


def test_ideal_mode_is_the_pressure_source_bit_for_bit(settled_physical, bit_equal):
    """``hydraulics.mode: ideal`` is the model-spec §6 plant: no valve parameter changes its run, bit for bit."""
    cfg, st = settled_physical
    ideal = cfg.with_overrides({"hydraulics.mode": "ideal"})
    a = Simulator.from_config(ideal, settled=st, method="semi_implicit")
    b = Simulator.from_config(cfg.with_overrides({"hydraulics.mode": "ideal",
                                                  "hydraulics.max_flow_m3_per_s": 1e-6}), settled=st,
                              method="semi_implicit")
    for sim in (a, b):
        sim.advance(200)
    assert bit_equal(a.state.y, b.state.y)


# full chain: a thrust-ratio step from a settled 1:1 state at 100 rad/s, 20 N m
RUNAWAY_WINDOW_S = 0.15       # the ideal source ran into the stop within 0.12 s at kappa = 3 (issue table)
MAX_SHIFT_RATE_PER_S = 3.0    # production kickdowns peak at 1-3 /s, limited by the oil flow


@pytest.fixture(scope="module")
def settled_100():
    from cvt_sim.shifting import operating_config
    from cvt_sim.simulate import settle
    cfg = operating_config(_valve_cfg(), 100.0, 20.0, 1.0)
    state, balanced, _ = settle(cfg)
    return cfg, state, balanced


@pytest.mark.parametrize("kappa", [3.0, 0.3])
def test_no_runaway_after_a_thrust_ratio_step(settled_100, kappa):
    cfg, state, balanced = settled_100
    sim = Simulator.from_config(cfg, settled=state, inputs=balanced)
    rule = ClampRule.from_config(cfg)
    p_p, p_s = thrust_pressures(rule, kappa, 20.0, float(sim.outputs().running_radius_m[0]))
    sim.inputs.primary_pressure_Pa, sim.inputs.secondary_pressure_Pa = p_p, p_s
    cap = cfg.hydraulics.max_flow_m3_per_s / cfg.sheaves.piston_area_primary_m2
    r0 = sim.outputs().ratio_geometric
    zmax_rate = 0.0
    n = int(round(0.005 / sim.dt))
    for _ in range(int(RUNAWAY_WINDOW_S / 0.005)):
        sim.advance(n)
        zmax_rate = max(zmax_rate, float(np.max(np.abs(sim.state.sheave_rate_m_per_s))))
        z = sim.state.sheave_travel_m
        assert np.all((z > cfg.sheaves.travel_min_m) & (z < cfg.sheaves.travel_max_m)), f"sheave at a stop: {z}"
    rate = (sim.outputs().ratio_geometric - r0) / RUNAWAY_WINDOW_S
    assert abs(rate) <= MAX_SHIFT_RATE_PER_S
    assert (rate < 0) if kappa > 1 else (rate > 0)
    assert zmax_rate <= cap * (1.0 + FLOW_CAP_REL_TOL) * 2.0   # both cylinders: the draining one may run at Q_max too


@pytest.mark.parametrize("override, needle", [
    ({"hydraulics.valve_area_m2": -1e-6}, "hydraulics.valve_area"),
    ({"hydraulics.valve_bandwidth_Hz": 0.0}, "hydraulics.valve_bandwidth"),
    ({"hydraulics.mode": "valve", "hydraulics.supply_pressure_Pa": 1.0e6}, "hydraulics.supply_pressure"),
    ({"sheaves.piston_area_primary_m2": -1e-3}, "sheaves.piston_area_primary"),
])
def test_bad_actuator_values_are_refused_naming_the_key(override, needle):
    with pytest.raises(ConfigError, match=needle):
        load_config("physical_involute", override)


def test_bad_actuator_value_in_a_file_is_one_error_line(tmp_path, capsys):
    from pathlib import Path
    text = Path(load_config("physical_involute").source_file).read_text()
    bad = text.replace("valve_bandwidth: {value: 20,", "valve_bandwidth: {value: 0,")
    assert bad != text
    f = tmp_path / "bad.yaml"
    f.write_text(bad)
    rc = main(["run", "--config", str(f), "--duration", "0.001"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1
    assert err[0].startswith("cvt-sim: error:") and "hydraulics.valve_bandwidth" in err[0] and str(f) in err[0]
