"""``sim_node``'s outputs as messages: records -> serialized bytes -> writers, in the contract's order.

* :class:`OutputMessages` -- the serialized messages of one period from the core's compiled records
  (pre-serialized ``cvt_msgs_py`` templates with stamp and payload patched; the bytes equal the plain
  converters', tested);
* :func:`create_output_publishers`, :func:`wanted_mask`, :func:`output_batch` -- the writers by topic bit,
  which of them have a subscriber, and one period's ``(writer, bytes)`` list (shared with the output process);
* :class:`Publisher` -- writes a period's batch at once or on a publisher thread.

Who writes what, when: :mod:`.output_writer`.
"""
from __future__ import annotations

import math
import queue
import threading
import time

import numpy as np

from .plant.records import ELEMENT_CLOUD_COLUMNS, status_fields, StatusFromRecord

# topic bits of a period's mask (and of the output process's H_WANTED)
B_JOINTS, B_RATIO, B_STATUS, B_POSES, B_ELEMENTS, B_CLOCK = (1 << i for i in range(6))
B_CHAIN = B_POSES | B_ELEMENTS
PUBLISH_QUEUE_PERIODS = 50     # publisher thread: at most this many periods' messages wait; a full queue makes
                               # the stepping loop wait (back-pressure: nothing is dropped, a late period is late)
PUBLISH_DRAIN_S = 5.0          # at exit, the publisher thread gets this long to write what is still queued
PUBLISH_BACKOFF_S = 2e-4       # a full publish queue is polled this often


def status_field_names() -> tuple[str, ...]:
    """The fields ``status`` carries: the contract's, then any further field of the core's record."""
    from cvt_msgs_py import convert as C
    from ..simulate import SCALAR_RECORD_FIELDS
    return status_fields(C.STATUS_FIELDS, SCALAR_RECORD_FIELDS)


class OutputMessages:
    """Serialized output messages of the simulator's current state, built from the core's compiled records.

    ``refresh`` takes the scalar record (one compiled call, :meth:`~cvt_sim.simulate.Simulator.fill_record`),
    ``refresh_elements`` the element table (:meth:`~cvt_sim.simulate.Simulator.fill_elements`).
    """

    def __init__(self, sim, frame_id: str, n: int | None = None):
        """From ``sim``'s records (``refresh``), or with ``sim`` None for ``n`` elements from records
        handed over (``load``: the output process)."""
        from cvt_msgs_py import convert as C
        from ..simulate import ELEMENT_RECORD_COLUMNS, SCALAR_RECORD_FIELDS, SCALAR_RECORD_INDEX as RI
        self.sim = sim
        n = sim.model.n if sim is not None else n
        names = status_field_names()
        self.ser_joints = C.JointStatesSerializer(frame_id)
        self.ser_status = C.RecordSerializer(names, frame_id)
        self.ser_elements = C.ElementsSerializer(n, frame_id)
        self.ser_poses = C.PosesSerializer(n, frame_id)
        self.ser_ratio = C.Float64Serializer()
        self.ser_clock = C.ClockSerializer()
        self.rec = np.zeros(len(SCALAR_RECORD_FIELDS))
        self.status_from = StatusFromRecord(names, RI)
        self.r_angle, self.r_speed = RI["pulley_angle_primary_rad"], RI["pulley_speed_primary_rad_per_s"]
        self.r_torque, self.r_ratio = RI["chain_torque_primary_Nm"], RI["ratio_geometric"]
        self.table = np.zeros((n, len(ELEMENT_RECORD_COLUMNS)))
        self.cloud = C.ChainElements.empty(n)
        self._pts = self.cloud.points.view("<f8").reshape(n, len(C.ELEMENT_FIELDS))     # z stays 0
        self._dst = np.array([C.ELEMENT_FIELDS.index(f) for f in ELEMENT_CLOUD_COLUMNS.values()])
        self._src = np.array([ELEMENT_RECORD_COLUMNS.index(c) for c in ELEMENT_CLOUD_COLUMNS])
        self.t = sim.state.t if sim is not None else 0.0

    def load(self, t: float, rec: np.ndarray, table: np.ndarray | None = None) -> None:
        """Take a period's records made elsewhere (``Simulator.fill_record`` / ``fill_elements`` output)."""
        self.t = t
        self.rec[:] = rec
        if table is not None:
            self.table[:] = table
            self._table_to_cloud()

    def refresh(self) -> bool:
        """Take the scalar record of the current state; False when it is not finite (publish nothing)."""
        self.t = self.sim.state.t
        return self.sim.fill_record(self.rec)

    @property
    def ratio(self) -> float:
        return float(self.rec[self.r_ratio])

    def joint_states(self) -> bytes:
        r, a, s, q = self.rec, self.r_angle, self.r_speed, self.r_torque
        return self.ser_joints.arrays_to_bytes(self.t, r[a:a + 2], r[s:s + 2], r[q:q + 2])

    def ratio_bytes(self) -> bytes:
        return self.ser_ratio.to_bytes(self.ratio)

    def status(self) -> bytes:
        return self.ser_status.array_to_bytes(self.t, self.status_from.values(self.rec))

    def refresh_elements(self) -> None:
        self.sim.fill_elements(self.table)
        self._table_to_cloud()

    def _table_to_cloud(self) -> None:
        self._pts[:, self._dst] = self.table[:, self._src]
        self.cloud.t = self.t

    def poses(self) -> bytes:
        return self.ser_poses.to_bytes(self.table[:, 0:3], self.t)

    def elements(self) -> bytes:
        return self.ser_elements.to_bytes(self.cloud)

    def clock(self, t: float) -> bytes:
        return self.ser_clock.to_bytes(t)


