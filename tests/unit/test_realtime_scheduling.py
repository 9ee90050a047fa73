"""``sim_node``'s real-time scheduling (``cvt_sim.ros.realtime``): pinning, SCHED_FIFO, parameter checks.

Run in a child process: pinning moves every other thread of the process, pytest's included.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from cvt_sim.ros.realtime import check_cpu, check_priority

CHILD = r"""
import json, os, threading, time
from cvt_sim.ros.realtime import Scheduling

class Log:
    def __init__(self): self.warnings = []
    def warning(self, m): self.warnings.append(m)

log = Log()
other = threading.Thread(target=time.sleep, args=(2.0,), daemon=True)
other.start()
out = {}
def stepping():
    s = Scheduling(int(os.environ["CPU"]), int(os.environ["PRIO"]), False, log)
    s.setup()
    out["own_affinity"] = sorted(os.sched_getaffinity(0))
    out["other_affinity"] = sorted(os.sched_getaffinity(other.native_id))
    out["main_affinity"] = sorted(os.sched_getaffinity(threading.main_thread().native_id))
    s.for_mode("realtime")
    out["realtime_policy"] = os.sched_getscheduler(0)
    out["state_realtime"] = s.state
    def worker(released):
        if released:
            s.release_worker()
        key = "released" if released else "inherited"
        out[key + "_affinity"] = sorted(os.sched_getaffinity(0))
        out[key + "_policy"] = os.sched_getscheduler(0)
    for released in (False, True):        # started from the stepping thread in realtime, as the recheck is
        w = threading.Thread(target=worker, args=(released,))
        w.start(); w.join()
    s.for_mode("fast")
    out["fast_policy"] = os.sched_getscheduler(0)
    out["state_fast"] = s.state
t = threading.Thread(target=stepping)
t.start(); t.join()
out["warnings"] = log.warnings
print(json.dumps(out))
"""


def _child(cpu: int, prio: int) -> dict:
    env = dict(os.environ, CPU=str(cpu), PRIO=str(prio))
    r = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="pinning apart needs two CPUs")
def test_stepping_thread_alone_on_its_cpu_and_fifo_only_in_realtime():
    cpus = sorted(os.sched_getaffinity(0))
    cpu = cpus[-1]
    out = _child(cpu, 10)
    assert out["own_affinity"] == [cpu]
    rest = [c for c in cpus if c != cpu]
    assert out["other_affinity"] == rest and out["main_affinity"] == rest
    assert out["fast_policy"] == os.SCHED_OTHER and "SCHED_OTHER" in out["state_fast"]
    if out["warnings"]:                       # an OS that refuses SCHED_FIFO: a warning, normal priority
        assert out["realtime_policy"] == os.SCHED_OTHER and "SCHED_FIFO refused" in out["warnings"][0]
    else:
        assert out["realtime_policy"] == os.SCHED_FIFO and "SCHED_FIFO 10" in out["state_realtime"]
    assert f"cpu {cpu}" in out["state_realtime"]


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="pinning apart needs two CPUs")
def test_a_worker_of_the_stepping_thread_leaves_its_cpu_and_priority():
    """A thread the stepping thread starts inherits its CPU and FIFO priority; ``release_worker`` undoes that
    (left inherited, the step-limit recheck held the stepping thread off its CPU for 65 ms)."""
    cpus = sorted(os.sched_getaffinity(0))
    cpu = cpus[-1]
    out = _child(cpu, 10)
    assert out["inherited_affinity"] == [cpu]                    # what the release is for
    assert out["released_affinity"] == [c for c in cpus if c != cpu]
    assert out["released_policy"] == os.SCHED_OTHER
    if not out["warnings"]:                                      # FIFO granted: the worker inherited it
        assert out["inherited_policy"] == os.SCHED_FIFO


def test_no_pinning_and_no_priority_change_nothing():
    out = _child(-1, 0)
    assert out["own_affinity"] == sorted(os.sched_getaffinity(0))
    assert out["realtime_policy"] == os.SCHED_OTHER and out["warnings"] == []
    assert out["state_fast"] == "SCHED_OTHER, unpinned"


@pytest.mark.parametrize("value, ok", [(-1, True), (0, True), (-2, False), (4096, False), (1.0, False),
                                       (True, False)])
def test_cpu_parameter_check(value, ok):
    assert (check_cpu(value) is None) == ok


@pytest.mark.parametrize("value, ok", [(0, True), (1, True), (99, True), (100, False), (-1, False),
                                       (50.0, False)])
def test_priority_parameter_check(value, ok):
    assert (check_priority(value) is None) == ok


def test_lateness_counts_overruns_their_episodes_and_reanchors():
    from cvt_sim.ros.plant.pacing import count_lateness, Lateness, OVERRUN_JITTER, REANCHOR_PERIODS
    period = 1e-3
    c = Lateness()
    small, over = 0.5 * OVERRUN_JITTER * period, 2 * OVERRUN_JITTER * period
    # early, on time within the jitter, then one stall making three late periods, early, one more late one
    seq = [-1e-4, small, over, over, over, -1e-5, over]
    assert [count_lateness(c, x, period) for x in seq] == [False] * len(seq)
    assert (c.overruns, c.overrun_episodes, c.reanchors) == (4, 2, 0)
    assert c.max_lateness_s == over
    assert count_lateness(c, 1.5 * REANCHOR_PERIODS * period, period)         # too far behind: re-anchor
    assert (c.overruns, c.overrun_episodes, c.reanchors) == (5, 2, 1)        # still the second episode
