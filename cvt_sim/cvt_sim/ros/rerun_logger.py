"""``rerun_logger``: every output topic of the contract into a Rerun recording or a live viewer.

    ros2 run cvt_sim rerun_logger --save out/run.rrd [--ros-args -r __ns:=/cvt -p rate_status:=1000.0]
    ros2 run cvt_sim rerun_logger --ros-args -p record_dir:=/data/runs   # record_dir/cvt_sim_<UTC>.rrd
    rerun_logger --connect rerun+http://127.0.0.1:9876/proxy     # stream to a running viewer
    rerun_logger --spawn                                          # start a viewer (needs a display)

Beside the recording ``DIR/NAME.rrd`` it writes a rosbag2 bag ``DIR/NAME/`` (MCAP storage,
:mod:`cvt_sim.ros.bag`) of the same topics, the payloads as DDS delivered them (``bag:=false``:
none).  With no ``save`` the files are named ``cvt_sim_<UTC date-time>`` in ``record_dir``
(default ``$ROS_HOME/cvt_sim``, i.e. ``~/.ros/cvt_sim``: never the directory a launch happened
to start in).

Messages are buffered and written in blocks through :mod:`cvt_sim.telemetry.tree` (the entity
tree and blueprint of the offline recordings), on the ``sim_time`` timeline from the message
stamps (unstamped topics -- ``ratio``, the commands -- take the latest ``/clock``) and on
``wall_time``, the arrival time (DDS's reception time of the sample).  The subscriptions are reliable
with a deep history (``LOGGER_QOS_DEPTH``), left out of the executor and taken in batches every
``POLL_PERIOD_S``, in arrival order (:func:`~cvt_sim.ros.runtime.polled_node`: no thread wake-up per
message), so that a block write never overflows the reader's queue; a message
missing from a stamped stream at its known publish rate (parameters ``rate_*``, the plant's
defaults) is counted as missed, reported at exit, on ``/diagnostics`` and in the recording.
A stamp that goes back (the plant's ``~/reset``) closes the recording, valid, and opens the
next one (``NAME.1.rrd``, ...); the bag goes on through resets (its log times never go back).
SIGINT / SIGTERM: the messages already queued are taken (until none arrives for
``DRAIN_IDLE_S``), then the recording is flushed and closed (exit 0).

Every block write ends with a blocking flush of the Rerun stream, at least every
``flush_period`` wall seconds and every ``FLUSH_SIM_PERIOD_S`` of simulated time, so a process
killed without a chance to close (``kill -9``, a crash) loses at most that much; such a file has
no footer, and ``cvt-sim rrd repair FILE.rrd`` rewrites what it holds so that it verifies.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .runtime import (declare, make_executor, ParamSpec, polled_node, polled_subscription, positive,
                      quiet_rosidl_import, report_startup_error, shutdown_ros, spin_slice, start_ros, StartupError,
                      StopFlag, take_in_arrival_order)

PROG = "rerun_logger"
LOGGER_QOS_DEPTH = 5000       # reader history: 5 s of a 1 kHz topic, far beyond a block write (~0.1 s)
DIAGNOSTIC_NAME = "cvt_sim: rerun_logger"
POLL_PERIOD_S = 0.02          # the messages DDS received are taken this often (the executor serves the rest meanwhile)
DRAIN_IDLE_S = 0.5            # at a stop, keep taking queued messages until none came for this long
DRAIN_MAX_S = 20.0            # ... or this long at most
MAX_GAPS_KEPT = 20            # gaps listed in the counts (where a loss happened), per topic
FLUSH_SIM_PERIOD_S = 1.0      # flush at least this often in simulated time (a fast plant outruns the wall period)
DEFAULT_RECORD_SUBDIR = "cvt_sim"   # under $ROS_HOME (default ~/.ros), beside ROS's own log/


def default_record_dir() -> Path:
    """``$ROS_HOME/cvt_sim`` (``~/.ros/cvt_sim``): per-user ROS data, like ROS's ``log/`` beside it."""
    home = os.environ.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros")
    return Path(home) / DEFAULT_RECORD_SUBDIR


