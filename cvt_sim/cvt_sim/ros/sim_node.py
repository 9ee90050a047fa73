"""``sim_node``: the chain CVT as a ROS 2 plant (contract: cvt_msgs_py / docs "ROS 2").

Wiring only.  The decisions live in the ROS-free :mod:`cvt_sim.ros.plant` (parameters, commands,
pacing, diagnostics, the stepping loop), the messages in :mod:`cvt_sim.ros.messages`.  Threads: the
executor (``cmd/ready``, services, parameter callbacks) spins in a background thread and only records
into the plant; the main thread owns the simulator and runs the loop, and takes the command samples
itself at each period's start (the command subscriptions are left out of the executor,
:func:`~cvt_sim.ros.runtime.polled_node`: no thread wake-up and GIL hand-over per command message).

Start-up is interruptible: SIGINT / SIGTERM end it at once with status 0 (the simulator is built on a
worker thread while the main thread waits in short slices); afterwards they stop the loop in order.

Run::

    sim_node --ros-args -p mode:=fast -p config:=physical_involute -r __ns:=/cvt
"""
from __future__ import annotations

import sys
import threading
import time

from .runtime import (early_stop_flag, polled_node, report_startup_error, run_interruptible, shutdown_ros,
                      spin_slice, StartupError)

PROG = "sim_node"
SPIN_SLICE_S = 0.1             # the executor hands messages to the callbacks in slices this long (stop checked between)
GIL_SWITCH_INTERVAL_S = 2e-4   # a thread waiting for the GIL (the stepping loop after advance) asks for it after this
                               # long (CPython's default 5 ms would let a busy executor callback delay a 1 ms period)
WRONG_TYPE_CHECK_S = 1.0       # wall seconds between checks for command publishers of the wrong message type
COMMAND_TYPES = {"cmd/primary_torque": "std_msgs/msg/Float64", "cmd/load_torque": "std_msgs/msg/Float64",
                 "cmd/primary_pressure": "sensor_msgs/msg/FluidPressure",
                 "cmd/secondary_pressure": "sensor_msgs/msg/FluidPressure", "cmd/ready": "std_msgs/msg/Header",
                 "cmd/actuators": "std_msgs/msg/Float64MultiArray"}


