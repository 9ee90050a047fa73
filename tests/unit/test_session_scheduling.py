"""The main job's real-time scheduling of the plant (``cvt-sim session``, realtime mode): the HIL recipe."""
from __future__ import annotations

from cvt_sim.ros.session import realtime_overrides, SESSION_RT_PRIORITY


def test_realtime_mode_gets_the_recipe_on_the_last_cpu():
    got = realtime_overrides("realtime", cpus={0, 1, 2, 3})
    assert got == ["publisher:=process", "cpu:=3", f"rt_priority:={SESSION_RT_PRIORITY}", "lock_memory:=true"]
    assert "cpu:=5" in realtime_overrides("realtime", cpus={2, 5})      # the affinity mask's last, not the count


def test_no_recipe_outside_realtime_or_on_one_cpu():
    assert realtime_overrides("fast", cpus={0, 1}) == []
    assert realtime_overrides("lockstep", cpus={0, 1}) == []
    assert realtime_overrides("realtime", cpus={0}) == []    # pinned FIFO on the only core would starve the others


def test_the_default_mask_is_this_process_affinity():
    import os
    cpus = sorted(os.sched_getaffinity(0))
    got = realtime_overrides("realtime")
    assert got == ([] if len(cpus) < 2 else realtime_overrides("realtime", cpus=cpus))
