"""sim_node and tcu_node at start-up, as separate processes: interruptible at any moment, one-line errors for
bad parameter files, the launch file's shutdown rules and their exit statuses."""
from __future__ import annotations

import signal
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import LOG_TAIL_CHARS, STOP_TIMEOUT_S, WALL_TIMEOUT_S, executable, ros_env  # noqa: E402

pytestmark = pytest.mark.ros

LAUNCH = Path(__file__).resolve().parents[2] / "cvt_sim" / "launch" / "cvt.launch.xml"
# The goal is an exit within 1 s of the signal (figures: python -m cvt_sim.ros.startup_bench).  This bound only
# tells "handled at once" from "ignored until the simulator is built" (4-15 s before) on a loaded 2-core machine.
INTERRUPT_EXIT_BOUND_S = 4.0
ERROR_EXIT_S = 60.0                 # a refused start-up ends this soon (imports on a loaded machine)
SETTLING_LINE = "wrapping and settling"


def _start(cmd: list[str], env: dict, log: Path) -> subprocess.Popen:
    with open(log, "w") as f:          # the child has its own descriptor
        return subprocess.Popen(cmd, env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)


def _wait_for_line(proc: subprocess.Popen, log: Path, text: str) -> None:
    end = time.monotonic() + WALL_TIMEOUT_S
    while text not in log.read_text():
        if proc.poll() is not None:
            raise AssertionError(f"exited with {proc.returncode} before logging {text!r}:\n"
                                 f"{log.read_text()[-LOG_TAIL_CHARS:]}")
        if time.monotonic() > end:
            raise AssertionError(f"no {text!r} within {WALL_TIMEOUT_S:g} s:\n{log.read_text()[-LOG_TAIL_CHARS:]}")
        time.sleep(0.02)


def _signal_and_time(proc: subprocess.Popen, sig: int) -> tuple[int, float]:
    import os
    t = time.monotonic()
    os.killpg(proc.pid, sig)
    try:
        rc = proc.wait(STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise AssertionError(f"still running {STOP_TIMEOUT_S:g} s after {signal.Signals(sig).name}") from None
    return rc, time.monotonic() - t


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_simulator_is_built_ends_the_node_at_once_with_status_0(ros_isolation, tmp_path, sig):
    env = ros_env(ros_isolation)
    env["CVT_SIM_CACHE_DIR"] = str(tmp_path / "cache")          # empty: the node settles (seconds of compiled code)
    log = tmp_path / "sim_node.log"
    proc = _start([executable("sim_node"), "--ros-args", "-p", "mode:=fast"], env, log)
    _wait_for_line(proc, log, SETTLING_LINE)
    rc, took = _signal_and_time(proc, sig)
    assert rc == 0, log.read_text()[-LOG_TAIL_CHARS:]
    assert took < INTERRUPT_EXIT_BOUND_S, f"{signal.Signals(sig).name} took {took:.2f} s to end the start-up"
    assert "Traceback" not in log.read_text()


def _handler_installed(pid: int) -> bool:
    """The node's own SIGTERM handler is in place (Python installs none): its first act in ``main``."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


@pytest.mark.parametrize("exe", ["sim_node", "tcu_node"])
def test_a_signal_during_the_imports_ends_the_node_with_status_0(ros_isolation, tmp_path, exe):
    """From the first line of ``main`` on (before rclpy, numpy and the core are imported); the interpreter's
    own start-up before it (tens of ms) keeps the default dispositions."""
    env = ros_env(ros_isolation)
    log = tmp_path / f"{exe}.log"
    proc = _start([executable(exe)], env, log)
    end = time.monotonic() + WALL_TIMEOUT_S
    while not _handler_installed(proc.pid):
        assert proc.poll() is None and time.monotonic() < end, log.read_text()[-LOG_TAIL_CHARS:]
        time.sleep(0.002)
    rc, took = _signal_and_time(proc, signal.SIGINT)
    assert rc == 0 and "Traceback" not in log.read_text(), log.read_text()[-LOG_TAIL_CHARS:]
    assert took < INTERRUPT_EXIT_BOUND_S


def _one_line_error(cmd: list[str], env: dict, *named: str) -> str:
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=ERROR_EXIT_S)
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, err[-LOG_TAIL_CHARS:])
    assert "Traceback" not in err and len(err.splitlines()) == 1, err[-LOG_TAIL_CHARS:]
    for n in named:
        assert n in err, err
    return err


@pytest.mark.parametrize("exe", ["sim_node", "tcu_node"])
def test_a_missing_or_bad_params_file_is_one_line_naming_it(ros_isolation, tmp_path, exe):
    env = ros_env(ros_isolation)
    missing = str(tmp_path / "nope.yaml")
    err = _one_line_error([executable(exe), "--ros-args", "--params-file", missing], env, missing, "no such file")
    assert err.startswith(f"{exe}: error:")
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/sim_node:\n  ros__parameters: [unclosed\n")
    _one_line_error([executable(exe), "--ros-args", "--params-file", str(bad)], env, str(bad), "YAML")


@pytest.mark.parametrize("exe", ["sim_node", "tcu_node"])
def test_the_launch_files_params_file_that_does_not_exist_stops_the_node(ros_isolation, tmp_path, exe):
    """ros2 launch only warns about a <param from> it cannot read; the launch file passes the name again."""
    env = ros_env(ros_isolation)
    missing = str(tmp_path / "missing.yaml")
    _one_line_error([executable(exe), "--ros-args", "-p", f"params_file:={missing}"], env, missing, "params")


def test_every_node_of_the_launch_file_shuts_the_launch_down_and_gets_its_params_file():
    root = ET.parse(LAUNCH).getroot()
    nodes = root.findall("node")
    assert nodes
    for n in nodes:
        assert n.get("on_exit") == "shutdown", n.get("exec")
        if n.get("exec") in ("sim_node", "tcu_node"):
            p = {c.get("name"): c.get("value") for c in n.findall("param") if c.get("name")}
            assert p.get("params_file") == "$(var params)", n.get("exec")
            assert [c.get("from") for c in n.findall("param") if c.get("from")] == ["$(var params)"]


def _ros_up(args: list[str], env: dict, log: Path) -> int:
    import sys
    cli = str(Path(sys.executable).parent / "cvt-sim")
    with open(log, "w") as f:
        r = subprocess.run([cli, "ros", "up", *args], env=env, stdout=f, stderr=subprocess.STDOUT,
                           timeout=WALL_TIMEOUT_S, start_new_session=True)
    return r.returncode


def test_ros_up_ends_with_a_non_zero_status_when_a_node_fails(ros_isolation, tmp_path):
    env = ros_env(ros_isolation)
    env["CVT_SIM_CACHE_DIR"] = str(tmp_path / "cache")
    log = tmp_path / "up.log"
    rc = _ros_up(["--mode", "fast", "--scenario", "nonexistent"], env, log)       # tcu_node refuses the scenario
    text = log.read_text()
    assert rc == 2, text[-LOG_TAIL_CHARS:]
    assert "tcu_node exited with status 2; stopping the others" in text
    assert "nonexistent" in text
    rc = _ros_up(["--arg", "mode:=banana"], env, tmp_path / "up2.log")          # both refuse the mode
    assert rc == 2, (tmp_path / "up2.log").read_text()[-LOG_TAIL_CHARS:]
