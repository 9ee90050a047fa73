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
from .tcu import NS_PER_S, stamp_seconds, TcuLaw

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
            "secondary_pressure_Pa": sim.inputs.secondary_pressure_Pa,
            "cylinder_pressure_primary_Pa": float(o["cylinder_pressure_Pa"][0]),
            "cylinder_pressure_secondary_Pa": float(o["cylinder_pressure_Pa"][1])}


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


# The TCU figures of a scenario run (issue "A plant a transmission engineer would trust", item 4)
STEP_MAX_S = 0.01             # setpoint rows closer than this are a step (the scenarios write steps 1 ms apart)
RATIO_STEP_MIN = 0.1          # a ratio change this large is a shift worth a settling time
TORQUE_STEP_MIN_NM = 10.0     # an input-torque change this large is a torque step
RAMP_MIN_PER_S = 0.05         # a setpoint moving at least this fast between rows is a ramp
SETTLE_BAND_REL = 0.02        # "settles within 2 %"
TORQUE_HOLD_MIN_S = 0.5       # a torque step is a hold test only if the ratio setpoint then holds this long
AFTER_STEP_S = 0.2            # slip and ramp tracking are judged outside the first 0.2 s after a step / ramp start


@dataclass(frozen=True)
class ShiftFigures:
    """Per event of the scenario: ratio steps (settling time into the 2 % band), ramps (largest relative
    tracking error after the first 0.2 s; ``judged`` False for a shift that starts in the spin-up), torque
    steps at a ratio then held for at least 0.5 s (largest relative error until the next change) and the
    largest speed-vs-geometric ratio difference outside the spin-up and 0.2 s after any step."""

    ratio_steps: tuple[dict, ...]
    ramps: tuple[dict, ...]
    torque_steps: tuple[dict, ...]
    slip_max_rel: float

    def as_dict(self) -> dict:
        return {"ratio_steps": list(self.ratio_steps), "ramps": list(self.ramps),
                "torque_steps": list(self.torque_steps), "slip_max_rel": self.slip_max_rel}


def shift_figures(series: dict[str, np.ndarray], scenario: Scenario, exclude_s: float = SETTLE_EXCLUDE_S) -> ShiftFigures:
    """The TCU figures of a run's ``series`` (:data:`SERIES`) on ``scenario`` (times from the scenario's start)."""
    t, r_set, r = series["t"] - series["t"][0], series["ratio_setpoint"], series["ratio_measured"]
    ts = np.asarray(scenario.times_s)
    cols = {c: np.array([row[i] for row in scenario.values]) for i, c in enumerate(scenario.channels)}
    rat = cols.get("ratio", np.full(len(ts), np.nan))
    tq = cols.get("input_torque", np.zeros(len(ts)))
    changes = [i for i in range(1, len(ts)) if rat[i] != rat[i - 1] or tq[i] != tq[i - 1]]
    def next_change(t0: float) -> float:
        later = [ts[i - 1] for i in changes if ts[i - 1] >= t0 - 1e-9 and ts[i] > t0 + 1e-9]
        return min(later + [float(t[-1])])
    steps, ramps, torques, quiet = [], [], [], t >= exclude_s
    for i in range(1, len(ts)):
        if ts[i - 1] >= t[-1]:            # the run ended before this event (a shortened or interrupted run)
            break
        dt_row = ts[i] - ts[i - 1]
        step = dt_row <= STEP_MAX_S
        if step and (abs(rat[i] - rat[i - 1]) >= RATIO_STEP_MIN or abs(tq[i] - tq[i - 1]) >= TORQUE_STEP_MIN_NM):
            quiet &= ~((t >= ts[i - 1]) & (t < ts[i] + AFTER_STEP_S))
        if step and abs(rat[i] - rat[i - 1]) >= RATIO_STEP_MIN:
            t_end = next_change(ts[i])
            sel = (t >= ts[i]) & (t <= t_end)
            out = np.abs(r[sel] / rat[i] - 1.0) > SETTLE_BAND_REL
            idx = np.flatnonzero(out)
            settle = (float(t[sel][idx[-1] + 1] - ts[i - 1]) if idx.size and idx[-1] + 1 < sel.sum() else
                      (math.inf if idx.size else 0.0))
            steps.append({"t_s": float(ts[i - 1]), "from": float(rat[i - 1]), "to": float(rat[i]),
                          "settling_time_s": settle, "held_until_s": float(t_end)})
        elif step and abs(tq[i] - tq[i - 1]) >= TORQUE_STEP_MIN_NM and rat[i] == rat[i - 1]:
            t_end = next_change(ts[i])
            if t_end - ts[i] < TORQUE_HOLD_MIN_S:       # the ratio moves on at once (a tip-out with a shift)
                continue
            sel = (t >= ts[i - 1]) & (t <= t_end)
            torques.append({"t_s": float(ts[i - 1]), "from_Nm": float(tq[i - 1]), "to_Nm": float(tq[i]),
                            "ratio": float(rat[i]), "error_max_rel": float(np.max(np.abs(r[sel] / rat[i] - 1.0)))})
        elif not step and abs(rat[i] - rat[i - 1]) / dt_row >= RAMP_MIN_PER_S:
            sel = (t >= ts[i - 1] + AFTER_STEP_S) & (t <= ts[i])
            err = np.abs(r[sel] / r_set[sel] - 1.0)
            ramps.append({"t_s": float(ts[i - 1]), "from": float(rat[i - 1]), "to": float(rat[i]),
                          "rate_per_s": float((rat[i] - rat[i - 1]) / dt_row),
                          "error_max_rel": float(err.max()) if err.size else math.nan,
                          "judged": bool(ts[i - 1] >= exclude_s)})      # a shift during the spin-up is not
    slip = np.abs(series["ratio_speed"][quiet] / series["ratio_geometric"][quiet] - 1.0)
    return ShiftFigures(tuple(steps), tuple(ramps), tuple(torques), float(slip.max()) if slip.size else math.nan)


