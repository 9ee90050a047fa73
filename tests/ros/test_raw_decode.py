"""raw_decode: the plant's messages read from their bytes equal what rclpy + the contract's converters give."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from cvt_sim.ros.runtime import quiet_rosidl_import  # noqa: E402

quiet_rosidl_import()

from cvt_msgs_py import convert as C  # noqa: E402
from cvt_msgs_py import topics as T  # noqa: E402

from cvt_sim.ros import raw_decode as RD  # noqa: E402

pytestmark = pytest.mark.ros
N = 75
MESSAGES = 40


def _reference(name: str, raw: bytes):
    """rclpy's way: deserialize, then the contract's converter."""
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PoseArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, PointCloud2
    if name == T.STATUS:
        m = deserialize_message(raw, PointCloud2)
        return C.stamp_to_ns(m.header.stamp), C.status_from_msg(m).values
    if name == T.TCU_STATUS:
        m = deserialize_message(raw, PointCloud2)
        return C.stamp_to_ns(m.header.stamp), C.tcu_status_from_msg(m).values
    if name == T.CHAIN_ELEMENTS:
        m = deserialize_message(raw, PointCloud2)
        return C.stamp_to_ns(m.header.stamp), C.elements_from_msg(m).points
    if name == T.CHAIN_POSES:
        m = deserialize_message(raw, PoseArray)
        return C.stamp_to_ns(m.header.stamp), C.poses_from_msg(m)
    if name == T.PULLEY_JOINT_STATES:
        m = deserialize_message(raw, JointState)
        return C.stamp_to_ns(m.header.stamp), C.joint_states_from_msg(m)
    if name == T.CMD_ACTUATORS:
        from std_msgs.msg import Float64MultiArray
        return None, np.array(deserialize_message(raw, Float64MultiArray).data, dtype=float)
    m = deserialize_message(raw, Clock)
    return C.stamp_to_ns(m.clock), None


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return list(a) == list(b) and np.array_equal(list(a.values()), list(b.values()))
    if isinstance(a, C.PulleyStates):
        return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("position", "velocity", "effort"))
    if a is None:
        return b is None
    return a.tobytes() == b.tobytes()


def _stream(name: str, rng):
    """Bytes as the plant publishes them (its pre-serialized templates), values changing every message."""
    if name in (T.STATUS, T.TCU_STATUS):
        fields = C.STATUS_FIELDS if name == T.STATUS else C.TCU_STATUS_FIELDS
        s = C.RecordSerializer(fields)
        return [s.array_to_bytes(k * 1e-3, rng.normal(size=len(fields))) for k in range(MESSAGES)]
    if name == T.CHAIN_ELEMENTS:
        s = C.ElementsSerializer(N)
        out = []
        for k in range(MESSAGES):
            el = C.ChainElements.empty(N, k * 5e-3)
            el.points.view("<f8")[:] = rng.normal(size=N * len(C.ELEMENT_FIELDS))
            out.append(s.to_bytes(el))
        return out
    if name == T.CHAIN_POSES:
        s = C.PosesSerializer(N)
        return [s.to_bytes(np.column_stack([rng.normal(size=N), rng.normal(size=N), rng.uniform(-3, 3, N)]),
                           k * 5e-3) for k in range(MESSAGES)]
    if name == T.PULLEY_JOINT_STATES:
        s = C.JointStatesSerializer()
        return [s.arrays_to_bytes(k * 1e-3, *rng.normal(size=(3, 2))) for k in range(MESSAGES)]
    if name == T.CMD_ACTUATORS:
        s = C.ActuatorsSerializer()
        return [s.to_bytes(*rng.normal(size=4)) for _ in range(MESSAGES)]
    s = C.ClockSerializer()
    return [s.to_bytes(k * 1e-3) for k in range(MESSAGES)]


@pytest.mark.parametrize("name", [T.STATUS, T.TCU_STATUS, T.CHAIN_ELEMENTS, T.CHAIN_POSES, T.PULLEY_JOINT_STATES,
                                  T.CLOCK, T.CMD_ACTUATORS])
def test_read_from_the_bytes_equals_rclpy_and_the_converters(name):
    rng = np.random.default_rng(3)
    dec = RD.decoders()[name]
    for raw in _stream(name, rng):
        t, payload = dec(raw)
        t_ref, ref = _reference(name, raw)
        assert t == t_ref and _same(payload, ref), name
    assert dec.slow == 1 and dec.fast == MESSAGES - 1          # one reference, then the template


def test_a_changed_layout_goes_the_reference_way_and_is_read_right():
    """Another field list, another frame, another element count: never read with a stale template."""
    rng = np.random.default_rng(4)
    dec = RD.decoders()[T.STATUS]
    a = C.RecordSerializer(C.STATUS_FIELDS)
    b = C.RecordSerializer(C.STATUS_FIELDS, frame_id="other")
    c = C.RecordSerializer(tuple(reversed(C.STATUS_FIELDS)))
    for k, s in enumerate([a, a, b, b, a, c, c, a]):
        raw = s.array_to_bytes(k * 1e-3, rng.normal(size=len(C.STATUS_FIELDS)))
        t, payload = dec(raw)
        t_ref, ref = _reference(T.STATUS, raw)
        assert t == t_ref and _same(payload, ref), k
    assert dec.slow == 5 and dec.fast == 3                      # a, b, a, c, a new; then a, b, c repeated
    el = RD.decoders()[T.CHAIN_ELEMENTS]
    sers = {n: C.ElementsSerializer(n) for n in (75, 60)}      # one publisher each (its padding bytes fixed)
    for n in (75, 75, 60, 60):
        e = C.ChainElements.empty(n, 0.1)
        e.points.view("<f8")[:] = rng.normal(size=n * len(C.ELEMENT_FIELDS))
        raw = sers[n].to_bytes(e)
        assert _same(el(raw)[1], _reference(T.CHAIN_ELEMENTS, raw)[1])
    assert el.slow == 2 and el.fast == 2


def test_equal_value_blocks_wait_for_a_message_that_tells_them_apart():
    """All-zero joint states: position, velocity and effort blocks look alike, so no template is made from
    them (each is decoded by rclpy) until a message whose blocks differ."""
    dec = RD.decoders()[T.PULLEY_JOINT_STATES]
    s = C.JointStatesSerializer()
    for k in range(3):
        raw = s.arrays_to_bytes(k * 1e-3, np.zeros(2), np.zeros(2), np.zeros(2))
        assert _same(dec(raw)[1], _reference(T.PULLEY_JOINT_STATES, raw)[1])
    assert dec.template is None and dec.slow == 3
    for k in range(3):
        raw = s.arrays_to_bytes(k * 1e-3, np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.array([5.0, 6.0 + k]))
        assert _same(dec(raw)[1], _reference(T.PULLEY_JOINT_STATES, raw)[1])
    assert dec.slow == 4 and dec.fast == 2


def test_an_unstamped_message_is_checked_from_its_first_byte():
    """cmd/actuators has no stamp: the bytes a stamp would take (its layout's dimension count and data offset)
    are compared like any field, so a message with another layout, or another number of values, is read by
    rclpy, never through the four-value template."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    dec = RD.decoders()[T.CMD_ACTUATORS]
    s = C.ActuatorsSerializer()
    four = [s.to_bytes(1.0, 2.0, 3.0, 4.0), s.to_bytes(5.0, 6.0, 7.0, 8.0)]
    offset = Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0])
    offset.layout.data_offset = 7                   # the same length, another layout field where a stamp would be
    dims = Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0])
    dims.layout.dim = [MultiArrayDimension(label="x", size=4, stride=4)]
    three = serialize_message(Float64MultiArray(data=[9.0, 8.0, 7.0]))
    for raw in [*four, serialize_message(offset), four[1], serialize_message(dims), three, four[0]]:
        t, payload = dec(raw)
        assert t is None and _same(payload, _reference(T.CMD_ACTUATORS, raw)[1])
    assert dec.slow == 6 and dec.fast == 1           # new: 4, offset, 4, dims, 3, 4; repeated: the second 4
