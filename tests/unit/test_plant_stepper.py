"""The plant's stepping loop without ROS: a stand-in outlet, the real simulator, each mode's contract."""
from __future__ import annotations

import threading


from cvt_sim.model import ChainModel, Inputs
from cvt_sim.ros.plant.settings import specs
from cvt_sim.ros.plant.stepper import Built, Plant, stamp_ns
from cvt_sim.ros.runtime import StopFlag
from cvt_sim.simulate import Simulator

PERIOD = 1e-3
STEPS = 40                 # 40 x 25 us: well inside the linear-implicit limit of the settled physical set
JOIN_S = 120.0             # wall bound of a loop thread on a loaded machine (never what a test asserts)


class Log:
    def __init__(self):
        self.lines = []

    def info(self, m):
        self.lines.append(("info", m))

    def warning(self, m):
        self.lines.append(("warning", m))

    def error(self, m):
        self.lines.append(("error", m))


class Outlet:
    """Records the tick of every publication; stops the loop after ``stop_at`` ticks."""

    def __init__(self, plant: Plant, stop_at: int):
        self.plant, self.stop_at, self.ticks, self.diags = plant, stop_at, [], 0

    def publish(self):
        self.ticks.append((self.plant.k, self.plant.sim.state.t, self.plant.sim.inputs.primary_torque_Nm))
        if self.plant.k >= self.stop_at:
            self.plant.stop.event.set()

    def diagnostics(self, force):
        self.diags += 1

    def handoff(self):
        pass


def _plant(settled_physical, **over) -> Plant:
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "linear_implicit_2d",
                    PERIOD / STEPS)
    p = {s.name: s.default for s in specs()}
    p.update({"mode": "fast", **over})
    inputs = sim.inputs.copy()
    return Plant(Built(cfg, sim, STEPS, st.copy(), inputs, False), p, StopFlag(), Log())


def _run(plant: Plant, stop_at: int) -> Outlet:
    out = Outlet(plant, stop_at)
    th = threading.Thread(target=plant.run, args=(out,), daemon=True)
    th.start()
    return out, th


def test_fast_mode_publishes_every_tick_on_the_simulated_time_grid_and_applies_commands(settled_physical):
    pl = _plant(settled_physical)
    assert pl.offer("primary_torque", 7.0)
    assert not pl.offer("primary_torque", 1e9)                    # out of range: the 7 holds
    out, th = _run(pl, 20)
    th.join(JOIN_S)
    assert not th.is_alive()
    ks = [k for k, _, _ in out.ticks]
    assert ks == list(range(len(ks))) and ks[-1] == 20
    assert all(stamp_ns(t) == k * 1_000_000 for k, t, _ in out.ticks)
    assert all(tq == 7.0 for k, _, tq in out.ticks if k >= 1)        # applied from the first period on
    assert pl.commands.counts.rejected_out_of_range == 1


def test_lockstep_advances_only_on_the_ready_of_the_current_period_and_reset_goes_back(settled_physical):
    pl = _plant(settled_physical, mode="lockstep", ready_timeout=60.0)
    out, th = _run(pl, 3)
    for k in range(3):
        want = k * 1_000_000
        # a ready for another period does not move it
        pl.on_ready(want + 1_000_000)
        th.join(0.2)
        assert pl.k == k
        pl.on_ready(want)
        end = threading.Event()
        for _ in range(int(JOIN_S / 0.01)):
            if pl.k == k + 1 or end.wait(0.01):
                break
        assert pl.k == k + 1
    th.join(JOIN_S)
    assert not th.is_alive()
    # a reset (requested from another thread) puts the settled state back at tick 0
    pl.stop.event.clear()
    out2, th2 = _run(pl, 10**9)
    assert pl.request_reset(JOIN_S)
    assert pl.k == 0 and pl.sim.state.t == 0.0
    pl.stop.event.set()
    pl.ready_event.set()
    th2.join(JOIN_S)
    assert not th2.is_alive()


def test_a_diverging_model_is_a_fault_not_a_dead_loop(settled_physical):
    import math
    pl = _plant(settled_physical)
    pl.sim.state.y[0] = math.nan
    out, th = _run(pl, 10**9)
    for _ in range(int(JOIN_S / 0.01)):
        if pl.fault:
            break
        threading.Event().wait(0.01)
    pl.stop.event.set()
    th.join(JOIN_S)
    assert pl.fault and any(lvl == "error" for lvl, _ in pl.log.lines)


def test_the_loop_takes_the_commands_itself_before_each_period(settled_physical):
    """``Plant.take_commands`` (sim_node: its polled subscriptions) runs at each period's start, before the
    commands are applied: a command it offers there acts from that period on."""
    pl = _plant(settled_physical)
    calls = []

    def take() -> int:
        calls.append(pl.k)
        if pl.k == 3:
            pl.offer("primary_torque", 4.0)
            return 1
        return 0
    pl.take_commands = take
    out, th = _run(pl, 8)
    th.join(JOIN_S)
    assert not th.is_alive()
    assert calls[:8] == list(range(8))                              # once a period, before its advance
    assert [tq for k, _, tq in out.ticks if k >= 4] == [4.0] * (len(out.ticks) - 4)
    assert all(tq != 4.0 for k, _, tq in out.ticks if k < 4)


SETUP_S = 0.12             # a start-up action longer than the re-anchor threshold (50 periods of 1 ms)


def test_realtime_starts_its_clock_after_the_start_up_actions(settled_physical):
    """``on_start`` (the node's scheduling set-up: gc freeze, pinning, mlockall) runs before the first period is
    stepped; the wall time it takes is no lateness of the plant, so the first period is not late by it (it was:
    one re-anchor at every start with ``lock_memory``, and its lateness in the largest lateness)."""
    import time
    pl = _plant(settled_physical, mode="realtime")
    out, th = _run_with_start(pl, 30, lambda: time.sleep(SETUP_S))
    th.join(JOIN_S)
    assert not th.is_alive()
    assert pl.pacer.late.reanchors == 0, "the start-up actions' wall time was counted as the plant's lateness"
    assert pl.pacer.late.max_lateness_s < SETUP_S / 2


def _run_with_start(plant: Plant, stop_at: int, on_start):
    out = Outlet(plant, stop_at)
    th = threading.Thread(target=plant.run, args=(out, on_start), daemon=True)
    th.start()
    return out, th
