"""Launch file, ROS packaging and ``cvt-sim ros up``; start-up errors of the nodes."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import (STOP_TIMEOUT_S, WALL_TIMEOUT_S, Client, NodeProcess, executable,  # noqa: E402
                     output_processes, wait_gone)

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "cvt_sim"
LAUNCH = PKG / "launch" / "cvt.launch.xml"
STARTUP_ERROR_TIMEOUT_S = 120.0


def test_every_executable_and_parameter_file_the_launch_file_names_exists():
    from cvt_sim.ros import bringup
    root = ET.parse(LAUNCH).getroot()
    execs = {n.get("exec") for n in root.iter("node")}
    assert execs == {"sim_node", "tcu_node", "rerun_logger"}
    # the logger is behind a launch argument that defaults to false
    args = {a.get("name"): a.get("default") for a in root.iter("arg")}
    assert args["logger"] == "false"
    _, nodes = bringup.read_launch(LAUNCH)
    assert [n.executable for n in nodes] == ["sim_node", "tcu_node"]
    for n in nodes:
        assert n.pkg == "cvt_sim" and n.namespace == "cvt"
        assert Path(bringup.find_executable(n.pkg, n.executable)).is_file()
        for f in n.param_files:
            assert Path(f).is_file()
            text = Path(f).read_text()
            assert f"/**/{n.name}:" in text                 # a section for this node, in any namespace
    # setup.py installs what `ros2 run` / `ros2 launch` need on a Jazzy install
    setup = (PKG / "setup.py").read_text()
    for exe in ("sim_node", "tcu_node"):
        assert re.search(rf'"{exe} = cvt_sim\.ros\.{exe}:main"', setup)
    assert "share/{PACKAGE}/launch" in setup and "configs/ros" in setup
    assert "lib/cvt_sim" in (PKG / "setup.cfg").read_text()
    assert (PKG / "resource" / "cvt_sim").exists() and (ROOT / "cvt_msgs_py" / "resource" / "cvt_msgs_py").exists()
    for link in ("cvt_sim", "cvt_msgs_py"):
        assert (ROOT / "ros2_ws" / "src" / link / "package.xml").exists()
    pkg_xml = ET.parse(PKG / "package.xml").getroot()
    deps = {d.text for d in pkg_xml.iter("exec_depend")}
    assert {"rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs",
            "std_srvs", "cvt_msgs_py"} <= deps
    # the ROS wheels stay out of the install requirements (a Jazzy install provides rclpy)
    for setup_py in (PKG / "setup.py", ROOT / "cvt_msgs_py" / "setup.py"):
        reqs = re.search(r"install_requires=\[(.*?)\]", setup_py.read_text(), re.S).group(1)
        assert "ros" not in reqs and "rclpy" not in reqs


def test_the_bring_up_plan_is_the_launch_file_with_its_parameter_file():
    from cvt_sim.ros import bringup
    cmds = bringup.plan(LAUNCH, {"mode": "fast", "scenario": "ratio_step"})
    assert [Path(c[0]).name for c in cmds] == ["sim_node", "tcu_node"]
    for c in cmds:
        i = c.index("--params-file")
        assert Path(c[i + 1]).name == "default.yaml"
        assert "mode:=fast" in c
    assert "scenario:=ratio_step" in cmds[1]
    with pytest.raises(bringup.BringupError, match="unknown launch argument"):
        bringup.plan(LAUNCH, {"mdoe": "fast"})


def _cli(*args, timeout=60):
    return subprocess.run([executable("cvt-sim"), *args], capture_output=True, text=True, timeout=timeout)


def test_logger_flag_adds_the_installed_logger():
    r = _cli("ros", "up", "--logger", "--print")
    assert r.returncode == 0, r.stderr
    assert [Path(line.split()[0]).name for line in r.stdout.splitlines() if line.strip()] == \
        ["sim_node", "tcu_node", "rerun_logger"]


def test_logger_flag_without_the_logger_installed_is_one_clear_line(monkeypatch, capsys):
    from cvt_sim.cli import main
    from cvt_sim.ros import bringup
    real = bringup.find_executable

    def without_logger(pkg, exe):
        if exe == "rerun_logger":
            raise bringup.BringupError(f"executable {exe!r} of package {pkg} is not installed (looked in a test)")
        return real(pkg, exe)
    monkeypatch.setattr(bringup, "find_executable", without_logger)
    rc = main(["ros", "up", "--logger", "--print"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "rerun_logger" in err and "not installed" in err


def test_cvt_sim_ros_up_runs_the_pair_and_stops_both_on_sigint(tmp_path):
    from sensor_msgs.msg import PointCloud2
    from cvt_msgs_py import topics as T
    log = tmp_path / "up.log"
    out = open(log, "w")
    proc = subprocess.Popen([executable("cvt-sim"), "ros", "up", "--mode", "fast", "--scenario", "ratio_step"],
                            stdout=out, stderr=subprocess.STDOUT, start_new_session=True, env=dict(os.environ))
    client = Client("bringup_observer")
    got = {"tcu": 0, "status": 0}
    client.node.create_subscription(PointCloud2, T.TCU_STATUS, lambda m: got.__setitem__("tcu", got["tcu"] + 1), 10)
    client.node.create_subscription(PointCloud2, T.STATUS, lambda m: got.__setitem__("status", got["status"] + 1),
                                    10)
    try:
        def names():
            return {(ns, n) for n, ns in client.node.get_node_names_and_namespaces()}
        client.spin_until(lambda: got["tcu"] > 10 and got["status"] > 10, timeout=WALL_TIMEOUT_S,
                          what="sim_node and tcu_node talking")
        assert {("/cvt", "sim_node"), ("/cvt", "tcu_node")} <= names()
        assert proc.poll() is None
    finally:
        client.close()
        os.killpg(proc.pid, signal.SIGINT)
        try:
            rc = proc.wait(60)
        finally:
            out.close()
    text = log.read_text()
    assert rc == 0, text[-3000:]
    pids = [int(p) for p in re.findall(r"started \w+ \(pid (\d+)\)", text)]
    assert len(pids) == 2
    time.sleep(0.5)
    for pid in pids:                             # every node of the set is gone
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


@pytest.mark.parametrize("exe, params, named", [
    ("sim_node", {"mode": "warp"}, "'mode'"),
    ("sim_node", {"mdoe": "fast"}, "mdoe"),
    ("sim_node", {"config": "no_such_set"}, "no_such_set"),
    ("sim_node", {"rate_status": 5000.0}, "'rate_status'"),
    ("sim_node", {"limits.primary_torque": [5.0, -5.0]}, "'limits.primary_torque'"),
    ("sim_node", {"control_period": 2}, "'control_period'"),
    ("sim_node", {"control_period": 0.01}, "control rate"),          # the default 1 kHz rates above 100 Hz
    ("sim_node", {"cpu": 4096}, "'cpu'"),
    ("sim_node", {"rt_priority": 100}, "'rt_priority'"),
    ("tcu_node", {"scenario": "no_such_scenario"}, "no_such_scenario"),
    ("tcu_node", {"ratio": 9.0}, "'ratio'"),
])
def test_bad_parameters_are_refused_at_start_up_naming_them(tmp_path, exe, params, named):
    log = tmp_path / "node.log"
    p = NodeProcess(exe, params, log=log)
    try:
        p.proc.wait(STARTUP_ERROR_TIMEOUT_S)
    finally:
        p.stop()
    text = log.read_text()
    assert p.proc.returncode == 2, text[-2000:]
    err = [ln for ln in text.splitlines() if ln.startswith(f"{exe}: error:")]
    assert len(err) == 1 and named in err[0], text[-2000:]
    assert "Traceback" not in text


def test_the_output_process_ends_when_its_plant_is_killed(tmp_path):
    """``publisher:=process``: a plant killed outright (SIGKILL, no clean-up) leaves no output process behind."""
    p = NodeProcess("sim_node", {"mode": "fast", "publisher": "process"}, log=tmp_path / "sim_node.log")
    client = Client("kill_observer")
    try:
        client.spin_until(lambda: len(output_processes(p.proc.pid)) == 1, what="the output process", proc=p)
        writer = output_processes(p.proc.pid)
        os.kill(p.proc.pid, signal.SIGKILL)
        p.proc.wait(STOP_TIMEOUT_S)
        assert not wait_gone(writer), p.log_text()[-2000:]
    finally:
        client.close()
        p.stop()


def test_sigterm_and_sigint_end_a_node_with_status_0(tmp_path):
    for sig in (signal.SIGTERM, signal.SIGINT):
        p = NodeProcess("tcu_node", {}, log=tmp_path / f"tcu_{sig}.log")
        client = Client("sig_observer")
        try:
            client.spin_until(lambda: ("/cvt", "tcu_node") in {(ns, n) for n, ns in
                                                               client.node.get_node_names_and_namespaces()},
                              what="tcu_node up", proc=p)
        finally:
            client.close()
        assert p.stop(sig) == 0, p.log_text()
