"""The main job's real-time scheduling of the plant (``cvt-sim session``, realtime mode): the HIL recipe."""
from __future__ import annotations

from cvt_sim.ros.session import realtime_overrides, SESSION_RT_PRIORITY


def test_realtime_mode_gets_the_recipe_on_the_last_cpu():
    got = realtime_overrides("realtime", cpus={0, 1, 2, 3}, memlock_unlimited=True)
    assert got == ["publisher:=process", "cpu:=3", f"rt_priority:={SESSION_RT_PRIORITY}", "lock_memory:=true"]
    assert "cpu:=5" in realtime_overrides("realtime", cpus={2, 5})      # the affinity mask's last, not the count


def test_memory_is_locked_only_under_an_unlimited_memlock_limit():
    # a finite limit the process fits at start would make a later allocation fail under mlockall's future pages
    got = realtime_overrides("realtime", cpus={0, 1}, memlock_unlimited=False)
    assert got == ["publisher:=process", "cpu:=1", f"rt_priority:={SESSION_RT_PRIORITY}"]


def test_no_recipe_outside_realtime_or_on_one_cpu():
    assert realtime_overrides("fast", cpus={0, 1}) == []
    assert realtime_overrides("lockstep", cpus={0, 1}) == []
    assert realtime_overrides("realtime", cpus={0}) == []    # pinned FIFO on the only core would starve the others


def test_the_defaults_read_this_process():
    import os
    import resource
    from cvt_sim.ros.session import _has_capability, CAP_IPC_LOCK
    cpus = sorted(os.sched_getaffinity(0))
    unlimited = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0] == resource.RLIM_INFINITY or _has_capability(CAP_IPC_LOCK)
    want = [] if len(cpus) < 2 else realtime_overrides("realtime", cpus=cpus, memlock_unlimited=unlimited)
    assert realtime_overrides("realtime") == want


def test_capability_bits_are_read_from_the_status_file(tmp_path):
    from cvt_sim.ros.session import _has_capability, CAP_IPC_LOCK
    f = tmp_path / "status"
    f.write_text("Name:\tpython\nCapInh:\t0000000000000000\nCapEff:\t0000000000004000\n")
    assert _has_capability(CAP_IPC_LOCK, str(f)) is True          # 0x4000 = bit 14
    assert _has_capability(0, str(f)) is False
    assert _has_capability(CAP_IPC_LOCK, str(tmp_path / "missing")) is False
