"""Reading the plant's fixed-layout messages from their serialized (CDR) bytes, checked against rclpy.

rclpy turns a serialized message into Python objects field by field, with a type check in every
setter: 0.24 ms for a ``status`` record (31 ``PointField`` objects), 1.3 ms for a 75-pose
``PoseArray``.  At the plant's default rates that is most of a CPU core spent before the logger
has read a single value.  But the plant's messages keep one layout from message to message:
only the header stamp and the value blocks change.  This is the reading twin of
:class:`cvt_msgs_py.convert.Serialized` (the publishing side's templates):

* the first message of a topic (and any message that does not match) is deserialized by rclpy and
  converted with the contract's converters (:mod:`cvt_msgs_py.convert`): that is the reference;
* its bytes become a template when each value block of the reference is found in them exactly once
  and reading the template back gives the reference's values bit for bit (and its stamp);
* a later message is read from the template only when it has the template's length and every byte
  outside the stamp and the value blocks equal to the template's (field names, offsets, counts,
  frame, joint names, sequence lengths): the same layout, so the value blocks are where the
  template says.  Anything else goes the reference way and becomes the new template.

So a message is never misread: it is either the template's layout, verified byte for byte, or
decoded by rclpy.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

STAMP = (4, 12)               # a message that starts with a Header (or a Time): int32 sec, uint32 nanosec


def stamp_ns(raw: bytes) -> int:
    """The stamp (ns) of a serialized message that starts with a Header or a Time (little-endian CDR)."""
    sec, nsec = struct.unpack_from("<iI", raw, 4)
    return sec * 1_000_000_000 + nsec


@dataclass
class _Kind:
    """How to read one message type: reference (rclpy objects) and template (raw bytes) alike."""
    msg_type: Any
    slow: Callable[[Any], Any]                       # message -> payload (the contract's converter)
    blocks: Callable[[Any, Any], list[bytes]]        # (message, payload) -> the value blocks as serialized
    fast: Callable[[memoryview, list[int], Any], Any]  # (raw, block offsets, reference payload) -> payload
    equal: Callable[[Any, Any], bool]
    stamp: Callable[[Any], int] | None               # message -> stamp ns (None: unstamped)


class _Template:
    def __init__(self, raw: bytes, offsets: list[int], sizes: list[int], ref, stamped: bool = True):
        self.raw = raw
        self.mv = memoryview(raw)
        self.offsets = offsets
        self.ref = ref
        # an unstamped message's first bytes are fields like any other: compared, not skipped
        varying = sorted(([STAMP] if stamped else []) + [(o, o + n) for o, n in zip(offsets, sizes)])
        fixed, pos = [], 0
        for a, b in varying:
            if a > pos:
                fixed.append((pos, a))
            pos = max(pos, b)
        if pos < len(raw):
            fixed.append((pos, len(raw)))
        self.fixed = fixed

    def matches(self, mv: memoryview) -> bool:
        if len(mv) != len(self.raw):
            return False
        t = self.mv
        return all(mv[a:b] == t[a:b] for a, b in self.fixed)


class RawDecoder:
    """``decoder(raw) -> (stamp_ns or None, payload)`` for one topic; ``fast`` / ``slow`` count the paths.  Bytes
    that are not a readable message of the topic's type and layout raise ``ValueError``."""

    def __init__(self, kind: _Kind):
        from rclpy.serialization import deserialize_message
        self._deserialize = deserialize_message
        self.kind = kind
        self.template: _Template | None = None
        self.fast = 0
        self.slow = 0

    def __call__(self, raw: bytes):
        k = self.kind
        mv = memoryview(raw)
        tp = self.template
        if tp is not None and tp.matches(mv):
            self.fast += 1
            return (stamp_ns(raw) if k.stamp else None), k.fast(mv, tp.offsets, tp.ref)
        self.slow += 1
        try:
            msg = self._deserialize(raw, k.msg_type)
        except Exception as exc:          # rclpy's RMWError: bytes that are no message of this type
            raise ValueError(f"not a {k.msg_type.__name__} message ({len(raw)} bytes): "
                             f"{' '.join(str(exc).split())[:160]}") from None
        try:                              # a message of the type but not of the layout: one error type for callers
            payload = k.slow(msg)
            t_ns = k.stamp(msg) if k.stamp else None
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"{k.msg_type.__name__} of another layout: {exc}") from None
        self.template = self._template(raw, msg, payload, t_ns)
        return t_ns, payload

    def _template(self, raw: bytes, msg, payload, t_ns) -> _Template | None:
        k = self.kind
        if k.stamp and stamp_ns(raw) != t_ns:
            return None
        offsets, sizes = [], []
        for b in k.blocks(msg, payload):
            i = raw.find(b, STAMP[1])
            if not b or i < 0 or raw.find(b, i + 1) >= 0:
                return None                           # not found, or not once: try again with the next message
            offsets.append(i)
            sizes.append(len(b))
        tp = _Template(raw, offsets, sizes, payload, stamped=k.stamp is not None)
        try:
            again = k.fast(memoryview(raw), offsets, payload)
        except (ValueError, IndexError):
            return None
        return tp if k.equal(again, payload) else None


