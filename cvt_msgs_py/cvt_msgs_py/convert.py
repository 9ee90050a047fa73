"""Field layouts of the interface and converters both ways (arrays <-> messages).

Plain data on the wire: each message kind has a small dataclass (``ChainElements``,
``Record``, ``PulleyStates``) and a pair ``*_to_msg`` / ``*_from_msg`` with
round-trip tests.  Building a message is cheap: PointCloud2 data is one
structured NumPy array turned into bytes; PoseArray messages can be refilled in
place (``poses_to_msg(..., msg=previous)``) without allocating per-element
objects.

Stamps: simulated time ``t`` [s] maps to ``builtin_interfaces/Time`` by rounding
to the nearest nanosecond (``stamp_ns``); two stamps made from the same ``t``
are equal, which the lockstep handshake relies on.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState, PointCloud2, PointField
from std_msgs.msg import Float64, Header

from .topics import FRAME_ID, PULLEY_JOINT_NAMES

NS_PER_S = 1_000_000_000

# ---- chain/elements: one point per element ------------------------------------------------
ELEMENT_FIELDS = ("x", "y", "z", "theta", "vx", "vy", "omega", "tension", "fn", "f_circ", "f_radial", "slip",
                  "stick", "pulley")
ELEMENT_UNITS = {
    "x": "m", "y": "m", "z": "m (always 0: the model is planar)", "theta": "rad", "vx": "m/s", "vy": "m/s",
    "omega": "rad/s", "tension": "N (front-joint force on the chord)",
    "fn": "N (normal force, summed over both sheave faces)", "f_circ": "N (circumferential friction, along z x e_r)",
    "f_radial": "N (in-plane radial force, along +e_r)", "slip": "m/s (slip speed at the pin)",
    "stick": "0 free, 1 slip, 2 stick, 3 transition", "pulley": "0 none, 1 primary, 2 secondary",
}
ELEMENT_DTYPE = np.dtype([(f, "<f8") for f in ELEMENT_FIELDS])

# ---- status: one record of the plant -------------------------------------------------------
STATUS_FIELDS = (
    "ratio_speed", "ratio_geometric",
    "running_radius_primary_m", "running_radius_secondary_m",
    "contact_radius_primary_m", "contact_radius_secondary_m",
    "clamp_force_primary_N", "clamp_force_secondary_N",
    "sheave_travel_primary_m", "sheave_travel_secondary_m",
    "chain_speed_m_per_s", "chain_slip_m_per_s",
    "pulley_speed_primary_rad_per_s", "pulley_speed_secondary_rad_per_s",
    "chain_torque_primary_Nm", "chain_torque_secondary_Nm",
    "applied_torque_primary_Nm", "applied_torque_secondary_Nm",
    "primary_pressure_Pa", "secondary_pressure_Pa",
    "power_in_W", "power_out_W", "power_loss_W",
    "power_friction_W", "power_damping_W", "power_pressure_W",
    "efficiency_instant", "efficiency",
    "pins_in_contact", "pins_stick", "pins_slip",
)
STATUS_UNITS = {
    "ratio_speed": "- (omega_primary / omega_secondary; 0 when the secondary stands)",
    "ratio_geometric": "- (mean contact radius secondary / primary)",
    "running_radius_primary_m": "m (v_chain / |omega|)", "running_radius_secondary_m": "m",
    "contact_radius_primary_m": "m (mean pin radius in contact)", "contact_radius_secondary_m": "m",
    "clamp_force_primary_N": "N (axial force of the pins on the movable sheave)", "clamp_force_secondary_N": "N",
    "sheave_travel_primary_m": "m", "sheave_travel_secondary_m": "m",
    "chain_speed_m_per_s": "m/s", "chain_slip_m_per_s": "m/s (mean over the pins in contact)",
    "pulley_speed_primary_rad_per_s": "rad/s (drive-positive)", "pulley_speed_secondary_rad_per_s": "rad/s",
    "chain_torque_primary_Nm": "N*m (torque of the chain on the pulley, drive-positive)",
    "chain_torque_secondary_Nm": "N*m",
    "applied_torque_primary_Nm": "N*m (input torque or speed-loop torque, drive-positive)",
    "applied_torque_secondary_Nm": "N*m",
    "primary_pressure_Pa": "Pa (clamp pressure in use)", "secondary_pressure_Pa": "Pa",
    "power_in_W": "W", "power_out_W": "W", "power_loss_W": "W (in - out)",
    "power_friction_W": "W (friction dissipation)", "power_damping_W": "W (joint, contact, bearing, sheave damping)",
    "power_pressure_W": "W (pressure work on the sheaves)",
    "efficiency_instant": "- (out / in; 0 without input power)",
    "efficiency": "- (cumulative E_out / E_in since the start or reset; 0 before any input)",
    "pins_in_contact": "count", "pins_stick": "count", "pins_slip": "count",
}

# ---- tcu/status: one record of the mock transmission controller -----------------------------
TCU_STATUS_FIELDS = (
    "ratio_setpoint", "ratio_measured", "ratio_error",
    "torque_demand_Nm", "clamp_torque_Nm", "load_torque_Nm",
    "primary_pressure_Pa", "secondary_pressure_Pa",
    "thrust_ratio_feedforward", "thrust_ratio_command", "integrator",
    "primary_radius_m", "saturated", "scenario_time_s", "scenario_active",
)
TCU_STATUS_UNITS = {
    "ratio_setpoint": "-", "ratio_measured": "-", "ratio_error": "- (setpoint - measured)",
    "torque_demand_Nm": "N*m", "clamp_torque_Nm": "N*m (torque the clamp rule is sized for)",
    "load_torque_Nm": "N*m (commanded load, scenario only)", "primary_pressure_Pa": "Pa (commanded)",
    "secondary_pressure_Pa": "Pa (commanded)", "thrust_ratio_feedforward": "- (F_p / F_s, steady state)",
    "thrust_ratio_command": "- (F_p / F_s commanded)", "integrator": "- (PI integral term, thrust-ratio units)",
    "primary_radius_m": "m (used by the clamp rule)", "saturated": "0/1 (pressure or rate limit active)",
    "scenario_time_s": "s", "scenario_active": "0/1",
}


# ---- time ----------------------------------------------------------------------------------
def stamp_ns(t: float) -> int:
    """Simulated time [s] -> integer nanoseconds (nearest)."""
    return int(round(float(t) * NS_PER_S))


def stamp(t: float) -> Time:
    """Simulated time [s] -> ``builtin_interfaces/Time``."""
    ns = stamp_ns(t)
    if ns < 0:
        raise ValueError(f"stamps must be >= 0, got t = {t}")
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def stamp_to_ns(s: Time) -> int:
    return int(s.sec) * NS_PER_S + int(s.nanosec)


def seconds(s: Time) -> float:
    """``builtin_interfaces/Time`` -> seconds (float)."""
    return int(s.sec) + int(s.nanosec) * 1e-9


def header(t: float, frame_id: str = FRAME_ID) -> Header:
    return Header(stamp=stamp(t), frame_id=frame_id)


def clock_msg(t: float) -> Clock:
    return Clock(clock=stamp(t))


def ready_msg(t: float) -> Header:
    """``cmd/ready`` for the control period starting at simulated time ``t``."""
    return header(t)


# ---- scalars -------------------------------------------------------------------------------
def float64_msg(value: float) -> Float64:
    return Float64(data=float(value))


def actuators_msg(primary_torque_Nm: float, load_torque_Nm: float, primary_pressure_Pa: float,
                  secondary_pressure_Pa: float):
    """``cmd/actuators``: the four commands of one period (``topics.ACTUATOR_ORDER``), the dim label naming them."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
    from .topics import ACTUATOR_ORDER
    return Float64MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(
        label=",".join(ACTUATOR_ORDER), size=len(ACTUATOR_ORDER), stride=len(ACTUATOR_ORDER))]),
        data=[float(primary_torque_Nm), float(load_torque_Nm), float(primary_pressure_Pa), float(secondary_pressure_Pa)])