def describe_shift_figures(fig: dict) -> str:
    """One line of :meth:`ShiftFigures.as_dict` for people (``cvt-sim run --scenario``, the session summary)."""
    parts = [f"step {st['from']:g} -> {st['to']:g} " + (f"into 2 % in {st['settling_time_s']:.2f} s"
                                                         if math.isfinite(st["settling_time_s"])
                                                         else "not settled into 2 % before the next change")
             for st in fig["ratio_steps"]]
    judged = [r["error_max_rel"] for r in fig["ramps"] if r["judged"]]
    if judged:
        parts.append(f"ramps' largest error {100 * max(judged):.1f} %")
    if fig["torque_steps"]:
        parts.append(f"held through torque steps within {100 * max(q['error_max_rel'] for q in fig['torque_steps']):.2f} %")
    parts.append(f"speed vs geometric ratio within {100 * fig['slip_max_rel']:.1f} %")
    return "; ".join(parts)


SERIES = ("t", "ratio_setpoint", "ratio_measured", "ratio_geometric", "ratio_speed", "torque_demand_Nm",
          "load_torque_Nm", "primary_pressure_Pa", "secondary_pressure_Pa", "thrust_ratio_feedforward",
          "thrust_ratio_command", "integrator", "saturated", "pulley_speed_primary_rad_per_s",
          "pulley_speed_secondary_rad_per_s", "sheave_travel_primary_m", "sheave_travel_secondary_m")


def run_scenario(cfg: Config, scenario: Scenario, tcu: dict, *, period_s: float = DEFAULT_PERIOD_S,
                 method: str | None = None, duration_s: float | None = None, sim: Simulator | None = None,
                 progress=None, sink_factory=None) -> SilResult:
    """Play ``scenario`` with the TCU law (parameters ``tcu``: the tcu_node parameter names) on the plant.

    ``sink_factory(sim)``, if given, returns a sink of :func:`cvt_sim.telemetry.offline.record`'s kind that reads
    the simulator itself (an ``.rrd`` writer): it gets every period's state (``add_state``) as the run goes and
    is closed with the run's metadata (also when the run fails)."""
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
    sink = sink_factory(sim) if sink_factory is not None else None
    dur = scenario.duration_s if duration_s is None else duration_s
    k_end = int(round(dur / period_s))
    rows = {k: np.empty(k_end + 1) for k in SERIES}
    try:
        _loop(sim, law, n, period_s, k_end, rows, sink, progress)
    finally:
        if sink is not None:
            sink.close({"scenario": scenario.name, "wall_s": time.perf_counter() - t0})
    meta = {"config": cfg.name, "scenario": scenario.name, "period_s": period_s, "dt_s": sim.dt,
            "integrator": sim.integrator.name, "steps_per_period": n, "wall_s": time.perf_counter() - t0,
            "tcu": {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in tcu.items()}}
    return SilResult(rows, meta)


def stamped(t: float) -> tuple[int, float]:
    """A plant time as the ROS path carries it: ``status`` is stamped with ``t`` rounded to the nanosecond and
    ``tcu_node`` reads the stamp back as seconds (``cvt_msgs_py.convert.stamp_ns`` and ``seconds``, the same
    arithmetic), so the controller sees the same times here and over ROS."""
    ns = int(round(float(t) * NS_PER_S))
    return ns, stamp_seconds(ns)


def _loop(sim: Simulator, law: TcuLaw, n: int, period_s: float, k_end: int, rows: dict, sink, progress) -> None:
    last_ns = None
    for k in range(k_end + 1):
        ns, t = stamped(sim.state.t)
        # tcu_node's dt: the configured period first, then the stamps' difference
        dt = period_s if last_ns is None else (ns - last_ns) * 1e-9
        last_ns = ns
        if sink is not None:
            sink.add_state(k)
        v = status_inputs(sim)
        cmd = law.update(t, v, dt)
        o = sim.scalar_outputs()
        st = cmd.status
        if sink is not None and hasattr(sink, "add_controller"):
            sink.add_controller(t, st)                  # the tcu/status record of this period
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
