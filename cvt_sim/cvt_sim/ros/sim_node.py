"""``sim_node``: the chain CVT as a ROS 2 plant (contract: cvt_msgs_py / README "ROS 2").

A thin adapter: it reads parameters, builds the simulator through the core's public
API (``Simulator.from_config``, ``advance``, ``outputs``, ``current_step_limit``,
``reset``), steps it between control ticks, applies the latest valid commands at
each tick and converts outputs to messages with ``cvt_msgs_py``.  No physics here.

Threads: the ROS executor (subscriptions, services, parameter callbacks) spins in a
background thread and only records commands and requests; the main thread owns the
simulator and runs the timing loop (``realtime`` / ``fast`` / ``lockstep``), so a
command flood or a slow subscriber never touches the model mid-step.  The outputs are written by
the main thread (``publisher:=inline``), a publisher thread (``thread``) or a child process fed
through shared memory (``process``, :mod:`cvt_sim.ros.output_process`); ``cpu`` / ``rt_priority`` /
``lock_memory`` pin and prioritise the stepping thread (:mod:`cvt_sim.ros.realtime`).

Run::

    sim_node --ros-args -p mode:=fast -p config:=physical_involute -r __ns:=/cvt
"""
from __future__ import annotations

import gc
import math
import queue
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from . import output_process as O
from .realtime import check_cpu, check_priority, Scheduling
from .runtime import (declare, interval, non_negative, one_of, ParamSpec, positive, quiet_rosidl_import,
                      report_startup_error, shutdown_ros, start_ros, StartupError, StopFlag)

PROG = "sim_node"
MODES = ("realtime", "fast", "lockstep")
SAFE_ACTIONS = ("zero_torque", "hold")
PUBLISHERS = ("inline", "thread", "process")


def steps_per_period(period: float, dt_limit: float, dt_requested: float = 0.0) -> int:
    """Steps per control period: ``dt_requested`` if > 0, else within ``(1 - STEP_HEADROOM)`` of the limit."""
    dt = dt_requested if dt_requested > 0 else dt_limit * (1.0 - STEP_HEADROOM)
    return max(1, math.ceil(period / dt * (1 - 1e-12)))


def _methods() -> tuple[str, ...]:
    from ..integrators import INTEGRATORS
    return ("", *INTEGRATORS)

REJECT_BURST_GAP_S = 1.0       # a rejection after this long without one starts a new burst (one warning each)
OVERRUN_JITTER = 0.2           # a realtime period counts as overrun when it ends later than its deadline by more
                               # than this fraction of a period (the wake-up jitter of a sleeping thread)
REANCHOR_PERIODS = 50          # further behind than this many periods: stop catching up, run on from now
REPUBLISH_FRACTION = 0.5      # lockstep: re-publish the waiting period's outputs after half the ready timeout
WAIT_SLICE_S = 0.05            # lockstep / pause waits in slices this long (stop, services, diagnostics)
SERVICE_WAIT_S = 30.0          # a reset request is answered within this (the loop handles it between periods)
STEP_LIMIT_RECHECK_MIN_WALL_S = 1.0   # at most one step-limit recheck per wall second (an eigenvalue solve)
PRESSURE_FLOOR_PA = 1e4        # relative-change reference floor for the step-limit recheck
STEP_HEADROOM = 0.05           # auto dt: at most 0.95 x the settled state's limit, room for the stiffer contacts of
                               # higher clamp pressures (the mock TCU's 10x lowers the limit by 3 %, measured)
PUBLISH_QUEUE_PERIODS = 50     # publisher thread: at most this many periods' messages wait; a full queue makes
                               # the stepping loop wait (back-pressure: nothing is dropped, a late period is late)
SUBSCRIBERS_RECHECK_S = 0.02   # subscription counts (a middleware call each) are refreshed this often (wall)
PUBLISH_DRAIN_S = 5.0          # at exit, the publisher thread gets this long to write what is still queued
PUBLISH_BACKOFF_S = 2e-4       # a full publish queue is polled this often
GIL_SWITCH_INTERVAL_S = 2e-4   # a thread waiting for the GIL (the stepping loop after advance) asks for it after this
                               # long (CPython's default 5 ms would let a busy executor callback delay a 1 ms period)


