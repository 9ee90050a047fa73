"""``sim_node``'s outputs written by a child process (parameter ``publisher:=process``).

The stepping loop spends most of its time outside the core's ``advance`` in the DDS writes (4–6 a period,
each waking a reader) and the Python around them; a thread cannot take them over, because they hold the
GIL the stepping loop needs back after every ``advance``.  Here the stepping loop only copies the core's
compiled records of each period into a ring of slots in shared memory (``OutputRing``, a few µs, no
system call); a child process (``python -m cvt_sim.ros.output_process``, node ``<name>_out`` in the
same namespace, same remaps) builds the very same messages from them (``OutputMessages.load``) and
publishes them, in order, on the contract's topics with the contract's QoS.

Ring protocol (one writer, one reader; x86 and ARM64 both keep a slot's stores before the counter's
when CPython writes them through numpy, and the reader reads the counter before the slot):
``H_WRITE`` counts committed slots (parent), ``H_READ`` published ones (child); the parent waits while
``H_WRITE - H_READ == slots`` (back-pressure: nothing is dropped, a slow reader makes a late period).
Each commit also writes an eventfd the child blocks on when the ring is empty (one system call a
period, instead of the 4–6 DDS writes, each waking a reader).  The child reports which topics have subscribers in ``H_WANTED`` (bit mask, refreshed every
``WANTED_REFRESH_S``), so the parent skips what nobody reads; ``H_READY`` = 1 once its publishers
exist; ``H_STOP`` = 1 asks it to publish what is queued and exit.  It also exits when its parent is
gone.  SIGINT is ignored by the child (a Ctrl-C to the process group stops the parent, which drains
and ends the child); SIGTERM makes it drain and exit.
"""
from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import time

import numpy as np

# header words (int64)
H_WRITE, H_READ, H_STOP, H_WANTED, H_READY, H_PARENT = range(6)
HEADER_WORDS = 8
# topic bits of a slot's mask and of H_WANTED
B_JOINTS, B_RATIO, B_STATUS, B_POSES, B_ELEMENTS, B_CLOCK = (1 << i for i in range(6))
SLOT_T, SLOT_MASK, SLOT_REC = 0, 1, 2          # slot layout: t, mask, scalar record, element table

RING_SLOTS = 64                 # periods that may wait for the writer process (64 ms of outputs at 1 kHz)
WANTED_REFRESH_S = 0.02         # the child refreshes the subscription mask this often (wall)
PARENT_CHECK_S = 0.1            # ... and checks that its parent is alive this often
FULL_BACKOFF_S = 1e-4           # the parent polls a full ring this often
NODE_SUFFIX = "_out"


B_CHAIN = B_POSES | B_ELEMENTS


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


def output_batch(m, pubs: dict[int, object], mask: int, t: float) -> list:
    """``(writer, bytes)`` of every output in ``mask``, in the contract's order, from ``m``
    (:class:`~cvt_sim.ros.sim_node.OutputMessages` holding the period's records); ``t``: the ``/clock`` stamp."""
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


def _layout(n: int, nrec: int, ncols: int) -> tuple[int, int]:
    width = SLOT_REC + nrec + n * ncols
    return width, 8 * (HEADER_WORDS + RING_SLOTS * width)


