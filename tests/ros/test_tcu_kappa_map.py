"""tcu_node refuses a kappa* feed-forward map (parameter thrust_ratio.map) that is missing or malformed:
exit status 2 and one line ``tcu_node: error: ...`` naming the file and the fault, before any ROS traffic."""
from __future__ import annotations

import subprocess

import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import LOG_TAIL_CHARS, executable, ros_env  # noqa: E402

pytestmark = pytest.mark.ros

ERROR_EXIT_S = 60.0                 # a refused start-up ends this soon (imports on a loaded machine)


def _refused(ros_isolation, value: str) -> str:
    r = subprocess.run([executable("tcu_node"), "--ros-args", "-p", f"thrust_ratio.map:={value}"],
                       env=ros_env(ros_isolation), capture_output=True, text=True, timeout=ERROR_EXIT_S)
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, err[-LOG_TAIL_CHARS:])
    assert "Traceback" not in err and len(err.splitlines()) == 1, err[-LOG_TAIL_CHARS:]
    return err


def test_a_missing_kappa_map_stops_tcu_node_with_status_2_naming_the_file(ros_isolation, tmp_path):
    missing = tmp_path / "kappa_star_gone.yaml"
    assert _refused(ros_isolation, str(missing)) == f"tcu_node: error: {missing}: kappa* map file not found"


def test_a_malformed_kappa_map_stops_tcu_node_naming_the_fault(ros_isolation, tmp_path):
    bad = tmp_path / "kappa_bad.yaml"
    bad.write_text("format: cvt_sim kappa-star map, version 1\n"
                   "axes:\n  ratio: {unit: '-', values: [1.0, 0.5]}\n  input_torque: {unit: N*m, values: [20.0]}\n"
                   "kappa_star: [[1.0], [1.1]]\n")
    err = _refused(ros_isolation, str(bad))
    assert err.startswith("tcu_node: error: ") and str(bad) in err and "axes.ratio.values must increase" in err