def _specs() -> list[ParamSpec]:
    return [
        ParamSpec("config", "physical_involute", "shipped parameter set name or YAML file", read_only=True),
        ParamSpec("overrides", [], "configuration overrides 'section.field=value' (SI), like cvt-sim run --set",
                  read_only=True, type_name="string_array"),
        ParamSpec("ratio", 0.0, "geometric ratio to wrap and settle at (0 = the configuration's)", non_negative,
                  read_only=True),
        ParamSpec("method", "", "integrator ('' = the configuration's)", one_of(*_methods()), read_only=True),
        ParamSpec("dt", 0.0, "step [s]; 0 = the largest step within the stability limit that divides "
                  "control_period", non_negative, read_only=True),
        ParamSpec("control_period", 0.001, "control period [s of simulated time]: commands are applied and "
                  "/clock published once per period", positive, read_only=True),
        ParamSpec("mode", "realtime", "timing mode: realtime, fast or lockstep", one_of(*MODES)),
        ParamSpec("rate_joint_states", 1000.0, "pulleys/joint_states rate [Hz of simulated time], 0 = off",
                  non_negative),
        ParamSpec("rate_ratio", 1000.0, "ratio rate [Hz of simulated time], 0 = off", non_negative),
        ParamSpec("rate_status", 1000.0, "status rate [Hz of simulated time], 0 = off", non_negative),
        ParamSpec("rate_chain", 200.0, "chain/poses and chain/elements rate [Hz of simulated time], 0 = off",
                  non_negative),
        ParamSpec("publish_clock", True, "publish /clock (simulated time) once per control period"),
        ParamSpec("primary_mode", "torque", "primary drive: torque (cmd/primary_torque) or speed (held at "
                  "primary_speed by the configuration's PI loop)", one_of("torque", "speed")),
        ParamSpec("primary_speed", 0.0, "primary speed [rad/s] in speed mode (0 = the configuration's)",
                  non_negative),
        ParamSpec("limits.primary_torque", [-500.0, 500.0], "accepted cmd/primary_torque range [N m]", interval),
        ParamSpec("limits.load_torque", [-500.0, 500.0], "accepted cmd/load_torque range [N m]", interval),
        ParamSpec("limits.primary_pressure", [0.0, 1.0e7], "accepted cmd/primary_pressure range [Pa]", interval),
        ParamSpec("limits.secondary_pressure", [0.0, 1.0e7], "accepted cmd/secondary_pressure range [Pa]",
                  interval),
        ParamSpec("command_timeout", 0.5, "commands older than this [s of simulated time] trigger safe_action "
                  "(0 = never)", non_negative),
        ParamSpec("safe_action", "zero_torque", "on stale commands: zero_torque (torques to zero, pressures "
                  "held) or hold (keep every last value)", one_of(*SAFE_ACTIONS)),
        ParamSpec("ready_timeout", 1.0, "lockstep: WARN after this long [s, wall clock] without cmd/ready",
                  positive),
        ParamSpec("diagnostics_period", 1.0, "/diagnostics period [s, wall clock]", positive),
        ParamSpec("qos_depth", 10, "history depth of the output writers (contract: 10); a subscriber that must "
                  "not lose samples in fast mode may ask for more, e.g. 1000", lambda v: None if isinstance(v, int)
                  and 1 <= v <= 100000 else "must be an integer in [1, 100000]", read_only=True),
        ParamSpec("frame_id", "cvt", "frame of poses and clouds (the earth frame, z up)", read_only=True),
        ParamSpec("publisher", "inline", "who writes the outputs: inline (the stepping thread), thread (a publisher "
                  "thread of the node) or process (a child process fed through shared memory; README \"Speed\")",
                  one_of(*PUBLISHERS), read_only=True),
        ParamSpec("cpu", -1, "run the stepping thread alone on this CPU and every other thread of the node on the "
                  "others (-1 = no pinning; README \"Real-time scheduling\")", check_cpu, read_only=True),
        ParamSpec("rt_priority", 0, "SCHED_FIFO priority of the stepping thread in realtime mode (1..99; 0 = normal "
                  "scheduling); the OS may refuse it (a warning, the node runs on)", check_priority, read_only=True),
        ParamSpec("lock_memory", False, "mlockall the node's memory (no page faults in a period)", read_only=True),
        ParamSpec("step_limit_recheck", 0.5, "recheck the step limit when a pressure changed by more than this "
                  "fraction since the last check (0 = never)", non_negative),
    ]


# the chain/elements cloud fields from the core's element record (ELEMENT_RECORD_COLUMNS -> cloud field)
ELEMENT_CLOUD_COLUMNS = {"x": "x", "y": "y", "theta": "theta", "vx": "vx", "vy": "vy", "omega": "omega",
                         "tension_N": "tension", "normal_force_N": "fn", "friction_circ_N": "f_circ",
                         "force_radial_N": "f_radial", "slip_m_per_s": "slip", "stick": "stick", "pulley": "pulley"}


def _record_index(name: str) -> int:
    from ..simulate import SCALAR_RECORD_INDEX
    return SCALAR_RECORD_INDEX[name]


R_ANGLE, R_SPEED, R_TORQUE, R_RATIO = (_record_index(n) for n in (
    "pulley_angle_primary_rad", "pulley_speed_primary_rad_per_s", "chain_torque_primary_Nm", "ratio_geometric"))


def status_values(o, inputs) -> dict[str, float]:
    """The ``status`` record from :class:`~cvt_sim.simulate.Outputs` (the definition; the node publishes
    :class:`StatusFromRecord`'s values, which equal these bit for bit, tested)."""
    pw = o.power_W
    p_in, p_out = pw["in"], pw["out"]
    return {
        "ratio_speed": o.ratio_speed, "ratio_geometric": o.ratio_geometric,
        "running_radius_primary_m": o.running_radius_m[0], "running_radius_secondary_m": o.running_radius_m[1],
        "contact_radius_primary_m": o.contact_radius_m[0], "contact_radius_secondary_m": o.contact_radius_m[1],
        "clamp_force_primary_N": o.clamp_force_N[0], "clamp_force_secondary_N": o.clamp_force_N[1],
        "sheave_travel_primary_m": o.sheave_travel_m[0], "sheave_travel_secondary_m": o.sheave_travel_m[1],
        "chain_speed_m_per_s": o.chain_speed_m_per_s,
        "chain_slip_m_per_s": float(np.mean(o.slip_m_per_s[o.pulley > 0])) if np.any(o.pulley > 0) else 0.0,
        "pulley_speed_primary_rad_per_s": o.pulley_speed_rad_per_s[0],
        "pulley_speed_secondary_rad_per_s": o.pulley_speed_rad_per_s[1],
        "chain_torque_primary_Nm": o.chain_torque_Nm[0], "chain_torque_secondary_Nm": o.chain_torque_Nm[1],
        "applied_torque_primary_Nm": o.applied_torque_Nm[0], "applied_torque_secondary_Nm": o.applied_torque_Nm[1],
        "primary_pressure_Pa": inputs.primary_pressure_Pa, "secondary_pressure_Pa": inputs.secondary_pressure_Pa,
        "power_in_W": p_in, "power_out_W": p_out, "power_loss_W": p_in - p_out,
        "power_friction_W": pw["friction"],
        "power_damping_W": pw["damp_joint"] + pw["damp_contact"] + pw["bearing"] + pw["sheave"],
        "power_pressure_W": pw["pressure"],
        "efficiency_instant": p_out / p_in if p_in > 0 else 0.0, "efficiency": o.efficiency,
        "pins_in_contact": float(np.count_nonzero(o.pulley > 0)),
        "pins_stick": float(np.count_nonzero(o.stick == 2)), "pins_slip": float(np.count_nonzero(o.stick == 1)),
    }


# status fields that are entries of the core's scalar record (the rest are derived in StatusFromRecord.values)
STATUS_RECORD_FIELDS = {
    "primary_pressure_Pa": "pressure_primary_Pa", "secondary_pressure_Pa": "pressure_secondary_Pa",
    "power_in_W": "P_in_W", "power_out_W": "P_out_W", "power_friction_W": "P_friction_W",
    "power_pressure_W": "P_pressure_W",
}
STATUS_DERIVED = ("power_loss_W", "power_damping_W", "efficiency_instant")


