"""``cvt-sim ros status``: the status records over real DDS, shown with their field names, values and units."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from cvt_sim.ros.runtime import quiet_rosidl_import  # noqa: E402

quiet_rosidl_import()

from cvt_msgs_py import convert as C  # noqa: E402
from cvt_msgs_py import topics as T  # noqa: E402

pytestmark = pytest.mark.ros

CLI = Path(sys.executable).with_name("cvt-sim")
RUN_WAIT_S = 120.0            # the view's start-up (imports, discovery) on a loaded machine
PUBLISH_PERIOD_S = 0.02


@pytest.fixture
def publisher():
    import rclpy
    from sensor_msgs.msg import PointCloud2
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("status_player", namespace="/cvt", context=ctx)
    pubs = {T.STATUS: node.create_publisher(PointCloud2, T.STATUS, T.OUTPUT_QOS),
            T.TCU_STATUS: node.create_publisher(PointCloud2, T.TCU_STATUS, T.OUTPUT_QOS)}
    yield pubs
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _values():
    status = {f: 0.5 + k for k, f in enumerate(C.STATUS_FIELDS)}
    status.update(primary_pressure_Pa=1.722e6, clamp_force_secondary_N=10064.4, efficiency=0.9351)
    tcu = {f: -1.25 * (k + 1) for k, f in enumerate(C.TCU_STATUS_FIELDS)}
    return C.Record(12.345, status), C.Record(12.344, tcu)


def _run_while_publishing(pubs, args: list[str], publish: bool = True) -> subprocess.CompletedProcess:
    st, tcu = _values()
    proc = subprocess.Popen([str(CLI), "ros", "status", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    deadline = time.monotonic() + RUN_WAIT_S
    try:
        while proc.poll() is None:
            assert time.monotonic() < deadline, "cvt-sim ros status --once did not finish"
            if publish:
                pubs[T.STATUS].publish(C.status_to_msg(st))
                pubs[T.TCU_STATUS].publish(C.tcu_status_to_msg(tcu))
            time.sleep(PUBLISH_PERIOD_S)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pipe in (proc.stdout, proc.stderr):     # closed on every path (communicate closes them too)
            pipe.close()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def test_once_prints_every_field_with_its_value_and_unit(publisher):
    p = _run_while_publishing(publisher, ["--once"])
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert any(ln.startswith("/cvt/status") and "t = 12.345000 s (sim)" in ln for ln in lines), p.stdout
    assert any(ln.startswith("/cvt/tcu/status") and "t = 12.344000 s (sim)" in ln for ln in lines), p.stdout
    sections: dict[str, dict[str, list[str]]] = {}       # topic -> field -> [value, unit, ...]
    for ln in lines:
        if ln.startswith("/cvt/"):
            rows = sections.setdefault(ln.split()[0], {})
        elif ln.startswith("  "):
            rows[ln.split()[0]] = ln.split()[1:]
    st, tcu = _values()
    for topic, rec, units in (("/cvt/status", st, C.STATUS_UNITS), ("/cvt/tcu/status", tcu, C.TCU_STATUS_UNITS)):
        rows = sections[topic]
        assert list(rows) == list(rec.values), topic                         # every field, in the layout's order
        for f, v in rec.values.items():
            assert float(rows[f][0]) == pytest.approx(v, rel=1e-6), f        # 7 significant digits shown
            assert rows[f][1] == units[f].split(" (")[0], f
    assert sections["/cvt/status"]["primary_pressure_Pa"][:2] == ["1722000", "Pa"]


def test_once_json_has_the_exact_values_and_units(publisher):
    p = _run_while_publishing(publisher, ["--once", "--json"])
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    st, tcu = _values()
    assert d["status"]["t"] == 12.345 and d["tcu_status"]["t"] == 12.344
    assert {f: x["value"] for f, x in d["status"]["fields"].items()} == st.values
    assert {f: x["value"] for f, x in d["tcu_status"]["fields"].items()} == tcu.values
    assert d["status"]["fields"]["efficiency"]["unit"] == "-"
    assert d["status"]["fields"]["clamp_force_secondary_N"]["unit"] == "N"


def test_no_publisher_is_one_line_naming_the_topics(publisher):
    p = _run_while_publishing(publisher, ["--once", "--only", "tcu", "--timeout", "3"], publish=False)
    assert p.returncode == 1
    assert p.stderr.startswith("cvt-sim: error: no message on /cvt/tcu/status within 3 s")
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_live_view_refreshes_until_ctrl_c(publisher, tmp_path):
    """Without --once it redraws every --period (plain blocks when not on a terminal); SIGINT ends it, exit 0."""
    import os
    import signal
    st, tcu = _values()
    log = tmp_path / "view.txt"
    with open(log, "w") as f:
        proc = subprocess.Popen([str(CLI), "ros", "status", "--period", "0.2"], stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)
    deadline = time.monotonic() + RUN_WAIT_S
    try:
        while log.read_text().count("t = 12.345000 s (sim)") < 2:
            assert proc.poll() is None, log.read_text()[-2000:]
            assert time.monotonic() < deadline, log.read_text()[-2000:]
            publisher[T.STATUS].publish(C.status_to_msg(st))
            publisher[T.TCU_STATUS].publish(C.tcu_status_to_msg(tcu))
            time.sleep(PUBLISH_PERIOD_S)
        os.killpg(proc.pid, signal.SIGINT)
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    out = log.read_text()
    assert rc == 0, out[-2000:]
    assert "age " in out and "/cvt/tcu/status" in out and "Traceback" not in out
