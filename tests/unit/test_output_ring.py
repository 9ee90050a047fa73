"""The output process's ring, without ROS: a writer here, a reader in another process, the counts that order
them only through the two eventfds (kernel-ordered), a small ring so the writer waits for the reader."""
from __future__ import annotations

import subprocess
import sys
import textwrap


from cvt_sim.ros import output_process as O

SLOTS = 4                # a small ring: the writer fills it many times over and must wait for the reader
COMMITS = 3000
N, NREC, NCOLS = 5, 7, 3

READER = textwrap.dedent("""
    import sys
    import numpy as np
    from cvt_sim.ros.output_process import RingReader
    r = RingReader(sys.argv[1:8])
    bad = 0
    for k in range(int(sys.argv[8])):
        while r.poll(1.0) == 0:
            pass
        s = r.slot()
        bad += int(not np.all(s == float(k)))      # a slot read before its commit or after its reuse
        r.release()
    r.close()
    print(bad, flush=True)
""")


def test_every_slot_is_read_whole_and_in_order_through_a_full_ring():
    w = O.RingWriter(N, NREC, NCOLS, slots=SLOTS)
    try:
        proc = subprocess.Popen([sys.executable, "-c", READER, *w.args(), str(COMMITS)], stdout=subprocess.PIPE,
                                text=True, pass_fds=(w.efd, w.efd_free))
        for k in range(COMMITS):
            slot = w.claim(alive=lambda: proc.poll() is None)
            assert slot is not None, f"reader gone at commit {k}: status {proc.returncode}"
            slot[:] = float(k)
            w.commit()
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0 and out.strip() == "0", out
        assert w.written == COMMITS and w.written - w.freed <= SLOTS
        assert w.wait_s > 0          # the ring was full at times: the free count came back through the eventfd
    finally:
        w.close()


def test_the_ring_decides_nothing_from_shared_memory_counts():
    """The header holds no read/write counters any more (plain stores are not ordered on ARM64)."""
    assert not hasattr(O, "H_WRITE") and not hasattr(O, "H_READ")
    assert (O.H_WANTED, O.H_READY, O.H_PARENT) == (0, 1, 2)


def test_the_writer_measures_how_far_the_reader_is_behind():
    """The lag is the simulated time between the newest commit and the oldest slot not yet published, sampled
    every BACKLOG_SAMPLE commits; it is what sim_node's diagnostics call output_backlog_max_s."""
    import os
    dt = 1e-3
    w = O.RingWriter(N, NREC, NCOLS, slots=4 * O.BACKLOG_SAMPLE)
    try:
        def commit(k):
            w.claim()[O.SLOT_T] = k * dt
            w.commit()
        for k in range(2 * O.BACKLOG_SAMPLE):          # a reader that has published nothing yet
            commit(k)
        behind = (2 * O.BACKLOG_SAMPLE - 1) * dt
        assert abs(w.backlog_max_s - behind) < 1e-12
        assert abs(w.take_backlog_peak() - behind) < 1e-12 and w.take_backlog_peak() == 0.0
        os.eventfd_write(w.efd_free, 2 * O.BACKLOG_SAMPLE)  # the reader catches up; one slot a commit from now on
        for k in range(2 * O.BACKLOG_SAMPLE, 4 * O.BACKLOG_SAMPLE):
            commit(k)
            os.eventfd_write(w.efd_free, 1)
        assert w.take_backlog_peak() == 0.0               # never more than the slot being committed
        assert abs(w.backlog_max_s - behind) < 1e-12     # the largest since start stays
        assert w.wait_s == 0.0                           # the ring was never full
    finally:
        w.close()
