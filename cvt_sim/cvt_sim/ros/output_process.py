"""``sim_node``'s outputs written by a child process (parameter ``publisher:=process``).

The stepping loop spends most of its time outside the core's ``advance`` in the DDS writes (4–6 a period,
each waking a reader) and the Python around them; a thread cannot take them over, because they hold the
GIL the stepping loop needs back after every ``advance``.  Here the stepping loop only copies the core's
compiled records of each period into a ring of slots in shared memory (``OutputRing``, a few µs, no
system call); a child process (``python -m cvt_sim.ros.output_process``, node ``<name>_out`` in the
same namespace, same remaps) builds the very same messages from them (``OutputMessages.load``) and
publishes them, in order, on the contract's topics with the contract's QoS.

Ring protocol (one writer, one reader).  The counts that order the two sides go through the kernel, never
through the shared memory: each commit writes 1 to an eventfd (parent -> child) and each published slot
writes 1 to a second eventfd (child -> parent).  ``eventfd_read`` returns the sum written since the last
read, so the child learns how many slots are committed and the parent how many are free from system
calls, which order memory on every architecture (x86 and ARM64 alike: a slot's stores happen before the
commit's write, the child's loads after its read; the same for a freed slot).  Plain stores to shared
memory carry no such order on ARM64, so no decision rests on them.  The parent keeps its own counts
(written, freed) and waits while ``written - freed == slots`` (back-pressure: nothing is dropped, a slow
reader makes a late period); it reads the free count then and every ``BACKLOG_SAMPLE`` commits (below).
The child blocks on the commit eventfd when it has nothing to publish (one system call a period, instead
of the 4-6 DDS writes, each waking a reader).

The ring is deep (``RING_SLOTS``, half a second of periods at 1 kHz): a DDS write in the child may block for
a few hundred ms (measured on the 2-core development VM: one ``pulleys/joint_states`` write held the child
333 ms, in about one main-job run in five), and a shallow ring then stopped the plant, which re-anchored its
clock.  With the deep ring the plant keeps time and the outputs are late instead; the parent reads the free
count every ``BACKLOG_SAMPLE`` commits and measures how far the child is behind (``backlog_max_s``,
``take_backlog_peak``: simulated time between the newest committed slot and the oldest unpublished one),
which ``sim_node``'s diagnostics report (``output_backlog_max_s``, a WARN above ``OUTPUT_LAG_WARN_S``).

Header words (informational, either order is harmless): ``H_WANTED`` the topics with subscribers (bit
mask, refreshed every ``WANTED_REFRESH_S`` by the child, so the parent skips what nobody reads),
``H_READY`` = 1 once the child's publishers exist, ``H_PARENT`` the parent's pid (the child exits when
its parent is gone).  SIGINT is ignored by the child (a Ctrl-C to the process group stops the parent,
which drains and ends the child); SIGTERM (the parent's close) makes it publish what is committed and exit.
"""
from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time

import numpy as np

from .messages import B_CHAIN, create_output_publishers, output_batch, wanted_mask

# header words (int64)
H_WANTED, H_READY, H_PARENT = range(3)
HEADER_WORDS = 8
SLOT_T, SLOT_MASK, SLOT_REC = 0, 1, 2          # slot layout: t, mask, scalar record, element table

RING_SLOTS = 512                # periods that may wait for the writer process (0.5 s of outputs at 1 kHz, 4.8 MB
                                # for the 75-element chain): outlasts the 0.27-0.33 s DDS write stalls measured
BACKLOG_SAMPLE = 8              # the parent reads the free count (one system call) every this many commits
WANTED_REFRESH_S = 0.02         # the child refreshes the subscription mask this often (wall)
PARENT_CHECK_S = 0.1            # ... and checks that its parent is alive this often
FULL_BACKOFF_S = 1e-4           # the parent polls a full ring this often
NODE_SUFFIX = "_out"