class OutputRing:
    """The parent's side: the shared ring and the child process that empties it."""

    def __init__(self, n: int, nrec: int, ncols: int, frame_id: str, qos_depth: int, node_name: str,
                 namespace: str, ros_args: list[str]):
        from multiprocessing import shared_memory
        self.n, self.nrec, self.ncols = n, nrec, ncols
        self.width, size = _layout(n, nrec, ncols)
        self.shm = shared_memory.SharedMemory(create=True, size=size)
        self.hdr = np.ndarray((HEADER_WORDS,), np.int64, self.shm.buf, 0)
        self.slots = np.ndarray((RING_SLOTS, self.width), np.float64, self.shm.buf, 8 * HEADER_WORDS)
        self.hdr[:] = 0
        self.hdr[H_PARENT] = os.getpid()
        self.efd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
        self.wait_s = 0.0
        self.error: str | None = None
        cmd = [sys.executable, "-m", "cvt_sim.ros.output_process", self.shm.name, str(n), str(nrec), str(ncols),
               frame_id, str(qos_depth), str(self.efd), "--ros-args", "-r", f"__node:={node_name}{NODE_SUFFIX}", "-r",
               f"__ns:={namespace}", *_without_node_remaps(ros_args)]
        self.proc = subprocess.Popen(cmd, pass_fds=(self.efd,))

    @property
    def ready(self) -> bool:
        return bool(self.hdr[H_READY])

    @property
    def wanted(self) -> int:
        return int(self.hdr[H_WANTED]) if self.ready else 0

    def alive(self) -> bool:
        if self.error is None and self.proc.poll() is not None:
            self.error = f"output process exited with status {self.proc.returncode}"
        return self.error is None

    def cpu_s(self) -> float:
        """CPU time the child has used (user + system), from /proc; NaN where that is not readable."""
        try:
            with open(f"/proc/{self.proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            return float("nan")

    def claim(self) -> np.ndarray | None:
        """The next free slot (waits while the ring is full); None when the child is gone."""
        h = self.hdr
        if h[H_WRITE] - h[H_READ] >= RING_SLOTS:
            w = time.monotonic()
            while h[H_WRITE] - h[H_READ] >= RING_SLOTS:
                if not self.alive():
                    return None
                time.sleep(FULL_BACKOFF_S)
            self.wait_s += time.monotonic() - w
        return self.slots[int(h[H_WRITE]) % RING_SLOTS]

    def commit(self) -> None:
        self.hdr[H_WRITE] += 1
        os.eventfd_write(self.efd, 1)

    def close(self, drain_s: float) -> None:
        """Let the child publish what is queued (at most ``drain_s``), then end it and free the memory."""
        self.hdr[H_STOP] = 1
        os.eventfd_write(self.efd, 1)
        try:
            self.proc.wait(timeout=drain_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.hdr = self.slots = None
        self.shm.close()
        self.shm.unlink()
        os.close(self.efd)


def _without_node_remaps(args: list[str]) -> list[str]:
    """The parent's ROS arguments without its node-name and namespace remaps (the child has its own)."""
    out, skip = [], False
    for i, a in enumerate(args):
        if skip:
            skip = False
            continue
        if a in ("-r", "--remap") and i + 1 < len(args) and args[i + 1].split(":=")[0] in ("__node", "__name",
                                                                                           "__ns"):
            skip = True
            continue
        if a == "--ros-args":
            continue
        out.append(a)
    return out


def ros_args_of(argv: list[str]) -> list[str]:
    """The ``--ros-args ... [--]`` sections of a command line."""
    out, inside = [], False
    for a in argv[1:]:
        if a == "--ros-args":
            inside = True
            continue
        if a == "--":
            inside = False
            continue
        if inside:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    shm_name, n, nrec, ncols, frame_id, depth, efd = argv[1], *map(int, argv[2:5]), argv[5], int(argv[6]), int(argv[7])
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stop = {"term": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("term", True))
    from multiprocessing import resource_tracker, shared_memory
    shm = shared_memory.SharedMemory(name=shm_name)
    try:                                       # the parent owns (and unlinks) the segment
        resource_tracker.unregister(shm._name, "shared_memory")
    except Exception:
        pass
    width, _ = _layout(n, nrec, ncols)
    hdr = np.ndarray((HEADER_WORDS,), np.int64, shm.buf, 0)
    slots = np.ndarray((RING_SLOTS, width), np.float64, shm.buf, 8 * HEADER_WORDS)
    parent = int(hdr[H_PARENT])

    from .runtime import quiet_rosidl_import
    quiet_rosidl_import()
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from .runtime import shutdown_ros
    from .sim_node import OutputMessages

    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)     # SIGINT / SIGTERM: see above
    node = rclpy.create_node("sim_node" + NODE_SUFFIX)
    pubs = create_output_publishers(node, depth)
    m = OutputMessages(None, frame_id, n=n)
    rec_end = SLOT_REC + nrec
    hdr[H_READY] = 1
    next_wanted = next_parent = 0.0
    s = None
    try:
        while True:
            now = time.monotonic()
            if now >= next_wanted:
                next_wanted = now + WANTED_REFRESH_S
                hdr[H_WANTED] = wanted_mask(pubs)
            if now >= next_parent:
                next_parent = now + PARENT_CHECK_S
                if os.getppid() != parent:      # the plant is gone (killed): nothing more will come
                    break
            r = int(hdr[H_READ])
            if r >= int(hdr[H_WRITE]):
                if hdr[H_STOP] or stop["term"]:
                    break
                select.select([efd], [], [], WANTED_REFRESH_S)      # until the next commit (or a refresh)
                try:
                    os.eventfd_read(efd)
                except BlockingIOError:
                    pass
                continue
            s = slots[r % RING_SLOTS]
            mask = int(s[SLOT_MASK])
            t = float(s[SLOT_T])
            m.load(t, s[SLOT_REC:rec_end], s[rec_end:].reshape(n, ncols) if mask & B_CHAIN else None)
            for pub, msg in output_batch(m, pubs, mask, t):
                pub.publish(msg)
            hdr[H_READ] = r + 1
    finally:
        shutdown_ros(None, node)
        del hdr, slots, s                       # views of the segment: closing needs them gone
        shm.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