def pressure_msg(pressure_Pa: float, t: float = 0.0, variance: float = 0.0) -> FluidPressure:
    return FluidPressure(header=header(t), fluid_pressure=float(pressure_Pa), variance=float(variance))


# ---- PointCloud2 helpers -------------------------------------------------------------------
def _fields(names: Sequence[str]) -> list[PointField]:
    return [PointField(name=n, offset=8 * i, datatype=PointField.FLOAT64, count=1) for i, n in enumerate(names)]


_ELEMENT_POINT_FIELDS = _fields(ELEMENT_FIELDS)
_DTYPES = {PointField.INT8: "i1", PointField.UINT8: "u1", PointField.INT16: "i2", PointField.UINT16: "u2",
           PointField.INT32: "i4", PointField.UINT32: "u4", PointField.FLOAT32: "f4", PointField.FLOAT64: "f8"}


def cloud_array(msg: PointCloud2) -> np.ndarray:
    """The points of any PointCloud2 as a structured array (a copy), fields by name and offset."""
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        if f.datatype not in _DTYPES:
            raise ValueError(f"PointCloud2 field {f.name!r} has unknown datatype {f.datatype}")
        names.append(f.name)
        formats.append((endian + _DTYPES[f.datatype], (f.count,)) if f.count > 1 else endian + _DTYPES[f.datatype])
        offsets.append(f.offset)
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step})
    n = msg.width * msg.height
    buf = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    if msg.row_step * msg.height != len(buf) or msg.point_step * msg.width > msg.row_step:
        raise ValueError(f"PointCloud2 data has {len(buf)} bytes, expected {msg.row_step * msg.height}")
    if msg.height == 1:
        return np.frombuffer(buf, dtype=dt, count=n).copy()
    rows = [np.frombuffer(buf[r * msg.row_step:], dtype=dt, count=msg.width) for r in range(msg.height)]
    return np.concatenate(rows)