def _layout(n: int, nrec: int, ncols: int, slots: int = RING_SLOTS) -> tuple[int, int]:
    width = SLOT_REC + nrec + n * ncols
    return width, 8 * (HEADER_WORDS + slots * width)


class RingWriter:
    """The writer's side of the ring: shared memory, the two eventfds, the writer's own counts."""

    def __init__(self, n: int, nrec: int, ncols: int, slots: int = RING_SLOTS):
        from multiprocessing import shared_memory
        self.n, self.nrec, self.ncols, self.nslots = n, nrec, ncols, slots
        self.width, size = _layout(n, nrec, ncols, slots)
        self.shm = shared_memory.SharedMemory(create=True, size=size)
        self.hdr = np.ndarray((HEADER_WORDS,), np.int64, self.shm.buf, 0)
        self.slots = np.ndarray((slots, self.width), np.float64, self.shm.buf, 8 * HEADER_WORDS)
        self.hdr[:] = 0
        self.hdr[H_PARENT] = os.getpid()
        self.efd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)          # commits: writer -> reader
        self.efd_free = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)     # published slots: reader -> writer
        self.written = 0
        self.freed = 0
        self.wait_s = 0.0
        self.backlog_max_s = 0.0        # the child's largest lag behind the commits (simulated s), since start
        self._backlog_peak_s = 0.0      # ... since the last take_backlog_peak()

    def args(self) -> list[str]:
        """What a reader needs: segment name, sizes and both descriptors (passed to it with ``pass_fds``)."""
        return [self.shm.name, str(self.n), str(self.nrec), str(self.ncols), str(self.nslots), str(self.efd),
                str(self.efd_free)]

    def _read_freed(self) -> None:
        try:
            self.freed += os.eventfd_read(self.efd_free)
        except BlockingIOError:
            pass

    def claim(self, alive=lambda: True) -> np.ndarray | None:
        """The next free slot (waits while the ring is full); None when ``alive()`` says the reader is gone."""
        if self.written - self.freed >= self.nslots:
            w = time.monotonic()
            while True:
                self._read_freed()
                if self.written - self.freed < self.nslots:
                    break
                if not alive():
                    return None
                time.sleep(FULL_BACKOFF_S)
            self.wait_s += time.monotonic() - w
        return self.slots[self.written % self.nslots]

    def commit(self) -> None:
        self.written += 1
        os.eventfd_write(self.efd, 1)
        if self.written % BACKLOG_SAMPLE == 0:
            self._read_freed()
            if self.written - self.freed > 1:      # the oldest unpublished slot is the reader's, read-only
                n = self.nslots
                lag = float(self.slots[(self.written - 1) % n, SLOT_T] - self.slots[self.freed % n, SLOT_T])
                if lag > self._backlog_peak_s:
                    self._backlog_peak_s = lag
                    self.backlog_max_s = max(self.backlog_max_s, lag)

    def take_backlog_peak(self) -> float:
        """The child's largest lag (simulated s) since the last call."""
        peak, self._backlog_peak_s = self._backlog_peak_s, 0.0
        return peak

    def close(self) -> None:
        self.hdr = self.slots = None
        self.shm.close()
        self.shm.unlink()
        os.close(self.efd)
        os.close(self.efd_free)


