"""The main job end to end: plant + mock controller + logger on a shortened scenario, summary from the recording."""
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

from cvt_sim.telemetry import VIEW_NAMES  # noqa: E402
from cvt_sim.telemetry.reader import read_chunks  # noqa: E402
from cvt_sim.ros.session import summarize  # noqa: E402

pytestmark = pytest.mark.ros

SESSION_TIMEOUT_S = 400       # settling the plant + the run, on a loaded 2-core machine
SCENARIO = """\
name: short_sweep
description: the default scenario's shape, shortened for the test suite
channels:
  ratio: {unit: "-", interpolation: linear}
  input_torque: {unit: "N*m", interpolation: linear}
  load_torque: {unit: "N*m", interpolation: linear}
  load_damping: {unit: "N*m*s/rad", interpolation: step}
table:
  - [0.0,  1.0,  0.0,  0.0, 0.25]
  - [0.1,  1.0,  20.0, 0.0, 0.25]
  - [0.3,  1.05, 20.0, 0.0, 0.25]
  - [0.4,  1.05, 30.0, 0.0, 0.25]
"""


@pytest.fixture
def env(tmp_path):
    e = dict(os.environ)
    e["ROS_DOMAIN_ID"] = str(random.randint(1, 100))
    e["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    e["ROS_LOG_DIR"] = str(tmp_path / "roslog")
    e["XDG_CONFIG_HOME"] = str(tmp_path / "xdg")
    rr = Path(sys.executable).with_name("rerun")
    subprocess.run([str(rr), "analytics", "disable"], env=e, capture_output=True, timeout=60, check=True)
    return e


def _verify(env, path):
    p = subprocess.run([str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(path)], env=env,
                       capture_output=True, text=True, timeout=120, start_new_session=True)
    return p.returncode, p.stdout + p.stderr


# the plant waits for its status readers (the launch file's wait_for_subscribers), but the logger's other
# subscriptions match topic by topic (DDS discovery: up to seconds apart under load), so the test interrupts once the
# bar shows this much simulated time recorded, not at the first sign of it
INTERRUPT_AFTER_SIM_S = 0.2


def _advanced(text: str) -> bool:
    import re
    return any(float(x) >= INTERRUPT_AFTER_SIM_S for x in re.findall(r"\| ([0-9.]+)/", text))


# the same scenario held to 3 s: the interrupted run needs the time to land mid-run (and a 0.4 s realtime run
# once ended before the logger received anything, before the plant waited for its status readers)
LONG_SCENARIO = SCENARIO + "  - [3.0,  1.05, 30.0, 0.0, 0.25]\n"


def _cmd(tmp_path, rrd, *extra, scenario: str = SCENARIO):
    sc = tmp_path / "short.yaml"
    sc.write_text(scenario)
    return [sys.executable, "-m", "cvt_sim.cli", "session", "--scenario", str(sc), "--rrd", str(rrd), *extra]


def test_main_job_end_to_end(tmp_path, env):
    rrd = tmp_path / "session.rrd"
    p = subprocess.run(_cmd(tmp_path, rrd, "--json", "--quiet", scenario=LONG_SCENARIO), env=env, capture_output=True, text=True,
                       timeout=SESSION_TIMEOUT_S, start_new_session=True)
    assert p.returncode == 0, p.stderr[-3000:]
    sm = json.loads(p.stdout)
    assert sm["messages_lost"] == 0 and sm["messages_received"] > 1000
    assert sm["sim_time_s"] >= 0.4                          # the whole scenario was played
    for key in ("ratio_error_rms", "ratio_error_max", "efficiency", "pins_slipping_mean", "real_time_factor"):
        assert sm[key] is not None, key
    from cvt_sim.scenario import load_scenario
    played = load_scenario(str(tmp_path / "short.yaml"))
    from cvt_sim import jsonsafe             # compared as the CLI writes them (NaN, the spin-up's unjudged ramp)
    ours = jsonsafe.dumps({k: v for k, v in sm.items() if k != "mode"}, sort_keys=True)
    assert ours == jsonsafe.dumps(summarize(rrd, scenario=played), sort_keys=True)   # all from the recording
    assert "slip_max_rel" in sm["shift_figures"], sm.get("shift_figures")  # the TCU's figures, as sil judges them
    rt = sm["realtime"]                                      # held or not, and why, from the plant's diagnostics
    assert isinstance(rt["held"], bool) and rt["windows"] >= 1 and "reanchors" in rt, rt
    from cvt_sim.telemetry import load_run
    rec = load_run(rrd)                  # the plant's status over the whole scenario (drained at the stop)
    assert rec.t[-1] - rec.t[0] >= 0.4
    assert _verify(env, rrd)[0] == 0
    _, _, views = read_chunks(rrd)
    for want in VIEW_NAMES:
        assert any(v.startswith(want) for v in views), want


def test_main_job_ctrl_c_keeps_the_recording_valid(tmp_path, env):
    rrd = tmp_path / "stopped.rrd"
    log = tmp_path / "session.err"
    with open(log, "w") as err:
        proc = subprocess.Popen(_cmd(tmp_path, rrd, "--json", scenario=LONG_SCENARIO), env=env, stdout=subprocess.PIPE, stderr=err,
                                text=True, start_new_session=True)
        deadline = time.monotonic() + SESSION_TIMEOUT_S
        # wait until the bar shows simulated time going (settling the plant comes first)
        while not _advanced(log.read_text()) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        if proc.poll() is not None:
            out, _ = proc.communicate()
            pytest.fail(f"the session ended (status {proc.returncode}) before the test could interrupt it: "
                        f"{log.read_text()[-3000:]}")
        os.kill(proc.pid, signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            raise
    assert proc.returncode == 130, log.read_text()[-3000:]
    assert _verify(env, rrd)[0] == 0
    sm = json.loads(out)
    assert sm["interrupted"] is True and sm["status_records"] > 0


STALL_TEST_S = 4.0            # the session's stall bound in the test (the default is 30 s)
STALL_WAIT_S = 120.0          # the session's own stop (nodes, then the summary from the recording) after it


def test_a_plant_that_stops_advancing_ends_the_session_with_an_error(tmp_path):
    """A paused plant (as a faulted one: no new status) ends the session after ``--stall`` with status 1 and a
    line naming the simulated time it stopped at; the recording stays valid."""
    from std_srvs.srv import SetBool
    from rosutil import Client
    env = dict(os.environ)            # the test session's isolated domain: this process calls the plant's pause
    env["XDG_CONFIG_HOME"] = str(tmp_path / "xdg")
    rrd, log = tmp_path / "stalled.rrd", tmp_path / "session.err"
    with open(log, "w") as err:
        proc = subprocess.Popen(_cmd(tmp_path, rrd, "--json", "--stall", str(STALL_TEST_S), scenario=LONG_SCENARIO),
                                env=env, stdout=subprocess.PIPE, stderr=err, text=True, start_new_session=True)
        cl = Client("stall_probe")
        try:
            deadline = time.monotonic() + SESSION_TIMEOUT_S
            while not _advanced(log.read_text()) and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.2)
            assert proc.poll() is None, f"the session ended before the test paused it: {log.read_text()[-3000:]}"
            assert cl.call(SetBool, "/cvt/sim_node/pause", SetBool.Request(data=True)).success
            t_paused = time.monotonic()
            out, _ = proc.communicate(timeout=STALL_TEST_S + STALL_WAIT_S)
        finally:
            cl.close()
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()
    text = log.read_text()
    assert proc.returncode == 1, text[-3000:]
    assert "the plant stopped advancing at t = " in text, text[-3000:]
    assert time.monotonic() - t_paused >= STALL_TEST_S
    assert _verify(env, rrd)[0] == 0
    assert json.loads(out)["status_records"] > 0


def test_the_stall_bound_must_be_positive(tmp_path, env):
    p = subprocess.run(_cmd(tmp_path, tmp_path / "x.rrd", "--stall", "0"), env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and "--stall 0.0: must be a positive number" in p.stderr, p.stderr[-2000:]


def test_the_realtime_diagnosis_reads_the_stepping_cpu_per_step_from_the_diagnostics():
    """From the plant's /diagnostics series: the stepping's share of the wall time and its CPU time per step
    (here 2 s of CPU for 1 s simulated at dt = 1e-5 s: 20 us a step), and not held below real time."""
    from io import StringIO

    from cvt_sim.ros.session import _realtime, print_summary
    s = {"diag_real_time_factor": np.array([1.0, 0.5, 0.5]), "diag_reanchors": np.array([0.0, 3.0, 7.0]),
         "diag_wall_s": np.array([1.0, 2.0, 3.0]), "diag_stepping_wall_s": np.array([0.0, 0.6, 1.2]),
         "diag_stepping_cpu_s": np.array([0.5, 1.5, 2.5]), "diag_sim_time_s": np.array([0.0, 0.5, 1.0]),
         "diag_dt_s": np.array([1e-5, 1e-5, 1e-5]), "diag_process_cpu_s": np.array([0.0, 0.9, 1.8])}
    rt = _realtime(s, 0.5)
    assert rt["stepping_fraction"] == pytest.approx(0.6) and rt["plant_cpu_per_wall"] == pytest.approx(0.9)
    assert rt["stepping_cpu_us_per_step"] == pytest.approx(20.0) and rt["reanchors"] == 7 and not rt["held"]
    out = StringIO()
    print_summary({"mode": "realtime", "realtime": rt, "recording": "x.rrd"}, out=out)
    assert "60 % of the wall time (20.0 us of CPU a step" in out.getvalue(), out.getvalue()
    del s["diag_stepping_cpu_s"]                  # a plant without that key (older recording): no figure, no error
    assert "stepping_cpu_us_per_step" not in _realtime(s, 0.5)


def test_the_summary_says_when_the_outputs_ran_late():
    """A held run whose output process fell behind (diagnostics' output_backlog_max_s) says so; a small lag not."""
    from io import StringIO

    from cvt_sim.ros.plant.diagnostics import OUTPUT_LAG_WARN_S
    from cvt_sim.ros.session import _realtime, print_summary
    s = {"diag_reanchors": np.array([0.0, 0.0]), "diag_output_backlog_max_s": np.array([0.0, 0.31])}
    out = StringIO()
    print_summary({"mode": "realtime", "realtime": _realtime(s, 1.0), "recording": "x.rrd"}, out=out)
    assert "real time: held" in out.getvalue() and "310 ms behind" in out.getvalue(), out.getvalue()
    s["diag_output_backlog_max_s"][-1] = 0.5 * OUTPUT_LAG_WARN_S
    out = StringIO()
    print_summary({"mode": "realtime", "realtime": _realtime(s, 1.0), "recording": "x.rrd"}, out=out)
    assert "behind the plant" not in out.getvalue(), out.getvalue()
