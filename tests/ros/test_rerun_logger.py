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
from cvt_sim.telemetry.schema import STATUS_EXTRA, STATUS_SERIES, TCU_PREFIX  # noqa: E402

pytestmark = pytest.mark.ros

N = 75
PERIODS = 300                 # 0.3 s of simulated time at 1 kHz
CHAIN_EVERY = 5               # 200 Hz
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

    def __init__(self, env):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from geometry_msgs.msg import PoseArray
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState, PointCloud2
        from std_msgs.msg import Float64
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node("player", namespace="/cvt", context=self.ctx)
        qos = QoSProfile(depth=2000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        mk = self.node.create_publisher
        self.pubs = {T.STATUS: mk(PointCloud2, T.STATUS, qos), T.PULLEY_JOINT_STATES: mk(JointState,
                     T.PULLEY_JOINT_STATES, qos), T.CHAIN_ELEMENTS: mk(PointCloud2, T.CHAIN_ELEMENTS, qos),
                     T.CHAIN_POSES: mk(PoseArray, T.CHAIN_POSES, qos), T.CLOCK: mk(Clock, T.CLOCK, qos),
                     T.TCU_STATUS: mk(PointCloud2, T.TCU_STATUS, qos), T.RATIO: mk(Float64, T.RATIO, qos)}
        self.rng = np.random.default_rng(7)
        self.sent: dict[str, list] = {k: [] for k in self.pubs}

    def wait_matched(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.pubs.values()):
                return
            time.sleep(0.1)
        raise AssertionError("rerun_logger never subscribed")

    def period(self, k: int) -> None:
        t = k * 1e-3
        r = self.rng
        status = {f: float(r.normal()) for f in C.STATUS_FIELDS}
        status.update(contact_radius_primary_m=0.05 + 0.01 * r.random(), contact_radius_secondary_m=0.05,
                      pins_stick=float(r.integers(0, 40)), pins_slip=float(r.integers(0, 10)),
                      pins_in_contact=40.0)
        self.pubs[T.STATUS].publish(C.status_to_msg(C.Record(t, status)))
        self.sent[T.STATUS].append((t, status))
        ps = C.PulleyStates(t, r.normal(size=2), r.normal(size=2), r.normal(size=2))
        self.pubs[T.PULLEY_JOINT_STATES].publish(C.joint_states_to_msg(ps))
        self.sent[T.PULLEY_JOINT_STATES].append((t, ps))
        tcu = {f: float(r.normal()) for f in C.TCU_STATUS_FIELDS}
        self.pubs[T.TCU_STATUS].publish(C.tcu_status_to_msg(C.Record(t, tcu)))
        self.sent[T.TCU_STATUS].append((t, tcu))
        self.pubs[T.CLOCK].publish(C.clock_msg(t))
        ratio = float(r.normal())
        self.pubs[T.RATIO].publish(C.float64_msg(ratio))
        self.sent[T.RATIO].append((t, ratio))
        if k % CHAIN_EVERY == 0:
            el = C.ChainElements.empty(N, t)
            for f in C.ELEMENT_FIELDS:
                el.points[f] = r.normal(size=N)
            el.points["z"] = 0.0
            el.points["x"] = 0.1 * np.cos(np.linspace(0, 2 * np.pi, N, endpoint=False))
            el.points["y"] = 0.05 * np.sin(np.linspace(0, 2 * np.pi, N, endpoint=False))
            el.points["stick"] = r.integers(0, 3, size=N)
            el.points["pulley"] = r.integers(0, 3, size=N)
            self.pubs[T.CHAIN_ELEMENTS].publish(C.elements_to_msg(el))
            self.sent[T.CHAIN_ELEMENTS].append((t, el.points.copy()))
            poses = np.column_stack([el.points["x"], el.points["y"], r.uniform(-3, 3, size=N)])
            self.pubs[T.CHAIN_POSES].publish(C.poses_to_msg(poses, t))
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
    # status -> the offline series names, value by value
    sent = player.sent[T.STATUS]
    assert np.array_equal(rec.t, np.array([C.stamp_to_ns(C.stamp(t)) for t, _ in sent]) * 1e-9)
    for name, fields in STATUS_SERIES.items():
        want = np.array([[v[f] for f in fields] for _, v in sent])
        got = rec.series[name].reshape(len(sent), len(fields))
        assert np.array_equal(got, want), name
    for field, s in STATUS_EXTRA.items():
        assert np.array_equal(rec.series[s.name], np.array([v[field] for _, v in sent])), field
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