class RingReader:
    """The reader's side: attach to the segment, take committed slots in order, free them."""

    def __init__(self, argv: list[str]):
        from multiprocessing import resource_tracker, shared_memory
        name, n, nrec, ncols, nslots, efd, efd_free = argv[0], *map(int, argv[1:7])
        self.n, self.nrec, self.ncols, self.nslots, self.efd, self.efd_free = n, nrec, ncols, nslots, efd, efd_free
        self.shm = shared_memory.SharedMemory(name=name)
        try:                                       # the writer owns (and unlinks) the segment
            resource_tracker.unregister(self.shm._name, "shared_memory")
        except Exception:
            pass
        width, _ = _layout(n, nrec, ncols, nslots)
        self.hdr = np.ndarray((HEADER_WORDS,), np.int64, self.shm.buf, 0)
        self.slots = np.ndarray((nslots, width), np.float64, self.shm.buf, 8 * HEADER_WORDS)
        self.read = 0
        self.available = 0                         # committed, not yet read (from the commit eventfd)

    def poll(self, timeout: float) -> int:
        """Slots committed and not yet read, waiting up to ``timeout`` for one when there is none."""
        if self.available == 0 and timeout > 0:
            select.select([self.efd], [], [], timeout)
        try:
            self.available += os.eventfd_read(self.efd)
        except BlockingIOError:
            pass
        return self.available

    def slot(self) -> np.ndarray:
        return self.slots[self.read % self.nslots]

    def release(self) -> None:
        """The current slot is published: the writer may reuse it."""
        self.read += 1
        self.available -= 1
        os.eventfd_write(self.efd_free, 1)

    def close(self) -> None:
        self.hdr = self.slots = None
        self.shm.close()


class OutputRing(RingWriter):
    """The parent's side: the shared ring and the child process that empties it."""

    def __init__(self, n: int, nrec: int, ncols: int, frame_id: str, qos_depth: int, node_name: str,
                 namespace: str, ros_args: list[str]):
        super().__init__(n, nrec, ncols)
        self.error: str | None = None
        # the child's own name and namespace first (rcl applies the first matching remap rule), then the
        # parent's command line as it is (its ROS arguments; the child removes them with remove_ros_args)
        cmd = [sys.executable, "-m", "cvt_sim.ros.output_process", *self.args(), frame_id, str(qos_depth),
               "--ros-args", "-r", f"__node:={node_name}{NODE_SUFFIX}", "-r", f"__ns:={namespace}", "--", *ros_args]
        self.proc = subprocess.Popen(cmd, pass_fds=(self.efd, self.efd_free))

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
        from .runtime import process_cpu_s
        return process_cpu_s(self.proc.pid)

    def claim(self) -> np.ndarray | None:
        return super().claim(self.alive)

    def close(self, drain_s: float) -> None:
        """Let the child publish what is committed (at most ``drain_s``), then end it and free the memory."""
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=drain_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        super().close()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stop = {"term": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("term", True))
    from rclpy.utilities import remove_ros_args
    own = remove_ros_args(argv)[1:]
    ring = RingReader(own[:7])
    frame_id, depth = own[7], int(own[8])
    n, nrec, ncols = ring.n, ring.nrec, ring.ncols
    parent = int(ring.hdr[H_PARENT])

    from .runtime import quiet_rosidl_import
    quiet_rosidl_import()
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from .messages import OutputMessages
    from .runtime import shutdown_ros

    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)     # SIGINT / SIGTERM: see above
    node = rclpy.create_node("sim_node" + NODE_SUFFIX)
    pubs = create_output_publishers(node, depth)
    m = OutputMessages(None, frame_id, n=n)
    rec_end = SLOT_REC + nrec
    ring.hdr[H_READY] = 1
    next_wanted = next_parent = 0.0
    s = None
    try:
        while True:
            now = time.monotonic()
            if now >= next_wanted:
                next_wanted = now + WANTED_REFRESH_S
                ring.hdr[H_WANTED] = wanted_mask(pubs)
            if now >= next_parent:
                next_parent = now + PARENT_CHECK_S
                if os.getppid() != parent:      # the plant is gone (killed): nothing more will come
                    break
            term = stop["term"]                 # read before polling: every commit before the signal is seen
            if ring.poll(0.0 if term else WANTED_REFRESH_S) == 0:
                if term:
                    break
                continue
            s = ring.slot()
            mask = int(s[SLOT_MASK])
            t = float(s[SLOT_T])
            m.load(t, s[SLOT_REC:rec_end], s[rec_end:].reshape(n, ncols) if mask & B_CHAIN else None)
            for pub, msg in output_batch(m, pubs, mask, t):
                pub.publish(msg)
            ring.release()
    finally:
        shutdown_ros(None, node)
        del s                                   # a view of the segment: closing needs it gone
        ring.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
