"""Software in the loop without ROS: the plant and the mock TCU's law in one process, on simulated time.

The loop is the ROS lockstep session's, period for period: the plant settles and starts as
``sim_node`` does (primary in torque mode, no torque until commanded, the step dividing the
control period), publishes its status at ``t_k``; the controller (:class:`cvt_sim.tcu.TcuLaw`,
the code ``tcu_node`` runs) answers with the commands, which hold over the next period.
Deterministic: the same configuration, scenario and period give bit-identical traces.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .params import Config
from .scenario import Scenario
from .simulate import Simulator
from .period import steps_per_period
from .tcu import TcuLaw

DEFAULT_PERIOD_S = 0.001
SETTLE_EXCLUDE_S = 1.0      # tracking figures leave out the spin-up


def status_inputs(sim: Simulator) -> dict[str, float]:
    """The status fields the TCU law reads, from the plant's outputs (the ``status`` topic's values)."""
    o = sim.scalar_outputs()
    return {"ratio_geometric": o["ratio_geometric"], "ratio_speed": o["ratio_speed"],
            "running_radius_primary_m": float(o["running_radius_m"][0]),
            "contact_radius_primary_m": float(o["contact_radius_m"][0]),
            "pulley_speed_secondary_rad_per_s": float(o["pulley_speed_rad_per_s"][1]),
            "primary_pressure_Pa": sim.inputs.primary_pressure_Pa,
            "secondary_pressure_Pa": sim.inputs.secondary_pressure_Pa}


@dataclass
class SilResult:
    series: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def summary(self) -> dict[str, float]:
        s = self.series
        t = s["t"]
        sel = t >= min(SETTLE_EXCLUDE_S, 0.5 * t[-1])
        err = (s["ratio_measured"][sel] - s["ratio_setpoint"][sel]) / s["ratio_setpoint"][sel]
        slip = np.abs(s["ratio_speed"][sel] / s["ratio_geometric"][sel] - 1.0)
        return {"duration_s": float(t[-1]), "ratio_error_max_rel": float(np.max(np.abs(err))),
                "ratio_error_rms_rel": float(np.sqrt(np.mean(err ** 2))),
                "speed_vs_geometric_ratio_max_rel": float(np.max(slip)),
                "ratio_end": float(s["ratio_measured"][-1]), "setpoint_end": float(s["ratio_setpoint"][-1]),
                "thrust_ratio_command_range": [float(np.min(s["thrust_ratio_command"])),
                                               float(np.max(s["thrust_ratio_command"]))],
                "saturated_fraction": float(np.mean(s["saturated"]))}

    def save_npz(self, path) -> None:
        import json
        np.savez(path, meta=json.dumps(self.meta, default=float), **self.series)


SERIES = ("t", "ratio_setpoint", "ratio_measured", "ratio_geometric", "ratio_speed", "torque_demand_Nm",
          "load_torque_Nm", "primary_pressure_Pa", "secondary_pressure_Pa", "thrust_ratio_feedforward",
          "thrust_ratio_command", "integrator", "saturated", "pulley_speed_primary_rad_per_s",
          "pulley_speed_secondary_rad_per_s", "sheave_travel_primary_m", "sheave_travel_secondary_m")


def run_scenario(cfg: Config, scenario: Scenario, tcu: dict, *, period_s: float = DEFAULT_PERIOD_S,
                 method: str | None = None, duration_s: float | None = None, sim: Simulator | None = None,
                 progress=None) -> SilResult:
    """Play ``scenario`` with the TCU law (parameters ``tcu``: the tcu_node parameter names) on the plant."""
    t0 = time.perf_counter()
    if sim is None:
        from .cache import settled_simulator
        sim, _ = settled_simulator(cfg, method=method)          # as sim_node starts (same cache, same bits)
    n = steps_per_period(period_s, sim.dt)             # sim_node's rule (auto dt: its step, less the headroom)
    sim = Simulator(sim.model, sim.state, sim.inputs, sim.integrator, period_s / n, sim.limit)
    sim.inputs.primary_mode = "torque"
    sim.inputs.primary_torque_Nm = 0.0
    sim.inputs.load_torque_Nm = 0.0
    law = TcuLaw.from_parameters(cfg, tcu, scenario)         # what tcu_node builds from the same names
    dur = scenario.duration_s if duration_s is None else duration_s
    k_end = int(round(dur / period_s))
    rows = {k: np.empty(k_end + 1) for k in SERIES}
    for k in range(k_end + 1):
        t = k * n * sim.dt
        v = status_inputs(sim)
        cmd = law.update(t, v, period_s)
        o = sim.scalar_outputs()
        st = cmd.status
        for name in ("ratio_setpoint", "ratio_measured", "torque_demand_Nm", "load_torque_Nm", "thrust_ratio_feedforward",
                     "thrust_ratio_command", "integrator", "saturated"):
            rows[name][k] = st[name]
        rows["t"][k] = t
        rows["ratio_geometric"][k], rows["ratio_speed"][k] = v["ratio_geometric"], v["ratio_speed"]
        rows["primary_pressure_Pa"][k], rows["secondary_pressure_Pa"][k] = cmd.primary_pressure_Pa, cmd.secondary_pressure_Pa
        rows["pulley_speed_primary_rad_per_s"][k], rows["pulley_speed_secondary_rad_per_s"][k] = o["pulley_speed_rad_per_s"]
        rows["sheave_travel_primary_m"][k], rows["sheave_travel_secondary_m"][k] = o["sheave_travel_m"]
        if k == k_end:
            break
        sim.inputs.primary_torque_Nm = cmd.primary_torque_Nm
        if cmd.load_torque_Nm is not None:
            sim.inputs.load_torque_Nm = cmd.load_torque_Nm
        sim.inputs.primary_pressure_Pa = cmd.primary_pressure_Pa
        sim.inputs.secondary_pressure_Pa = cmd.secondary_pressure_Pa
        sim.advance(n)
        if progress is not None and k % 100 == 0:
            progress(k / k_end)
    meta = {"config": cfg.name, "scenario": scenario.name, "period_s": period_s, "dt_s": sim.dt,
            "integrator": sim.integrator.name, "steps_per_period": n, "wall_s": time.perf_counter() - t0,
            "tcu": {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in tcu.items()}}
    return SilResult(rows, meta)


def tcu_parameters(overrides: dict | None = None) -> dict:
    """The tcu_node parameters of the shipped ROS parameter file (``configs/ros/default.yaml``), overridden."""
    from pathlib import Path

    from .params import read_yaml_mapping
    raw = read_yaml_mapping(Path(__file__).resolve().parent / "configs" / "ros" / "default.yaml")
    def num(v):          # PyYAML (YAML 1.1) reads 1.0e5 as a string; the ROS parameter parser does not
        if isinstance(v, list):
            return [num(x) for x in v]
        if isinstance(v, str):
            try:
                return float(v)
            except ValueError:
                return v
        return v
    p = {k: num(v) for k, v in raw["/**/tcu_node"]["ros__parameters"].items()}
    p.update(overrides or {})
    return p