def _check_names(arr: np.ndarray, want: Sequence[str], what: str) -> None:
    missing = [f for f in want if f not in (arr.dtype.names or ())]
    if missing:
        raise ValueError(f"{what}: PointCloud2 lacks field(s) {', '.join(missing)}")


# ---- chain/elements ------------------------------------------------------------------------
@dataclass
class ChainElements:
    """``chain/elements`` at simulated time ``t``: ``points`` is an (N,) array of ``ELEMENT_DTYPE``."""

    t: float
    points: np.ndarray

    @classmethod
    def empty(cls, n: int, t: float = 0.0) -> "ChainElements":
        return cls(t, np.zeros(n, dtype=ELEMENT_DTYPE))

    @property
    def n(self) -> int:
        return len(self.points)

    def column(self, name: str) -> np.ndarray:
        return self.points[name]


def elements_to_msg(el: ChainElements, frame_id: str = FRAME_ID) -> PointCloud2:
    """One point per element, FLOAT64 fields ``ELEMENT_FIELDS``, little-endian, dense, height 1."""
    pts = el.points
    if pts.dtype != ELEMENT_DTYPE:
        raise TypeError(f"points must have ELEMENT_DTYPE, got {pts.dtype}")
    n = len(pts)
    return PointCloud2(header=header(el.t, frame_id), height=1, width=n, fields=_ELEMENT_POINT_FIELDS,
                       is_bigendian=False, point_step=ELEMENT_DTYPE.itemsize, row_step=ELEMENT_DTYPE.itemsize * n,
                       data=np.ascontiguousarray(pts).tobytes(), is_dense=True)


def elements_from_msg(msg: PointCloud2) -> ChainElements:
    arr = cloud_array(msg)
    _check_names(arr, ELEMENT_FIELDS, "chain/elements")
    out = np.zeros(len(arr), dtype=ELEMENT_DTYPE)
    for f in ELEMENT_FIELDS:
        out[f] = arr[f]
    return ChainElements(seconds(msg.header.stamp), out)


# ---- one-record clouds: status, tcu/status -------------------------------------------------
@dataclass
class Record:
    """A stamped record of named scalars (``status``, ``tcu/status``)."""

    t: float
    values: dict[str, float] = field(default_factory=dict)

    def __getitem__(self, key: str) -> float:
        return self.values[key]