def _specs() -> list[ParamSpec]:
    # the publish rates a gap is counted against: the plant's own defaults (one source, so they cannot drift)
    from .plant.settings import specs as plant_specs
    plant = {sp.name: sp.default for sp in plant_specs()}
    return [
        ParamSpec("save", "", "recording file (.rrd); '' = record_dir/cvt_sim_<UTC date-time>.rrd unless "
                              "connect/spawn"),
        ParamSpec("record_dir", "", "directory of the recordings named by date ('' = $ROS_HOME/cvt_sim, "
                                    "i.e. ~/.ros/cvt_sim)"),
        ParamSpec("bag", True, "also write a rosbag2 bag (MCAP) of the same topics beside the recording"),
        ParamSpec("bag_path", "", "bag directory ('' = beside the recording: DIR/NAME.rrd -> DIR/NAME/)"),
        ParamSpec("connect", "", "gRPC address of a Rerun viewer to stream to ('' = none)"),
        ParamSpec("spawn", False, "start a Rerun viewer and stream to it (needs a display)"),
        ParamSpec("config", "physical_involute", "the plant's configuration (pulley geometry of the chain view)"),
        ParamSpec("flush_period", 0.2, "wall seconds between block writes", positive),
        ParamSpec("rate_joint_states", float(plant["rate_joint_states"]),
                  "publish rate of pulleys/joint_states [Hz sim time] (default: sim_node's)", positive),
        ParamSpec("rate_status", float(plant["rate_status"]), "publish rate of status [Hz sim time] "
                                                              "(default: sim_node's)", positive),
        ParamSpec("rate_chain", float(plant["rate_chain"]), "publish rate of chain/poses and chain/elements "
                                                            "[Hz sim time] (default: sim_node's)", positive),
        ParamSpec("control_period", float(plant["control_period"]), "period of /clock and tcu/status "
                                                                     "[s sim time] (default: sim_node's)", positive),
        ParamSpec("progress_file", "", "write {sim_time_s, received, missed} here at every flush (JSON)"),
        ParamSpec("summary_file", "", "write the final counts here at exit (JSON)"),
    ]


class _Stream:
    """Arrivals of one topic: stamps [ns], arrival [ns], payloads; gap count at a known period."""

    def __init__(self, name: str, period_ns: int | None):
        self.name = name
        self.period_ns = period_ns
        self.t: list[int] = []
        self.wall: list[int] = []
        self.first: tuple[int, int] | None = None      # (stamp, arrival) of the first message
        self.running: tuple[int, int] | None = None    # ... of the first one stamped later than it
        self.latest: tuple[int, int] | None = None
        self.data: list[object] = []
        self.received = 0
        self.missed = 0
        self.duplicates = 0
        self.gaps: list[list] = []                      # [stamp before, stamp after, missed, arrival ns]
        self.last: int | None = None

    def add(self, t_ns: int, wall_ns: int, payload) -> bool:
        """Append; False when the stamp went back (a reset of the plant): the caller rotates first."""
        if self.last is not None and t_ns < self.last:
            return False
        if self.period_ns and t_ns == self.last:       # a re-publication (lockstep waits): keep the first
            self.duplicates += 1
            return True
        if self.period_ns and self.last is not None:
            gap = int(round((t_ns - self.last) / self.period_ns)) - 1
            if gap > 0:
                self.missed += gap
                if len(self.gaps) < MAX_GAPS_KEPT:
                    self.gaps.append([self.last * 1e-9, t_ns * 1e-9, gap, wall_ns])
        self.last = t_ns
        if self.first is None:
            self.first = (t_ns, wall_ns)
        elif self.running is None and t_ns > self.first[0]:
            self.running = (t_ns, wall_ns)
        self.latest = (t_ns, wall_ns)
        self.t.append(t_ns)
        self.wall.append(wall_ns)
        self.data.append(payload)
        self.received += 1
        return True

    def real_time_factor(self) -> float | None:
        """Simulated over wall time from the second stamp to the latest.  The plant publishes its initial state
        (the first stamp) before it starts: it waits there for its readers' acknowledgement
        (``wait_for_subscribers``), freezes its garbage and takes its CPU and memory, and its realtime clock
        starts after that (measured 0.1-0.4 s in the main job, a real-time factor of 0.978 for a run that was
        never behind by more than 6 ms).  That is start-up, not the run."""
        a, b = self.running, self.latest
        if a is None or b is None or b[1] <= a[1]:
            return None
        return (b[0] - a[0]) / (b[1] - a[1])

    def take(self):
        t, w, d = np.array(self.t, dtype=np.int64), np.array(self.wall, dtype=np.int64), self.data
        self.t, self.wall, self.data = [], [], []
        return t, w, d