# ---- the kinds ---------------------------------------------------------------------------------
def _record_kind(from_msg):
    from sensor_msgs.msg import PointCloud2
    from cvt_msgs_py import convert as C

    def fast(mv, offs, ref):
        v = np.frombuffer(mv, dtype="<f8", count=len(ref), offset=offs[0])
        return dict(zip(ref.keys(), v.tolist()))

    def blocks(msg, payload):
        # a one-point cloud of FLOAT64 fields in field order: its data are the values, nothing else
        data = bytes(msg.data)
        return [data] if data == np.array(list(payload.values()), dtype="<f8").tobytes() else [b""]

    return _Kind(PointCloud2, lambda m: from_msg(m).values, blocks, fast,
                 lambda a, b: list(a) == list(b) and np.array_equal(np.array(list(a.values())),
                                                                     np.array(list(b.values()))),
                 lambda m: C.stamp_to_ns(m.header.stamp))


def _elements_kind():
    from sensor_msgs.msg import PointCloud2
    from cvt_msgs_py import convert as C

    def fast(mv, offs, ref):
        return np.frombuffer(mv, dtype=C.ELEMENT_DTYPE, count=len(ref), offset=offs[0]).copy()

    return _Kind(PointCloud2, lambda m: C.elements_from_msg(m).points,
                 lambda m, p: [np.ascontiguousarray(p).tobytes()] if bytes(m.data) == p.tobytes() else [b""],
                 fast, lambda a, b: a.dtype == b.dtype and a.tobytes() == b.tobytes(),
                 lambda m: C.stamp_to_ns(m.header.stamp))


def _poses_kind():
    from geometry_msgs.msg import PoseArray
    from cvt_msgs_py import convert as C

    def blocks(msg, payload):
        arr = np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                         p.orientation.z, p.orientation.w] for p in msg.poses], dtype="<f8")
        return [arr.tobytes()]

    def fast(mv, offs, ref):
        a = np.frombuffer(mv, dtype="<f8", count=7 * len(ref), offset=offs[0]).reshape(-1, 7)
        out = np.empty((len(a), 3))
        out[:, 0] = a[:, 0]
        out[:, 1] = a[:, 1]
        out[:, 2] = [2.0 * math.atan2(z, w) for z, w in zip(a[:, 5].tolist(), a[:, 6].tolist())]
        return out

    return _Kind(PoseArray, C.poses_from_msg, blocks, fast,
                 lambda a, b: a.shape == b.shape and a.tobytes() == b.tobytes(),
                 lambda m: C.stamp_to_ns(m.header.stamp))


def _joint_states_kind():
    from sensor_msgs.msg import JointState
    from cvt_msgs_py import convert as C

    def blocks(msg, payload):
        return [np.asarray(a, dtype="<f8").tobytes() for a in (msg.position, msg.velocity, msg.effort)]

    def fast(mv, offs, ref):
        idx, n = ref.idx, ref.n
        arrs = [np.frombuffer(mv, dtype="<f8", count=n, offset=o)[idx] for o in offs]
        return C.PulleyStates(0.0, *arrs)

    def slow(msg):
        ps = C.joint_states_from_msg(msg)
        ps.idx = [list(msg.name).index(j) for j in C.PULLEY_JOINT_NAMES]
        ps.n = len(msg.position)
        return ps

    def equal(a, b):
        return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("position", "velocity", "effort"))

    def fast_keep(mv, offs, ref):
        ps = fast(mv, offs, ref)
        ps.idx, ps.n = ref.idx, ref.n
        return ps

    return _Kind(JointState, slow, blocks, fast_keep, equal, lambda m: C.stamp_to_ns(m.header.stamp))


def _clock_kind():
    from rosgraph_msgs.msg import Clock
    from cvt_msgs_py import convert as C
    return _Kind(Clock, lambda m: None, lambda m, p: [], lambda mv, offs, ref: None, lambda a, b: True,
                 lambda m: C.stamp_to_ns(m.clock))


def _actuators_kind():
    """``cmd/actuators``: the four commands of a period (``Float64MultiArray``, empty layout), as a float array."""
    from std_msgs.msg import Float64MultiArray

    def fast(mv, offs, ref):
        return np.frombuffer(mv, dtype="<f8", count=len(ref), offset=offs[0]).copy()

    return _Kind(Float64MultiArray, lambda m: np.array(m.data, dtype=float),
                 lambda m, p: [p.astype("<f8").tobytes()], fast,
                 lambda a, b: a.shape == b.shape and a.tobytes() == b.tobytes(), None)


def actuators_decoder() -> RawDecoder:
    """The decoder of ``cmd/actuators`` alone (the plant's command path)."""
    return RawDecoder(_actuators_kind())


def decoders() -> dict[str, RawDecoder]:
    """A decoder for each fixed-layout topic the logger reads (the others: rclpy as usual)."""
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    return {T.STATUS: RawDecoder(_record_kind(C.status_from_msg)),
            T.TCU_STATUS: RawDecoder(_record_kind(C.tcu_status_from_msg)),
            T.CHAIN_ELEMENTS: RawDecoder(_elements_kind()),
            T.CHAIN_POSES: RawDecoder(_poses_kind()),
            T.PULLEY_JOINT_STATES: RawDecoder(_joint_states_kind()),
            T.CLOCK: RawDecoder(_clock_kind()),
            T.CMD_ACTUATORS: actuators_decoder()}
