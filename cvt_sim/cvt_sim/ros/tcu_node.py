"""``tcu_node``: a mock transmission controller for ``sim_node`` (or any plant with the same topics).

Takes a ratio setpoint (``cmd/ratio``) and an input-torque demand (``cmd/torque_demand``),
or plays a scenario (parameter ``scenario``), and commands the plant: the primary
torque, the secondary clamp pressure from the clamping rule ``F_s = SF T cos(beta) /
(2 mu R_p)`` and the primary pressure from a ratio controller (PI on the ratio error
with feed-forward from the steady-state thrust ratio, pressure and rate limits) —
both in :mod:`cvt_sim.control`, ROS-free.  With a scenario that has load channels it
also commands the load torque (a dynamometer: ``load_torque + load_damping * (omega_s - load_speed)``).

It runs on simulated time: each update is triggered by a ``status`` record of the
plant and uses its stamp, so in ``lockstep`` (``mode: lockstep``, it then answers every
period with ``cmd/ready``) the pair is deterministic whatever the machine speed.
"""
from __future__ import annotations

import math
import sys
import threading

from .runtime import (declare, early_stop_flag, interval, make_executor, non_negative, one_of, params_file_spec,
                      ParamSpec, positive, quiet_rosidl_import, report_startup_error, shutdown_ros, spin_slice,
                      start_ros, StartupError, StopFlag)

PROG = "tcu_node"
SPIN_SLICE_S = 0.1             # the executor hands messages to the callbacks in slices this long (stop checked between)
RATIO_RANGE = (0.3, 3.0)        # accepted ratio setpoints (the wrap covers about 0.45-2.2)
TORQUE_RANGE = (-1e4, 1e4)      # accepted torque demands [N m]
STAMP_GRID_TOL_NS = 1000        # a status stamp within 1 us of the controller grid is on it (ns rounding)


def _specs() -> list[ParamSpec]:
    from .plant.settings import QOS_DEPTH_RANGE
    from ..control import (DEFAULT_MIN_CLAMP_FORCE_N, DEFAULT_PRESSURE_RANGE_PA, DEFAULT_PRESSURE_RATE_PA_PER_S,
                           DEFAULT_RATE_FEEDFORWARD_S, DEFAULT_RATIO_KI, DEFAULT_RATIO_KP, DEFAULT_SAFETY_FACTOR,
                           DEFAULT_THRUST_RATIO_RANGE)
    return [
        params_file_spec(),
        ParamSpec("config", "physical_involute", "plant parameter set the clamp rule is calibrated for "
                  "(friction, sheave angle, piston areas)", read_only=True),
        ParamSpec("overrides", [], "configuration overrides 'section.field=value'", read_only=True,
                  type_name="string_array"),
        ParamSpec("scenario", "", "scenario to play on simulated time (shipped name or YAML file; '' = follow "
                  "cmd/ratio and cmd/torque_demand)", read_only=True),
        ParamSpec("mode", "realtime", "the plant's timing mode; lockstep: answer every period with cmd/ready",
                  one_of("realtime", "fast", "lockstep"), read_only=True),
        ParamSpec("period", 0.001, "controller period [s of simulated time]; the plant must publish status at "
                  "least this often", positive, read_only=True),
        ParamSpec("ratio", 1.0, "ratio setpoint until cmd/ratio or a scenario gives one",
                  lambda v: None if RATIO_RANGE[0] <= v <= RATIO_RANGE[1] else f"must lie in {list(RATIO_RANGE)}"),
        ParamSpec("torque_demand", 0.0, "input-torque demand [N m] until cmd/torque_demand or a scenario gives one",
                  lambda v: None if TORQUE_RANGE[0] <= v <= TORQUE_RANGE[1] else "out of range"),
        ParamSpec("ratio_feedback", "geometric", "measured ratio: geometric (pin radii) or speed (omega_p / "
                  "omega_s)", one_of("geometric", "speed")),
        ParamSpec("safety_factor", DEFAULT_SAFETY_FACTOR, "clamp safety factor SF >= 1",
                  lambda v: None if v >= 1 else "must be >= 1", read_only=True),
        ParamSpec("min_clamp_force", DEFAULT_MIN_CLAMP_FORCE_N, "secondary clamp floor [N]", non_negative,
                  read_only=True),
        ParamSpec("kp", DEFAULT_RATIO_KP, "thrust ratio per unit ratio error", non_negative, read_only=True),
        ParamSpec("ki", DEFAULT_RATIO_KI, "integral gain [1/s]", non_negative, read_only=True),
        ParamSpec("rate_feedforward", DEFAULT_RATE_FEEDFORWARD_S, "setpoint-rate feed-forward [s]: kappa per unit "
                  "ratio rate at 100 rad/s of primary speed (scaled by 100 / omega_p)", non_negative, read_only=True),
        ParamSpec("thrust_ratio.ratios", [1.0], "ratios of the steady-state thrust-ratio table", read_only=True,
                  type_name="double_array"),
        ParamSpec("thrust_ratio.values", [1.0], "F_p / F_s holding each ratio (feed-forward)", read_only=True,
                  type_name="double_array"),
        ParamSpec("thrust_ratio.map", "auto", "kappa*(ratio, torque) feed-forward map (cvt-sim shiftmap "
                  "--write-kappa-map): a YAML file or shipped map name; 'auto' = the shipped map of 'config' if "
                  "one ships, else the table; '' = the thrust_ratio.ratios/values table", read_only=True),
        ParamSpec("thrust_ratio.limits", list(DEFAULT_THRUST_RATIO_RANGE), "commanded F_p / F_s range", interval,
                  read_only=True),
        ParamSpec("pressure.limits", list(DEFAULT_PRESSURE_RANGE_PA), "commanded pressure range [Pa]", interval,
                  read_only=True),
        ParamSpec("pressure.rate_limit", DEFAULT_PRESSURE_RATE_PA_PER_S, "pressure slew limit [Pa/s]", positive,
                  read_only=True),
        ParamSpec("exit_after_scenario", False, "exit (status 0) when the scenario has played", read_only=True),
        ParamSpec("qos_depth", 10, "history depth of the tcu/status writer (contract: 10); a subscriber that must "
                  "not lose a record on a busy machine may ask for more, e.g. 1000", read_only=True,
                  range=QOS_DEPTH_RANGE),
    ]