class RerunLogger:
    def __init__(self, node, params: dict, stop: StopFlag, *, save: str | None, connect: str | None, spawn: bool,
                 bag: str | None = None):
        from cvt_msgs_py import topics as T
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import FluidPressure, JointState, PointCloud2
        from std_msgs.msg import Float64, Float64MultiArray

        from ..params import load_config
        from ..telemetry.recording import Recording, check_writable
        from ..telemetry.schema import MIN_INPUT_ENERGY_J, MIN_INPUT_POWER_W
        self.node, self.p, self.stop, self.T = node, params, stop, T
        self.log = node.get_logger()
        try:
            cfg = load_config(params["config"])
        except Exception as exc:
            raise StartupError(f"parameter 'config': {exc}") from None
        cd = cfg.pulleys.centre_distance_m
        self.centres = np.array([[-0.5 * cd, 0.0], [0.5 * cd, 0.0]])
        self.pitch_m = cfg.chain.pitch_m
        if save:
            try:
                self.save_path = check_writable(save, "save")
            except ValueError as exc:
                raise StartupError(str(exc)) from None
        else:
            self.save_path = None
        self.connect, self.spawn = connect, spawn
        self.bag = None
        if bag:
            from .bag import BagError, BagWriter
            try:
                self.bag = BagWriter(bag)
            except BagError as exc:
                raise StartupError(str(exc)) from None
        self._bag_topics: dict[str, str] = {}        # relative name -> resolved name, once registered
        self._Recording = Recording
        self.segment = 0
        self.lock = threading.RLock()       # a reset seen in a callback flushes under the same lock
        self.clock_ns = 0
        self.meta = {"source": PROG, "namespace": node.get_namespace(), "config": cfg.name,
                     "config_file": cfg.source_file,
                     "rates_Hz": {k: params[k] for k in ("rate_joint_states", "rate_status", "rate_chain")},
                     "control_period_s": params["control_period"],
                     "efficiency_nan_below": {"input_energy_J": MIN_INPUT_ENERGY_J, "input_power_W": MIN_INPUT_POWER_W}}
        self.scales = None
        self.contact_radius = np.full(2, np.nan)
        self.n_elements = None
        per = lambda hz: int(round(1e9 / hz))          # noqa: E731
        cp = int(round(params["control_period"] * 1e9))
        self.streams = {
            T.STATUS: _Stream(T.STATUS, per(params["rate_status"])),
            T.PULLEY_JOINT_STATES: _Stream(T.PULLEY_JOINT_STATES, per(params["rate_joint_states"])),
            T.CHAIN_ELEMENTS: _Stream(T.CHAIN_ELEMENTS, per(params["rate_chain"])),
            T.CHAIN_POSES: _Stream(T.CHAIN_POSES, per(params["rate_chain"])),
            T.CLOCK: _Stream(T.CLOCK, cp),
            T.TCU_STATUS: _Stream(T.TCU_STATUS, None),     # sent on each status it acts on, not periodic
            T.RATIO: _Stream(T.RATIO, None),
            T.DIAGNOSTICS: _Stream(T.DIAGNOSTICS, None),
            **{c: _Stream(c, None) for c in (T.CMD_PRIMARY_TORQUE, T.CMD_LOAD_TORQUE, T.CMD_PRIMARY_PRESSURE,
                                             T.CMD_SECONDARY_PRESSURE, T.CMD_RATIO, T.CMD_TORQUE_DEMAND,
                                             T.CMD_ACTUATORS)},
        }
        self.resets = 0
        self.late_after_reset = 0
        self.unreadable = 0            # messages of another layout (or no message of their type): skipped
        self._pre_reset_last: dict[str, int | None] | None = None   # each stream's last stamp before the reset
        self._segment_max_ns = 0                                      # newest stamp of the current segment
        # messages of one period reach us topic by topic: a stream's message stamped from before the reset
        # can arrive after another stream's first stamp after it; such a message is more than this ahead
        # of every stamp the new segment has seen (legitimate ones advance by a publish period at a time)
        self._late_slack_ns = 2 * max(s.period_ns or 0 for s in self.streams.values())
        self.rec = None
        self.flushed: dict[str, int] = {}          # messages per topic in the recording at the last flush
        self._open()
        qos = QoSProfile(depth=LOGGER_QOS_DEPTH, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        types = {T.STATUS: PointCloud2, T.PULLEY_JOINT_STATES: JointState, T.CHAIN_ELEMENTS: PointCloud2,
                 T.CHAIN_POSES: PoseArray, T.CLOCK: Clock, T.TCU_STATUS: PointCloud2, T.RATIO: Float64,
                 T.DIAGNOSTICS: DiagnosticArray, T.CMD_PRIMARY_TORQUE: Float64, T.CMD_LOAD_TORQUE: Float64,
                 T.CMD_PRIMARY_PRESSURE: FluidPressure, T.CMD_SECONDARY_PRESSURE: FluidPressure,
                 T.CMD_RATIO: Float64, T.CMD_TORQUE_DEMAND: Float64, T.CMD_ACTUATORS: Float64MultiArray}
        self.types = types
        from .raw_decode import decoders
        self.decoders = decoders()
        # serialized (raw) messages: the bag takes them as they came, the recording deserializes them
        self.subs = {name: polled_subscription(node, types[name], name, qos, raw=True) for name in types}
        self._handlers = {name: self._callback(name) for name in types}
        self.diag_pub = node.create_publisher(DiagnosticArray, T.DIAGNOSTICS, T.DIAGNOSTICS_QOS)
        self.last_flush = time.monotonic()
        self.last_diag = time.monotonic()
        self._flushed_sim_ns: int | None = None     # newest stamp at the last flush (None: none in this segment)
        self._e_in_state = None                     # (t_ns, P_in, E_in) of the last status: input energy of the segment

    # ---- recording segments ----------------------------------------------------------------
    def _segment_path(self) -> Path | None:
        if self.save_path is None:
            return None
        if self.segment == 0:
            return self.save_path
        return self.save_path.with_name(f"{self.save_path.stem}.{self.segment}{self.save_path.suffix}")

    def _open(self) -> None:
        path = self._segment_path()
        self.rec = self._Recording(save=path, connect=self.connect or None, spawn=self.spawn and self.segment == 0)
        self.static_done = False

    def _rotate(self) -> None:
        """The plant went back in time (reset): close this recording valid, start the next."""
        self.flush()
        self._close_recording(reset=True)
        self.resets += 1
        self.segment += 1
        self._pre_reset_last = {n: s.last for n, s in self.streams.items()}
        for s in self.streams.values():
            s.last = s.first = s.running = s.latest = None
        self._flushed_sim_ns = None
        self._e_in_state = None
        self.log.info(f"stamps went back (reset of the plant): recording continues in {self._segment_path()}")
        self._open()

    # ---- taking the messages: cheap, under the lock -------------------------------------------
    def poll(self) -> int:
        """Take every message received since the last call, in arrival order; the number taken."""
        got = take_in_arrival_order(self.subs)
        for wall, name, raw in got:
            self._handlers[name](raw, wall)
        return len(got)

    def _callback(self, name: str):
        from rclpy.serialization import deserialize_message
        from cvt_msgs_py import topics as T
        msg_type = self.types[name]
        decode = self.decoders.get(name)          # fixed-layout topics: read from the bytes (raw_decode)

        def cb(raw: bytes, wall: int) -> None:
            if decode is not None:
                try:
                    t_ns, payload = decode(raw)   # status, tcu/status: values; joint states; element points; poses
                except ValueError as exc:
                    self.unreadable += 1          # another layout, or no message of this type: skipped, said once a s
                    self.log.error(f"unreadable message on {name} skipped: {exc}", throttle_duration_sec=1.0)
                    return
                if name == T.CLOCK:
                    self.clock_ns = t_ns
                elif t_ns is None:
                    t_ns = self.clock_ns                  # unstamped (cmd/actuators): the latest /clock
            else:
                payload = deserialize_message(raw, msg_type)
                if name == T.DIAGNOSTICS and payload.status and \
                        all(st.name == DIAGNOSTIC_NAME for st in payload.status):
                    return                                # our own diagnostics
                t_ns = self.clock_ns                      # unstamped: the latest /clock
            with self.lock:
                if self.bag is not None:
                    self._bag_write(name, raw, wall, t_ns)
                st = self.streams[name]
                if self._late_from_before_reset(name, t_ns):
                    st.received += 1                      # received, but it belongs to the closed recording
                    self.late_after_reset += 1
                    return
                if not st.add(t_ns, wall, payload):
                    self._rotate()
                    self._segment_max_ns = t_ns
                    st.add(t_ns, wall, payload)
                self._segment_max_ns = max(self._segment_max_ns, t_ns)
        return cb

    def _bag_write(self, name: str, raw: bytes, wall_ns: int, t_ns: int) -> None:
        """Into the bag as received: log time = arrival, publish time = the simulated time it shows."""
        topic = self._bag_topics.get(name)
        if topic is None:
            from .bag import qos_dict
            topic = self.subs[name].topic_name
            cls = self.types[name]
            type_name = f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"
            try:
                qos = [qos_dict(i.qos_profile) for i in self.node.get_publishers_info_by_topic(topic)]
            except Exception:                              # graph query failed: the QoS stays unknown
                qos = []
            self.bag.add_topic(topic, type_name, qos)
            self._bag_topics[name] = topic
        self.bag.write(topic, raw, wall_ns, t_ns)

    def _late_from_before_reset(self, name: str, t_ns: int) -> bool:
        """A message stamped before the last reset that arrives after it (see ``_late_slack_ns``)."""
        if self._pre_reset_last is None:
            return False
        old = self._pre_reset_last.get(name)
        # the tail of the old sequence continues from where that stream was, far ahead of the new segment
        return old is not None and t_ns >= old and t_ns > self._segment_max_ns + self._late_slack_ns

    # ---- block writes ----------------------------------------------------------------------
    def _static(self, first_elements=None) -> None:
        from ..telemetry import tree
        if first_elements is not None:
            pts = first_elements
            poses = np.column_stack([pts["x"], pts["y"], pts["theta"]])
            f = tree.contact_vectors(poses[None], pts["f_radial"][None], pts["f_circ"][None],
                                     pts["pulley"].astype(np.int64)[None], self.centres)
            self.scales = tree.ViewScales.from_frame(pts["tension"], np.hypot(f[..., 0], f[..., 1]), self.centres,
                                                     self.pitch_m)
            self.n_elements = len(pts)
        meta = dict(self.meta, n_elements=self.n_elements, segment=self.segment,
                    scales={"tension_max_N": self.scales.tension_max_N, "arrow_m_per_N": self.scales.arrow_m_per_N}
                    if self.scales else None)
        pitch = np.where(np.isfinite(self.contact_radius), self.contact_radius, 0.0)
        tree.log_static(self.rec.stream, meta, centres=self.centres, pitch_radii=pitch, with_setpoint=True)
        from ..telemetry.schema import STATUS_EXTRA, JOINT_STATE_SERIES, RATIO_TOPIC
        import rerun as rr
        for s in (*STATUS_EXTRA.values(), *JOINT_STATE_SERIES, RATIO_TOPIC):
            self.rec.stream.log(s.entity, rr.SeriesLines(names=[f"{lab} [{s.unit}]" for lab in s.labels]),
                                static=True)
        self.static_done = True

    def flush(self) -> None:
        """Write every buffered message as one block per entity (called from the executor thread)."""
        from cvt_msgs_py import convert as C
        from ..telemetry import schema, tree
        import rerun as rr
        T = self.T
        with self.lock:
            taken = {name: s.take() for name, s in self.streams.items()}
            taken_counts = {name: s.received for name, s in self.streams.items()}
            taken_sim_ns = self._segment_max_ns
        stream = self.rec.stream
        el_t, el_w, el_pts = taken[T.CHAIN_ELEMENTS]            # element points (raw_decode payloads)
        if not self.static_done and el_pts:          # geometry and scales from the first chain frame
            st_recs = taken[T.STATUS][2]
            if st_recs:
                v = st_recs[0]
                self.contact_radius = np.array([v["contact_radius_primary_m"], v["contact_radius_secondary_m"]])
            self._static(el_pts[0])
        # status -> the offline series of the same quantities, plus its own extras
        t, w, recs = taken[T.STATUS]                           # status values by field
        if len(t):
            cols = {name: np.array([[r[f] for f in fields] for r in recs])
                    for name, fields in schema.STATUS_SERIES.items()}
            extra = {k: np.array([r[k] for r in recs]) for k in schema.STATUS_EXTRA}
            # efficiency: NaN over (near) no input (schema.MIN_INPUT_ENERGY_J / MIN_INPUT_POWER_W)
            p_in = np.array([r["power_in_W"] for r in recs])
            e_in, self._e_in_state = tree.input_energy(t, p_in, self._e_in_state)
            cols["efficiency"] = tree.shown_efficiency(cols["efficiency"][:, 0], e_in)
            extra["efficiency_instant"] = tree.shown_instant_efficiency(extra["efficiency_instant"], p_in)
            tree.log_scalar_block(stream, t, cols, wall_ns=w)
            tree.log_scalar_block(stream, t, extra, wall_ns=w, series=tuple(schema.STATUS_EXTRA.values()))
            cr = cols["contact_radius_m"]
            self.contact_radius = cr[-1]
            status_t, status_cr = t, cr
        else:
            status_t, status_cr = None, None
        t, w, ps = taken[T.PULLEY_JOINT_STATES]                # PulleyStates
        if len(t):
            cols = {"pulley_angle_rad": np.array([p.position for p in ps]),
                    "joint_velocity_rad_per_s": np.array([p.velocity for p in ps]),
                    "joint_effort_Nm": np.array([p.effort for p in ps])}
            tree.log_scalar_block(stream, t, cols, wall_ns=w, series=schema.JOINT_STATE_SERIES)
        t, w, msgs = taken[T.RATIO]
        if len(t):
            tree.log_scalar_block(stream, t, {"ratio_topic": np.array([m.data for m in msgs])}, wall_ns=w,
                                  series=(schema.RATIO_TOPIC,))
        t, w, recs = taken[T.TCU_STATUS]                       # tcu/status values by field
        if len(t):
            tree.log_scalar_block(stream, t, {"ratio_setpoint": np.array([r["ratio_setpoint"] for r in recs])},
                                  wall_ns=w, series=(schema.SETPOINT,))
            idx = [tree.sim_time(t), tree.wall_time(w)]
            for f in C.TCU_STATUS_FIELDS:
                stream.send_columns(f"{schema.TCU_PREFIX}/{f}", indexes=idx,
                                    columns=rr.Scalars.columns(scalars=np.array([r[f] for r in recs])))
        for name in (T.CMD_PRIMARY_TORQUE, T.CMD_LOAD_TORQUE, T.CMD_RATIO, T.CMD_TORQUE_DEMAND,
                     T.CMD_PRIMARY_PRESSURE, T.CMD_SECONDARY_PRESSURE):
            t, w, msgs = taken[name]
            if len(t):
                vals = np.array([m.fluid_pressure if hasattr(m, "fluid_pressure") else m.data for m in msgs])
                stream.send_columns(f"{schema.COMMAND_PREFIX}/{name.split('/')[-1]}",
                                    indexes=[tree.sim_time(t), tree.wall_time(w)],
                                    columns=rr.Scalars.columns(scalars=vals))
        t, w, msgs = taken[T.CMD_ACTUATORS]     # the four commands of a period in one message (raw_decode: a float
        keep = [i for i, m in enumerate(msgs) if len(m) == len(T.ACTUATOR_ORDER)]   # array): the same series as the
        if keep:                               # single topics, named by T.ACTUATOR_ORDER; other lengths (which the
            vals = np.stack([msgs[i] for i in keep])   # plant rejects) are in the bag only
            idx = [tree.sim_time(t[keep]), tree.wall_time(w[keep])]
            for j, f in enumerate(T.ACTUATOR_ORDER):
                stream.send_columns(f"{schema.COMMAND_PREFIX}/{f}", indexes=idx,
                                    columns=rr.Scalars.columns(scalars=vals[:, j]))
        t, w, msgs = taken[T.DIAGNOSTICS]
        for ti, wi, m in zip(t.tolist(), w.tolist(), msgs):
            d = C.diagnostic_values(m)
            if d is None:
                continue
            stream.set_time(tree.TIMELINE, duration=np.timedelta64(ti, "ns"))
            stream.set_time(tree.WALL_TIMELINE, timestamp=np.datetime64(wi, "ns"))
            for k, v in d.items():
                try:
                    x = float(v)
                except (TypeError, ValueError):
                    continue
                if math.isfinite(x):
                    stream.log(f"{schema.DIAGNOSTICS_PREFIX}/{k}", rr.Scalars(x))
        t, w, pose_list = taken[T.CHAIN_POSES]                 # (N, 3) x, y, yaw
        if len(t):
            poses = np.array(pose_list)
            n = poses.shape[1]
            import pyarrow as pa
            stream.send_columns(schema.POSES_ENTITY, indexes=[tree.sim_time(t), tree.wall_time(w)],
                                columns=rr.AnyValues.columns(poses=pa.FixedSizeListArray.from_arrays(
                                    pa.array(poses.reshape(-1)), 3 * n)))
        if el_pts:
            pts = np.stack(el_pts)                                   # (k, N) structured
            cols = {"poses": np.stack([pts["x"], pts["y"], pts["theta"]], axis=-1),
                    "velocities": np.stack([pts["vx"], pts["vy"], pts["omega"]], axis=-1)}
            for ours, theirs in schema.ROS_ELEMENT_SERIES.items():
                cols[ours] = pts[theirs]
            if status_t is not None and len(status_t):
                j = np.clip(np.searchsorted(status_t, el_t, side="right") - 1, 0, len(status_t) - 1)
                cr = status_cr[j]
            else:
                cr = np.tile(self.contact_radius, (len(el_t), 1))
            tree.log_element_block(stream, el_t, cols, self.scales, wall_ns=el_w, contact_radius_m=cr)
        rec_t = np.array([time.time_ns()], dtype=np.int64)
        stream.send_columns(f"{schema.LOGGER_ENTITY}/missed", indexes=[tree.wall_time(rec_t)],
                            columns=rr.Scalars.columns(scalars=np.array([float(self.missed)])))
        # on disk now (the OS has it): a kill -9 after this point loses nothing written so far
        stream.flush()
        self.last_flush = time.monotonic()
        with self.lock:
            self._flushed_sim_ns = taken_sim_ns
            self.flushed = taken_counts
        self._progress()

    @property
    def received(self) -> int:
        return sum(s.received for s in self.streams.values())

    @property
    def missed(self) -> int:
        return sum(s.missed for s in self.streams.values())

    def counts(self) -> dict:
        return {"received": self.received, "missed": self.missed, "resets": self.resets,
                "late_after_reset": self.late_after_reset, "unreadable": self.unreadable,
                "per_topic": {n: {"received": s.received, "missed": s.missed, "duplicates": s.duplicates,
                                  "gaps": s.gaps} for n, s in self.streams.items()},
                "sim_time_s": max((s.last or 0) for s in self.streams.values()) * 1e-9,
                "real_time_factor": self._rtf(),
                "flushed": dict(self.flushed),
                "recording": str(self._segment_path()) if self.save_path else None,
                "bag": str(self.bag.dir) if self.bag is not None else None,
                "bag_messages": self.bag.message_count if self.bag is not None else 0,
                # messages read from their bytes (a template of the layout) / decoded by rclpy (raw_decode)
                "raw_decode": {n: {"fast": d.fast, "slow": d.slow} for n, d in self.decoders.items()}}

    def _sim_since_flush_s(self) -> float:
        """Simulated time received since the last flush (of this segment)."""
        with self.lock:
            if self._flushed_sim_ns is None:
                first = [s.first[0] for s in self.streams.values() if s.first is not None]
                if not first:
                    return 0.0
                return (self._segment_max_ns - min(first)) * 1e-9
            return (self._segment_max_ns - self._flushed_sim_ns) * 1e-9

    def _rtf(self) -> float | None:
        return self.streams[self.T.STATUS].real_time_factor()

    def _progress(self) -> None:
        pf = self.p["progress_file"]
        if pf:
            tmp = f"{pf}.tmp"
            with open(tmp, "w") as f:
                json.dump(self.counts(), f)
            os.replace(tmp, pf)

    def diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        c = self.counts()
        st = DiagnosticStatus(level=DiagnosticStatus.OK if c["missed"] == 0 else DiagnosticStatus.WARN,
                              name=DIAGNOSTIC_NAME, hardware_id="cvt_sim",
                              message=f"{c['received']} received, {c['missed']} missed")
        st.values = [KeyValue(key=k, value=str(c[k])) for k in ("received", "missed", "resets", "recording")]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.diag_pub.publish(msg)
        self.last_diag = time.monotonic()

    def tick(self) -> None:
        now = time.monotonic()
        if now - self.last_flush >= self.p["flush_period"] or self._sim_since_flush_s() >= FLUSH_SIM_PERIOD_S:
            self.flush()
        if now - self.last_diag >= 1.0:
            self.diagnostics()

    def _close_recording(self, reset: bool = False) -> None:
        import rerun as rr
        from ..telemetry import schema
        if self.rec is None:
            return
        if not self.static_done:
            self._static(None)
        final = dict(self.meta, n_elements=self.n_elements, segment=self.segment, counts=self.counts(),
                     closed_by="reset" if reset else "shutdown",
                     scales={"tension_max_N": self.scales.tension_max_N, "arrow_m_per_N": self.scales.arrow_m_per_N}
                     if self.scales else None)
        self.rec.stream.log(schema.META_ENTITY, rr.AnyValues(json=json.dumps(final, default=float, sort_keys=True)),
                            static=True)
        self.rec.close()
        self.rec = None

    def close(self) -> dict:
        self.flush()
        c = self.counts()
        self._close_recording()
        if self.bag is not None:
            self.bag.close()
        sf = self.p["summary_file"]
        if sf:
            Path(sf).write_text(json.dumps(c, indent=2))
        return c


def _parse(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--save", help="recording file (.rrd), written as the messages arrive")
    ap.add_argument("--connect", help="stream to a Rerun viewer at this gRPC address")
    ap.add_argument("--spawn", action="store_true", help="start a Rerun viewer (needs a display)")
    ap.add_argument("--bag", help="rosbag2 bag directory (default: beside the recording, DIR/NAME.rrd -> DIR/NAME/)")
    ap.add_argument("--no-bag", action="store_true", help="no rosbag2 bag")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    quiet_rosidl_import()
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import remove_ros_args
    from cvt_msgs_py import topics as T
    args = sys.argv if argv is None else argv
    ours = _parse(remove_ros_args(args)[1:])
    stop = start_ros(args)
    node = logger = executor = None
    try:
        node = polled_node(PROG, namespace=T.DEFAULT_NAMESPACE)
        try:
            params = declare(node, _specs())
            save = ours.save or params["save"] or None
            connect = ours.connect or params["connect"] or None
            spawn = ours.spawn or params["spawn"]
            record_dir = Path(params["record_dir"]).expanduser() if params["record_dir"] else default_record_dir()
            stem = time.strftime("cvt_sim_%Y%m%d-%H%M%S", time.gmtime())
            if not (save or connect or spawn):          # ros2 run / a launch file with no path: a dated file
                save = str(record_dir / f"{stem}.rrd")
            bag = None
            if params["bag"] and not ours.no_bag:
                from .bag import bag_path_for
                bag = (ours.bag or params["bag_path"] or
                       str(bag_path_for(Path(save)) if save else record_dir / stem))
            logger = RerunLogger(node, params, stop, save=save, connect=connect, spawn=spawn, bag=bag)
        except (StartupError, ValueError) as exc:
            return report_startup_error(PROG, str(exc))
        print(f"{PROG}: recording to {logger.save_path or connect or 'a spawned viewer'}"
              + (f", bag {logger.bag.dir}" if logger.bag is not None else ""), file=sys.stderr, flush=True)
        executor = make_executor()
        executor.add_node(node)
        while not stop:
            spin_slice(executor, POLL_PERIOD_S)
            logger.poll()
            logger.tick()
        # drain: what DDS already holds for us (a backlog when the plant was faster) goes in the recording too
        deadline = time.monotonic() + DRAIN_MAX_S
        last_n, last_change = logger.received, time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - last_change < DRAIN_IDLE_S:
            spin_slice(executor, POLL_PERIOD_S)
            logger.poll()
            logger.tick()
            if logger.received != last_n:
                last_n, last_change = logger.received, time.monotonic()
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if logger is not None:
            c = logger.close()
            print(f"{PROG}: {c['received']} messages received, {c['missed']} missed, {c['resets']} resets; "
                  f"recording {c['recording']}" + (f"; bag {c['bag']} ({c['bag_messages']} messages)"
                                                   if c["bag"] else ""), file=sys.stderr, flush=True)
        shutdown_ros(executor, node)


if __name__ == "__main__":
    sys.exit(main())
