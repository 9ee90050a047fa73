"""``cvt-sim ros bench``: real-time factor of ``sim_node`` beside the core's own figure.

1. core: the same configuration, integrator, step and control period stepped in this
   process (``Simulator.advance`` per period, no ROS), the same inputs the node starts with;
2. node, ``fast``: ``sim_node`` as a subprocess with the default publish rates, this process
   subscribing to every output (it counts what arrives against what was due);
3. node, ``realtime`` (``--realtime-seconds``, default 60): overruns and the largest lateness
   over that window, from the node's /diagnostics.

Figures are printed with the load average: on a shared machine they are noisy.
"""
from __future__ import annotations

import contextlib
import json
import os
import platform
import random
import signal
import subprocess
import tempfile
import time
from pathlib import Path

WARMUP_WALL_S = 3.0          # after the first /clock: caches warm, discovery done
STARTUP_TIMEOUT_S = 300.0    # settling + compile cache load on a loaded machine


def _core_sim(config: str, control_period: float, method: str | None = None):
    """The simulator the node would step, and its steps per period: the configuration's settled state, the
    node's step rule, the inputs the node starts with (no torque)."""
    from ..params import load_config
    from ..simulate import Simulator
    cfg = load_config(config)
    sim = Simulator.from_config(cfg, method=method or None)
    from .plant.settings import steps_per_period
    n = steps_per_period(control_period, sim.dt)          # the node's own rule
    sim = Simulator(sim.model, sim.state, sim.inputs, sim.integrator, control_period / n, sim.limit)
    sim.inputs.primary_mode = "torque"
    sim.inputs.primary_torque_Nm = 0.0
    sim.inputs.load_torque_Nm = 0.0
    return sim, n


def core_rtf(config: str, control_period: float, seconds: float, method: str | None = None) -> dict:
    sim, n = _core_sim(config, control_period, method)
    sim.advance(n * 20)
    t0, w0, c0 = sim.state.t, time.perf_counter(), time.thread_time()
    while time.perf_counter() - w0 < seconds:
        sim.advance(n)
    wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
    return {"integrator": sim.integrator.name, "dt_s": sim.dt, "steps_per_period": n,
            "real_time_factor": (sim.state.t - t0) / wall, "us_per_step": 1e6 * wall / ((sim.state.t - t0) / sim.dt),
            "cpu_real_time_factor": (sim.state.t - t0) / cpu}


@contextlib.contextmanager
def _scheduled_as_the_stepping_thread(cpu: int, priority: int, res: dict):
    """The calling (probe) thread pinned to ``cpu`` and at ``SCHED_FIFO priority`` as the node's stepping thread
    in realtime mode (``Scheduling``; -1 / 0: not), back to normal scheduling on leaving; a refusal's warning
    goes to ``res["warning"]``."""
    from .realtime import Scheduling

    class _Log:
        def warning(self, msg):
            res["warning"] = msg
    sch = Scheduling(cpu, priority, False, _Log())
    if cpu >= 0:
        os.sched_setaffinity(0, {cpu})
    sch.for_mode("realtime")
    try:
        yield
    finally:
        sch.for_mode("fast")


def _run_on_a_thread(fn, name: str) -> None:
    """``fn`` on a thread of its own, waited for (its pinning and priority leave the caller's as they are)."""
    import threading
    t = threading.Thread(target=fn, name=name)
    t.start()
    t.join()


