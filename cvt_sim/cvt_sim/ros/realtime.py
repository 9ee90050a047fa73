"""Real-time scheduling of ``sim_node``'s stepping thread (parameters ``cpu``, ``rt_priority``, ``lock_memory``).

What a real-time ROS 2 process does on Linux, with the standard library only:

* ``cpu``: the stepping thread runs alone on that core; every other thread of the process
  (ROS executor, DDS receive and event threads, publisher) is moved to the other cores, and
  threads they start inherit that.  Other processes (a controller, a logger) are not touched:
  give them the other cores with ``taskset`` if they must not share.
* ``rt_priority``: ``SCHED_FIFO`` at that priority for the stepping thread while the node is in
  ``realtime`` mode (back to ``SCHED_OTHER`` in ``fast`` and ``lockstep``, where it never sleeps).
  A FIFO thread is not preempted by ordinary threads and has no timer slack, so its wake-up at
  each period's deadline is not delayed by the rest of the machine.
* ``lock_memory``: ``mlockall`` (current and future pages): no page fault in a period.
* a worker thread that the stepping thread starts (the step-limit recheck) inherits its CPU and its
  ``SCHED_FIFO`` priority; :meth:`Scheduling.release_worker`, called first in the worker, gives it normal
  scheduling on the other cores.  Left as inherited, a FIFO worker of equal priority on the stepping CPU
  runs to its end before the stepping thread gets the CPU back (measured: 39 + 26 ms for one recheck).

The operating system may refuse a priority or the memory lock (``CAP_SYS_NICE`` /
``CAP_IPC_LOCK``, or ``rtprio`` / ``memlock`` in ``/etc/security/limits.conf``): the node then
logs a warning and runs on at normal priority; diagnostics report what is in force.
"""
from __future__ import annotations

import ctypes
import errno
import os
import threading

MCL_CURRENT, MCL_FUTURE = 1, 2          # <sys/mman.h>
MAX_PRIORITY = 99                       # SCHED_FIFO priorities are 1..99 on Linux


def check_cpu(v) -> str | None:
    if not isinstance(v, int) or isinstance(v, bool):
        return "must be an integer (-1 = no pinning)"
    if v == -1:
        return None
    allowed = sorted(os.sched_getaffinity(0))
    if v not in allowed:
        return f"{v} is not one of this process's CPUs {allowed} (-1 = no pinning)"
    return None


def check_priority(v) -> str | None:
    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= MAX_PRIORITY:
        return f"must be an integer in [0, {MAX_PRIORITY}] (0 = normal scheduling)"
    return None


class Scheduling:
    """Pinning, priority and memory lock of the calling (stepping) thread; ``state`` says what holds."""

    def __init__(self, cpu: int, priority: int, lock_memory: bool, log):
        self.cpu, self.priority, self.lock_memory, self.log = cpu, priority, lock_memory, log
        self.pinned = False
        self.fifo = False
        self.memory_locked = False
        self.moved_threads = 0
        self._tid: int | None = None
        self._others: set[int] | None = None

    def setup(self, other_pids=()) -> None:
        """Call once from the stepping thread, after every other thread of the process has started;
        ``other_pids``: helper processes of the node (the output process) that go with the other threads."""
        self._tid = threading.get_native_id()
        if self.cpu >= 0:
            self._pin(other_pids)
        if self.lock_memory:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
                self.memory_locked = True
            else:
                self.log.warning(f"lock_memory: mlockall refused ({os.strerror(ctypes.get_errno())}); "
                                 "pages may fault in a period (needs CAP_IPC_LOCK or a memlock limit)")

    def _pin(self, other_pids=()) -> None:
        allowed = os.sched_getaffinity(0)
        others = allowed - {self.cpu} or allowed          # one CPU only: everything shares it
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        for pid in other_pids:
            try:
                tids += [int(t) for t in os.listdir(f"/proc/{pid}/task")]
            except FileNotFoundError:
                pass
        for tid in tids:
            if tid == self._tid:
                continue
            try:
                os.sched_setaffinity(tid, others)
                self.moved_threads += 1
            except (ProcessLookupError, PermissionError):      # a thread that just ended; a foreign policy
                pass
        os.sched_setaffinity(0, {self.cpu})
        self._others = others
        self.pinned = True

    def release_worker(self) -> None:
        """Call first in a thread the stepping thread starts: ``SCHED_OTHER``, and the other CPUs when pinned.

        A new thread inherits its creator's policy, priority and CPU mask (Linux), so without this a worker of
        the pinned FIFO stepping thread would share its CPU at its priority.  Best effort: a refusal leaves
        the worker as it is."""
        try:
            if os.sched_getscheduler(0) != os.SCHED_OTHER:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            if self._others is not None:
                os.sched_setaffinity(0, self._others)
        except OSError:
            pass

    def for_mode(self, mode: str) -> None:
        """``SCHED_FIFO`` while ``mode`` is realtime and a priority is set; ``SCHED_OTHER`` otherwise."""
        want = self.priority > 0 and mode == "realtime"
        if want == self.fifo:
            return
        try:
            if want:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
            else:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            self.fifo = want
        except OSError as exc:
            if want:
                why = "not permitted" if exc.errno == errno.EPERM else exc.strerror
                self.log.warning(f"rt_priority {self.priority}: SCHED_FIFO refused ({why}; needs CAP_SYS_NICE or "
                                 "an rtprio limit); running at normal priority")
                self.priority = 0           # asked once, not at every mode change

    @property
    def state(self) -> str:
        parts = [f"SCHED_FIFO {self.priority}" if self.fifo else "SCHED_OTHER"]
        parts.append(f"cpu {self.cpu} ({self.moved_threads} other threads moved off)" if self.pinned else "unpinned")
        if self.memory_locked:
            parts.append("memory locked")
        return ", ".join(parts)
