"""fmpy driving the FMU through the default scenario gives the traces of the same inputs through ``Simulator.advance``.

The step sequence is the same on both sides (the plant step the FMU reports, the same number of steps per
communication step, inputs applied at the start of each step), so the traces are compared bit for bit.
The commands close the loop as the mock TCU does: the scenario's ratio set point through the ratio controller
(clamp pressures), its input torque, and its dynamometer load ``load_torque + load_damping * omega_s``.
"""
from __future__ import annotations

import math

import numpy as np

from cvt_sim.control import ClampRule, RatioController
from cvt_sim.model import ChainModel, ChainState, Inputs
from cvt_sim.params import load_config
from cvt_sim.scenario import load_scenario
from cvt_sim.simulate import SCALAR_RECORD_FIELDS, SCALAR_RECORD_INDEX as RI, Simulator

H = 1e-3                 # communication step: the ROS node's control period
HORIZON_S = 0.15         # 150 communication steps of the default scenario's spin-up (keeps the tier short)
NREC = len(SCALAR_RECORD_FIELDS)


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
                "load_torque_Nm": s["load_torque"] + s["load_damping"] * rec[RI["pulley_speed_secondary_rad_per_s"]],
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
    state = ChainState.load(fmu_data / "settled.npz", ChainModel.from_config(cfg))
    sim0 = Simulator.from_config(cfg, settled=state, inputs=Inputs(np.array(meta["settled_inputs"])))
    # the plant step: h / n with the least n that keeps it within the core's step (its limit here)
    n = round(H / dt)
    assert n * dt == H or abs(n * dt - H) <= 1e-15, "plant step does not divide the communication step"
    assert dt <= sim0.dt and (n == 1 or H / (n - 1) > sim0.dt), "plant step is not the largest within the limit"
    tcu = Tcu(cfg)
    recs = [sim0.scalar_record()]
    sim = Simulator(sim0.model, sim0.state, sim0.inputs, sim0.integrator, dt, sim0.limit)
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


def test_integrator_change_keeps_the_stored_settled_state(master):
    """integrator.method does not touch the settled state: the FMU starts from the exported one (no settling)."""
    a = master("as_exported")
    a.init()
    b = master("rk4")
    b.fmu.setString([b.vr["integrator.method"]], ["rk4"])
    b.init()
    assert "settling" not in b.messages()
    names = ["pulley_angle_primary_rad", "clamp_force_secondary_N", "chain_torque_primary_Nm"]
    assert a.get(names) == b.get(names), "same settled state, same outputs at t = 0"
    assert b.get(["plant_step_s"])[0] < a.get(["plant_step_s"])[0], "rk4's limit is below linear_implicit_2d's"


def test_a_changed_physical_parameter_settles_anew(master, fmu_meta):
    m = master("damped")
    vr = m.vr["chain.joint_damping_Ns_per_m"]
    base = m.fmu.getFloat64([vr])[0]
    m.fmu.setFloat64([vr], [2.0 * base + 1.0])
    m.init()
    assert "settling the plant" in m.messages(), m.messages()
    m.fmu.doStep(0.0, H)
    assert math.isfinite(m.get(["pulley_speed_primary_rad_per_s"])[0])
