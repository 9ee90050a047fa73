"""Lockstep: the cmd/ready handshake of the contract, with this process as the controller."""
from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import WALL_TIMEOUT_S, Client, NodeProcess, children, output_processes, wait_gone  # noqa: E402

pytestmark = pytest.mark.ros

PERIOD_NS = 1_000_000
N_PERIODS = 150                 # 0.15 s of simulated time per run
READY_TIMEOUT_S = 0.5           # wall: the plant warns after this long without cmd/ready
CHAIN_HZ = 200.0                # chain frames every 5th period (the default 50 Hz: too few in 150 periods)
SILENCE_WALL_S = 2.0            # how long the controller stays silent (4 ready timeouts)


class Controller:
    """Answers every period: reads status(t_k), publishes commands computed from k, then ready(t_k)."""

    def __init__(self, client: Client):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import FluidPressure, JointState, PointCloud2
        from std_msgs.msg import Float64, Header
        from cvt_msgs_py import convert as C
        from cvt_msgs_py import topics as T
        self.C, self.T, self.client = C, T, client
        q = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        n = client.node
        self.status: dict[int, np.ndarray] = {}
        self.joints: dict[int, np.ndarray] = {}
        self.elements: dict[int, np.ndarray] = {}
        self.clock: list[int] = []
        self.diag = None
        self.accepting: set[str] = set()
        n.create_subscription(PointCloud2, T.STATUS, self._on_status, q)
        n.create_subscription(JointState, T.PULLEY_JOINT_STATES, self._on_joints, q)
        n.create_subscription(PointCloud2, T.CHAIN_ELEMENTS, self._on_el, q)
        n.create_subscription(Clock, T.CLOCK, self._on_clock, q)
        n.create_subscription(DiagnosticArray, T.DIAGNOSTICS, self._on_diag, T.DIAGNOSTICS_QOS)
        self.pub_tq = n.create_publisher(Float64, T.CMD_PRIMARY_TORQUE, T.COMMAND_QOS)
        self.pub_load = n.create_publisher(Float64, T.CMD_LOAD_TORQUE, T.COMMAND_QOS)
        self.pub_pp = n.create_publisher(FluidPressure, T.CMD_PRIMARY_PRESSURE, T.COMMAND_QOS)
        self.pub_ready = n.create_publisher(Header, T.CMD_READY, T.COMMAND_QOS)

    def _fresh(self, topic: str, ns: int) -> bool:
        """After a reset, a topic's pre-reset samples (re-published while the plant waited) come before
        its period-0 sample: accept from that one on."""
        if ns == 0:
            self.accepting.add(topic)
        return topic in self.accepting

    def _on_status(self, m):
        ns = self.C.stamp_to_ns(m.header.stamp)
        if self._fresh("status", ns):
            self.status.setdefault(ns, self.C.cloud_array(m))

    def _on_joints(self, m):
        ns = self.C.stamp_to_ns(m.header.stamp)
        if self._fresh("joints", ns):
            js = self.C.joint_states_from_msg(m)
            self.joints.setdefault(ns, np.concatenate([js.position, js.velocity, js.effort]))

    def _on_el(self, m):
        ns = self.C.stamp_to_ns(m.header.stamp)
        if self._fresh("elements", ns):
            self.elements.setdefault(ns, self.C.elements_from_msg(m).points)

    def _on_clock(self, m):
        ns = self.C.stamp_to_ns(m.clock)
        if self._fresh("clock", ns):
            self.clock.append(ns)

    def _on_diag(self, m):
        d = self.C.diagnostic_values(m)
        if d is not None:
            self.diag = d

    def clear(self):
        self.accepting.clear()
        self.status.clear()
        self.joints.clear()
        self.elements.clear()
        self.clock.clear()

    def step(self, k: int, proc) -> None:
        ns = k * PERIOD_NS
        self.client.spin_until(lambda: ns in self.status, what=f"status at period {k}", proc=proc)
        base = self.status[0]["primary_pressure_Pa"][0]
        self.pub_tq.publish(self.C.float64_msg(5.0 + 3.0 * math.sin(k / 10)))
        self.pub_load.publish(self.C.float64_msg(2.0))
        self.pub_pp.publish(self.C.pressure_msg(base * (1.0 + 0.2 * math.sin(k / 7)), ns * 1e-9))
        self.pub_ready.publish(self.C.ready_msg(ns * 1e-9))

    def run(self, proc) -> dict:
        for k in range(N_PERIODS):
            self.step(k, proc)
        end = N_PERIODS * PERIOD_NS
        # every topic's last sample: each is its own writer, so status can arrive before the others
        self.client.spin_until(lambda: end in self.status and end in self.elements and end in self.joints
                               and end in self.clock, what="last period", proc=proc)
        return {"status": dict(self.status), "joints": dict(self.joints), "elements": dict(self.elements),
                "clock": list(self.clock)}