def paced_core(sim, steps: int, seconds: float, cpu: int = -1, priority: int = 0) -> dict:
    """The core alone paced at real time as the node's realtime loop paces it (:class:`~.plant.pacing.Pacer`:
    ``steps`` steps a period, sleep to the period's deadline, re-anchor 50 periods behind), on a thread pinned to
    ``cpu`` at ``SCHED_FIFO priority`` when given, for ``seconds`` of wall time; no ROS, no commands, no outputs.

    The node's realtime loop does this work plus its telemetry, so its overruns cannot be fewer than these:
    the floor that the machine leaves the plant.  On a VM the work itself slows when the host is busy, which the
    wake-up probe (:func:`wakeup_latency`, sleep only) does not see.  Returns the per-period ``advance`` wall
    times' quantiles and how many exceeded the period, and the node's own lateness counts."""
    from .plant.pacing import Pacer
    period = steps * sim.dt
    res: dict = {}

    def run():
        pacer = Pacer(period)
        work = []
        with _scheduled_as_the_stepping_thread(cpu, priority, res):
            sim.advance(steps)                       # warm: the first call after a pause is slower
            w0 = time.monotonic()
            pacer.anchor(sim.state.t)
            while time.monotonic() - w0 < seconds:
                w = time.perf_counter()
                sim.advance(steps)
                work.append(time.perf_counter() - w)
                sleep = pacer.after_period(sim.state.t)
                if sleep > 0:
                    time.sleep(sleep)
        work.sort()
        k, late = len(work), pacer.late
        res.update(periods=k, period_s=period, cpu=cpu, priority=priority, work_p50_s=work[k // 2],
                   work_p99_s=work[int(0.99 * k)], work_p999_s=work[int(0.999 * k)], work_max_s=work[-1],
                   work_over_period=sum(x > period for x in work), overruns=late.overruns,
                   overrun_episodes=late.overrun_episodes, reanchors=late.reanchors,
                   max_lateness_s=late.max_lateness_s)
    _run_on_a_thread(run, "paced-core")
    return res


def core_paced(config: str, control_period: float, seconds: float, method: str | None = None, cpu: int = -1,
               priority: int = 0) -> dict:
    """:func:`paced_core` of the configuration's simulator as the node would step it."""
    sim, n = _core_sim(config, control_period, method)
    return paced_core(sim, n, seconds, cpu, priority)


def core_rtf_neighbour_busy(config: str, control_period: float, seconds: float, method: str | None = None) -> dict:
    """``core_rtf`` while another process spins on every other CPU: how much the core itself slows when the
    rest of the machine is busy (on a VM whose CPUs share a physical core, a node's subscribers and DDS
    threads slow its stepping although they run on another CPU)."""
    import sys
    spin = "import os, sys; os.sched_setaffinity(0, {int(sys.argv[1])})\nwhile True: pass"
    me = os.sched_getaffinity(0)
    if len(me) < 2:
        return {"skipped": "one CPU only"}
    cpu = min(me)
    os.sched_setaffinity(0, {cpu})
    procs = [subprocess.Popen([sys.executable, "-c", spin, str(c)]) for c in sorted(me - {cpu})]
    try:
        time.sleep(0.2)
        return core_rtf(config, control_period, seconds, method)
    finally:
        for p in procs:
            p.kill()
            p.wait()
        os.sched_setaffinity(0, me)


def wakeup_latency(seconds: float, period: float = 1e-3, cpu: int = -1, priority: int = 0) -> dict:
    """A cyclictest-like probe of the machine: a thread that only sleeps to absolute 1 ms deadlines (pinned
    to ``cpu`` and at ``SCHED_FIFO priority`` when given, as the node's stepping thread), and how late it wakes.
    Periods later than the node's overrun threshold here are the floor of its realtime overruns."""
    from .plant.pacing import count_lateness, Lateness, OVERRUN_JITTER
    threshold = OVERRUN_JITTER * period          # the node's own overrun threshold
    res: dict = {}

    def probe():
        late = []
        with _scheduled_as_the_stepping_thread(cpu, priority, res):
            t0 = nxt = time.monotonic()
            while nxt - t0 < seconds:
                nxt += period
                now = time.monotonic()
                if nxt > now:
                    time.sleep(nxt - now)
                late.append(time.monotonic() - nxt)
        c = Lateness()                           # counted as the node counts its realtime periods
        for x in late:
            count_lateness(c, x, period)
        res["episodes"] = c.overrun_episodes
        late.sort()
        n = len(late)
        res.update(periods=n, late_over_threshold=c.overruns, p99_s=late[int(0.99 * n)],
                   p999_s=late[int(0.999 * n)], max_s=late[-1], cpu=cpu, priority=priority, threshold_s=threshold)
    _run_on_a_thread(probe, "latency-probe")
    return res


class _Sink:
    """Subscribes to every output of the contract; counts messages and reads diagnostics.

    ``raw`` (the default) takes the serialized messages (rclpy ``raw=True``) and only counts them (the stamp
    of ``/clock`` read from its CDR bytes): the benchmark measures the node, and a deserializing Python reader
    on the same two cores would measure itself.  ``raw=False`` builds every message as a Python object, as a
    typical rclpy client does.  The outputs are taken in batches (:meth:`take`, every ``SINK_POLL_S``), as the
    logger takes them, not by an executor's callback per message: that cost this reader about 0.45 of a core
    at the main job's rate on the 2-core development VM, a core the node and its peers then lacked.
    """

    def __init__(self, node, ns: str, topics: list[str] | None = None, raw: bool = True, depth: int = 0):
        from diagnostic_msgs.msg import DiagnosticArray
        from cvt_msgs_py import convert as C
        from cvt_msgs_py import topics as T
        from .runtime import polled_subscription
        self.C = C
        every = (T.CHAIN_POSES, T.CHAIN_ELEMENTS, T.PULLEY_JOINT_STATES, T.RATIO, T.STATUS, T.CLOCK)
        self.count = {name: 0 for name in every if topics is None or name in topics or name == T.CLOCK}
        self.clock_t = None
        self.diag = None
        self.raw = raw
        self.clock = T.CLOCK
        self.subs = {}
        for name in self.count:
            typ = T.TOPICS[name].type
            qos = T.with_depth(T.qos_for(name), max(depth, SINK_MIN_DEPTH))
            self.subs[name] = polled_subscription(node, typ, T.qualified(name, ns), qos, raw=raw)
        node.create_subscription(DiagnosticArray, T.DIAGNOSTICS, self._on_diag, T.DIAGNOSTICS_QOS)

    def take(self) -> None:
        """Count what every output's reader holds; the latest ``/clock`` gives the simulated time."""
        from .runtime import take_in_arrival_order
        last = None
        for _, name, msg in take_in_arrival_order(self.subs):
            self.count[name] += 1
            if name == self.clock:
                last = msg
        if last is not None:
            if self.raw:       # serialized builtin_interfaces/Time
                from .raw_decode import stamp_ns
                self.clock_t = 1e-9 * stamp_ns(last)
            else:
                self.clock_t = self.C.seconds(last.clock)

    def _on_diag(self, msg):
        d = self.C.diagnostic_values(msg)
        if d is not None:
            self.diag = d


SINK_POLL_S = 0.01         # the benchmark's reader takes its samples this often (10 of a 1 kHz topic)
SINK_MIN_DEPTH = 200       # its history per topic: 20 polls of a 1 kHz topic, so a late poll loses nothing


BENCH_NS = "/cvt_bench"
TELEMETRY_GOAL = 0.20       # the issue's goal: sim_node in fast mode costs less than this share of the core's speed


def product_peers(mode: str, log_dir: str, ns: str = BENCH_NS) -> list[list[str]]:
    """The main job's other processes, from the launch file as ``cvt-sim session`` starts them: ``tcu_node``
    playing the default scenario in ``mode`` (its four commands every period, and ``cmd/ready`` in lockstep) and
    ``rerun_logger`` saving a recording (a second reader of every output), in the benchmark's namespace."""
    from . import bringup
    cmds = bringup.plan(None, {"mode": mode, "logger": "true", "scenario": "default"})
    out = []
    for c in cmds:
        name = Path(c[0]).name
        if name == "sim_node":
            continue
        c = [a.replace("__ns:=/cvt", f"__ns:={ns}") if a.startswith("__ns:=") else a for a in c]
        if name == "rerun_logger":
            c += ["-p", f"save:={Path(log_dir) / f'bench_{mode}.rrd'}"]
        out.append(c)
    return out


def node_run(mode: str, seconds: float, config: str, env: dict, log_dir: str,
             topics: list[str] | None = None, params: list[str] | None = None, raw: bool = True,
             depth: int = 0, peers: list[list[str]] | None = None, tag: str = "") -> dict:
    """Start sim_node in ``mode`` (and ``peers``: more processes, e.g. :func:`product_peers`), subscribe to
    everything, measure over ``seconds`` of wall time."""
    import rclpy
    from .runtime import find_executable, process_cpu_s
    exe = find_executable("cvt_sim", "sim_node")
    ns = BENCH_NS
    proc = subprocess.Popen([exe, "--ros-args", "-r", f"__ns:={ns}", "-p", f"mode:={mode}", "-p",
                             f"config:={config}", "-p", "diagnostics_period:=0.5",
                             *(a for prm in params or () for a in ("-p", prm))], env=env,
                            start_new_session=True, stdout=open(Path(log_dir) / f"sim_node_{mode}{tag}.log", "w"),
                            stderr=subprocess.STDOUT)
    others = [subprocess.Popen(c, env=env, start_new_session=True, stderr=subprocess.STDOUT,
                               stdout=open(Path(log_dir) / f"{Path(c[0]).name}_{mode}{tag}.log", "w"))
              for c in peers or ()]
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    from .runtime import polled_node
    node = polled_node("cvt_bench_sink", context=ctx)
    from .runtime import make_executor, spin_slice
    ex = make_executor(ctx)
    ex.add_node(node)
    sink = _Sink(node, ns, topics, raw, depth)

    def pump(seconds: float) -> None:          # diagnostics on the executor, the outputs taken in batches
        w_end = time.monotonic() + seconds
        while True:
            spin_slice(ex, SINK_POLL_S)
            sink.take()
            if time.monotonic() >= w_end:
                return

    try:
        t_end = time.monotonic() + STARTUP_TIMEOUT_S
        while sink.clock_t is None:
            if proc.poll() is not None or time.monotonic() > t_end:
                raise RuntimeError(f"sim_node did not start (see {log_dir})")
            pump(0.1)
        pump(WARMUP_WALL_S)
        c0, t0, w0 = dict(sink.count), sink.clock_t, time.monotonic()
        d0 = dict(sink.diag or {})
        pc0, r0 = [process_cpu_s(p.pid) for p in others], time.process_time()
        pump(seconds)
        wall = time.monotonic() - w0
        pc1, r1 = [process_cpu_s(p.pid) for p in others], time.process_time()
        t1 = sink.clock_t
        got = {k: sink.count[k] - c0[k] for k in sink.count}
        pump(2.0)                              # one more diagnostics record covering the window
        d1 = sink.diag
    finally:
        for p in others + [proc]:               # the controller first, the logger before the plant: as the session
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in others + [proc]:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    sim_s = t1 - t0
    periods = sim_s / 1e-3
    from .plant.settings import specs
    rate = {s.name: s.default for s in specs()}      # the node runs at its default rates here
    due_all = {"/clock": periods, "pulleys/joint_states": sim_s * rate["rate_joint_states"],
               "ratio": sim_s * rate["rate_ratio"], "status": sim_s * rate["rate_status"],
               "chain/poses": sim_s * rate["rate_chain"], "chain/elements": sim_s * rate["rate_chain"]}
    due = {k: due_all[k] for k in got}
    out = {"mode": mode, "wall_s": wall, "sim_s": sim_s, "real_time_factor": sim_s / wall,
           "received": got, "received_fraction": {k: got[k] / due[k] if due[k] else float("nan") for k in got},
           "exit_code": proc.returncode, "peers": [Path(c[0]).name for c in peers or ()],
           "peer_exit_codes": [p.returncode for p in others],
           # cores each peer process and this benchmark's reader used over the window
           "peer_cores": {Path(c[0]).name: (b - a) / wall for c, a, b in zip(peers or (), pc0, pc1)},
           "reader_cores": (r1 - r0) / wall}
    if d1 and d0:
        out["overruns"] = int(d1.get("overruns", 0)) - int(d0.get("overruns", 0))
        out["overrun_episodes"] = int(d1.get("overrun_episodes", 0)) - int(d0.get("overrun_episodes", 0))
        out["max_lateness_s"] = float(d1.get("max_lateness_s", "nan"))
        out["reanchors"] = int(d1.get("reanchors", 0)) - int(d0.get("reanchors", 0))
        dw = float(d1["wall_s"]) - float(d0["wall_s"])
        # measured inside the node over the same window: immune to the machine's load changing between runs
        out["stepping_fraction"] = (float(d1["stepping_wall_s"]) - float(d0["stepping_wall_s"])) / dw if dw > 0 \
            else float("nan")
        d_sim = float(d1["sim_time_s"]) - float(d0["sim_time_s"])
        dc_main = float(d1["cpu_s"]) - float(d0["cpu_s"])
        if dc_main > 0:
            out["cpu_real_time_factor"] = d_sim / dc_main      # simulated s per CPU s of the stepping thread
        if "process_cpu_s" in d1 and "process_cpu_s" in d0:
            # every thread of the node (stepping, publisher, executor, DDS) and its output process, if any,
            # per wall second of the window
            dp = float(d1["process_cpu_s"]) - float(d0["process_cpu_s"])
            dp += float(d1.get("output_process_cpu_s", 0.0)) - float(d0.get("output_process_cpu_s", 0.0))
            out["process_cpu_per_wall"] = dp / dw if dw > 0 else float("nan")
            out["publisher"] = d1.get("publisher")
            out["process_cpu_real_time_factor"] = d_sim / dp if dp > 0 else float("nan")
            out["publish_wait_s"] = float(d1.get("publish_wait_s", 0.0)) - float(d0.get("publish_wait_s", 0.0))
        dc = float(d1["cpu_s"]) - float(d0["cpu_s"])
        out["stepping_cpu_fraction"] = (float(d1["stepping_cpu_s"]) - float(d0["stepping_cpu_s"])) / dc if dc > 0 \
            else float("nan")
    return out


def cpu_budget(run: dict, target_rtf: float, cores: int) -> dict:
    """Where the CPU of a fast-mode window went, and how many cores the same work needs at ``target_rtf``.

    In fast mode the stepping thread runs flat out and is not ``SCHED_FIFO`` (``rt_priority`` applies to
    realtime mode), so it shares its CPU with whatever else is runnable.  ``stepping`` is the share of the wall
    time it ran (its real-time factor over its CPU real-time factor); ``others`` the cores of everything else in
    the window (the node's other threads and output process, the peers, the benchmark's reader), which work per
    message and so scale with the simulated rate.  ``needed`` is one core for the stepping thread plus
    ``others`` scaled to ``target_rtf``: what the machine must have for the plant to run at that rate without
    sharing its CPU.  NaN where a figure is missing."""
    nan = float("nan")
    rtf, cpu_rtf = run.get("real_time_factor", nan), run.get("cpu_real_time_factor", nan)
    stepping = rtf / cpu_rtf if cpu_rtf and cpu_rtf == cpu_rtf else nan
    used = run.get("process_cpu_per_wall", nan) + sum(run.get("peer_cores", {}).values()) \
        + run.get("reader_cores", nan)
    others = used - stepping
    return {"stepping": stepping, "used": used, "cores": cores, "others": others,
            "target_rtf": target_rtf, "needed": 1.0 + others * target_rtf / rtf if rtf > 0 else nan}


def _per_thousand(count, periods) -> str:
    if not isinstance(count, (int, float)) or not periods:
        return "n/a per 1 000 periods"
    return f"{1000 * count / periods:.1f} per 1 000 periods"


def cmd_bench(a) -> int:
    from ..bench import _cpu_name
    from .runtime import quiet_rosidl_import
    quiet_rosidl_import()
    log_dir = tempfile.mkdtemp(prefix="cvt_ros_bench_")
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_LOG_DIR", log_dir)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")})
    res = {"machine": {"python": platform.python_version(), "cpu": _cpu_name(), "cores_visible": os.cpu_count(),
                       "load_average_start": os.getloadavg()}, "config": a.config}
    res["core"] = core_rtf(a.config, 1e-3, a.seconds, a.method)
    topics = a.topics.split(",") if a.topics else None
    res["subscribed"] = topics or "all"
    params = [f"method:={a.method}"] * bool(a.method) + [f"qos_depth:={a.qos_depth}"] * bool(a.qos_depth) \
        + list(a.param or [])
    res["node_params"] = params
    raw = not a.deserialize
    res["subscriber"] = "raw (counts serialized messages)" if raw else "deserializing rclpy subscriber"
    res["qos_depth"] = a.qos_depth or "contract (10)"
    res["reader_depth"] = max(a.qos_depth, SINK_MIN_DEPTH)
    res["node_fast"] = node_run("fast", a.seconds, a.config, env, log_dir, topics, params, raw, a.qos_depth)
    if not a.no_product:
        # what the main job adds: the TCU's four commands every period and the logger reading every output (with
        # the launch file's deep writer history for it); fast mode (the cost goal) and lockstep (TCU in the loop)
        pp = params + ["qos_depth:=2000"] * (not a.qos_depth)
        res["node_fast_product"] = node_run("fast", a.seconds, a.config, env, log_dir, topics, pp, raw, a.qos_depth,
                                            product_peers("fast", log_dir), "_product")
        res["node_lockstep_product"] = node_run("lockstep", a.seconds, a.config, env, log_dir, topics, pp, raw,
                                                a.qos_depth, product_peers("lockstep", log_dir), "_product")
    # the core again after the node window: on a shared machine the load moves; the cost uses the mean
    res["core_after"] = core_rtf(a.config, 1e-3, a.seconds, a.method)
    res["core_neighbour_busy"] = core_rtf_neighbour_busy(a.config, 1e-3, a.seconds, a.method)
    core_mean = 0.5 * (res["core"]["real_time_factor"] + res["core_after"]["real_time_factor"])
    res["telemetry_cost"] = 1.0 - res["node_fast"]["real_time_factor"] / core_mean
    if "node_fast_product" in res:
        res["telemetry_cost_product"] = 1.0 - res["node_fast_product"]["real_time_factor"] / core_mean
        res["lockstep_cost_product"] = 1.0 - res["node_lockstep_product"]["real_time_factor"] / core_mean
        res["cpu_budget_product"] = cpu_budget(res["node_fast_product"], (1.0 - TELEMETRY_GOAL) * core_mean,
                                               os.cpu_count() or 1)
    if "cpu_real_time_factor" in res["node_fast"]:
        cpu_mean = 0.5 * (res["core"]["cpu_real_time_factor"] + res["core_after"]["cpu_real_time_factor"])
        res["telemetry_cost_cpu"] = 1.0 - res["node_fast"]["cpu_real_time_factor"] / cpu_mean
    kv = dict(prm.split(":=", 1) for prm in params if ":=" in prm)
    cpu, priority = int(kv.get("cpu", -1)), int(kv.get("rt_priority", 0))     # the stepping thread's, for the probes
    if a.probe_seconds > 0:
        res["wakeup_probe"] = wakeup_latency(a.probe_seconds, 1e-3, cpu, priority)
    if a.paced_seconds > 0:
        res["paced_core"] = core_paced(a.config, 1e-3, a.paced_seconds, a.method, cpu, priority)
    if a.realtime_seconds > 0:
        res["node_realtime"] = node_run("realtime", a.realtime_seconds, a.config, env, log_dir, topics, params, raw,
                                        a.qos_depth)
    res["machine"]["load_average_end"] = os.getloadavg()
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    c, f = res["core"], res["node_fast"]
    print(f"cvt-sim ros bench: {a.config}, {c['integrator']} dt = {c['dt_s']:.4g} s ({c['steps_per_period']} steps "
          f"per 1 ms control period), one core of {res['machine']['cpu']}")
    print(f"  load average at start {res['machine']['load_average_start'][0]:.2f}, "
          f"at end {res['machine']['load_average_end'][0]:.2f} ({os.cpu_count()} cores)")
    ca = res["core_after"]
    print(f"  core (no ROS)          real-time factor {c['real_time_factor']:.3f} ({c['us_per_step']:.2f} us/step) "
          f"before, {ca['real_time_factor']:.3f} after the node window")
    nb = res["core_neighbour_busy"]
    if "real_time_factor" in nb:
        print(f"  core, other CPUs busy  real-time factor {nb['real_time_factor']:.3f} (a process spinning on every "
              f"other CPU: what the machine itself takes from the core when the subscriber's CPU is busy)")
    print(f"  subscribed: {res['subscribed']} (+ /clock), {res['subscriber']}, taken every {1e3 * SINK_POLL_S:g} ms "
          f"(history {res['reader_depth']}), writers' QoS depth {res['qos_depth']}; node parameters: "
          f"{' '.join(params) or 'defaults'}")
    print(f"  sim_node fast          real-time factor {f['real_time_factor']:.3f}  -> telemetry costs "
          f"{100 * res['telemetry_cost']:.1f} % of the core's speed (mean of before and after; "
          f"goal < {100 * TELEMETRY_GOAL:.0f} %)")
    if "node_fast_product" in res:
        fp, lp = res["node_fast_product"], res["node_lockstep_product"]
        print(f"  with the main job's traffic (tcu_node sending its commands every period, rerun_logger reading "
              f"every output and saving, {', '.join(fp['peers'])}):")
        print(f"    sim_node fast        real-time factor {fp['real_time_factor']:.3f}  -> telemetry costs "
              f"{100 * res['telemetry_cost_product']:.1f} % of the core's speed (goal < {100 * TELEMETRY_GOAL:.0f} "
              f"%); the node process used {fp.get('process_cpu_per_wall', float('nan')):.2f} cores")
        b = res["cpu_budget_product"]
        parts = ", ".join(f"{k} {v:.2f}" for k, v in fp.get("peer_cores", {}).items())
        print(f"    CPU in that window: sim_node {fp.get('process_cpu_per_wall', float('nan')):.2f}, {parts}, this "
              f"reader {fp.get('reader_cores', float('nan')):.2f} cores: {b['used']:.2f} of {b['cores']}; the stepping "
              f"thread ran {100 * b['stepping']:.0f} % of the wall time (fast mode: not SCHED_FIFO, it shares its CPU)")
        print(f"    at the goal's rate (real-time factor {b['target_rtf']:.2f}) the same work needs {b['needed']:.1f} "
              f"cores: one for the stepping thread, {b['needed'] - 1:.1f} for the rest (scaled with the rate)")
        print(f"    sim_node lockstep    real-time factor {lp['real_time_factor']:.3f} with tcu_node answering every "
              f"1 ms period ({100 * res['lockstep_cost_product']:.1f} % below the core: the round trip per period)")
    if "stepping_fraction" in f:
        print(f"  inside the node (same window): {100 * f['stepping_fraction']:.1f} % of the wall time in the core's "
              f"advance, {100 * (1 - f['stepping_fraction']):.1f} % in telemetry and the loop; of its main thread's CPU "
              f"time {100 * f['stepping_cpu_fraction']:.1f} % in advance, "
              f"{100 * (1 - f['stepping_cpu_fraction']):.1f} % in telemetry")
    if "cpu_real_time_factor" in f:
        cc = 0.5 * (c["cpu_real_time_factor"] + ca["cpu_real_time_factor"])
        print(f"  CPU time (load-independent): core {cc:.3f} simulated s per CPU s; the node's stepping thread "
              f"{f['cpu_real_time_factor']:.3f} (telemetry {100 * (1 - f['cpu_real_time_factor'] / cc):.1f} % of it), "
              f"all its threads {f.get('process_cpu_real_time_factor', float('nan')):.3f}")
    if "process_cpu_per_wall" in f:
        print(f"  the node process used {f['process_cpu_per_wall']:.2f} cores (all its threads and its output process, if any; publisher: "
              f"{f['publisher']}, stepping waited {f['publish_wait_s']:.2f} s for a full publish queue)")
    print("  received / due in the window: " + ", ".join(f"{k} {v:.3f}" for k, v in f["received_fraction"].items()))
    if "node_realtime" in res:
        r = res["node_realtime"]
        per = r["sim_s"] / 1e-3
        print(f"  sim_node realtime      {r['wall_s']:.0f} s: real-time factor {r['real_time_factor']:.4f}, overruns "
              f"{r.get('overruns', 'n/a')} ({_per_thousand(r.get('overruns'), per)}) in {r.get('overrun_episodes', 'n/a')} "
              f"episodes, largest lateness {1e3 * r.get('max_lateness_s', float('nan')):.2f} ms, "
              f"re-anchors {r.get('reanchors', 'n/a')}")
    if "wakeup_probe" in res:
        w = res["wakeup_probe"]
        print(f"  machine wake-up probe  {w['periods']} periods of 1 ms (sleep only, cpu {w['cpu']}, priority "
              f"{w['priority']}): {w['late_over_threshold']} ({_per_thousand(w['late_over_threshold'], w['periods'])}, "
              f"in {w['episodes']} episodes) woke more than {1e3 * w['threshold_s']:.1f} ms late, "
              f"p99 {1e3 * w['p99_s']:.3f} ms, p99.9 {1e3 * w['p999_s']:.3f} ms, max {1e3 * w['max_s']:.2f} ms "
              "(the machine's wake-up floor)")
    if "paced_core" in res:
        q = res["paced_core"]
        print(f"  core paced (no ROS)    {q['periods']} periods at real time (cpu {q['cpu']}, priority {q['priority']}): "
              f"advance per period p50 {1e3 * q['work_p50_s']:.3f} ms, p99 {1e3 * q['work_p99_s']:.3f}, p99.9 "
              f"{1e3 * q['work_p999_s']:.3f}, max {1e3 * q['work_max_s']:.2f}; {q['work_over_period']} longer than the "
              f"period; overruns {q['overruns']} ({_per_thousand(q['overruns'], q['periods'])}) in "
              f"{q['overrun_episodes']} episodes, re-anchors {q['reanchors']} (the plant's own floor: the node does "
              "this work and its telemetry)" + (f"; {q['warning']}" if "warning" in q else ""))
    return 0
