"""tcu_node given status it cannot read: one throttled error line, no command, and it keeps serving (the next
readable status is answered)."""
from __future__ import annotations

import math

import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import Client, NodeProcess  # noqa: E402

pytestmark = pytest.mark.ros

NAMESPACE = "/tcu_errors"          # its own: no other test's plant or controller sees these messages
ANSWER_WAIT_S = 60.0               # tcu_node start-up (imports, DDS discovery) on a loaded 2-core machine
QUIET_S = 1.0                      # wall time in which an unreadable status must not be answered


def _status(C, t: float):
    v = {f: 0.0 for f in C.STATUS_FIELDS}
    v.update(ratio_geometric=1.0, ratio_speed=1.0, running_radius_primary_m=0.06, running_radius_secondary_m=0.06,
             contact_radius_primary_m=0.06, contact_radius_secondary_m=0.06)
    v.update({f: 100.0 for f in C.STATUS_FIELDS if f.startswith("pulley_speed")})
    return C.status_to_msg(C.Record(t, {k: v[k] for k in C.STATUS_FIELDS}))


def test_unreadable_status_is_reported_and_skipped(tmp_path):
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    from sensor_msgs.msg import PointCloud2, PointField
    log = tmp_path / "tcu_node.log"
    tcu = NodeProcess("tcu_node", {"config": "physical_involute"}, log=log,
                      extra=["-r", f"__ns:={NAMESPACE}"])
    cl = Client("tcu_errors_probe", namespace=NAMESPACE)
    try:
        got = []
        cl.node.create_subscription(PointCloud2, T.TCU_STATUS, lambda m: got.append(C.tcu_status_from_msg(m).t),
                                    T.OUTPUT_QOS)
        pub = cl.node.create_publisher(PointCloud2, T.STATUS, T.OUTPUT_QOS)
        cl.spin_until(lambda: pub.get_subscription_count() >= 1, ANSWER_WAIT_S, "tcu_node reading status", proc=tcu)
        # a cloud of another layout (one field), then bytes that are no PointCloud2 at all
        wrong = PointCloud2(height=1, width=1, point_step=8, row_step=8, data=bytes(8),
                            fields=[PointField(name="x", offset=0, datatype=PointField.FLOAT64, count=1)])
        wrong.header.stamp = C.stamp(0.001)
        pub.publish(wrong)
        pub.publish(b"\x00\x01\x00\x00" + bytes(13))
        cl.spin_for(QUIET_S)
        assert not got, f"tcu_node answered an unreadable status: {got}"
        assert tcu.alive(), tcu.log_text()[-3000:]
        assert "unreadable status" in tcu.log_text(), tcu.log_text()[-3000:]
        # ... and the next readable one is answered
        pub.publish(_status(C, 0.002))
        cl.spin_until(lambda: bool(got), ANSWER_WAIT_S, "tcu/status for a readable status", proc=tcu)
        assert math.isclose(got[0], 0.002, abs_tol=1e-9), got
    finally:
        cl.close()
        rc = tcu.stop()
    assert rc == 0, log.read_text()[-3000:]


def test_the_logger_skips_an_unreadable_message_and_records_on(tmp_path):
    import json
    from cvt_msgs_py import topics as T
    from sensor_msgs.msg import PointCloud2
    log, counts = tmp_path / "rerun_logger.log", tmp_path / "counts.json"
    logger = NodeProcess("rerun_logger", {"save": str(tmp_path / "x.rrd"), "bag": False,
                                          "summary_file": str(counts)}, log=log, extra=["-r", f"__ns:={NAMESPACE}"])
    cl = Client("logger_errors_probe", namespace=NAMESPACE)
    try:
        pub = cl.node.create_publisher(PointCloud2, T.STATUS, T.OUTPUT_QOS)
        cl.spin_until(lambda: pub.get_subscription_count() >= 1, ANSWER_WAIT_S, "rerun_logger reading status",
                      proc=logger)
        pub.publish(b"\x00\x01\x00\x00" + bytes(13))
        cl.spin_until(lambda: "unreadable message" in logger.log_text(), ANSWER_WAIT_S, "the logger's error line",
                      proc=logger)
        assert logger.alive(), logger.log_text()[-3000:]
    finally:
        cl.close()
        rc = logger.stop()
    assert rc == 0, log.read_text()[-3000:]
    assert json.loads(counts.read_text())["unreadable"] == 1