def create_output_publishers(node, depth: int) -> dict[int, object]:
    """The plant's output writers on ``node``, by topic bit: the contract's types and QoS, history ``depth``."""
    from geometry_msgs.msg import PoseArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import Float64
    from cvt_msgs_py import topics as T
    q = T.with_depth(T.OUTPUT_QOS, depth)
    return {B_JOINTS: node.create_publisher(JointState, T.PULLEY_JOINT_STATES, q),
            B_RATIO: node.create_publisher(Float64, T.RATIO, q),
            B_STATUS: node.create_publisher(PointCloud2, T.STATUS, q),
            B_POSES: node.create_publisher(PoseArray, T.CHAIN_POSES, q),
            B_ELEMENTS: node.create_publisher(PointCloud2, T.CHAIN_ELEMENTS, q),
            B_CLOCK: node.create_publisher(Clock, T.CLOCK, q)}


def wanted_mask(pubs: dict[int, object]) -> int:
    """The bits of the writers that have a subscriber (a middleware call each)."""
    return sum(b for b, p in pubs.items() if p.get_subscription_count() > 0)


def output_batch(m: OutputMessages, pubs: dict[int, object], mask: int, t: float) -> list:
    """``(writer, bytes)`` of every output in ``mask``, in the contract's order; ``t``: the ``/clock`` stamp."""
    out = []
    if mask & B_JOINTS:
        out.append((pubs[B_JOINTS], m.joint_states()))
    if mask & B_RATIO and math.isfinite(m.ratio):
        out.append((pubs[B_RATIO], m.ratio_bytes()))
    if mask & B_STATUS:
        out.append((pubs[B_STATUS], m.status()))
    if mask & B_POSES:
        out.append((pubs[B_POSES], m.poses()))
    if mask & B_ELEMENTS:
        out.append((pubs[B_ELEMENTS], m.elements()))
    if mask & B_CLOCK:
        out.append((pubs[B_CLOCK], m.clock(t)))
    return out


class Publisher:
    """Writes the messages of each period, in order: on its own thread (``threaded``) or at once.

    At most ``PUBLISH_QUEUE_PERIODS`` batches wait: a full queue makes ``put`` wait, so nothing is dropped
    and a plant that publishes slower than it steps is slowed (and, in realtime, counted late).
    """

    def __init__(self, threaded: bool):
        self.threaded = threaded
        self.wait_s = 0.0                 # stepping-thread time spent waiting for a full queue
        self.error: str | None = None
        if threaded:
            self._q: queue.SimpleQueue = queue.SimpleQueue()      # C-level: a put costs far less than Queue's
            self._thread = threading.Thread(target=self._run, name="ros-publisher", daemon=True)
            self._thread.start()

    def put(self, batch: list) -> None:
        if not batch:
            return
        if not self.threaded:
            self._write(batch)
            return
        if self._q.qsize() >= PUBLISH_QUEUE_PERIODS:
            w = time.monotonic()
            while self._q.qsize() >= PUBLISH_QUEUE_PERIODS and self._thread.is_alive():
                time.sleep(PUBLISH_BACKOFF_S)
            self.wait_s += time.monotonic() - w
        self._q.put(batch)

    def _write(self, batch: list) -> None:
        for pub, msg in batch:
            pub.publish(msg)

    def _run(self) -> None:
        while True:
            batch = self._q.get()
            if batch is None:
                return
            try:
                self._write(batch)
            except Exception as exc:      # a context shut down under us at exit; anything else is reported
                self.error = f"{type(exc).__name__}: {exc}"

    def close(self) -> None:
        """Write what is queued (at most ``PUBLISH_DRAIN_S``), then end the thread."""
        if self.threaded and self._thread.is_alive():
            self._q.put(None)
            self._thread.join(timeout=PUBLISH_DRAIN_S)