_RECORD_FIELD_CACHE: dict[tuple[str, ...], list[PointField]] = {}


def record_to_msg(rec: Record, names: Sequence[str], frame_id: str = FRAME_ID) -> PointCloud2:
    """A one-point PointCloud2 with one FLOAT64 field per name, in the order of ``names``.

    Every name must be in ``rec.values``; a value that is not finite is written as 0.0,
    so no non-finite number ever goes on the wire (the unit tables say what 0 means).
    """
    names = tuple(names)
    missing = [n for n in names if n not in rec.values]
    if missing:
        raise KeyError(f"record lacks field(s) {', '.join(missing)}")
    vals = np.array([rec.values[n] for n in names], dtype="<f8")
    vals[~np.isfinite(vals)] = 0.0
    flds = _RECORD_FIELD_CACHE.get(names)
    if flds is None:
        flds = _RECORD_FIELD_CACHE[names] = _fields(names)
    return PointCloud2(header=header(rec.t, frame_id), height=1, width=1, fields=flds, is_bigendian=False,
                       point_step=8 * len(names), row_step=8 * len(names), data=vals.tobytes(), is_dense=True)


def record_from_msg(msg: PointCloud2, names: Sequence[str] | None = None) -> Record:
    """Read a one-record cloud; ``names`` (optional) are required to be present."""
    arr = cloud_array(msg)
    if len(arr) != 1:
        raise ValueError(f"a record cloud has exactly one point, this one has {len(arr)}")
    if names is not None:
        _check_names(arr, names, "record")
    return Record(seconds(msg.header.stamp), {n: float(arr[n][0]) for n in arr.dtype.names})


def status_to_msg(rec: Record) -> PointCloud2:
    return record_to_msg(rec, STATUS_FIELDS)


def status_from_msg(msg: PointCloud2) -> Record:
    return record_from_msg(msg, STATUS_FIELDS)


def tcu_status_to_msg(rec: Record) -> PointCloud2:
    return record_to_msg(rec, TCU_STATUS_FIELDS)


def tcu_status_from_msg(msg: PointCloud2) -> Record:
    return record_from_msg(msg, TCU_STATUS_FIELDS)


# ---- chain/poses ---------------------------------------------------------------------------
def poses_to_msg(poses: np.ndarray, t: float, msg: PoseArray | None = None, frame_id: str = FRAME_ID) -> PoseArray:
    """(N, 3) x [m], y [m], theta [rad] -> PoseArray (z = 0, yaw = theta).

    Pass a message this function made as ``msg`` to refill its N poses in place (no per-element
    allocation on a publisher's hot path; it must not be in use by another thread).
    """
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3), got {p.shape}")
    n = len(p)
    if msg is None or len(msg.poses) != n:
        msg = PoseArray(poses=[Pose() for _ in range(n)])
    msg.header = header(t, frame_id)
    half = 0.5 * p[:, 2]
    cols = zip(p[:, 0].tolist(), p[:, 1].tolist(), np.sin(half).tolist(), np.cos(half).tolist())
    # z, q.x and q.y stay 0 from construction (a planar model): only four fields change per pose
    for pose, (x, y, qz, qw) in zip(msg.poses, cols):
        pos, q = pose.position, pose.orientation
        pos.x = x
        pos.y = y
        q.z = qz
        q.w = qw
    return msg


def poses_from_msg(msg: PoseArray) -> np.ndarray:
    """PoseArray -> (N, 3) x, y, yaw (the yaw of a z-axis rotation quaternion)."""
    out = np.empty((len(msg.poses), 3))
    for i, pose in enumerate(msg.poses):
        q = pose.orientation
        out[i, 0] = pose.position.x
        out[i, 1] = pose.position.y
        out[i, 2] = 2.0 * math.atan2(q.z, q.w)
    return out


