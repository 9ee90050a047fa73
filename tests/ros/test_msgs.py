"""cvt_msgs_py: contract tables and round trips of every converter (no DDS needed)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from cvt_msgs_py import convert as C  # noqa: E402
from cvt_msgs_py import topics as T  # noqa: E402
from rclpy.qos import ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

pytestmark = pytest.mark.ros

N_ELEMENTS = 75
QUAT_ROUNDTRIP_TOL = 1e-12    # yaw through sin/cos/atan2 of the half angle: round-off only


def _wire(msg):
    """Serialize and deserialize as DDS would (catches fields that only look right in Python)."""
    return deserialize_message(serialize_message(msg), type(msg))


def test_contract_names_and_types_match_the_spec():
    from geometry_msgs.msg import PoseArray
    from sensor_msgs.msg import FluidPressure, JointState, PointCloud2
    from std_msgs.msg import Float64, Header
    want = {"cmd/primary_torque": Float64, "cmd/load_torque": Float64, "cmd/ready": Header,
            "cmd/primary_pressure": FluidPressure, "cmd/secondary_pressure": FluidPressure,
            "chain/poses": PoseArray, "chain/elements": PointCloud2, "pulleys/joint_states": JointState,
            "ratio": Float64, "status": PointCloud2}
    for name, typ in want.items():
        assert T.TOPICS[name].type is typ
    assert T.qualified(T.RATIO) == "/cvt/ratio"
    assert T.qualified(T.CLOCK, "/other") == "/clock"
    assert T.qualified(T.RATIO, "/") == "/ratio"
    for name in T.TOPICS:
        q = T.qos_for(name)
        assert q.reliability == ReliabilityPolicy.RELIABLE and q.depth == 10
    with pytest.raises(KeyError):
        T.qos_for("no/such/topic")


def test_stamps_round_to_nanoseconds_and_are_stable():
    dt = 2.7282185635082956e-05
    for k in (0, 1, 36, 36651, 10 ** 7 + 3):
        t = k * dt
        s = C.stamp(t)
        assert C.stamp_to_ns(s) == C.stamp_ns(t)
        assert abs(C.seconds(s) - t) <= 0.5e-9 + 1e-15 * t
        assert C.stamp_to_ns(_wire(C.header(t)).stamp) == C.stamp_ns(t)
    with pytest.raises(ValueError):
        C.stamp(-1.0)


def test_elements_round_trip_through_the_wire():
    rng = np.random.default_rng(3)
    el = C.ChainElements.empty(N_ELEMENTS, t=1.25)
    for f in C.ELEMENT_FIELDS:
        el.points[f] = rng.normal(size=N_ELEMENTS)
    el.points["z"] = 0.0
    el.points["stick"] = rng.integers(0, 3, N_ELEMENTS)
    msg = C.elements_to_msg(el)
    assert [f.name for f in msg.fields] == list(C.ELEMENT_FIELDS)
    assert all(f.datatype == f.FLOAT64 and f.count == 1 for f in msg.fields)
    assert msg.width == N_ELEMENTS and msg.height == 1 and msg.point_step == 8 * len(C.ELEMENT_FIELDS)
    assert msg.header.frame_id == T.FRAME_ID
    back = C.elements_from_msg(_wire(msg))
    assert back.t == 1.25 and back.n == N_ELEMENTS
    np.testing.assert_array_equal(back.points, el.points)     # bit-identical
    with pytest.raises(TypeError):
        C.elements_to_msg(C.ChainElements(0.0, np.zeros(3)))


def test_cloud_array_reads_foreign_layouts():
    """A reader must go by field names and offsets, not by our own ordering."""
    from sensor_msgs.msg import PointCloud2, PointField
    dt = np.dtype({"names": ["b", "a"], "formats": ["<f4", "<f8"], "offsets": [8, 0], "itemsize": 16})
    arr = np.zeros(4, dtype=dt)
    arr["a"] = [1, 2, 3, 4]
    arr["b"] = [5, 6, 7, 8]
    msg = PointCloud2(height=1, width=4, point_step=16, row_step=64, data=arr.tobytes(),
                      fields=[PointField(name="a", offset=0, datatype=PointField.FLOAT64, count=1),
                              PointField(name="b", offset=8, datatype=PointField.FLOAT32, count=1)])
    out = C.cloud_array(_wire(msg))
    np.testing.assert_array_equal(out["a"], [1, 2, 3, 4])
    np.testing.assert_array_equal(out["b"], [5, 6, 7, 8])
    with pytest.raises(ValueError, match="lacks field"):
        C.elements_from_msg(msg)


def test_status_and_tcu_status_round_trip_and_never_carry_non_finite_values():
    vals = {f: float(i) + 0.5 for i, f in enumerate(C.STATUS_FIELDS)}
    vals["efficiency"] = float("nan")
    vals["ratio_speed"] = float("inf")
    msg = C.status_to_msg(C.Record(0.002, vals))
    assert [f.name for f in msg.fields] == list(C.STATUS_FIELDS) and msg.width == 1
    back = C.status_from_msg(_wire(msg))
    assert back.t == 0.002
    assert back["efficiency"] == 0.0 and back["ratio_speed"] == 0.0
    for f in C.STATUS_FIELDS:
        if f not in ("efficiency", "ratio_speed"):
            assert back[f] == vals[f]
    assert set(C.STATUS_UNITS) == set(C.STATUS_FIELDS)
    assert set(C.TCU_STATUS_UNITS) == set(C.TCU_STATUS_FIELDS)
    assert set(C.ELEMENT_UNITS) == set(C.ELEMENT_FIELDS)
    tv = {f: -float(i) for i, f in enumerate(C.TCU_STATUS_FIELDS)}
    assert C.tcu_status_from_msg(_wire(C.tcu_status_to_msg(C.Record(3.0, tv)))).values == tv
    with pytest.raises(KeyError, match="lacks"):
        C.status_to_msg(C.Record(0.0, {"ratio_speed": 1.0}))


def test_poses_round_trip_and_refill_in_place():
    rng = np.random.default_rng(7)
    p = np.column_stack([rng.normal(size=N_ELEMENTS), rng.normal(size=N_ELEMENTS),
                         rng.uniform(-math.pi + 1e-3, math.pi - 1e-3, N_ELEMENTS)])
    msg = C.poses_to_msg(p, 0.5)
    back = C.poses_from_msg(_wire(msg))
    np.testing.assert_allclose(back, p, rtol=0, atol=QUAT_ROUNDTRIP_TOL)
    assert all(ps.position.z == 0.0 for ps in msg.poses)
    first = msg.poses[0]
    msg2 = C.poses_to_msg(p[::-1], 0.75, msg=msg)
    assert msg2 is msg and msg2.poses[0] is first          # refilled, not rebuilt
    np.testing.assert_allclose(C.poses_from_msg(msg2), p[::-1], atol=QUAT_ROUNDTRIP_TOL)
    assert C.seconds(msg2.header.stamp) == 0.75


def test_joint_states_round_trip_by_name():
    ps = C.PulleyStates(0.1, np.array([1.0, -2.0]), np.array([40.0, 39.0]), np.array([19.5, -20.1]))
    msg = C.joint_states_to_msg(ps)
    assert list(msg.name) == list(T.PULLEY_JOINT_NAMES)
    back = C.joint_states_from_msg(_wire(msg))
    for a in ("position", "velocity", "effort"):
        np.testing.assert_array_equal(getattr(back, a), getattr(ps, a))
    # order on the wire is by name, not by position
    msg.name = list(reversed(msg.name))
    sw = C.joint_states_from_msg(msg)
    np.testing.assert_array_equal(sw.velocity, [39.0, 40.0])


def test_scalar_commands_clock_and_ready():
    assert _wire(C.float64_msg(12.5)).data == 12.5
    fp = _wire(C.pressure_msg(1.5e6, t=0.25))
    assert fp.fluid_pressure == 1.5e6 and C.seconds(fp.header.stamp) == 0.25
    assert C.stamp_to_ns(_wire(C.clock_msg(0.003)).clock) == 3_000_000
    assert C.stamp_to_ns(_wire(C.ready_msg(0.004)).stamp) == 4_000_000


def test_diagnostic_values_reads_the_plant_status():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    st = DiagnosticStatus(level=DiagnosticStatus.WARN, name=T.DIAGNOSTIC_NAME, message="stale commands",
                          values=[KeyValue(key="overruns", value="3")])
    d = C.diagnostic_values(_wire(DiagnosticArray(status=[st])))
    assert d == {"overruns": "3", "level": 1, "message": "stale commands"}
    assert C.diagnostic_values(DiagnosticArray()) is None


def test_pre_serialized_fast_path_gives_the_same_messages():
    """Every *Serializer's bytes deserialize to exactly what the plain converters build."""
    from geometry_msgs.msg import PoseArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import Float64, Float64MultiArray
    rng = np.random.default_rng(11)
    for t in (0.0, 0.001, 12.345678901):
        vals = {f: float(v) for f, v in zip(C.STATUS_FIELDS, rng.normal(size=len(C.STATUS_FIELDS)))}
        vals["efficiency"] = float("nan")
        got = deserialize_message(C.RecordSerializer(C.STATUS_FIELDS).to_bytes(t, vals), PointCloud2)
        assert got == C.status_to_msg(C.Record(t, vals))
        el = C.ChainElements.empty(N_ELEMENTS, t)
        el.points.view("<f8")[:] = rng.normal(size=N_ELEMENTS * len(C.ELEMENT_FIELDS))
        assert deserialize_message(C.ElementsSerializer(N_ELEMENTS).to_bytes(el), PointCloud2) == C.elements_to_msg(el)
        ps = C.PulleyStates(t, rng.normal(size=2), rng.normal(size=2), rng.normal(size=2))
        assert deserialize_message(C.JointStatesSerializer().to_bytes(ps), JointState) == C.joint_states_to_msg(ps)
        p = np.column_stack([rng.normal(size=N_ELEMENTS), rng.normal(size=N_ELEMENTS),
                             rng.uniform(-3, 3, N_ELEMENTS)])
        assert deserialize_message(C.PosesSerializer(N_ELEMENTS).to_bytes(p, t), PoseArray) == C.poses_to_msg(p, t)
        assert deserialize_message(C.Float64Serializer().to_bytes(t + 0.5), Float64) == C.float64_msg(t + 0.5)
        assert deserialize_message(C.ClockSerializer().to_bytes(t), Clock) == C.clock_msg(t)
        tcu = {f: float(v) for f, v in zip(C.TCU_STATUS_FIELDS, rng.normal(size=len(C.TCU_STATUS_FIELDS)))}
        got = deserialize_message(C.RecordSerializer(C.TCU_STATUS_FIELDS).to_bytes(t, tcu), PointCloud2)
        assert got == C.tcu_status_to_msg(C.Record(t, tcu))
        cmd = rng.normal(size=4).tolist()
        assert deserialize_message(C.ActuatorsSerializer().to_bytes(*cmd), Float64MultiArray) == C.actuators_msg(*cmd)


def test_the_ros_free_run_reads_stamps_as_tcu_node_does():
    """``cvt_sim.tcu.stamp_seconds`` (``cvt-sim run --scenario`` and ``tcu_node``) is ``convert.seconds`` of the
    stamp: the bit identity of the ROS and ROS-free controller runs rests on it."""
    from cvt_sim.tcu import stamp_seconds
    rng = np.random.default_rng(5)
    for t in np.concatenate([rng.uniform(0, 1e4, 20000), np.arange(0, 20, 0.001)]):
        assert stamp_seconds(C.stamp_ns(t)) == C.seconds(C.stamp(t)), t