class StatusFromRecord:
    """``status`` values in field order from the core's scalar record: one gather and three sums."""

    def __init__(self, names):
        from ..simulate import SCALAR_RECORD_INDEX as RI
        self.names = tuple(names)
        self.src = np.array([0 if n in STATUS_DERIVED else RI[STATUS_RECORD_FIELDS.get(n, n)] for n in self.names])
        self.i_loss, self.i_damp, self.i_eff = (self.names.index(n) for n in STATUS_DERIVED)
        self.p_in, self.p_out = RI["P_in_W"], RI["P_out_W"]
        self.damp = tuple(RI[f"P_{k}_W"] for k in ("damp_joint", "damp_contact", "bearing", "sheave"))

    def values(self, rec: np.ndarray) -> np.ndarray:
        v = rec[self.src]
        p_in, p_out = rec[self.p_in], rec[self.p_out]
        a, b, c, d = self.damp
        v[self.i_loss] = p_in - p_out
        v[self.i_damp] = rec[a] + rec[b] + rec[c] + rec[d]
        v[self.i_eff] = p_out / p_in if p_in > 0 else 0.0
        return v


class OutputMessages:
    """Serialized output messages of the simulator's current state, built from the core's compiled records.

    ``refresh`` takes the scalar record (one compiled call, :meth:`~cvt_sim.simulate.Simulator.fill_record`),
    ``refresh_elements`` the element table (:meth:`~cvt_sim.simulate.Simulator.fill_elements`); each
    message is a pre-serialized template (``cvt_msgs_py.*Serializer``) with its stamp and payload bytes
    patched.  The bytes equal those of the plain converters fed from ``Simulator.outputs()`` (tested).
    """

    def __init__(self, sim, frame_id: str, n: int | None = None):
        """From ``sim``'s records (``refresh``), or with ``sim`` None for ``n`` elements from records
        handed over (``load``: the output process)."""
        from cvt_msgs_py import convert as C
        from ..simulate import ELEMENT_RECORD_COLUMNS, SCALAR_RECORD_FIELDS
        self.C, self.sim = C, sim
        n = sim.model.n if sim is not None else n
        self.ser_joints = C.JointStatesSerializer(frame_id)
        self.ser_status = C.RecordSerializer(C.STATUS_FIELDS, frame_id)
        self.ser_elements = C.ElementsSerializer(n, frame_id)
        self.ser_poses = C.PosesSerializer(n, frame_id)
        self.ser_ratio = C.Float64Serializer()
        self.ser_clock = C.ClockSerializer()
        self.rec = np.zeros(len(SCALAR_RECORD_FIELDS))
        self.status_from = StatusFromRecord(C.STATUS_FIELDS)
        self.table = np.zeros((n, len(ELEMENT_RECORD_COLUMNS)))
        self.cloud = C.ChainElements.empty(n)
        self._pts = self.cloud.points.view("<f8").reshape(n, len(C.ELEMENT_FIELDS))     # z stays 0
        self._dst = np.array([C.ELEMENT_FIELDS.index(f) for f in ELEMENT_CLOUD_COLUMNS.values()])
        self._src = np.array([ELEMENT_RECORD_COLUMNS.index(c) for c in ELEMENT_CLOUD_COLUMNS])
        self.t = sim.state.t if sim is not None else 0.0

    def load(self, t: float, rec: np.ndarray, table: np.ndarray | None = None) -> None:
        """Take a period's records made elsewhere (``Simulator.fill_record`` / ``fill_elements`` output)."""
        self.t = t
        self.rec[:] = rec
        if table is not None:
            self.table[:] = table
            self._table_to_cloud()

    def refresh(self) -> bool:
        """Take the scalar record of the current state; False when it is not finite (publish nothing)."""
        self.t = self.sim.state.t
        return self.sim.fill_record(self.rec)

    @property
    def ratio(self) -> float:
        return float(self.rec[R_RATIO])

    def joint_states(self) -> bytes:
        r = self.rec
        return self.ser_joints.arrays_to_bytes(self.t, r[R_ANGLE:R_ANGLE + 2], r[R_SPEED:R_SPEED + 2],
                                               r[R_TORQUE:R_TORQUE + 2])

    def ratio_bytes(self) -> bytes:
        return self.ser_ratio.to_bytes(self.ratio)

    def status(self) -> bytes:
        return self.ser_status.array_to_bytes(self.t, self.status_from.values(self.rec))

    def refresh_elements(self) -> None:
        self.sim.fill_elements(self.table)
        self._table_to_cloud()

    def _table_to_cloud(self) -> None:
        self._pts[:, self._dst] = self.table[:, self._src]
        self.cloud.t = self.t

    def poses(self) -> bytes:
        return self.ser_poses.to_bytes(self.table[:, 0:3], self.t)

    def elements(self) -> bytes:
        return self.ser_elements.to_bytes(self.cloud)

    def clock(self, t: float) -> bytes:
        return self.ser_clock.to_bytes(t)