# ---- pulleys/joint_states ------------------------------------------------------------------
@dataclass
class PulleyStates:
    """Primary and secondary pulley at ``t``: angle [rad], speed [rad/s] drive-positive, chain torque [N m]."""

    t: float
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def joint_states_to_msg(ps: PulleyStates, frame_id: str = FRAME_ID) -> JointState:
    return JointState(header=header(ps.t, frame_id), name=list(PULLEY_JOINT_NAMES),
                      position=[float(v) for v in ps.position], velocity=[float(v) for v in ps.velocity],
                      effort=[float(v) for v in ps.effort])


def joint_states_from_msg(msg: JointState) -> PulleyStates:
    idx = []
    for name in PULLEY_JOINT_NAMES:
        if name not in msg.name:
            raise ValueError(f"joint_states lacks joint {name!r}")
        idx.append(list(msg.name).index(name))
    pos, vel, eff = (np.asarray(a, dtype=float) for a in (msg.position, msg.velocity, msg.effort))
    return PulleyStates(seconds(msg.header.stamp), pos[idx], vel[idx], eff[idx])


def values_finite(values: Mapping[str, float]) -> bool:
    return all(math.isfinite(v) for v in values.values())


# ---- /diagnostics --------------------------------------------------------------------------
def diagnostic_values(msg, name: str | None = None) -> dict[str, str] | None:
    """``{key: value}`` of the plant's DiagnosticStatus in a DiagnosticArray (None if absent),
    with the status ``level`` (int) under ``"level"`` and its message under ``"message"``."""
    from .topics import DIAGNOSTIC_NAME
    want = name or DIAGNOSTIC_NAME
    for st in msg.status:
        if st.name == want:
            d: dict = {kv.key: kv.value for kv in st.values}
            d["level"] = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
            d["message"] = st.message
            return d
    return None