class SimNode:
    """The rclpy side of the plant: interfaces, parameter callbacks, the loop's outlet (messages, diagnostics).
    ``node``: made by :func:`~cvt_sim.ros.runtime.polled_node` (the loop takes the commands itself)."""

    def __init__(self, node, params: dict, stop, argv: list[str] | None = None, built=None):
        from cvt_msgs_py import topics as T
        from .output_writer import OutputWriter
        from .plant import settings as S
        from .plant.stepper import build, Plant
        from .realtime import Scheduling
        self.node, self.p, self.stop, self.T, self.log = node, params, stop, T, node.get_logger()
        self.specs = {s.name: s for s in S.specs()}
        self.t_start = time.perf_counter()
        self.plant = Plant(built if built is not None else build(params, self.log), params, stop, self.log)
        argv = list(sys.argv if argv is None else argv)
        self.out = OutputWriter(node, self.plant, params, self.log, argv[1:])
        self.sched = Scheduling(params["cpu"], params["rt_priority"], params["lock_memory"], self.log)
        self.plant.release_worker = self.sched.release_worker
        self._wrong_seen: list[str] = []          # command publishers of the wrong type (the executor's timer)
        self._make_interfaces()
        self._diag_wall = time.monotonic()
        self._warn_rounded(S.RATE_PARAMS)

    @property
    def sim(self):
        return self.plant.sim

    def _make_interfaces(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import FluidPressure
        from std_msgs.msg import Float64, Float64MultiArray, Header
        from std_srvs.srv import SetBool, Trigger
        from cvt_msgs_py import convert as C
        from .raw_decode import actuators_decoder
        from .runtime import coerce_doubles, polled_subscription, take_in_arrival_order
        T, nd, pl = self.T, self.node, self.plant
        self.C = C
        self.pub_diag = nd.create_publisher(DiagnosticArray, T.DIAGNOSTICS, T.DIAGNOSTICS_QOS)
        # The command samples are taken by the plant (its loop at each period's start and while it waits) and,
        # in lockstep, by the cmd/ready callback before it releases the period: the commands a controller
        # published before its ready are applied in that period (an executor can run ready before a command
        # DDS had received first: measured, a pressure received 3.6 us ahead of its ready was run after it).
        # One lock makes each take-and-offer whole, so the two threads never reorder samples.
        subs, handlers = {}, {}
        for topic, typ, name, field in ((T.CMD_PRIMARY_TORQUE, Float64, "primary_torque", "data"),
                                        (T.CMD_LOAD_TORQUE, Float64, "load_torque", "data"),
                                        (T.CMD_PRIMARY_PRESSURE, FluidPressure, "primary_pressure", "fluid_pressure"),
                                        (T.CMD_SECONDARY_PRESSURE, FluidPressure, "secondary_pressure",
                                         "fluid_pressure")):
            subs[topic] = polled_subscription(nd, typ, topic, T.COMMAND_QOS, raw=False)
            handlers[topic] = lambda m, n=name, f=field: pl.offer(n, getattr(m, f))
        # the TCU's path, every period: read from the serialized bytes (raw_decode's checked template), as rclpy's
        # message object cost about 20 us more a message
        subs[T.CMD_ACTUATORS] = polled_subscription(nd, Float64MultiArray, T.CMD_ACTUATORS, T.COMMAND_QOS, raw=True)
        actuators = actuators_decoder()

        def on_actuators(raw: bytes) -> None:
            try:
                values = actuators(raw)[1]
            except ValueError as exc:
                pl.commands.reject_actuators(f"bytes that are no readable message ({exc})")
                return
            pl.offer_actuators(values)
        handlers[T.CMD_ACTUATORS] = on_actuators
        take_lock = threading.Lock()

        def take_commands() -> int:
            with take_lock:
                got = take_in_arrival_order(subs)
                for _, topic, msg in got:
                    handlers[topic](msg)
            return len(got)
        pl.take_commands = take_commands

        def on_ready(m) -> None:
            take_commands()
            pl.on_ready(C.stamp_to_ns(m.stamp))
        nd.create_subscription(Header, T.CMD_READY, on_ready, T.COMMAND_QOS)
        # the graph query (six topics) runs on the executor thread: on the stepping thread it took up to a fifth of
        # the loop's wall time beside a controller and a logger (the diagnostics read its last result)
        from rclpy.clock import Clock, ClockType
        nd.create_timer(WRONG_TYPE_CHECK_S, self._wrong_type_publishers, clock=Clock(clock_type=ClockType.STEADY_TIME))
        nd.create_service(Trigger, T.SRV_RESET, self._on_reset)
        nd.create_service(SetBool, T.SRV_PAUSE, self._on_pause)
        specs = list(self.specs.values())
        nd.add_pre_set_parameters_callback(lambda params: coerce_doubles(params, specs))
        nd.add_on_set_parameters_callback(self._on_set_parameters)
        nd.add_post_set_parameters_callback(self._post_set_parameters)

    # ---- executor thread: record only ------------------------------------------------------
    def _on_reset(self, req, resp):
        ok = self.plant.request_reset()
        resp.success = bool(ok)
        resp.message = ("reset to the settled initial state of " + self.plant.cfg.name) if ok else "reset timed out"
        return resp

    def _on_pause(self, req, resp):
        self.plant.set_paused(bool(req.data))
        resp.success = True
        resp.message = "paused" if req.data else "running"
        return resp

    def _on_set_parameters(self, params):
        """Validation only (rclpy has checked types, ranges and read-only flags against the descriptors)."""
        from rcl_interfaces.msg import SetParametersResult
        from .plant.settings import validate
        new = {**self.p, **_values(params)}
        why = validate(new, self.specs, list(_values(params)), self.plant.period)
        return SetParametersResult(successful=why is None, reason=why or "")

    def _post_set_parameters(self, params) -> None:
        """Application: the loop reads ``self.p`` (shared with the plant) between periods."""
        from .plant.settings import RATE_PARAMS
        old_mode, new = self.p["mode"], _values(params)
        self.p.update(new)
        self.out.rates_changed = True
        self._warn_rounded([n for n in new if n in RATE_PARAMS])
        if self.p["mode"] != old_mode:
            self.plant.on_mode_changed()

    def _warn_rounded(self, names) -> None:
        from .plant.settings import rate_rounding
        for n in names:
            w = rate_rounding(n, self.p[n], self.plant.period)
            if w:
                self.log.warning(w)

    # ---- the loop's outlet (stepping thread) ---------------------------------------------------
    def publish(self) -> None:
        self.out.publish(self)

    def handoff(self) -> None:
        self.out.handoff()

    def set_fault(self, cause: str) -> None:
        self.plant.set_fault(cause, self)

    def diagnostics(self, force: bool) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from builtin_interfaces.msg import Time
        from .plant import diagnostics as D
        now = time.monotonic()
        if not force and now - self._diag_wall < self.p["diagnostics_period"]:
            return
        self._diag_wall = now
        pl, sim, p, T = self.plant, self.plant.sim, self.p, self.T
        t = sim.state.t
        w0, t0, r0 = pl.window_start
        late = pl.pacer.late
        win = D.Window(D.window_rtf(t, t0, now, w0), late.reanchors - r0, now - w0)
        pl.window_start = (now, t, late.reanchors)
        wrong = self._wrong_seen
        waiting = pl.waiting_s()
        ring = self.out.ring
        lag = ring.take_backlog_peak() if ring is not None else 0.0
        level, msg = D.assess(p["mode"], win, stale=pl.commands.stale, safe_action=p["safe_action"],
                              waiting_s=waiting, ready_timeout=p["ready_timeout"], t=t, wrong_types=wrong,
                              dt=sim.dt, dt_limit=pl.step_limit_s, publish_errors=self.out.errors(),
                              paused=pl.paused, fault=pl.fault, output_lag_s=lag)
        c, f, o = pl.commands.counts, D.flag, self.out
        div = o.div or o.divisors()
        vals = {
            "mode": p["mode"], "sim_time_s": f"{t:.9f}", "real_time_factor": f"{win.rtf:.4f}", "dt_s": f"{sim.dt:.6g}",
            "dt_limit_s": f"{pl.step_limit_s:.6g}", "steps_per_period": str(pl.steps_per_period),
            "control_period_s": f"{pl.period:.6g}", "wall_s": f"{time.perf_counter() - self.t_start:.6f}",
            "stepping_wall_s": f"{pl.stepping_wall_s:.6f}", "cpu_s": f"{time.thread_time() - self._cpu0:.6f}",
            "stepping_cpu_s": f"{pl.stepping_cpu_s:.6f}", "overruns": str(late.overruns),
            "overrun_episodes": str(late.overrun_episodes), "max_lateness_s": f"{late.max_lateness_s:.6f}",
            "reanchors": str(late.reanchors), "commands_received": str(c.received),
            "rejected_commands": str(c.rejected), "rejected_nonfinite": str(c.rejected_nonfinite),
            "rejected_out_of_range": str(c.rejected_out_of_range), "rejected_malformed": str(c.rejected_malformed),
            "stale_events": str(c.stale_events),
            "stale": f(pl.commands.stale), "ready_timeouts": str(pl.ready_timeouts),
            "waiting_for_ready": f(waiting is not None and waiting > p["ready_timeout"]), "paused": f(pl.paused),
            "fault": f(pl.fault is not None), "fault_cause": pl.fault or "", "wrong_type_publishers": str(len(wrong)),
            "step_limit_violations": str(pl.step_limit_violations), "step_limit_rechecks": str(pl.step_limit_rechecks),
            "process_cpu_s": f"{time.process_time() - self._pcpu0:.6f}",
            "publisher": "inline" if o.ring_error else p["publisher"],
            "publish_wait_s": f"{o.publisher.wait_s + (ring.wait_s if ring is not None else 0.0):.6f}",
            "publish_error": o.publisher.error or o.ring_error or "", "scheduling": self.sched.state,
            "output_process_cpu_s": f"{ring.cpu_s():.6f}" if ring is not None else "0",
            "output_backlog_max_s": f"{ring.backlog_max_s:.6f}" if ring is not None else "0",
            "method": sim.integrator.name, "ratio_initial": f"{self._ratio0:.6g}",
            **{f"{r}_hz": f"{1.0 / (d * pl.period) if d else 0.0:.6g}" for r, d in div.items()},
            "start_s": f"{self.start_s:.3f}", "settled_from_cache": f(self.from_cache),
        }
        st = DiagnosticStatus(level=bytes([level]), name=T.DIAGNOSTIC_NAME, message=msg,
                              hardware_id=T.DIAGNOSTIC_HARDWARE_ID,
                              values=[KeyValue(key=k, value=vals[k]) for k in T.DIAG_KEYS])
        ns = time.time_ns()
        # /diagnostics is about the node, so its stamp is the simulated time when /clock is published
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.C.stamp(t) if p["publish_clock"] else Time(sec=ns // 10**9, nanosec=ns % 10**9)
        self.out.publish_aside(self.pub_diag, arr)

    def _wrong_type_publishers(self) -> list[str]:        # executor thread (a steady timer)
        ns = self.node.get_namespace().rstrip("/")
        out = []
        for name, typ in COMMAND_TYPES.items():
            try:
                infos = self.node.get_publishers_info_by_topic(f"{ns}/{name}")
            except Exception:
                continue
            out += [f"{name} ({i.topic_type} from {i.node_namespace.rstrip('/')}/{i.node_name})" for i in infos
                    if i.topic_type != typ]
        if out and out != self._wrong_seen:
            self.log.warning("ignoring publisher(s) of the wrong message type on " + ", ".join(out))
        self._wrong_seen = out
        return out

    def _wait_for_subscribers(self) -> None:
        """``wait_for_subscribers``: DDS matches a reader some time after both exist (seconds on a loaded machine);
        a run that starts before its logger matched loses its start (the outputs are volatile)."""
        want, limit = int(self.p["wait_for_subscribers"]), float(self.p["wait_for_subscribers_timeout"])
        if want <= 0:
            return
        topic = self.T.qualified(self.T.STATUS, self.node.get_namespace())
        writer = self._status_writer()
        # the status writer's own matches where this process writes (else the ROS graph's count)
        count = writer.get_subscription_count if writer is not None else lambda: self.node.count_subscribers(topic)
        t0 = time.monotonic()
        while not self.stop and count() < want:
            if time.monotonic() - t0 > limit:
                self.log.warning(f"{count()} of {want} subscribers on {topic} after "
                                 f"{limit:g} s (wait_for_subscribers): starting anyway")
                return
            time.sleep(0.02)
        if not self.stop:
            self.log.info(f"{want} subscriber(s) on {topic} after {time.monotonic() - t0:.2f} s: starting")

    def _status_writer(self):
        from .messages import B_STATUS
        return self.out.pubs.get(B_STATUS) if self.out.ring is None else None

    def _first_period_acknowledged(self) -> None:
        """``wait_for_subscribers``: the first period's status reaches the readers that were waited for.  The
        writer matches a reader before the reader has matched the writer (discovery runs both ways, seconds apart
        on a loaded machine), and in fast mode the next periods push the first out of a shallow history before
        that: so the run goes on once its reliable readers acknowledged it (at most the wait's timeout)."""
        writer = self._status_writer()
        if int(self.p["wait_for_subscribers"]) <= 0 or writer is None:
            return
        from rclpy.duration import Duration
        self.out.handoff()
        limit = float(self.p["wait_for_subscribers_timeout"])
        if not writer.wait_for_all_acked(Duration(nanoseconds=int(limit * 1e9))):
            self.log.warning(f"the first status was not acknowledged by every reader within {limit:g} s "
                             "(wait_for_subscribers): running on")

    def run(self, start_s: float = 0.0, from_cache: bool = False) -> None:
        import gc
        pl = self.plant
        self.start_s, self.from_cache = start_s, from_cache
        self.t_start = time.perf_counter()
        self._cpu0, self._pcpu0 = time.thread_time(), time.process_time()
        self._ratio0 = float(pl.sim.outputs().ratio_geometric)
        self.log.info(f"{pl.cfg.name}: {pl.sim.model.n} elements, {pl.sim.integrator.name} dt = {pl.sim.dt:.4g} s "
                      f"({pl.steps_per_period} steps per {pl.period:g} s period), mode {self.p['mode']}; started in "
                      f"{start_s:.2f} s{' (settled state from the cache)' if from_cache else ''}")

        self._wait_for_subscribers()
        first = [True]

        def on_start():
            if first[0]:
                first[0] = False
                self._first_period_acknowledged()
                # everything alive now leaves the cyclic collector's scans (its full collections would walk them
                # mid-period); every other thread has started: the output process goes with them
                gc.collect()
                gc.freeze()
                self.sched.setup(other_pids=[self.out.ring.proc.pid] if self.out.ring is not None else [])
                if self.sched.pinned or self.sched.memory_locked:
                    self.log.info(f"stepping thread: {self.sched.state}")
            self.sched.for_mode(self.p["mode"])
        pl.run(self, on_start)


def main(argv: list[str] | None = None) -> int:
    stop = early_stop_flag()            # first: a signal during the imports below ends the start-up at once
    t_start = time.perf_counter()
    args = sys.argv if argv is None else argv
    from .runtime import declare, make_executor, quiet_rosidl_import, start_ros
    quiet_rosidl_import()
    from rclpy.executors import ExternalShutdownException
    from cvt_msgs_py import topics as T
    from .plant.settings import RATE_PARAMS, rate_error, specs
    from .plant.stepper import build, StartupProgress
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    start_ros(args, stop)
    node = executor = spin = plant = None
    try:
        node = polled_node(PROG, namespace=T.DEFAULT_NAMESPACE)
        log = node.get_logger()
        try:
            params = declare(node, specs())
            for r in RATE_PARAMS:
                err = rate_error(params[r], params["control_period"])
                if err:
                    raise StartupError(f"parameter {r!r}: {err}")
            progress = StartupProgress(log)
            built = run_interruptible(lambda: build(params, log, progress.settling), stop, progress.waited)
            plant = SimNode(node, params, stop, args, built)
        except StartupError as exc:
            return report_startup_error(PROG, str(exc))
        executor = make_executor()
        executor.add_node(node)
        spin = threading.Thread(target=_spin, args=(executor, stop), name="ros-executor", daemon=True)
        spin.start()
        stop.started()                  # from here a signal stops the loop in order
        plant.run(time.perf_counter() - t_start, built.from_cache)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        stop.event.set()
        if plant is not None:
            plant.out.close()
        if spin is not None:
            spin.join(timeout=5.0)
        shutdown_ros(executor, node)


def _values(params) -> dict:
    """Our parameters' new values (arrays as lists); ``use_sim_time`` is rclpy's own."""
    return {p.name: list(p.value) if isinstance(p.value, (tuple, list)) or type(p.value).__name__ == "array"
            else p.value for p in params if p.name != "use_sim_time"}


def _spin(executor, stop) -> None:
    from rclpy.executors import ExternalShutdownException
    try:
        while not stop:
            spin_slice(executor, SPIN_SLICE_S)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except Exception as exc:     # an executor failure must not leave a zombie plant
        print(f"{PROG}: executor stopped: {exc}", file=sys.stderr)
        stop.event.set()


if __name__ == "__main__":
    sys.exit(main())