class Publisher:
    """Writes the messages of each period, in order: on its own thread (``threaded``) or at once.

    The stepping loop hands over one batch per period, a list of ``(publisher, message)``; the thread
    writes them while the loop steps the next period (the core's ``advance`` releases the GIL; rclpy's
    write holds it only for its own short call).  At most ``PUBLISH_QUEUE_PERIODS`` batches wait: a
    full queue makes ``put`` wait, so nothing is dropped and a plant that publishes slower than it
    steps is slowed (and, in realtime, counted late) rather than lying about it.
    """

    def __init__(self, threaded: bool):
        self.threaded = threaded
        self.wait_s = 0.0                 # stepping-thread time spent waiting for a full queue
        self.error: str | None = None
        if threaded:
            self._q: queue.SimpleQueue = queue.SimpleQueue()      # C-level: a put costs far less than Queue's
            self._thread = threading.Thread(target=self._run, name="ros-publisher", daemon=True)
            self._thread.start()

    def put(self, batch: list) -> None:
        if not batch:
            return
        if not self.threaded:
            self._write(batch)
            return
        if self._q.qsize() >= PUBLISH_QUEUE_PERIODS:
            w = time.monotonic()
            while self._q.qsize() >= PUBLISH_QUEUE_PERIODS and self._thread.is_alive():
                time.sleep(PUBLISH_BACKOFF_S)
            self.wait_s += time.monotonic() - w
        self._q.put(batch)

    def _write(self, batch: list) -> None:
        for pub, msg in batch:
            pub.publish(msg)

    def _run(self) -> None:
        while True:
            batch = self._q.get()
            if batch is None:
                return
            try:
                self._write(batch)
            except Exception as exc:      # a context shut down under us at exit; anything else is reported
                self.error = f"{type(exc).__name__}: {exc}"

    def close(self) -> None:
        """Write what is queued (at most ``PUBLISH_DRAIN_S``), then end the thread."""
        if self.threaded and self._thread.is_alive():
            self._q.put(None)
            self._thread.join(timeout=PUBLISH_DRAIN_S)


RATE_PARAMS = ("rate_joint_states", "rate_ratio", "rate_status", "rate_chain")
RATE_BITS = {"rate_joint_states": O.B_JOINTS, "rate_ratio": O.B_RATIO, "rate_status": O.B_STATUS,
             "rate_chain": O.B_CHAIN}           # the outputs each rate parameter paces
LIMIT_PARAMS = {"primary_torque": "limits.primary_torque", "load_torque": "limits.load_torque",
                "primary_pressure": "limits.primary_pressure", "secondary_pressure": "limits.secondary_pressure"}


def _rate_error(rate: float, period: float) -> str | None:
    if rate > 0 and rate * period > 1.0 + 1e-9:
        return f"{rate:g} Hz is above the control rate {1.0 / period:g} Hz (outputs are published at control ticks)"
    return None


@dataclass
class _Slot:
    """Latest valid value of one command and the simulated time it arrived."""

    value: float | None = None
    t_arrival: float | None = None


class _Counters:
    def __init__(self) -> None:
        self.rejected_nonfinite = 0
        self.rejected_out_of_range = 0
        self.stale_events = 0
        self.overruns = 0
        self.overrun_episodes = 0      # runs of consecutive overrun periods (one stall makes many late periods)
        self.in_overrun = False
        self.ready_timeouts = 0
        self.step_limit_violations = 0
        self.step_limit_rechecks = 0
        self.reanchors = 0
        self.max_lateness_s = 0.0
        self.received = 0

    @property
    def rejected(self) -> int:
        return self.rejected_nonfinite + self.rejected_out_of_range


