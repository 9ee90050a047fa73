"""Helpers of the ROS test tier: node processes on an isolated domain and an in-process client.

Every wait is bounded by a generous wall-clock timeout that is never what a test asserts:
assertions are on simulated time and physics only (the machine may be slow and shared).
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

WALL_TIMEOUT_S = 240.0       # start-up (settling, compiled-code cache) on a loaded 2-core machine
STOP_TIMEOUT_S = 30.0
ROS_SWITCH_ENV = "CVT_SIM_ROS"      # "off": skip this tier where rclpy is missing (never in CI: CI=true fails)
LOG_TAIL_CHARS = 3000               # what a failure message quotes of a node's output


def require_ros() -> None:
    """Called by every test module of the tier before it imports ROS: a missing rclpy fails the run (a
    collection error naming the cause), unless the tier is switched off explicitly outside CI."""
    import pytest
    try:
        import rclpy  # noqa: F401
    except ImportError as exc:
        in_ci = os.environ.get("CI", "").lower() in ("true", "1", "yes")
        if os.environ.get(ROS_SWITCH_ENV) == "off" and not in_ci:
            pytest.skip(f"rclpy is not importable ({exc}) and {ROS_SWITCH_ENV}=off", allow_module_level=True)
        raise ImportError(f"the ROS test tier needs rclpy (the pinned PyPI wheels, requirements.txt): {exc}; "
                          f"outside CI, {ROS_SWITCH_ENV}=off skips the tier") from exc


def ros_env(log_dir: Path) -> dict[str, str]:
    """The environment of this test session's ROS processes (set once per session in conftest)."""
    env = dict(os.environ)
    env["ROS_LOG_DIR"] = str(log_dir)
    env.setdefault("AMENT_PREFIX_PATH", str(Path(sys.prefix)))
    env["PYTHONUNBUFFERED"] = "1"
    return env


def executable(name: str) -> str:
    """An installed console script of cvt_sim (``lib/cvt_sim`` of an ament prefix, or this venv's bin)."""
    from cvt_sim.ros.runtime import find_executable
    return find_executable("cvt_sim", name)


HELPER_EXIT_S = 10.0            # wall: a node's helper processes are gone this long after it exited