def _plant(publisher: str, log, ns: str = "/cvt"):
    return NodeProcess("sim_node", {"mode": "lockstep", "ready_timeout": READY_TIMEOUT_S, "diagnostics_period": 0.2,
                                    "command_timeout": 0.0, "publisher": publisher, "rate_chain": CHAIN_HZ}, log=log,
                       extra=["-r", f"__ns:={ns}"])


@pytest.fixture(scope="module", params=["inline", "process"])
def lockstep(request, tmp_path_factory):
    """The plant in lockstep, its outputs written by the stepping thread (``inline``) or by its output
    process (``publisher:=process``)."""
    log = tmp_path_factory.mktemp("lockstep") / "sim_node.log"
    proc = _plant(request.param, log)
    client = Client("lockstep_controller")
    ctl = Controller(client)
    try:
        # the plant publishes period 0 and re-publishes it while it waits: a late controller still finds it
        client.spin_until(lambda: 0 in ctl.status, what="sim_node start-up", proc=proc)
        ctl.startup_status = ctl.status[0].copy()
        helpers = children(proc.proc.pid)         # the output process (and multiprocessing's resource tracker)
        assert len(output_processes(proc.proc.pid)) == (request.param == "process")
        yield client, proc, ctl, request.param
    finally:
        client.close()
        rc = proc.stop(signal.SIGINT)
        assert rc == 0, f"sim_node exited with {rc} on SIGINT:\n{proc.log_text()[-3000:]}"
    alive = wait_gone(helpers)                  # every helper process ended with the plant
    assert not alive, alive


def test_polled_commands_are_taken_in_order_from_another_process():
    """What the plant's loop and its cmd/ready callback rely on: every command sample DDS holds for a polled
    subscription (``runtime.polled_node``) is taken, oldest first, across the topics, by
    ``take_in_arrival_order`` alone (the subscriber's node is served by no executor here)."""
    from std_msgs.msg import Float64
    from cvt_msgs_py import topics as T
    from cvt_sim.ros import runtime
    pub_side = Client("polled_pub")
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = runtime.polled_node("polled_sub", namespace="/cvt", context=ctx)
        subs = {k: runtime.polled_subscription(node, Float64, f"polled_probe_{k}", T.COMMAND_QOS, raw=False)
                for k in ("a", "b")}
        pubs = {k: pub_side.node.create_publisher(Float64, f"polled_probe_{k}", T.COMMAND_QOS) for k in subs}
        # matched both ways: a sample sent before the reader knows the writer comes later, by repair
        pub_side.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                            and all(s.get_publisher_count() >= 1 for s in subs.values()),
                            what="the probe subscriptions to match")
        sent = [("a", 0.0), ("b", 1.0), ("b", 2.0), ("a", 3.0), ("b", 4.0)]
        for k, v in sent:
            pubs[k].publish(Float64(data=v))
            time.sleep(0.002)
        got: list = []
        end = time.monotonic() + WALL_TIMEOUT_S
        while len(got) < len(sent) and time.monotonic() < end:
            got += runtime.take_in_arrival_order(subs)
            time.sleep(0.01)
        assert [(k, m.data) for _, k, m in got] == sent
        assert runtime.take_in_arrival_order(subs) == []
        node.destroy_node()
    finally:
        pub_side.close()
        rclpy.shutdown(context=ctx)


def _reset(client, ctl, ns: str = "/cvt"):
    from std_srvs.srv import Trigger
    ctl.clear()
    assert client.call(Trigger, f"{ns}/sim_node/reset", Trigger.Request()).success


def _differing(x: np.ndarray, y: np.ndarray) -> str:
    """The fields (or the first indices) in which two records differ, with both values."""
    if x.dtype.names:
        return ", ".join(f"{n}: {x[n].ravel()[:3]} vs {y[n].ravel()[:3]}" for n in x.dtype.names
                         if x[n].tobytes() != y[n].tobytes())
    i = np.flatnonzero(x.ravel() != y.ravel())[:5]
    return f"indices {i.tolist()}: {x.ravel()[i]} vs {y.ravel()[i]}"