class SimNode:
    """The plant node: a ``rclpy`` node plus the stepping loop that owns the simulator."""

    def __init__(self, node, params: dict, stop: StopFlag, argv: list[str] | None = None):
        from cvt_msgs_py import topics as T
        self.node = node
        self.log = node.get_logger()
        self.p = params
        self.stop = stop
        self.argv = list(sys.argv if argv is None else argv)
        self.T = T
        self.lock = threading.Lock()          # guards the command slots and requests
        self.cnt = _Counters()
        self.sim = None
        self._build_simulator()
        self._init_commands()
        self._make_interfaces()

    # ---- set-up --------------------------------------------------------------------------
    def _build_simulator(self) -> None:
        from ..params import ConfigError, load_config, parse_set_args
        from ..simulate import SimulationDiverged, Simulator
        from ..steplimit import StepTooLargeError
        from ..initial import WrapError
        p = self.p
        try:
            cfg = load_config(p["config"], parse_set_args(list(p["overrides"])))
            sim = Simulator.from_config(cfg, ratio=p["ratio"] or None, method=p["method"] or None)
            period = p["control_period"]
            n = steps_per_period(period, sim.dt, p["dt"])
            dt_use = period / n
            # same model, state and inputs; a step that divides the period exactly, checked against the limit
            sim = Simulator(sim.model, sim.state, sim.inputs, sim.integrator, dt_use, sim.limit)
        except (ConfigError, WrapError, StepTooLargeError, SimulationDiverged, ValueError) as exc:
            raise StartupError(" ".join(str(exc).split())) from None
        self.cfg = cfg
        self.sim = sim
        self.steps_per_period = n
        self.period = n * dt_use
        self.settled = sim.state.copy()
        inputs = sim.inputs.copy()
        inputs.primary_mode = p["primary_mode"]
        if p["primary_speed"] > 0:
            inputs.primary_speed_rad_per_s = p["primary_speed"]
        inputs.primary_torque_Nm = 0.0      # no torque until commanded (also the safe action)
        inputs.load_torque_Nm = 0.0
        self.initial_inputs = inputs
        sim.inputs = inputs.copy()
        self.k = 0
        self.fault: str | None = None
        self.paused = False
        self._checked_pressures = (sim.inputs.primary_pressure_Pa, sim.inputs.secondary_pressure_Pa)
        self._last_recheck_wall = -1e9
        self.step_limit_s = float(sim.limit.dt_limit_s[sim.integrator.name]) if sim.limit else float("nan")

    def _init_commands(self) -> None:
        self.slots = {name: _Slot() for name in LIMIT_PARAMS}
        self.stale = False
        self._ready_ns: int | None = None
        self._ready_event = threading.Event()
        self._reset_req: threading.Event | None = None
        self._reset_done = threading.Event()
        self._burst_last: dict[str, float] = {}
        self._rates_changed = True
        self._mode_changed = False

    def _make_interfaces(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import FluidPressure
        from std_msgs.msg import Float64, Header
        from std_srvs.srv import SetBool, Trigger
        from cvt_msgs_py import convert as C
        T, nd = self.T, self.node
        self.C = C
        self.ring = None
        self.pubs: dict[int, object] = {}            # output writers by topic bit (none while the ring writes)
        if self.p["publisher"] == "process":
            from ..simulate import ELEMENT_RECORD_COLUMNS, SCALAR_RECORD_FIELDS
            from .output_process import OutputRing, ros_args_of
            self.ring = OutputRing(self.sim.model.n, len(SCALAR_RECORD_FIELDS), len(ELEMENT_RECORD_COLUMNS),
                                   self.p["frame_id"], self.p["qos_depth"], nd.get_name(), nd.get_namespace(),
                                   ros_args_of(self.argv))
        else:
            self.pubs = O.create_output_publishers(nd, self.p["qos_depth"])
        self.pub_diag = nd.create_publisher(DiagnosticArray, T.DIAGNOSTICS, T.DIAGNOSTICS_QOS)
        # command subscriptions first: when a command and cmd/ready are ready together, the executor
        # runs the callbacks in creation order, so the commands of a period land before its ready
        nd.create_subscription(Float64, T.CMD_PRIMARY_TORQUE, lambda m: self._on_cmd("primary_torque", m.data),
                               T.COMMAND_QOS)
        nd.create_subscription(Float64, T.CMD_LOAD_TORQUE, lambda m: self._on_cmd("load_torque", m.data),
                               T.COMMAND_QOS)
        nd.create_subscription(FluidPressure, T.CMD_PRIMARY_PRESSURE,
                               lambda m: self._on_cmd("primary_pressure", m.fluid_pressure), T.COMMAND_QOS)
        nd.create_subscription(FluidPressure, T.CMD_SECONDARY_PRESSURE,
                               lambda m: self._on_cmd("secondary_pressure", m.fluid_pressure), T.COMMAND_QOS)
        nd.create_subscription(Header, T.CMD_READY, self._on_ready, T.COMMAND_QOS)
        nd.create_service(Trigger, T.SRV_RESET, self._on_reset)
        nd.create_service(SetBool, T.SRV_PAUSE, self._on_pause)
        nd.add_on_set_parameters_callback(self._on_set_parameters)
        self.msgs = OutputMessages(self.sim, self.p["frame_id"])
        self.publisher = Publisher(self.p["publisher"] == "thread")
        self._pending: list = []            # messages of this period not yet handed to the publisher
        self._wanted: int | None = None       # bits of the writers with a subscriber (inline / thread)
        self._wanted_wall = 0.0
        self.sched = Scheduling(self.p["cpu"], self.p["rt_priority"], self.p["lock_memory"], self.log)
        self.ring_error: str | None = None

    def _ring_failed(self) -> None:
        """The output process is gone: say so, and publish from this process from now on."""
        err = self.ring.error or "output process gone"
        self.log.error(f"{err}; publishing from the plant's own thread from now on")
        self.ring_error = err
        self.ring = None
        self.pubs = O.create_output_publishers(self.node, self.p["qos_depth"])
        self._wanted = None

    # ---- callbacks (executor thread): record only -------------------------------------------
    def _on_cmd(self, name: str, value: float) -> None:
        self.cnt.received += 1
        lo, hi = self.p[LIMIT_PARAMS[name]]
        v = float(value)
        if not math.isfinite(v):
            self.cnt.rejected_nonfinite += 1
            self._warn_burst(name, f"rejected {name} = {v} (not finite); the previous value holds")
            return
        if not lo <= v <= hi:
            self.cnt.rejected_out_of_range += 1
            self._warn_burst(name, f"rejected {name} = {v:g} (outside [{lo:g}, {hi:g}], parameter "
                                   f"{LIMIT_PARAMS[name]}); the previous value holds")
            return
        with self.lock:
            s = self.slots[name]
            s.value = v
            s.t_arrival = self.sim.state.t

    def _warn_burst(self, name: str, msg: str) -> None:
        now = time.monotonic()
        last = self._burst_last.get(name, -1e9)
        self._burst_last[name] = now
        if now - last > REJECT_BURST_GAP_S:
            self.log.warning(msg + " (further rejections in this burst are only counted in /diagnostics)")

    def _on_ready(self, msg) -> None:
        self._ready_ns = self.C.stamp_to_ns(msg.stamp)
        self._ready_event.set()

    def _on_reset(self, req, resp):
        ev = threading.Event()
        with self.lock:
            self._reset_req = ev
        ok = ev.wait(SERVICE_WAIT_S)
        resp.success = bool(ok)
        resp.message = ("reset to the settled initial state of " + self.cfg.name) if ok else "reset timed out"
        return resp

    def _on_pause(self, req, resp):
        self.paused = bool(req.data)
        resp.success = True
        resp.message = "paused" if self.paused else "running"
        self._ready_event.set()         # wake a lockstep wait so the loop sees it
        return resp

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        specs = {s.name: s for s in _specs()}
        new = dict(self.p)
        for prm in params:
            if prm.name == "use_sim_time":
                continue
            s = specs.get(prm.name)
            if s is None:
                return SetParametersResult(successful=False, reason=f"unknown parameter {prm.name!r}")
            v = prm.value
            v = list(v) if not isinstance(v, (str, bool, int, float)) and v is not None else v
            err = s.check(v) if s.check else None
            if err:
                return SetParametersResult(successful=False, reason=f"{prm.name} = {v!r}: {err}")
            new[prm.name] = v
        for r in RATE_PARAMS:
            err = _rate_error(new[r], self.period)
            if err:
                return SetParametersResult(successful=False, reason=f"{r}: {err}")
        mode_changed = new["mode"] != self.p["mode"]
        self.p = new
        self._rates_changed = True
        if mode_changed:
            self._mode_changed = True
            self._ready_event.set()
        return SetParametersResult(successful=True)

    # ---- commands (main thread) ----------------------------------------------------------
    def _apply_commands(self) -> None:
        t = self.sim.state.t
        timeout = self.p["command_timeout"]
        inputs = self.sim.inputs
        with self.lock:
            arrivals = [s.t_arrival for s in self.slots.values() if s.t_arrival is not None]
            last = max(arrivals) if arrivals else 0.0
            stale = timeout > 0 and (t - last) > timeout + 1e-12
            if stale and not self.stale:
                self.cnt.stale_events += 1
                what = ("torques set to zero, pressures held" if self.p["safe_action"] == "zero_torque"
                        else "every last value held")
                self.log.warning(f"commands stale: none for {t - last:.3g} s of simulated time (command_timeout "
                                 f"{timeout:g} s): {what}")
                if self.p["safe_action"] == "zero_torque":
                    for name in ("primary_torque", "load_torque"):
                        self.slots[name].value = 0.0
            elif self.stale and not stale:
                self.log.info("fresh commands: leaving the safe state")
            self.stale = stale
            vals = {k: s.value for k, s in self.slots.items()}
        if vals["primary_torque"] is not None:
            inputs.primary_torque_Nm = vals["primary_torque"]
        if vals["load_torque"] is not None:
            inputs.load_torque_Nm = vals["load_torque"]
        if vals["primary_pressure"] is not None:
            inputs.primary_pressure_Pa = vals["primary_pressure"]
        if vals["secondary_pressure"] is not None:
            inputs.secondary_pressure_Pa = vals["secondary_pressure"]
        inputs.primary_mode = self.p["primary_mode"]
        if self.p["primary_speed"] > 0:
            inputs.primary_speed_rad_per_s = self.p["primary_speed"]
        self._maybe_recheck_step_limit()

    def _maybe_recheck_step_limit(self) -> None:
        frac = self.p["step_limit_recheck"]
        if frac <= 0:
            return
        inp = self.sim.inputs
        now_p = (inp.primary_pressure_Pa, inp.secondary_pressure_Pa)
        change = max(abs(a - b) / max(abs(b), PRESSURE_FLOOR_PA) for a, b in zip(now_p, self._checked_pressures))
        if change <= frac or time.monotonic() - self._last_recheck_wall < STEP_LIMIT_RECHECK_MIN_WALL_S:
            return
        self._last_recheck_wall = time.monotonic()
        self._checked_pressures = now_p
        try:
            lim = self.sim.current_step_limit()
        except Exception as exc:          # the check must never take the plant down
            self.log.warning(f"step-limit recheck failed: {exc}")
            return
        self.step_limit_s = float(lim.dt_limit_s[self.sim.integrator.name])
        self.cnt.step_limit_rechecks += 1
        if self.sim.dt > self.step_limit_s:
            self.cnt.step_limit_violations += 1
            self.log.warning(f"step limit violated after a command change: dt = {self.sim.dt:.4g} s is above the "
                             f"limit {self.step_limit_s:.4g} s at the current inputs (p = {now_p[0]:.4g}, "
                             f"{now_p[1]:.4g} Pa); the run may diverge - lower the pressures or restart with a "
                             "smaller dt")

    # ---- outputs -------------------------------------------------------------------------
    def _divisors(self) -> dict[str, int]:
        out = {}
        for r in RATE_PARAMS:
            rate = self.p[r]
            out[r] = 0 if rate <= 0 else max(1, int(round(1.0 / (rate * self.period))))
        return out

    def _subscribed(self) -> int:
        """Bits of the outputs somebody subscribes to (asked of the middleware at most every
        ``SUBSCRIBERS_RECHECK_S``; the output process reports its own writers')."""
        if self.ring is not None:
            return self.ring.wanted
        now = time.monotonic()
        if self._wanted is None or now - self._wanted_wall > SUBSCRIBERS_RECHECK_S:
            self._wanted_wall = now
            self._wanted = O.wanted_mask(self.pubs)
        return self._wanted

    def _publish(self) -> None:
        """Every output due at tick k, stamped with the simulated time of the state."""
        if self._rates_changed:
            self.div = self._divisors()
            self._rates_changed = False
        k = self.k
        mask = O.B_CLOCK if self.p["publish_clock"] else 0
        for r, d in self.div.items():
            if d > 0 and k % d == 0:
                mask |= RATE_BITS[r]
        # a topic nobody subscribes to costs nothing: its message is neither built nor published
        mask &= self._subscribed()
        if not mask:
            return
        if self.ring is not None:
            self._publish_ring(mask)
            return
        m = self.msgs
        if mask & ~O.B_CLOCK:
            if not m.refresh():
                self._set_fault(f"non-finite state at t = {m.t:.6g} s")
                return
            if mask & O.B_CHAIN:
                m.refresh_elements()
        self._pending.extend(O.output_batch(m, self.pubs, mask, self.sim.state.t))

    def _publish_ring(self, mask: int) -> None:
        """``_publish`` through the output process: this period's records into the next ring slot."""
        ring = self.ring
        slot = ring.claim() if ring.alive() else None
        if slot is None:
            self._ring_failed()
            self._publish()
            return
        rec_end = O.SLOT_REC + ring.nrec
        if mask & ~O.B_CLOCK and not self.sim.fill_record(slot[O.SLOT_REC:rec_end]):
            self._set_fault(f"non-finite state at t = {self.sim.state.t:.6g} s")
            return
        if mask & O.B_CHAIN:
            self.sim.fill_elements(slot[rec_end:].reshape(ring.n, ring.ncols))
        slot[O.SLOT_T] = self.sim.state.t
        slot[O.SLOT_MASK] = mask
        ring.commit()

    # ---- diagnostics ---------------------------------------------------------------------
    def _maybe_diagnostics(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._diag_wall < self.p["diagnostics_period"]:
            return
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from builtin_interfaces.msg import Time
        T = self.T
        t = self.sim.state.t
        span = now - self._diag_wall
        rtf = (t - self._diag_t) / span if span > 0 else 0.0
        self._diag_wall, self._diag_t = now, t
        wrong = self._wrong_type_publishers()
        waiting = self.p["mode"] == "lockstep" and self._waiting_since is not None and \
            now - self._waiting_since > self.p["ready_timeout"]
        level, msg = DiagnosticStatus.OK, "running"
        warn = []
        if self.stale:
            warn.append(f"commands stale (safe action: {self.p['safe_action']})")
        if waiting:
            warn.append(f"lockstep: no cmd/ready for t = {t:.6f} s for {now - self._waiting_since:.1f} s; paused")
        if wrong:
            warn.append("publisher(s) of the wrong type on " + ", ".join(wrong))
        if self.step_limit_s == self.step_limit_s and self.sim.dt > self.step_limit_s:
            warn.append(f"dt {self.sim.dt:.4g} s above the current step limit {self.step_limit_s:.4g} s")
        if self.publisher.error:
            warn.append(f"publisher thread: {self.publisher.error}")
        if self.ring is not None and not self.ring.alive():
            warn.append(self.ring.error)
        if self.ring_error:
            warn.append(f"{self.ring_error}: publishing from the plant's thread")
        if self.paused:
            msg = "paused (~/pause)"
        if warn:
            level, msg = DiagnosticStatus.WARN, "; ".join(warn)
        if self.fault:
            level, msg = DiagnosticStatus.ERROR, f"fault: {self.fault}; stepping stopped, call ~/reset"
        c = self.cnt
        vals = {
            "mode": self.p["mode"], "sim_time_s": f"{t:.9f}", "real_time_factor": f"{rtf:.4f}",
            "dt_s": f"{self.sim.dt:.6g}", "dt_limit_s": f"{self.step_limit_s:.6g}",
            "steps_per_period": str(self.steps_per_period), "control_period_s": f"{self.period:.6g}",
            "wall_s": f"{time.perf_counter() - self._start_wall:.6f}", "stepping_wall_s": f"{self.stepping_wall_s:.6f}",
            "cpu_s": f"{time.thread_time() - self._start_cpu:.6f}", "stepping_cpu_s": f"{self.stepping_cpu_s:.6f}",
            "overruns": str(c.overruns), "overrun_episodes": str(c.overrun_episodes), "max_lateness_s": f"{c.max_lateness_s:.6f}", "reanchors": str(c.reanchors),
            "commands_received": str(c.received), "rejected_commands": str(c.rejected), "rejected_nonfinite": str(c.rejected_nonfinite),
            "rejected_out_of_range": str(c.rejected_out_of_range), "stale_events": str(c.stale_events),
            "stale": str(self.stale).lower(), "ready_timeouts": str(c.ready_timeouts),
            "waiting_for_ready": str(bool(waiting)).lower(), "paused": str(self.paused).lower(),
            "fault": str(self.fault is not None).lower(), "fault_cause": self.fault or "",
            "wrong_type_publishers": str(len(wrong)), "step_limit_violations": str(c.step_limit_violations),
            "step_limit_rechecks": str(c.step_limit_rechecks),
            "process_cpu_s": f"{time.process_time() - self._start_pcpu:.6f}",
            "publisher": "inline" if self.ring_error else self.p["publisher"],
            "publish_wait_s": f"{self.publisher.wait_s + (self.ring.wait_s if self.ring is not None else 0.0):.6f}",
            "publish_error": self.publisher.error or self.ring_error or "", "scheduling": self.sched.state,
            "output_process_cpu_s": f"{self.ring.cpu_s():.6f}" if self.ring is not None else "0",
        }
        st = DiagnosticStatus(level=level, name=T.DIAGNOSTIC_NAME, message=msg, hardware_id=T.DIAGNOSTIC_HARDWARE_ID,
                              values=[KeyValue(key=k, value=v) for k, v in vals.items()])
        ns = time.time_ns()
        # /diagnostics is about the node, so its stamp is the simulated time when /clock is published
        stamp = self.C.stamp(t) if self.p["publish_clock"] else Time(sec=ns // 10**9, nanosec=ns % 10**9)
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = stamp
        self._pending.append((self.pub_diag, arr))

    def _wrong_type_publishers(self) -> list[str]:
        want = {self.T.CMD_PRIMARY_TORQUE: "std_msgs/msg/Float64", self.T.CMD_LOAD_TORQUE: "std_msgs/msg/Float64",
                self.T.CMD_PRIMARY_PRESSURE: "sensor_msgs/msg/FluidPressure",
                self.T.CMD_SECONDARY_PRESSURE: "sensor_msgs/msg/FluidPressure",
                self.T.CMD_READY: "std_msgs/msg/Header"}
        ns = self.node.get_namespace().rstrip("/")
        out = []
        for name, typ in want.items():
            try:
                infos = self.node.get_publishers_info_by_topic(f"{ns}/{name}")
            except Exception:
                continue
            for info in infos:
                if info.topic_type != typ:
                    out.append(f"{name} ({info.topic_type} from {info.node_namespace.rstrip('/')}/{info.node_name})")
        if out and out != getattr(self, "_wrong_seen", None):
            self.log.warning("ignoring publisher(s) of the wrong message type on " + ", ".join(out))
        self._wrong_seen = out
        return out

    # ---- faults, requests ----------------------------------------------------------------
    def _set_fault(self, cause: str) -> None:
        if self.fault is None:
            self.fault = cause
            self.log.error(f"stepping stopped: {cause}; the node keeps serving, call ~/reset to recover")
            self._maybe_diagnostics(force=True)

    def _handle_requests(self) -> bool:
        """Reset if requested; True when the loop must restart the period (state replaced)."""
        with self.lock:
            ev, self._reset_req = self._reset_req, None
        if ev is None:
            return False
        self.sim.inputs = self.initial_inputs.copy()
        self.sim.reset(self.settled)
        with self.lock:
            for s in self.slots.values():
                s.value, s.t_arrival = None, None
            self.stale = False
        self.k = 0
        self.fault = None
        self._published_k = None
        self._ready_ns = None
        self._anchor()
        self.log.info("reset to the settled initial state")
        ev.set()
        return True

    def _anchor(self) -> None:
        self._wall0 = time.monotonic()
        self._t0 = self.sim.state.t

    # ---- the loop ------------------------------------------------------------------------
    def _handoff(self) -> None:
        """Give the messages built so far to the publisher.  Called just before the loop releases the GIL (the
        core's advance, a wait), so that the publisher thread never competes with the loop's own Python."""
        if self._pending:
            batch, self._pending = self._pending, []
            self.publisher.put(batch)

    def _wait(self, seconds: float) -> None:
        self._handoff()
        self.stop.event.wait(seconds)

    def _wait_ready(self) -> bool:
        """Lockstep: wait for cmd/ready stamped with this period's time; False to re-run the loop."""
        want = self.C.stamp_ns(self.sim.state.t)
        if self._waiting_since is None:
            self._waiting_since = time.monotonic()
            self._timeout_counted = False
            self._next_republish = REPUBLISH_FRACTION * self.p["ready_timeout"]
        while not self.stop:
            if self._ready_ns == want:
                self._waiting_since = None
                return True
            if self._handle_requests() or self._mode_changed or self.paused:
                return False
            waited = time.monotonic() - self._waiting_since
            if waited > self._next_republish:
                # a controller that joined late (or lost a sample) gets this period's outputs again, same
                # stamp and content; controllers answer each stamp once
                self._next_republish += self.p["ready_timeout"]
                self._publish()
            if waited > self.p["ready_timeout"] and not self._timeout_counted:
                self._timeout_counted = True
                self.cnt.ready_timeouts += 1
                self.log.warning(f"lockstep: no cmd/ready for t = {self.sim.state.t:.6f} s within "
                                 f"{self.p['ready_timeout']:g} s; the plant stays paused")
                self._maybe_diagnostics(force=True)
            self._maybe_diagnostics()
            self._handoff()
            self._ready_event.wait(WAIT_SLICE_S)
            self._ready_event.clear()
        return False

    def run(self) -> None:
        from ..simulate import SimulationDiverged
        self._diag_wall = time.monotonic()
        self._diag_t = self.sim.state.t
        self._start_wall = time.perf_counter()
        self.stepping_wall_s = 0.0         # wall time spent in the core's advance (the rest: ROS, waits)
        self.stepping_cpu_s = 0.0          # CPU time of this thread in advance (a loaded machine preempts)
        self._start_cpu = time.thread_time()
        self._start_pcpu = time.process_time()     # every thread: stepping, publisher, executor, DDS
        self._waiting_since = None
        self._published_k = None
        self.div = self._divisors()
        self._anchor()
        self.log.info(f"{self.cfg.name}: {self.sim.model.n} elements, {self.sim.integrator.name} dt = "
                      f"{self.sim.dt:.4g} s ({self.steps_per_period} steps per {self.period:g} s period), mode "
                      f"{self.p['mode']}")
        self._publish()
        self._published_k = self.k
        # everything alive now (model, libraries, ROS entities) leaves the cyclic collector's scans: its full
        # collections would otherwise walk them in the middle of a period
        gc.collect()
        gc.freeze()
        # every other thread (executor, DDS, publisher) has started by now; the output process goes with them
        self.sched.setup(other_pids=[self.ring.proc.pid] if self.ring is not None else [])
        self.sched.for_mode(self.p["mode"])
        if self.sched.pinned or self.sched.fifo or self.sched.memory_locked:
            self.log.info(f"stepping thread: {self.sched.state}")
        while not self.stop:
            if self._handle_requests():
                self._publish()
                self._published_k = self.k
                continue
            if self._mode_changed:
                self._mode_changed = False
                self.sched.for_mode(self.p["mode"])
                self._anchor()
            self._maybe_diagnostics()
            if self.fault or self.paused:
                self._waiting_since = None
                self._wait(WAIT_SLICE_S)
                self._anchor()
                continue
            mode = self.p["mode"]
            if mode == "lockstep":
                if self._published_k != self.k:
                    self._publish()
                    self._published_k = self.k
                if not self._wait_ready():
                    continue
            self._apply_commands()
            self._handoff()
            w, c = time.perf_counter(), time.thread_time()
            try:
                self.sim.advance(self.steps_per_period)
            except SimulationDiverged as exc:
                self._set_fault(" ".join(str(exc).split()))
                continue
            except Exception as exc:          # never die with the model: report and keep serving
                self._set_fault(f"{type(exc).__name__}: {exc}")
                continue
            self.stepping_wall_s += time.perf_counter() - w
            self.stepping_cpu_s += time.thread_time() - c
            self.k += 1
            if mode != "lockstep":
                self._publish()
                self._published_k = self.k
            if mode == "realtime":
                self._pace()

    def _pace(self) -> None:
        deadline = self._wall0 + (self.sim.state.t - self._t0)
        now = time.monotonic()
        late = now - deadline
        if count_lateness(self.cnt, late, self.period):
            self._anchor()
        elif late < 0:
            self._wait(-late)


def count_lateness(c: _Counters, late: float, period: float) -> bool:
    """Count one realtime period that ended ``late`` seconds after its deadline (negative: early) into
    ``c``: overruns (later than ``OVERRUN_JITTER`` periods), their episodes (runs of consecutive overruns)
    and the largest lateness.  True when the loop is to re-anchor (further behind than
    ``REANCHOR_PERIODS``), which is counted too."""
    if late < 0:
        c.in_overrun = False
        return False
    c.max_lateness_s = max(c.max_lateness_s, late)
    over = late > OVERRUN_JITTER * period
    if over:
        c.overruns += 1
        c.overrun_episodes += not c.in_overrun
    c.in_overrun = over
    if late > REANCHOR_PERIODS * period:
        c.reanchors += 1
        return True
    return False


def main(argv: list[str] | None = None) -> int:
    quiet_rosidl_import()
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from cvt_msgs_py import topics as T
    args = sys.argv if argv is None else argv
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    stop = start_ros(args)
    node = None
    executor = None
    spin = None
    plant = None
    try:
        node = rclpy.create_node(PROG, namespace=T.DEFAULT_NAMESPACE)
        try:
            params = declare(node, _specs())
            for r in RATE_PARAMS:
                err = _rate_error(params[r], params["control_period"])
                if err:
                    raise StartupError(f"parameter {r!r}: {err}")
            plant = SimNode(node, params, stop, args)
        except StartupError as exc:
            return report_startup_error(PROG, str(exc))
        if stop:
            return 0
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin = threading.Thread(target=_spin, args=(executor, stop), name="ros-executor", daemon=True)
        spin.start()
        plant.run()
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        stop.event.set()
        if plant is not None:
            plant._handoff()
            plant.publisher.close()          # the last periods' messages go out before the node goes
            if plant.ring is not None:
                plant.ring.close(PUBLISH_DRAIN_S)
        if spin is not None:
            spin.join(timeout=5.0)
        shutdown_ros(executor, node)


def _spin(executor, stop: StopFlag) -> None:
    from rclpy.executors import ExternalShutdownException
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.1)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except Exception as exc:     # an executor failure must not leave a zombie plant
        print(f"{PROG}: executor stopped: {exc}", file=sys.stderr)
        stop.event.set()


if __name__ == "__main__":
    sys.exit(main())
