"""rerun_logger: every message it receives reads back from the .rrd equal, on sim_time; signals; missed = 0.

A publisher node in the test process plays the plant's topics with known values (stamped on
a 1 ms grid, chain topics every 5 ms); ``rerun_logger`` runs as its own process, isolated on a
random ROS domain on localhost, and is stopped by SIGINT or SIGTERM to its process group.
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from cvt_sim.ros.runtime import quiet_rosidl_import  # noqa: E402

quiet_rosidl_import()

from cvt_msgs_py import convert as C  # noqa: E402
from cvt_msgs_py import topics as T  # noqa: E402

from cvt_sim.telemetry import load_run  # noqa: E402
from cvt_sim.telemetry.reader import _rows, read_chunks  # noqa: E402
from cvt_sim.telemetry.schema import (COMMAND_PREFIX, MIN_INPUT_ENERGY_J, MIN_INPUT_POWER_W,  # noqa: E402
                                      STATUS_EXTRA, STATUS_SERIES, TCU_PREFIX)

pytestmark = pytest.mark.ros

N = 75
PERIODS = 300                 # 0.3 s of simulated time at 1 kHz
CHAIN_EVERY = 20              # 50 Hz: the plant's default rate of chain/*, which the logger counts gaps against
LOW_POWER_PERIODS = 100      # status input power ~0 W for the first 0.1 s (efficiency shown as NaN)
MALFORMED_EVERY = 50          # every 50th cmd/actuators carries 3 values, not 4 (a faulty controller)
START_WAIT_S = 90.0           # logger start-up (imports, DDS discovery) on a loaded machine
DRAIN_WAIT_S = 60.0
LOGGER = Path(sys.executable).with_name("rerun_logger")


@pytest.fixture
def ros_env(tmp_path, rerun_env):
    env = dict(rerun_env)
    env["ROS_DOMAIN_ID"] = str(random.randint(1, 100))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(tmp_path / "roslog")
    return env


@pytest.fixture
def rerun_env(tmp_path_factory):
    env = dict(os.environ)
    env["XDG_CONFIG_HOME"] = str(tmp_path_factory.mktemp("xdg"))
    rr = Path(sys.executable).with_name("rerun")
    subprocess.run([str(rr), "analytics", "disable"], env=env, capture_output=True, timeout=60, check=True)
    return env


def _verify(env, path) -> tuple[int, str]:
    p = subprocess.run([str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(path)], env=env,
                       capture_output=True, text=True, timeout=120, start_new_session=True)
    return p.returncode, p.stdout + p.stderr


class Player:
    """The plant's and the controller's topics, with values that tell every message apart."""

    def __init__(self, env, tap: bool = False):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from geometry_msgs.msg import PoseArray
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState, PointCloud2
        from std_msgs.msg import Float64, Float64MultiArray
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node("player", namespace="/cvt", context=self.ctx)
        qos = QoSProfile(depth=2000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        mk = self.node.create_publisher
        self.pubs = {T.STATUS: mk(PointCloud2, T.STATUS, qos), T.PULLEY_JOINT_STATES: mk(JointState,
                     T.PULLEY_JOINT_STATES, qos), T.CHAIN_ELEMENTS: mk(PointCloud2, T.CHAIN_ELEMENTS, qos),
                     T.CHAIN_POSES: mk(PoseArray, T.CHAIN_POSES, qos), T.CLOCK: mk(Clock, T.CLOCK, qos),
                     T.TCU_STATUS: mk(PointCloud2, T.TCU_STATUS, qos), T.RATIO: mk(Float64, T.RATIO, qos),
                     T.CMD_ACTUATORS: mk(Float64MultiArray, T.CMD_ACTUATORS, qos)}
        self.rng = np.random.default_rng(7)
        self.sent: dict[str, list] = {k: [] for k in self.pubs}
        self.t_first_ns = None                     # wall clock at the first publication
        # tap: raw subscriptions of our own, over DDS like the logger's, so the bytes on the wire are known
        # (rclpy's serialize_message leaves CDR padding uninitialised: not a reference for bit-equality)
        self.tap: dict[str, list[bytes]] = {k: [] for k in self.pubs}
        self.tap_subs = []
        if tap:
            from rclpy.executors import SingleThreadedExecutor
            tqos = QoSProfile(depth=5000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
            self.tap_subs = [self.node.create_subscription(
                p.msg_type, k, (lambda raw, k=k: self.tap[k].append(raw)), tqos,
                raw=True) for k, p in self.pubs.items()]
            self.ex = SingleThreadedExecutor(context=self.ctx)
            self.ex.add_node(self.node)

    def _publish(self, topic: str, msg) -> None:
        self.t_first_ns = self.t_first_ns or time.time_ns()
        self.pubs[topic].publish(msg)

    def drain_tap(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while any(len(self.tap[k]) < len(self.sent_of(k)) for k in self.pubs):
            assert time.monotonic() < deadline, {k: (len(self.tap[k]), len(self.sent_of(k))) for k in self.pubs}
            self.ex.spin_once(timeout_sec=0.05)

    def sent_of(self, topic: str) -> list:
        return self.sent[T.STATUS] if topic == T.CLOCK else self.sent[topic]     # one /clock a period

    def wait_matched(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > (1 if self.tap_subs else 0) for p in self.pubs.values()):
                return
            time.sleep(0.1)
        raise AssertionError("rerun_logger never subscribed")

    def period(self, k: int) -> None:
        t = k * 1e-3
        r = self.rng
        status = {f: float(r.normal()) for f in C.STATUS_FIELDS}
        # input power near zero for the first LOW_POWER_PERIODS (a start-up), then about 1 kW
        status["power_in_W"] = float(r.normal()) if k < LOW_POWER_PERIODS else 1000.0 + 50.0 * float(r.normal())
        status.update(contact_radius_primary_m=0.05 + 0.01 * r.random(), contact_radius_secondary_m=0.05,
                      pins_stick=float(r.integers(0, 40)), pins_slip=float(r.integers(0, 10)),
                      pins_in_contact=40.0)
        self._publish(T.STATUS, C.status_to_msg(C.Record(t, status)))
        self.sent[T.STATUS].append((t, status))
        ps = C.PulleyStates(t, r.normal(size=2), r.normal(size=2), r.normal(size=2))
        self._publish(T.PULLEY_JOINT_STATES, C.joint_states_to_msg(ps))
        self.sent[T.PULLEY_JOINT_STATES].append((t, ps))
        tcu = {f: float(r.normal()) for f in C.TCU_STATUS_FIELDS}
        self._publish(T.TCU_STATUS, C.tcu_status_to_msg(C.Record(t, tcu)))
        self.sent[T.TCU_STATUS].append((t, tcu))
        self._publish(T.CLOCK, C.clock_msg(t))
        ratio = float(r.normal())
        self._publish(T.RATIO, C.float64_msg(ratio))
        self.sent[T.RATIO].append((t, ratio))
        act = r.normal(size=3 if k % MALFORMED_EVERY == MALFORMED_EVERY - 1 else len(T.ACTUATOR_ORDER))
        self._publish(T.CMD_ACTUATORS, self.pubs[T.CMD_ACTUATORS].msg_type(data=act.tolist()))
        self.sent[T.CMD_ACTUATORS].append((t, act))
        if k % CHAIN_EVERY == 0:
            el = C.ChainElements.empty(N, t)
            for f in C.ELEMENT_FIELDS:
                el.points[f] = r.normal(size=N)
            el.points["z"] = 0.0
            el.points["x"] = 0.1 * np.cos(np.linspace(0, 2 * np.pi, N, endpoint=False))
            el.points["y"] = 0.05 * np.sin(np.linspace(0, 2 * np.pi, N, endpoint=False))
            el.points["stick"] = r.integers(0, 3, size=N)
            el.points["pulley"] = r.integers(0, 3, size=N)
            self._publish(T.CHAIN_ELEMENTS, C.elements_to_msg(el))
            self.sent[T.CHAIN_ELEMENTS].append((t, el.points.copy()))
            poses = np.column_stack([el.points["x"], el.points["y"], r.uniform(-3, 3, size=N)])
            self._publish(T.CHAIN_POSES, C.poses_to_msg(poses, t))
            self.sent[T.CHAIN_POSES].append((t, poses))

    def total(self) -> int:
        return sum(len(v) for v in self.sent.values()) + len(self.sent[T.STATUS])   # + /clock, one per period

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


def _start_logger(env, tmp_path, rrd):
    prog = tmp_path / "progress.json"
    log = open(tmp_path / "logger.log", "w")
    cmd = [str(LOGGER), "--save", str(rrd), "--ros-args", "-r", "__ns:=/cvt", "-p", f"progress_file:={prog}",
           "-p", f"summary_file:={tmp_path / 'counts.json'}", "-p", "flush_period:=0.05"]
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    proc.log_file = log
    return proc, prog


def _wait_received(prog: Path, want: int, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    c = {}
    while time.monotonic() < deadline:
        try:
            c = json.loads(prog.read_text())
            if c["received"] >= want:
                return c
        except (OSError, ValueError):
            pass
        time.sleep(0.1)
    return c


def _stop(proc, sig) -> int:
    os.killpg(proc.pid, sig)
    try:
        return proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    finally:
        proc.log_file.close()


def _play(player, prog: Path, periods, gap_s: float) -> dict:
    """Play the given periods once every subscription matched; the logger's counts once it has them all."""
    player.wait_matched(START_WAIT_S)
    time.sleep(0.5)                     # every subscription matched both ways
    for k in periods:
        player.period(k)
        time.sleep(gap_s)
    return _wait_received(prog, player.total(), DRAIN_WAIT_S)


