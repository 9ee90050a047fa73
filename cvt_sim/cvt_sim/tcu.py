"""The mock transmission controller's law, ROS-free: one update per control period from a plant status.

``tcu_node`` (ROS) and ``cvt-sim run --scenario`` (software in the loop, one process) both run
this class, so they are the same controller code.  Per update, from the plant's status values
(the ``status`` topic's fields; only the ones named in :data:`STATUS_INPUTS` are read) and the
simulated time: the scenario's setpoints (or the fixed ones), the input-torque demand, the
dynamometer load (``load_torque + load_damping * (omega_s - load_speed)``, scenarios with load channels), the
secondary clamp from the clamping rule and the primary pressure from the ratio controller
(:mod:`cvt_sim.control`), and the ``tcu/status`` record.  Pure Python on plain numbers: the
same sequence of calls gives bit-identical commands.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from .control import ClampRule, RatioController, RatioControllerParams
from .params import Config
from .scenario import Scenario

# the plant status fields the law reads (names of the ``status`` topic, cvt_msgs_py.convert.STATUS_FIELDS)
STATUS_INPUTS = ("ratio_geometric", "ratio_speed", "running_radius_primary_m", "contact_radius_primary_m",
                 "pulley_speed_secondary_rad_per_s", "primary_pressure_Pa", "secondary_pressure_Pa",
                 "cylinder_pressure_primary_Pa", "cylinder_pressure_secondary_Pa")   # the last two: if reported
RATIO_FEEDBACKS = ("geometric", "speed")
NS_PER_S = 1_000_000_000


def stamp_seconds(ns: int) -> float:
    """A stamp's integer nanoseconds as seconds, as ``tcu_node`` reads the plant's ``status`` stamp (the
    arithmetic of ``cvt_msgs_py.convert.seconds``); ``cvt-sim run --scenario`` uses it too, so the controller sees
    the same times with and without ROS."""
    return int(ns // NS_PER_S) + int(ns % NS_PER_S) * 1e-9


MIN_RADIUS_M = 1e-3          # the clamp rule's radius when the plant reports none (no pin in contact yet)


@dataclass(frozen=True)
class TcuCommand:
    """The commands of one update and the ``tcu/status`` record (``cvt_msgs_py.convert.TCU_STATUS_FIELDS``)."""

    primary_torque_Nm: float
    load_torque_Nm: float | None            # None: the scenario has no load channels (the load is not commanded)
    primary_pressure_Pa: float
    secondary_pressure_Pa: float
    status: dict[str, float]
    scenario_finished: bool                 # True on the first update after the scenario's last row


class TcuLaw:
    """Setpoints, clamp rule and ratio controller of the mock TCU (see the module doc)."""

    def __init__(self, cfg: Config, rule: ClampRule, params: RatioControllerParams, *,
                 scenario: Scenario | None = None, ratio: float = 1.0, torque_demand: float = 0.0,
                 ratio_feedback: str = "geometric"):
        if ratio_feedback not in RATIO_FEEDBACKS:
            raise ValueError(f"ratio_feedback must be one of {RATIO_FEEDBACKS}, got {ratio_feedback!r}")
        self.cfg = cfg
        self.ctl = RatioController(rule, params)
        self.scenario = scenario
        self.ratio_feedback = ratio_feedback
        self.ratio_set = float(ratio)
        self.torque_set = float(torque_demand)
        self.t_start: float | None = None
        self.done = False

    @classmethod
    def from_parameters(cls, cfg: Config, p: Mapping, scenario: Scenario | None = None) -> "TcuLaw":
        """The law from ``tcu_node``'s parameters by their names (``configs/ros/default.yaml``): the node and the
        ROS-free run (:mod:`cvt_sim.sil`) build it here, so both run the same controller."""
        from .kappa_map import AUTO, load_kappa_map, resolve_map_path
        rule = ClampRule.from_config(cfg, safety_factor=p["safety_factor"], min_force_N=p["min_clamp_force"])
        # thrust_ratio.map: the kappa*(ratio, torque) feed-forward ('auto': the configuration's shipped map, if
        # any; '': the 1-D table); a missing or malformed file is a KappaMapError (a ConfigError: one line)
        map_path = resolve_map_path(p.get("thrust_ratio.map", AUTO), cfg.name)
        kmap = load_kappa_map(map_path) if map_path is not None else None
        cp = RatioControllerParams(
            kp=p["kp"], ki_per_s=p["ki"], thrust_ratio_ratios=tuple(p["thrust_ratio.ratios"]),
            thrust_ratio_values=tuple(p["thrust_ratio.values"]),
            thrust_ratio_min=p["thrust_ratio.limits"][0], thrust_ratio_max=p["thrust_ratio.limits"][1],
            pressure_min_Pa=p["pressure.limits"][0], pressure_max_Pa=p["pressure.limits"][1],
            pressure_rate_Pa_per_s=p["pressure.rate_limit"], rate_feedforward_s=p["rate_feedforward"],
            thrust_ratio_map=kmap)
        return cls(cfg, rule, cp, scenario=scenario, ratio=float(p.get("ratio", 1.0)),
                   torque_demand=float(p.get("torque_demand", 0.0)),
                   ratio_feedback=p.get("ratio_feedback", "geometric"))

    def reset(self) -> None:
        """Plant time went back: controller and scenario restart at the next update."""
        self.ctl.reset()
        self.t_start = None
        self.done = False

    def update(self, t: float, v: Mapping[str, float], dt: float) -> TcuCommand:
        """One control period at plant time ``t`` [s] with status values ``v``; ``dt`` [s] since the last one."""
        if self.t_start is None:
            self.t_start = t
            if self.ctl.last is None:
                self.ctl.reset(v["primary_pressure_Pa"], v["secondary_pressure_Pa"])
        ts = t - self.t_start
        load = None
        active = 0.0
        finished = False
        if self.scenario is not None:
            s = self.scenario.at(ts)
            self.ratio_set = s.get("ratio", self.ratio_set)
            self.torque_set = s.get("input_torque", self.torque_set)
            if "load_torque" in s or "load_damping" in s:
                load = s.get("load_torque", 0.0) + s.get("load_damping", 0.0) * (
                    v["pulley_speed_secondary_rad_per_s"] - s.get("load_speed", 0.0))
            active = 1.0 if ts <= self.scenario.duration_s else 0.0
            if not active and not self.done:
                self.done = finished = True
        r_meas = v["ratio_geometric"] if self.ratio_feedback == "geometric" else v["ratio_speed"]
        rp = v["running_radius_primary_m"] or v["contact_radius_primary_m"]
        if not (r_meas > 0 and rp > 0):
            r_meas, rp = self.ratio_set, max(v["contact_radius_primary_m"], MIN_RADIUS_M)
        omega_p = v["ratio_speed"] * v["pulley_speed_secondary_rad_per_s"]       # omega_p / omega_s * omega_s
        cmd = self.ctl.update(max(dt, 1e-9), self.ratio_set, r_meas, self.torque_set, rp, omega_p)
        # torque coordination: the primary torque follows the demand only as far as the acting clamps carry it (an
        # instant 20 -> 80 N m against clamps that take ~30 ms to rise slipped the chain by 11 % and moved the ratio
        # by 1 %); real TCUs ask the engine for this torque limit while the line pressure rises
        cap = self.ctl.rule.torque_capacity_Nm(self._acting_clamp_N(v), max(rp, MIN_RADIUS_M))
        torque_cmd = math.copysign(min(abs(self.torque_set), cap), self.torque_set)
        status = {
            "ratio_setpoint": self.ratio_set, "ratio_measured": r_meas, "ratio_error": self.ratio_set - r_meas,
            "torque_demand_Nm": self.torque_set, "clamp_torque_Nm": cmd.clamp_torque_Nm,
            "load_torque_Nm": load if load is not None else math.nan,
            "primary_pressure_Pa": cmd.primary_pressure_Pa, "secondary_pressure_Pa": cmd.secondary_pressure_Pa,
            "thrust_ratio_feedforward": cmd.thrust_ratio_feedforward,
            "thrust_ratio_command": cmd.thrust_ratio_command, "integrator": cmd.integrator,
            "primary_radius_m": rp, "saturated": float(cmd.saturated), "scenario_time_s": ts,
            "scenario_active": active}
        return TcuCommand(torque_cmd, load, cmd.primary_pressure_Pa, cmd.secondary_pressure_Pa, status, finished)

    def _acting_clamp_N(self, v: Mapping[str, float]) -> float:
        """The weaker pulley's clamp force now: the cylinder pressures the plant reports (its status), else the
        commanded ones, times the piston areas."""
        rule = self.ctl.rule
        p_p = v.get("cylinder_pressure_primary_Pa", v["primary_pressure_Pa"])
        p_s = v.get("cylinder_pressure_secondary_Pa", v["secondary_pressure_Pa"])
        return min(p_p * rule.piston_area_primary_m2, p_s * rule.piston_area_secondary_m2)
