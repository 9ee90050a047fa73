"""fmpy driving the FMU through the default scenario gives the traces of the same inputs through ``Simulator.advance``.

The step sequence is the same on both sides (the plant step the FMU reports, the same number of steps per
communication step, inputs applied at the start of each step), so the traces are compared bit for bit.
The commands close the loop as the mock TCU does: the scenario's ratio set point through the ratio controller
(clamp pressures), its input torque, and its dynamometer load ``load_torque + load_damping * (omega_s - load_speed)``.
"""
from __future__ import annotations

import math

import numpy as np

from cvt_sim.control import ClampRule, RatioController
from cvt_sim.model import ChainModel, ChainState, Inputs
from cvt_sim.params import load_config
from cvt_sim.scenario import load_scenario
from cvt_sim.period import steps_per_period
from cvt_sim.simulate import SCALAR_RECORD_FIELDS, SCALAR_RECORD_INDEX as RI, Simulator

H = 1e-3                 # communication step: the ROS node's control period
HORIZON_S = 0.15         # 150 communication steps of the default scenario's spin-up (keeps the tier short)
NREC = len(SCALAR_RECORD_FIELDS)
LIMIT_REL = 1e-9         # the FMU recomputes the stability limit at the same state: an eigenvalue solve, equal to
                         # the export's up to LAPACK's round-off


class Tcu:
    """The commands of one communication step from the scenario and the plant's record at its start."""

    def __init__(self, cfg):
        self.sc = load_scenario("default")
        self.ctl = RatioController(ClampRule.from_config(cfg))

    def __call__(self, t: float, rec) -> dict[str, float]:
        s = self.sc.at(t)
        cmd = self.ctl.update(H, s["ratio"], rec[RI["ratio_geometric"]], s["input_torque"],
                              rec[RI["running_radius_primary_m"]])
        return {"primary_torque_Nm": s["input_torque"],
                "load_torque_Nm": s["load_torque"] + s["load_damping"] * (rec[RI["pulley_speed_secondary_rad_per_s"]]
                                                                          - s.get("load_speed", 0.0)),
                "primary_pressure_Pa": cmd.primary_pressure_Pa, "secondary_pressure_Pa": cmd.secondary_pressure_Pa}


def _fmu_run(m, cfg, steps: int):
    m.init()
    names = list(SCALAR_RECORD_FIELDS)
    tcu = Tcu(cfg)
    recs = [m.get(names)]
    cmds = []
    t = 0.0
    for _ in range(steps):
        c = tcu(t, recs[-1])
        cmds.append(c)
        m.set(c)
        m.fmu.doStep(t, H)
        t += H
        recs.append(m.get(names))
    return np.array(recs), cmds, m.get(["plant_step_s"])[0]


def _direct_run(cfg, fmu_data, meta, dt: float, steps: int):
    """The same plant through the core's API: the exported settled state and inputs, the FMU's plant step."""
    model = ChainModel.from_config(cfg)
    state = ChainState.load(fmu_data / "settled.npz", model)
    # the plant step: h / n with sim_node's rule (cvt_sim.period) on the core's step (the stored stability limit)
    limit = meta["step_limit"]["dt_limit_s"][cfg.integrator.method]
    n = round(H / dt)
    assert abs(n * dt - H) <= 1e-15, "plant step does not divide the communication step"
    assert n == steps_per_period(H, limit), f"plant step {dt} ({n} a step) is not sim_node's rule on the limit {limit}"
    sim = Simulator(model, state, Inputs(np.array(meta["settled_inputs"])), cfg.integrator.method, dt)
    tcu = Tcu(cfg)
    recs = [sim.scalar_record()]       # the record does not depend on the step
    t = 0.0
    for _ in range(steps):
        c = tcu(t, recs[-1])
        for name, x in c.items():
            setattr(sim.inputs, name, x)
        sim.advance(n)
        recs.append(sim.scalar_record())
        t += H
    return np.array(recs)


def test_default_scenario_traces_equal_a_direct_run_bit_for_bit(master, fmu_data, fmu_meta):
    cfg = load_config(fmu_data / "config.yaml", fmu_meta["overrides"])
    steps = round(HORIZON_S / H)
    fmu_recs, cmds, dt = _fmu_run(master("trace"), cfg, steps)
    direct = _direct_run(cfg, fmu_data, fmu_meta, dt, steps)
    assert fmu_recs.shape == direct.shape == (steps + 1, NREC)
    assert np.isfinite(fmu_recs[:, RI["pulley_speed_primary_rad_per_s"]]).all()
    assert max(c["primary_torque_Nm"] for c in cmds) > 0, "the scenario's torque ramp did not start"
    diff = [SCALAR_RECORD_FIELDS[j] for j in range(NREC) if fmu_recs[:, j].tobytes() != direct[:, j].tobytes()]
    assert not diff, f"FMU and direct traces differ in {diff}"
    assert fmu_recs[-1, RI["t"]] == direct[-1, RI["t"]] and math.isclose(fmu_recs[-1, RI["t"]], HORIZON_S)


def test_integrator_change_keeps_the_stored_settled_state(master, fmu_data, fmu_meta):
    """integrator.method does not touch the settled state: the FMU starts from the exported one (no settling)."""
    m = master("rk4")
    m.fmu.setString([m.vr["integrator.method"]], ["rk4"])
    m.init()
    assert "settling" not in m.messages()
    cfg = load_config(fmu_data / "config.yaml", fmu_meta["overrides"])
    model = ChainModel.from_config(cfg)
    sim = Simulator(model, ChainState.load(fmu_data / "settled.npz", model),
                    Inputs(np.array(fmu_meta["settled_inputs"])), "rk4", 1e-6)
    got = np.array(m.get(list(SCALAR_RECORD_FIELDS)))
    assert got.tobytes() == sim.scalar_record().tobytes(), "not the exported settled state (bit for bit)"
    assert math.isclose(m.get(["plant_step_s"])[0], fmu_meta["step_limit"]["dt_limit_s"]["rk4"], rel_tol=LIMIT_REL)


def test_a_changed_physical_parameter_settles_anew_then_comes_from_the_cache(master, settled_cache):
    def start(name):
        m = master(name)
        vr = m.vr["chain.joint_damping_Ns_per_m"]
        m.fmu.setFloat64([vr], [2.0 * m.fmu.getFloat64([vr])[0] + 1.0])
        m.init()
        return m
    first = start("damped")
    assert "primary sheave held" in first.messages(), f"no settling report: {first.messages()}"
    assert list(settled_cache.glob("settled_*.npz")), "the settled state was not stored in the cache"
    second = start("damped_again")
    assert "settled state from the cache" in second.messages(), second.messages()
    names = list(SCALAR_RECORD_FIELDS)
    assert np.array(first.get(names)).tobytes() == np.array(second.get(names)).tobytes()
    second.fmu.doStep(0.0, H)
    assert math.isfinite(second.get(["pulley_speed_primary_rad_per_s"])[0])