def test_every_received_message_reads_back_equal(tmp_path, ros_env):
    rrd = tmp_path / "ros.rrd"
    proc, prog = _start_logger(ros_env, tmp_path, rrd)
    player = Player(ros_env)
    try:
        counts = _play(player, prog, range(PERIODS), 0.0005)
        assert counts.get("received") == player.total(), counts
    finally:
        rc = _stop(proc, signal.SIGINT)
        player.close()
    assert rc == 0, (tmp_path / "logger.log").read_text()
    assert "0 missed" in (tmp_path / "logger.log").read_text()
    assert _verify(ros_env, rrd)[0] == 0
    rec = load_run(rrd)
    assert rec.meta["counts"]["missed"] == 0
    # the fixed-layout topics were read from their bytes (raw_decode), all but a first message or so
    dec = json.loads((tmp_path / "counts.json").read_text())["raw_decode"]
    for topic in (T.STATUS, T.TCU_STATUS, T.PULLEY_JOINT_STATES, T.CHAIN_ELEMENTS, T.CHAIN_POSES, T.CLOCK):
        assert dec[topic]["fast"] >= 0.9 * (dec[topic]["fast"] + dec[topic]["slow"]), (topic, dec[topic])
    # status -> the offline series names, value by value
    sent = player.sent[T.STATUS]
    assert np.array_equal(rec.t, np.array([C.stamp_to_ns(C.stamp(t)) for t, _ in sent]) * 1e-9)
    # efficiency: NaN while the input energy (trapezoids of power_in_W) is under MIN_INPUT_ENERGY_J, and the
    # instantaneous one while power_in_W is under MIN_INPUT_POWER_W; every other value as sent
    p_in = np.array([v["power_in_W"] for _, v in sent])
    e_in = np.concatenate([[0.0], np.cumsum(0.5 * (p_in[1:] + p_in[:-1]) * 1e-3)])
    shown = {"efficiency": np.where(e_in >= MIN_INPUT_ENERGY_J, [v["efficiency"] for _, v in sent], np.nan),
             "efficiency_instant": np.where(p_in >= MIN_INPUT_POWER_W, [v["efficiency_instant"] for _, v in sent],
                                            np.nan)}
    first_shown = int(np.argmax(e_in >= MIN_INPUT_ENERGY_J))
    assert LOW_POWER_PERIODS < first_shown < LOW_POWER_PERIODS + 20       # ~10 ms of 1 kW
    assert np.isnan(rec.series["efficiency"][:first_shown]).all()
    for name, fields in STATUS_SERIES.items():
        want = np.array([[v[f] for f in fields] for _, v in sent]) if name not in shown else shown[name][:, None]
        got = rec.series[name].reshape(len(sent), len(fields))
        assert np.array_equal(got, want, equal_nan=True), name
    for field, s in STATUS_EXTRA.items():
        want = shown.get(field, np.array([v[field] for _, v in sent]))
        assert np.array_equal(rec.series[s.name], want, equal_nan=True), field
    js = player.sent[T.PULLEY_JOINT_STATES]
    assert np.array_equal(rec.series["pulley_angle_rad"], np.array([p.position for _, p in js]))
    assert np.array_equal(rec.series["joint_effort_Nm"], np.array([p.effort for _, p in js]))
    tcu = player.sent[T.TCU_STATUS]
    assert np.array_equal(rec.series["ratio_setpoint"], np.array([v["ratio_setpoint"] for _, v in tcu]))
    assert np.array_equal(rec.series["ratio_topic"], np.array([v for _, v in player.sent[T.RATIO]]))
    el = player.sent[T.CHAIN_ELEMENTS]
    pts = np.stack([p for _, p in el])
    assert np.allclose(rec.element_t, [t for t, _ in el], rtol=0, atol=1e-12)
    assert np.array_equal(rec.element_series["poses"], np.stack([pts["x"], pts["y"], pts["theta"]], axis=-1))
    assert np.array_equal(rec.element_series["tension_N"], pts["tension"])
    assert np.array_equal(rec.element_series["stick"], pts["stick"].astype(np.int64))
    temporal, static, _ = read_chunks(rrd)
    for f in ("ratio_error", "integrator", "scenario_time_s"):
        parts = temporal[f"{TCU_PREFIX}/{f}"]["Scalars:scalars"]
        got = np.concatenate([c.flatten().to_numpy() for _, c in parts])
        assert np.array_equal(got, np.array([v[f] for _, v in tcu])), f
    # cmd/actuators (read from its bytes): the four-value messages as the commands' series; the faulty
    # three-value ones neither there nor a crash of the block write
    act = np.stack([v for _, v in player.sent[T.CMD_ACTUATORS] if len(v) == len(T.ACTUATOR_ORDER)])
    assert len(act) == PERIODS - PERIODS // MALFORMED_EVERY
    for j, f in enumerate(T.ACTUATOR_ORDER):
        got = np.concatenate([c.flatten().to_numpy() for _, c in temporal[f"{COMMAND_PREFIX}/{f}"]["Scalars:scalars"]])
        assert np.array_equal(got, act[:, j]), f
    assert dec[T.CMD_ACTUATORS]["fast"] >= 0.9 * len(act), dec[T.CMD_ACTUATORS]
    poses = np.concatenate([_rows(c) for _, c in temporal["/ros/chain_poses"]["poses"]]).reshape(-1, N, 3)
    assert np.allclose(poses, np.stack([p for _, p in player.sent[T.CHAIN_POSES]]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_stream_leaves_a_valid_recording(tmp_path, ros_env, sig):
    rrd = tmp_path / "sig.rrd"
    proc, prog = _start_logger(ros_env, tmp_path, rrd)
    player = Player(ros_env)
    try:
        player.wait_matched(START_WAIT_S)
        time.sleep(0.5)
        k = 0
        while k < 100 or not prog.exists():
            player.period(k)
            k += 1
            time.sleep(0.001)
        _wait_received(prog, 300, DRAIN_WAIT_S)
        rc = _stop(proc, sig)                # mid-stream: the player has not stopped
    finally:
        player.close()
    assert rc == 0, (tmp_path / "logger.log").read_text()
    code, text = _verify(ros_env, rrd)
    assert code == 0, text
    counts = json.loads((tmp_path / "counts.json").read_text())
    rec = load_run(rrd)
    n_status = counts["per_topic"][T.STATUS]["received"]
    assert n_status >= 50 and len(rec.t) == n_status          # everything received up to the signal
    assert rec.meta["counts"]["received"] == counts["received"]


def test_unwritable_save_path_is_one_line_error(tmp_path, ros_env):
    blocker = tmp_path / "file"
    blocker.write_text("")
    p = subprocess.run([str(LOGGER), "--save", str(blocker / "x.rrd")], env=ros_env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2
    assert p.stderr.startswith("rerun_logger: error:") and "cannot write" in p.stderr and "Traceback" not in p.stderr


def test_connect_streams_to_a_viewer_server(tmp_path, ros_env):
    """--connect: the logger streams to a gRPC server (headless ``rerun --save``, localhost), which saves it."""
    import socket
    import warnings
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    got = tmp_path / "from_server.rrd"
    rr = Path(sys.executable).with_name("rerun")
    server = subprocess.Popen([str(rr), "--save", str(got), "--bind", "127.0.0.1", "--port", str(port)],
                              env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    prog = tmp_path / "progress.json"
    log = open(tmp_path / "logger.log", "w")
    proc = subprocess.Popen([str(LOGGER), "--connect", f"rerun+http://127.0.0.1:{port}/proxy", "--ros-args", "-r",
                             "__ns:=/cvt", "-p", f"progress_file:={prog}", "-p", "flush_period:=0.05"],
                            env=ros_env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    proc.log_file = log
    player = Player(ros_env)
    try:
        counts = _play(player, prog, range(50), 0.001)
        assert counts.get("received") == player.total(), counts
    finally:
        rc = _stop(proc, signal.SIGINT)
        player.close()
        time.sleep(1.0)
        # SIGTERM, not SIGINT: the server installs no SIGINT handler, so under a shell that started the
        # tests as a background job (SIGINT ignored, inherited through exec) a Ctrl-C never reaches it
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=60)
    assert rc == 0, (tmp_path / "logger.log").read_text()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")   # a server's stream file has none
        rec = load_run(got)
    assert len(rec.t) == 50 and rec.meta["counts"]["missed"] == 0
    assert np.array_equal(rec.series["ratio_setpoint"], np.array([v["ratio_setpoint"] for _, v in
                                                                   player.sent[T.TCU_STATUS]]))


def test_plant_reset_closes_the_recording_and_opens_the_next(tmp_path, ros_env):
    """Stamps going back (the plant's ~/reset): FILE.rrd closes valid, FILE.1.rrd continues."""
    rrd = tmp_path / "reset.rrd"
    proc, prog = _start_logger(ros_env, tmp_path, rrd)
    player = Player(ros_env)
    try:
        counts = _play(player, prog, list(range(60)) + list(range(40)), 0.001)   # back to t = 0 after 60
        assert counts.get("resets") == 1, counts
    finally:
        rc = _stop(proc, signal.SIGINT)
        player.close()
    assert rc == 0
    second = tmp_path / "reset.1.rrd"
    for path, n in ((rrd, 60), (second, 40)):
        assert _verify(ros_env, path)[0] == 0, path
        rec = load_run(path)
        # the first recording closes when the first stamp from after the reset arrives; messages of the old
        # run still in flight on other topics then are counted (late_after_reset) and not written: it holds
        # an unbroken prefix of the old run
        assert 0 < len(rec.t) <= n and rec.t[0] == 0.0
        assert np.allclose(np.diff(rec.t), 1e-3)
    assert len(load_run(second).t) == 40
    assert load_run(rrd).meta["closed_by"] == "reset"
    assert load_run(second).meta["counts"]["missed"] == 0
    # the bag goes on through the reset, one bag of everything received (late messages included), in arrival order
    from rosbags.rosbag2 import Reader
    counts = json.loads((tmp_path / "counts.json").read_text())
    with Reader(tmp_path / "reset") as reader:
        assert reader.message_count == counts["received"] == counts["bag_messages"]
        logs = [t for _, t, _ in reader.messages()]
    assert logs == sorted(logs)


# ---- the rosbag2 bag beside the recording ---------------------------------------------------------
TYPES = {T.STATUS: "sensor_msgs/msg/PointCloud2", T.PULLEY_JOINT_STATES: "sensor_msgs/msg/JointState",
         T.CHAIN_ELEMENTS: "sensor_msgs/msg/PointCloud2", T.CHAIN_POSES: "geometry_msgs/msg/PoseArray",
         T.CLOCK: "rosgraph_msgs/msg/Clock", T.TCU_STATUS: "sensor_msgs/msg/PointCloud2",
         T.RATIO: "std_msgs/msg/Float64", T.CMD_ACTUATORS: "std_msgs/msg/Float64MultiArray"}


# each topic reaches the logger on its own reader: the latest /clock when a ratio arrives can be a few
# periods from the one it was sent with
UNSTAMPED_SLACK_NS = 5 * 10**6


def _padded(cdr: bytes) -> bytes:
    """The CDR stream as a reader in another process gets it: Fast DDS pads the serialized payload with zeros
    to a multiple of 4 bytes; a reader in the publishing process (the tap) gets it unpadded."""
    return cdr + b"\0" * (-len(cdr) % 4)


def _absolute(name: str) -> str:
    return name if name.startswith("/") else f"/cvt/{name}"


def test_bag_holds_every_message_bit_equal_with_its_times(tmp_path, ros_env):
    """The bag beside the .rrd, read back with ``rosbags`` (an independent rosbag2/MCAP reader and CDR
    decoder): every message the player sent, byte for byte, typed by the bag's own schemas; log time =
    arrival (the .rrd's wall_time of the same message), publish time = the header stamp / the clock."""
    from mcap.reader import make_reader
    from rosbags.interfaces import QosReliability
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    rrd = tmp_path / "bagged.rrd"
    proc, prog = _start_logger(ros_env, tmp_path, rrd)
    player = Player(ros_env, tap=True)
    try:
        counts = _play(player, prog, range(PERIODS), 0.0005)
        assert counts.get("received") == player.total(), counts
        t_done = time.time_ns()
        player.drain_tap(DRAIN_WAIT_S)
    finally:
        rc = _stop(proc, signal.SIGINT)
        player.close()
    log = (tmp_path / "logger.log").read_text()
    assert rc == 0, log
    bag = tmp_path / "bagged"
    assert sorted(p.name for p in bag.iterdir()) == ["bagged_0.mcap", "metadata.yaml"], log
    store = get_typestore(Stores.EMPTY)
    with Reader(bag) as reader:
        assert reader.message_count == player.total()
        assert reader.ros_distro == "jazzy"
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == {_absolute(k) for k in TYPES}
        for topic, typ in TYPES.items():
            c = conns[_absolute(topic)]
            assert c.msgtype == typ and c.msgcount == len(player.sent_of(topic)), topic
            assert c.ext.serialization_format == "cdr"
            # the publishers' QoS as discovered (DDS does not announce a writer's depth: rosbag2 records 0 too)
            assert [q.reliability for q in c.ext.offered_qos_profiles] == [QosReliability.RELIABLE], topic
            assert c.digest.startswith("RIHS01_"), topic
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        got: dict[str, list] = {k: [] for k in TYPES}
        by_topic = {_absolute(k): k for k in TYPES}
        last_log = 0
        for c, log_ns, raw in reader.messages():
            got[by_topic[c.topic]].append((log_ns, bytes(raw)))
            assert log_ns >= last_log            # written in arrival order
            last_log = log_ns
    for topic in TYPES:
        assert [r for _, r in got[topic]] == [_padded(bytes(b)) for b in player.tap[topic]] or \
            [r for _, r in got[topic]] == [bytes(b) for b in player.tap[topic]], f"{topic}: payloads differ"
        for log_ns, _ in got[topic]:
            assert player.t_first_ns <= log_ns <= t_done, topic
    # the bag's own schemas decode its payloads (rosbags' CDR decoder): stamps as sent
    for k, (_, raw) in enumerate(got[T.STATUS]):
        m = store.deserialize_cdr(raw, TYPES[T.STATUS])
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == C.stamp_to_ns(C.stamp(player.sent[T.STATUS][k][0]))
        assert [f.name for f in m.fields] == list(C.STATUS_FIELDS)
    # log time = arrival: the recording's wall_time of the same status messages
    from rerun.chunk import RrdReader
    wall = []
    for ch in RrdReader(str(rrd)).stream().to_chunks():
        if ch.entity_path == "/ratio/speed" and not ch.is_static:
            b = ch.to_record_batch()
            wall.append(b.column("wall_time").cast("int64").to_numpy())
    assert np.array_equal(np.sort(np.concatenate(wall)), np.array([t for t, _ in got[T.STATUS]]))
    # publish time = the simulated time the message shows: its stamp (and /clock its clock)
    with open(bag / "bagged_0.mcap", "rb") as f:
        pub: dict[str, list[int]] = {}
        for _, ch, msg in make_reader(f).iter_messages(log_time_order=False):
            pub.setdefault(ch.topic, []).append(msg.publish_time)
    for topic in (T.STATUS, T.PULLEY_JOINT_STATES, T.TCU_STATUS, T.CLOCK, T.CHAIN_ELEMENTS, T.CHAIN_POSES):
        want = [C.stamp_to_ns(C.stamp(t)) for t, _ in player.sent.get(topic, [])] if topic != T.CLOCK else \
            [C.stamp_to_ns(C.stamp(t)) for t, _ in player.sent[T.STATUS]]
        assert pub[_absolute(topic)] == want, topic
    # unstamped (ratio): the latest /clock at arrival, never ahead of the period it was sent in
    sent_ns = [C.stamp_to_ns(C.stamp(t)) for t, _ in player.sent[T.RATIO]]
    assert all(abs(s - p) <= UNSTAMPED_SLACK_NS for p, s in zip(pub[_absolute(T.RATIO)], sent_ns))


# ---- kill -9: the loss is bounded by the flushes, and the file is repaired --------------------------
KILL_AFTER_SIM_S = 2.0        # simulated seconds flushed before the kill (the 1 s rule, twice)


def test_kill9_loses_at_most_the_last_flush_and_repairs(tmp_path, ros_env):
    """With the wall-clock flush period out of reach (60 s), the recording is flushed every simulated
    second; after ``kill -9`` the file has no footer (verify fails), ``cvt-sim rrd repair`` makes it
    verify, and it holds every status record up to the last flush, as sent."""
    from cvt_sim.telemetry.repair import repair
    rrd = tmp_path / "killed.rrd"
    prog = tmp_path / "progress.json"
    log = open(tmp_path / "logger.log", "w")
    proc = subprocess.Popen([str(LOGGER), "--save", str(rrd), "--ros-args", "-r", "__ns:=/cvt",
                             "-p", f"progress_file:={prog}", "-p", "flush_period:=60.0"],
                            env=ros_env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    player = Player(ros_env)
    try:
        player.wait_matched(START_WAIT_S)
        time.sleep(0.5)
        want = int(KILL_AFTER_SIM_S * 1000)
        k, flushed = 0, {}
        deadline = time.monotonic() + DRAIN_WAIT_S
        while flushed.get(T.STATUS, 0) < want:
            assert time.monotonic() < deadline, f"no flush of {want} status records: {flushed}"
            player.period(k)
            k += 1
            time.sleep(0.0005)
            if k % 50 == 0 and prog.exists():
                try:
                    flushed = json.loads(prog.read_text())["flushed"]
                except (OSError, ValueError):
                    pass
        for j in range(k, k + 300):          # more after the flush: in flight or buffered when it dies
            player.period(j)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        flushed = json.loads(prog.read_text())["flushed"]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()
        player.close()
    code, text = _verify(ros_env, rrd)
    assert code != 0 and "footer" in text, text
    fixed = tmp_path / "fixed.rrd"
    r = repair(rrd, fixed)
    assert not r.was_valid and r.path == fixed
    code, text = _verify(ros_env, fixed)
    assert code == 0, text
    rec = load_run(fixed)
    n = flushed[T.STATUS]
    assert n >= KILL_AFTER_SIM_S * 1000
    assert len(rec.t) >= n, f"{len(rec.t)} status records after repair, {n} were flushed"
    sent = player.sent[T.STATUS][:len(rec.t)]
    assert np.array_equal(rec.t, np.array([C.stamp_to_ns(C.stamp(t)) for t, _ in sent]) * 1e-9)
    assert np.array_equal(rec.series["ratio_speed"], np.array([v["ratio_speed"] for _, v in sent]))
    # the bag beside it: no summary, no metadata.yaml; cvt-sim bag repair keeps its complete chunks, in order
    from cvt_sim.ros.bag import repair_bag
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    assert not (tmp_path / "killed" / "metadata.yaml").exists()
    rb = repair_bag(tmp_path / "killed")
    assert rb.torn or rb.messages > 0
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / "killed") as reader:
        conns = [c for c in reader.connections if c.topic == "/cvt/status"]
        stamps = [store.deserialize_cdr(raw, c.msgtype).header.stamp for c, _, raw in reader.messages(conns)]
    got = [s_.sec * 10**9 + s_.nanosec for s_ in stamps]
    assert len(got) > 0
    assert got == [C.stamp_to_ns(C.stamp(t)) for t, _ in player.sent[T.STATUS][:len(got)]]


def test_repair_cli_in_place_keeps_a_backup(tmp_path, rerun_env):
    """``cvt-sim rrd repair FILE``: a recording cut mid-write verifies afterwards, the original kept."""
    import rerun as rr
    from cvt_sim.telemetry.recording import Recording
    src = tmp_path / "cut.rrd"
    with Recording(save=tmp_path / "whole.rrd") as rec:
        for i in range(400):
            rec.stream.set_time("sim_time", duration=np.timedelta64(i, "ms"))
            rec.stream.log("/ratio/speed", rr.Scalars(float(i)))
            if i == 199:
                rec.stream.flush()
                src.write_bytes((tmp_path / "whole.rrd").read_bytes())     # what a kill here leaves
    cli = Path(sys.executable).with_name("cvt-sim")
    p = subprocess.run([str(cli), "rrd", "repair", str(src)], env=rerun_env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert "repaired" in p.stdout and (tmp_path / "cut.backup.rrd").exists()
    assert _verify(rerun_env, src)[0] == 0
    assert _verify(rerun_env, tmp_path / "cut.backup.rrd")[0] != 0
    from rerun.chunk import RrdReader
    vals = np.concatenate([ch.to_record_batch().column("Scalars:scalars").flatten().to_numpy()
                           for ch in RrdReader(str(src)).stream().to_chunks()
                           if ch.entity_path == "/ratio/speed" and not ch.is_static])
    assert np.array_equal(np.sort(vals), np.arange(200.0))
    bad = subprocess.run([str(cli), "rrd", "repair", str(tmp_path / "none.rrd")], env=rerun_env,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("cvt-sim: error:") and "no such file" in bad.stderr


# ---- where the recordings go -----------------------------------------------------------------------
def test_record_dir_names_the_files_by_date_there(tmp_path, ros_env):
    """No --save: cvt_sim_<UTC>.rrd and its bag cvt_sim_<UTC>/ in record_dir (created), nothing in the CWD."""
    rd = tmp_path / "runs" / "today"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    log = open(tmp_path / "logger.log", "w")
    proc = subprocess.Popen([str(LOGGER), "--ros-args", "-r", "__ns:=/cvt", "-p", f"record_dir:={rd}"], env=ros_env,
                            cwd=cwd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    proc.log_file = log
    deadline = time.monotonic() + START_WAIT_S
    while "recording to" not in (tmp_path / "logger.log").read_text():
        assert proc.poll() is None and time.monotonic() < deadline, (tmp_path / "logger.log").read_text()
        time.sleep(0.2)
    assert _stop(proc, signal.SIGINT) == 0
    rrds = list(rd.glob("cvt_sim_*.rrd"))
    assert len(rrds) == 1 and rrds[0].stem[len("cvt_sim_"):].replace("-", "").isdigit(), list(rd.iterdir())
    bag = rd / rrds[0].stem
    assert (bag / "metadata.yaml").exists() and (bag / f"{bag.name}_0.mcap").exists()
    assert _verify(ros_env, rrds[0])[0] == 0
    assert list(cwd.iterdir()) == []


def test_default_record_dir_is_under_ros_home(monkeypatch, tmp_path):
    from cvt_sim.ros.rerun_logger import default_record_dir
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "rh"))
    assert default_record_dir() == tmp_path / "rh" / "cvt_sim"
    monkeypatch.delenv("ROS_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_record_dir() == tmp_path / "home" / ".ros" / "cvt_sim"


def test_launch_passes_record_dir_and_bag_to_the_logger(tmp_path):
    """The launch file's record_dir / bag arguments reach the logger's parameters (read by cvt-sim ros up)."""
    cli = Path(sys.executable).with_name("cvt-sim")
    p = subprocess.run([str(cli), "ros", "up", "--logger", "--arg", f"record_dir:={tmp_path}", "--arg", "bag:=false",
                        "--print"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    (line,) = [ln for ln in p.stdout.splitlines() if "rerun_logger" in ln.split()[0]]
    assert f"record_dir:={tmp_path}" in line and "bag:=false" in line
    p = subprocess.run([str(cli), "ros", "up", "--logger", "--print"], capture_output=True, text=True, timeout=120)
    (line,) = [ln for ln in p.stdout.splitlines() if "rerun_logger" in ln.split()[0]]
    assert "record_dir:=" in line and "bag:=true" in line      # empty: the logger's default ($ROS_HOME/cvt_sim)


def test_the_real_time_factor_counts_from_the_first_period():
    """The plant's initial record (t = 0) comes before its start-up actions and its readers' acknowledgement:
    a run paced exactly at real time from its first period on reads 1.0, whatever that pause was."""
    from cvt_sim.ros.rerun_logger import _Stream
    s = _Stream("status", period_ns=1_000_000)
    s.add(0, 5_000_000_000, None)                           # t = 0, then a 0.4 s start-up
    for k in range(1, 1001):
        s.add(k * 1_000_000, 5_400_000_000 + k * 1_000_000, None)
    assert s.real_time_factor() == pytest.approx(1.0, rel=1e-12)
    assert s.missed == 0