# ---- pre-serialized fast path --------------------------------------------------------------
class Serialized:
    """A message of fixed layout serialized once (CDR); each ``fill`` patches the stamp and the
    payload blocks in place and returns bytes for ``Publisher.publish`` (rclpy publishes them raw).

    Publishing a Python message converts every nested field on each call (31 PointFields of a
    status record, 75 Poses of a PoseArray); the template path writes a few byte ranges instead.
    ``msg`` must hold distinct marker values in each block; the round-trip tests check that the bytes
    deserialize to the message the plain converters build.
    """

    def __init__(self, msg, blocks: Sequence[bytes], stamped: bool = True):
        from rclpy.serialization import serialize_message
        self._buf = bytearray(serialize_message(msg))
        if self._buf[:2] != b"\x00\x01":
            raise ValueError("pre-serialized path needs little-endian CDR")
        self._stamped = stamped
        self._blocks: list[tuple[int, int]] = []
        for raw in blocks:
            i = self._buf.find(raw)
            if i < 0 or self._buf.find(raw, i + 1) >= 0:
                raise ValueError("marker block not found exactly once in the serialized template")
            self._blocks.append((i, len(raw)))

    def fill(self, t: float | None, *blocks: bytes) -> bytes:
        if self._stamped:
            ns = stamp_ns(t)
            struct.pack_into("<II", self._buf, 4, (ns // NS_PER_S) & 0xFFFFFFFF, ns % NS_PER_S)
        for (i, n), raw in zip(self._blocks, blocks):
            if len(raw) != n:
                raise ValueError(f"block of {len(raw)} bytes where the layout has {n}")
            self._buf[i:i + n] = raw
        return bytes(self._buf)


def _markers(n: int, seed: int) -> np.ndarray:
    return (np.arange(n, dtype="<f8") + 1.0) * (math.pi * 1e-3) + seed * 1e3 + 0.123456789


class RecordSerializer:
    """Bytes of ``record_to_msg`` for a fixed field list (status, tcu/status)."""

    def __init__(self, names: Sequence[str], frame_id: str = FRAME_ID):
        self.names = tuple(names)
        mk = _markers(len(self.names), 1)
        msg = record_to_msg(Record(0.0, dict(zip(self.names, mk.tolist()))), self.names, frame_id)
        self._s = Serialized(msg, [mk.tobytes()])

    def to_bytes(self, t: float, values: Mapping[str, float]) -> bytes:
        return self.array_to_bytes(t, np.array([values[n] for n in self.names], dtype="<f8"))

    def array_to_bytes(self, t: float, values: np.ndarray) -> bytes:
        """The same from the values in field order (float64, ``len(names)``; non-finite ones go out as 0)."""
        v = np.asarray(values, dtype="<f8")
        if v.shape != (len(self.names),):
            raise ValueError(f"{v.shape} values for {len(self.names)} fields")
        if not np.isfinite(v).all():
            v = np.where(np.isfinite(v), v, 0.0)
        return self._s.fill(t, v.tobytes())


class ActuatorsSerializer:
    """Bytes of ``actuators_msg`` (``cmd/actuators``, unstamped)."""

    def __init__(self):
        mk = _markers(4, 7)
        self._s = Serialized(actuators_msg(*mk.tolist()), [mk.tobytes()], stamped=False)

    def to_bytes(self, primary_torque_Nm: float, load_torque_Nm: float, primary_pressure_Pa: float,
                 secondary_pressure_Pa: float) -> bytes:
        return self._s.fill(None, np.array([primary_torque_Nm, load_torque_Nm, primary_pressure_Pa,
                                            secondary_pressure_Pa], dtype="<f8").tobytes())


class ElementsSerializer:
    """Bytes of ``elements_to_msg`` for N elements."""

    def __init__(self, n: int, frame_id: str = FRAME_ID):
        el = ChainElements.empty(n)
        el.points.view("<f8")[:] = _markers(n * len(ELEMENT_FIELDS), 2)
        self._s = Serialized(elements_to_msg(el, frame_id), [el.points.tobytes()])

    def to_bytes(self, el: ChainElements) -> bytes:
        return self._s.fill(el.t, np.ascontiguousarray(el.points).tobytes())


class JointStatesSerializer:
    """Bytes of ``joint_states_to_msg``."""

    def __init__(self, frame_id: str = FRAME_ID):
        m = [_markers(2, s) for s in (3, 4, 5)]
        msg = joint_states_to_msg(PulleyStates(0.0, *m), frame_id)
        self._s = Serialized(msg, [a.tobytes() for a in m])

    def to_bytes(self, ps: PulleyStates) -> bytes:
        return self.arrays_to_bytes(ps.t, ps.position, ps.velocity, ps.effort)

    def arrays_to_bytes(self, t: float, position, velocity, effort) -> bytes:
        """The same from the three (2,) arrays (float64), without a ``PulleyStates``."""
        return self._s.fill(t, *(np.ascontiguousarray(a, dtype="<f8").tobytes() for a in (position, velocity, effort)))


class PosesSerializer:
    """Bytes of ``poses_to_msg`` for N elements (planar: z = 0, yaw about z)."""

    def __init__(self, n: int, frame_id: str = FRAME_ID):
        block = _markers(7 * n, 6).reshape(n, 7)
        msg = PoseArray(header=header(0.0, frame_id), poses=[Pose() for _ in range(n)])
        for pose, r in zip(msg.poses, block.tolist()):
            pose.position.x, pose.position.y, pose.position.z = r[0], r[1], r[2]
            q = pose.orientation
            q.x, q.y, q.z, q.w = r[3], r[4], r[5], r[6]
        self._s = Serialized(msg, [block.tobytes()])
        self._block = np.zeros((n, 7), dtype="<f8")

    def to_bytes(self, poses: np.ndarray, t: float) -> bytes:
        b = self._block
        b[:, 0] = poses[:, 0]
        b[:, 1] = poses[:, 1]
        half = 0.5 * poses[:, 2]
        b[:, 5] = np.sin(half)
        b[:, 6] = np.cos(half)
        return self._s.fill(t, b.tobytes())


class Float64Serializer:
    def __init__(self):
        mk = _markers(1, 7)
        self._s = Serialized(Float64(data=float(mk[0])), [mk.tobytes()], stamped=False)

    def to_bytes(self, value: float) -> bytes:
        return self._s.fill(None, np.array([value], dtype="<f8").tobytes())


class ClockSerializer:
    def __init__(self):
        self._s = Serialized(clock_msg(1.0), [], stamped=True)

    def to_bytes(self, t: float) -> bytes:
        return self._s.fill(t)