def test_two_runs_with_the_same_commands_are_bit_identical(lockstep):
    client, proc, ctl, publisher = lockstep
    _reset(client, ctl)
    a = ctl.run(proc)
    _reset(client, ctl)
    b = ctl.run(proc)
    ks = sorted(a["status"])
    assert ks == [k * PERIOD_NS for k in range(N_PERIODS + 1)]          # one status per period, on the grid
    # ~/reset starts as the node did: its first status equals the start-up one (the outputs of the inputs in effect)
    assert a["status"][0].tobytes() == ctl.startup_status.tobytes(), \
        f"status at t = 0 after a reset: {_differing(a['status'][0], ctl.startup_status)}"
    assert sorted(a["joints"]) == ks
    assert sorted(a["elements"]) == [k * PERIOD_NS for k in range(0, N_PERIODS + 1, 5)]   # CHAIN_HZ
    for key in ("status", "joints", "elements"):
        assert sorted(a[key]) == sorted(b[key])
        for t in sorted(a[key]):
            assert a[key][t].tobytes() == b[key][t].tobytes(), \
                f"{key} differs at t = {t * 1e-9} s: {_differing(a[key][t], b[key][t])}"
    # the run did something: the commanded torque spun the chain up
    v0 = a["joints"][0][2]
    v1 = a["joints"][N_PERIODS * PERIOD_NS][2]
    assert v1 > v0
    clk = np.array(a["clock"])
    assert np.all(np.diff(np.unique(clk)) == PERIOD_NS)


def test_a_controller_that_stops_sending_ready_leaves_the_plant_paused_with_a_warning(lockstep):
    client, proc, ctl, _ = lockstep
    _reset(client, ctl)
    for k in range(10):
        ctl.step(k, proc)
    t_wait = 10 * PERIOD_NS
    client.spin_until(lambda: t_wait in ctl.status, what="period 10", proc=proc)
    w0 = time.monotonic()
    while time.monotonic() - w0 < SILENCE_WALL_S:
        client.ex.spin_once(timeout_sec=0.05)
    assert max(ctl.status) == t_wait and max(ctl.clock) == t_wait          # not drifting
    client.spin_until(lambda: ctl.diag is not None and ctl.diag["waiting_for_ready"] == "true", what="WARN",
                      proc=proc)
    d = ctl.diag
    assert d["level"] == 1 and "cmd/ready" in d["message"] and int(d["ready_timeouts"]) >= 1
    assert float(d["sim_time_s"]) == pytest.approx(t_wait * 1e-9, abs=1e-12)
    ctl.step(10, proc)                                                        # resume
    client.spin_until(lambda: 11 * PERIOD_NS in ctl.status, timeout=WALL_TIMEOUT_S, what="resume", proc=proc)
    assert proc.alive()


ONE_RUN_NS = "/cvt_one_run"    # not the module fixture's plant's: a plant left waiting there re-publishes its period
                               # and would answer this controller's commands (and ready) too


def _one_run(publisher: str, log) -> dict:
    """One controller run of N_PERIODS against a fresh plant with ``publisher``, from its settled state."""
    proc = _plant(publisher, log, ONE_RUN_NS)
    client = Client(f"lockstep_controller_{publisher}", namespace=ONE_RUN_NS)
    try:
        ctl = Controller(client)
        client.spin_until(lambda: 0 in ctl.status, what=f"sim_node start-up (publisher {publisher})", proc=proc)
        _reset(client, ctl, ONE_RUN_NS)
        return ctl.run(proc)
    finally:
        client.close()
        rc = proc.stop(signal.SIGINT)
        assert rc == 0, f"sim_node exited with {rc} on SIGINT:\n{proc.log_text()[-3000:]}"


def test_the_output_process_publishes_the_states_the_stepping_thread_does(tmp_path):
    """``publisher:=process`` changes who writes, not what: the same commands give the same published
    states, bit for bit, as the stepping thread's own writes (a run of each, in this test)."""
    a = _one_run("inline", tmp_path / "inline.log")
    b = _one_run("process", tmp_path / "process.log")
    for key in ("status", "joints", "elements"):
        assert sorted(a[key]) == sorted(b[key])
        for t in sorted(a[key]):
            assert a[key][t].tobytes() == b[key][t].tobytes(), \
                f"{key} differs at t = {t * 1e-9} s: {_differing(a[key][t], b[key][t])}"
    assert sorted(set(a["clock"])) == sorted(set(b["clock"]))     # (a period re-published while waiting repeats)