def cmdline(pid: int) -> bytes:
    """The command line of a live process, b"" once it is gone (or a zombie)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except (FileNotFoundError, ProcessLookupError):
        return b""


def children(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux /proc)."""
    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        out += [int(c) for c in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
    return out


def output_processes(pid: int) -> list[int]:
    """The ``publisher:=process`` output processes of the sim_node with ``pid``."""
    return [c for c in children(pid) if b"cvt_sim.ros.output_process" in cmdline(c)]


def wait_gone(pids: list[int], timeout: float = HELPER_EXIT_S) -> list[bytes]:
    """Wait until every process of ``pids`` has ended; the command lines of those still alive after ``timeout``."""
    t_end = time.monotonic() + timeout
    while (alive := [p for p in pids if cmdline(p)]) and time.monotonic() < t_end:
        time.sleep(0.1)
    return [cmdline(p) for p in alive]


class NodeProcess:
    """A node started as its own process group; ``stop()`` sends a signal and returns the exit code."""

    def __init__(self, exe: str, params: dict[str, object] | None = None, env: dict | None = None,
                 log: Path | None = None, extra: list[str] | None = None):
        args = [executable(exe), "--ros-args"]
        for k, v in (params or {}).items():
            args += ["-p", f"{k}:={_yaml(v)}"]
        args += extra or []
        self.log_path = log
        self.out = open(log, "w") if log else subprocess.DEVNULL
        self.proc = subprocess.Popen(args, env=env, stdout=self.out, stderr=subprocess.STDOUT,
                                     start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        if self.out is not subprocess.DEVNULL:
            self.out.close()
        return self.proc.returncode

    def log_text(self) -> str:
        return self.log_path.read_text() if self.log_path and self.log_path.exists() else ""


def _yaml(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return v if v else '""'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml(x) for x in v) + "]"
    return repr(v)


class Client:
    """An rclpy node in the test process with helpers to wait on simulated-time conditions."""

    def __init__(self, name: str = "test_client", namespace: str = "/cvt"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        from cvt_sim.ros.runtime import polled_node
        self.node = polled_node(name, namespace=namespace, context=self.ctx)   # a plain node, plus recorders
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def spin_until(self, pred, timeout: float = WALL_TIMEOUT_S, what: str = "condition",
                   proc: NodeProcess | None = None) -> None:
        end = time.monotonic() + timeout
        while not pred():
            if proc is not None and not proc.alive():
                raise AssertionError(f"node exited with {proc.proc.returncode} while waiting for {what}:\n"
                                     + proc.log_text()[-LOG_TAIL_CHARS:])
            if time.monotonic() > end:
                tail = f"; the node's output ends:\n{proc.log_text()[-LOG_TAIL_CHARS:]}" if proc is not None else ""
                raise AssertionError(f"timed out after {timeout:g} s (wall) waiting for {what}{tail}")
            self.ex.spin_once(timeout_sec=0.02)

    def call(self, srv_type, name: str, request, timeout: float = 60.0):
        cli = self.node.create_client(srv_type, name)
        self.spin_until(lambda: cli.service_is_ready(), timeout, f"service {name}")
        fut = cli.call_async(request)
        self.spin_until(fut.done, timeout, f"answer of {name}")
        self.node.destroy_client(cli)
        return fut.result()

    def recorder(self, topics: dict[str, type], qos) -> "Recorder":
        """Every sample of ``topics`` (``{name: message type}``) as the logger takes them (see :class:`Recorder`)."""
        return Recorder(self.node, topics, qos)

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


class Recorder:
    """Every sample of some stamped topics, kept as the serialized bytes DDS delivered and decoded after the run.

    The subscriptions are polled (``cvt_sim.ros.runtime.polled_subscription``): :meth:`take` empties them in one
    batch, as the logger does, instead of an executor's callback per message.  A test process that built and
    decoded every message of two 1 kHz topics in Python callbacks (and rebuilt its wait set for each) fell behind
    the plant on the loaded 2-core CI machine until the writers' history overflowed: a CI run lost 129 status
    records in 40 ms of simulated time, 10 s into an 11 s run."""

    def __init__(self, node, topics: dict[str, type], qos):
        from cvt_sim.ros.runtime import polled_subscription
        self.types = dict(topics)
        self.subs = {name: polled_subscription(node, typ, name, qos, raw=True) for name, typ in self.types.items()}
        self.raw: dict[str, dict[int, bytes]] = {name: {} for name in self.types}
        self.last_ns: dict[str, int] = {name: -1 for name in self.types}

    def take(self) -> "Recorder":
        """Take what every subscription holds; the first sample of a stamp is kept (as the observer always did)."""
        from cvt_sim.ros.runtime import take_in_arrival_order
        for _, name, data in take_in_arrival_order(self.subs):
            ns = stamp_ns_of(data)
            self.raw[name].setdefault(ns, data)
            if ns > self.last_ns[name]:
                self.last_ns[name] = ns
        return self

    def decoded(self, name: str, convert) -> dict[int, object]:
        """``{stamp ns: convert(message)}`` of one topic."""
        from rclpy.serialization import deserialize_message
        typ = self.types[name]
        return {ns: convert(deserialize_message(data, typ)) for ns, data in sorted(self.raw[name].items())}


CDR_LITTLE_ENDIAN = (b"\x00\x01", b"\x00\x03")    # CDR and PL_CDR, little-endian encapsulation identifiers


def stamp_ns_of(data: bytes) -> int:
    """The header stamp (ns) of a serialized message whose first field is a ``std_msgs/Header`` (or ``/clock``'s
    ``builtin_interfaces/Time``), read by the logger's reader (``cvt_sim.ros.raw_decode.stamp_ns``) once the
    encapsulation says little-endian CDR."""
    from cvt_sim.ros.raw_decode import stamp_ns
    if bytes(data[:2]) not in CDR_LITTLE_ENDIAN:
        raise ValueError(f"not a little-endian CDR message (encapsulation {bytes(data[:4])!r})")
    return stamp_ns(data)


def random_domain() -> int:
    return random.SystemRandom().randint(1, 100)