class Tcu:
    def __init__(self, node, p: dict, stop: StopFlag):
        from ..params import ConfigError, load_config, parse_set_args
        from ..scenario import load_scenario
        from ..tcu import TcuLaw
        from cvt_msgs_py import convert as C
        from cvt_msgs_py import topics as T
        self.node, self.p, self.stop, self.C, self.T = node, p, stop, C, T
        self.log = node.get_logger()
        try:
            cfg = load_config(p["config"], parse_set_args(list(p["overrides"])))
            scenario = load_scenario(p["scenario"]) if p["scenario"] else None
            # the control law itself is ROS-free (cvt_sim.tcu): the same code runs in `cvt-sim run --scenario`
            self.law = TcuLaw.from_parameters(cfg, p, scenario)
        except (ConfigError, ValueError) as exc:
            raise StartupError(" ".join(str(exc).split())) from None
        self.cfg = cfg
        self.scenario = scenario
        self.period_ns = C.stamp_ns(p["period"])
        self.last_ns: int | None = None
        self.lock = threading.Lock()
        self._make_interfaces()

    def _make_interfaces(self) -> None:
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import FluidPressure, PointCloud2
        from std_msgs.msg import Float64, Float64MultiArray, Header
        T, nd = self.T, self.node
        self.pub_torque = nd.create_publisher(Float64, T.CMD_PRIMARY_TORQUE, T.COMMAND_QOS)
        self.pub_pp = nd.create_publisher(FluidPressure, T.CMD_PRIMARY_PRESSURE, T.COMMAND_QOS)
        self.pub_ps = nd.create_publisher(FluidPressure, T.CMD_SECONDARY_PRESSURE, T.COMMAND_QOS)
        self.pub_act = nd.create_publisher(Float64MultiArray, T.CMD_ACTUATORS, T.COMMAND_QOS)
        self.pub_ready = nd.create_publisher(Header, T.CMD_READY, T.COMMAND_QOS)
        self.pub_status = nd.create_publisher(PointCloud2, T.TCU_STATUS,
                                              T.with_depth(T.OUTPUT_QOS, int(self.p["qos_depth"])))
        # both per-period messages go out from serialized templates (convert.Serialized): building them as Python
        # messages each period took a tenth of this node's CPU
        self._status_bytes = self.C.RecordSerializer(self.C.TCU_STATUS_FIELDS)
        self._actuators_bytes = self.C.ActuatorsSerializer()
        nd.create_subscription(Float64, T.CMD_RATIO, self._on_ratio, T.COMMAND_QOS)
        nd.create_subscription(Float64, T.CMD_TORQUE_DEMAND, self._on_torque, T.COMMAND_QOS)
        # status is read from its serialized bytes (the logger's checked template reader, ros/raw_decode.py): rclpy's
        # own deserialization and the cloud converter took ~0.3 ms of the ~1.4 ms a period cost this node
        from .raw_decode import decoders
        from ..tcu import stamp_seconds
        self._decode, self._seconds = decoders()[T.STATUS], stamp_seconds
        nd.create_subscription(PointCloud2, T.STATUS, self._on_status_raw, T.OUTPUT_QOS, raw=True)
        if self.p["mode"] == "lockstep":           # only lockstep answers periods off its grid
            nd.create_subscription(Clock, T.CLOCK, self._on_clock, T.CLOCK_QOS)

    # ---- setpoints -----------------------------------------------------------------------
    def _on_ratio(self, msg) -> None:
        v = float(msg.data)
        if not (math.isfinite(v) and RATIO_RANGE[0] <= v <= RATIO_RANGE[1]):
            self.log.warning(f"rejected ratio setpoint {v} (must be finite, in {list(RATIO_RANGE)})",
                             throttle_duration_sec=1.0)
            return
        if self.scenario is not None:
            self.log.warning("cmd/ratio ignored: a scenario is playing", once=True)
            return
        self.law.ratio_set = v

    def _on_torque(self, msg) -> None:
        v = float(msg.data)
        if not (math.isfinite(v) and TORQUE_RANGE[0] <= v <= TORQUE_RANGE[1]):
            self.log.warning(f"rejected torque demand {v}", throttle_duration_sec=1.0)
            return
        if self.scenario is not None:
            self.log.warning("cmd/torque_demand ignored: a scenario is playing", once=True)
            return
        self.law.torque_set = v

    # ---- control -------------------------------------------------------------------------
    def _on_grid(self, ns: int) -> bool:
        r = ns % self.period_ns
        return r <= STAMP_GRID_TOL_NS or self.period_ns - r <= STAMP_GRID_TOL_NS

    def _on_clock(self, msg) -> None:
        """Lockstep: periods off the controller grid are answered at once (commands hold)."""
        if self.p["mode"] != "lockstep":
            return
        ns = self.C.stamp_to_ns(msg.clock)
        if not self._on_grid(ns):
            self.pub_ready.publish(self.C.ready_msg(ns * 1e-9))

    def _on_status_raw(self, raw: bytes) -> None:
        try:
            ns, values = self._decode(raw)
        except ValueError as exc:         # the decoder requires every status field (convert.status_from_msg)
            self.log.error(f"unreadable status: {exc}", throttle_duration_sec=1.0)
            return
        self._on_record(ns, self.C.Record(self._seconds(ns), values))

    def _on_record(self, ns: int, rec) -> None:
        """One status record stamped ``ns`` (its time ``rec.t`` in seconds as ``convert.seconds`` reads it)."""
        C = self.C
        with self.lock:
            if self.last_ns is not None and ns < self.last_ns:
                self.log.info("plant time went back (reset): controller and scenario restart")
                self.law.reset()
                self.last_ns = None
            if self.last_ns is not None and ns == self.last_ns:
                return                   # the plant re-published this period (late joiner): already answered
            if not self._on_grid(ns):
                return
            dt = self.p["period"] if self.last_ns is None else (ns - self.last_ns) * 1e-9
            self.last_ns = ns
            self._update(rec, dt)
        if self.p["mode"] == "lockstep":
            self.pub_ready.publish(C.header(rec.t))

    def _update(self, rec, dt: float) -> None:
        C = self.C
        t = rec.t
        cmd = self.law.update(t, rec.values, dt)
        if cmd.scenario_finished:
            self.log.info(f"scenario {self.scenario.name} played ({self.scenario.duration_s:g} s)")
            if self.p["exit_after_scenario"]:
                self.stop.event.set()
        if cmd.load_torque_Nm is not None:   # all four commands of the period: one cmd/actuators message (contract)
            self.pub_act.publish(self._actuators_bytes.to_bytes(cmd.primary_torque_Nm, cmd.load_torque_Nm,
                                                                cmd.primary_pressure_Pa, cmd.secondary_pressure_Pa))
        else:                                # no load of its own: whoever else commands it keeps it
            self.pub_torque.publish(C.float64_msg(cmd.primary_torque_Nm))
            self.pub_pp.publish(C.pressure_msg(cmd.primary_pressure_Pa, t))
            self.pub_ps.publish(C.pressure_msg(cmd.secondary_pressure_Pa, t))
        self.pub_status.publish(self._status_bytes.to_bytes(t, cmd.status))


def main(argv: list[str] | None = None) -> int:
    stop = early_stop_flag()            # a signal during start-up ends it at once (status 0)
    quiet_rosidl_import()
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from cvt_msgs_py import topics as T
    args = sys.argv if argv is None else argv
    start_ros(args, stop)
    node = None
    executor = None
    try:
        node = rclpy.create_node(PROG, namespace=T.DEFAULT_NAMESPACE)
        try:
            params = declare(node, _specs())
            Tcu(node, params, stop)
        except StartupError as exc:
            return report_startup_error(PROG, str(exc))
        executor = make_executor()
        executor.add_node(node)
        stop.started()
        while not stop:
            spin_slice(executor, SPIN_SLICE_S)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        shutdown_ros(executor, node)


if __name__ == "__main__":
    sys.exit(main())
