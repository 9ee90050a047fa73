"""The plant's command rules, ROS-free: the range check, the latest valid value, staleness, the safe action."""
from __future__ import annotations

import math

import pytest

from cvt_sim.ros.plant.commands import apply_to_inputs, check_command, CommandBook

LIMITS = (-500.0, 500.0)


class Log:
    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def warning(self, m):
        self.lines.append(("warning", m))

    def info(self, m):
        self.lines.append(("info", m))


@pytest.mark.parametrize("value", [0.0, 10.0, -500.0, 500.0, 499.999])
def test_a_command_inside_the_limits_is_accepted(value):
    assert check_command("primary_torque", value, LIMITS) is None


@pytest.mark.parametrize("value,why", [(500.0001, "outside [-500, 500]"), (-1e6, "outside"), (math.nan, "not finite"),
                                       (math.inf, "not finite"), (-math.inf, "not finite")])
def test_a_command_outside_the_limits_or_not_finite_is_refused_with_its_reason(value, why):
    r = check_command("primary_torque", value, LIMITS, "limits.primary_torque")
    assert r is not None and why in r and "primary_torque" in r
    if math.isfinite(value):
        assert "limits.primary_torque" in r


def test_the_book_keeps_valid_values_counts_rejections_and_warns_once_per_burst():
    log = Log()
    b = CommandBook(log)
    assert b.offer("primary_torque", 2.0, 0.1, LIMITS)
    for v in (math.nan, 1e6, -1e6):
        assert not b.offer("primary_torque", v, 0.2, LIMITS)
    c = b.counts
    assert (c.received, c.rejected_nonfinite, c.rejected_out_of_range, c.rejected) == (4, 1, 2, 3)
    assert sum(1 for lvl, _ in log.lines if lvl == "warning") == 1          # one burst, one warning
    a = b.take(0.3, timeout=0.5, safe_action="zero_torque")
    assert a.values["primary_torque"] == 2.0 and not a.stale


def test_no_stale_warning_before_any_command_has_arrived():
    b = CommandBook(Log())
    for t in (0.0, 0.6, 5.0, 100.0):
        a = b.take(t, timeout=0.5, safe_action="zero_torque")
        assert not a.stale and not a.became_stale
    assert b.counts.stale_events == 0


def test_stale_after_commands_flowed_then_the_safe_action_then_fresh_again():
    b = CommandBook(Log())
    b.offer("primary_torque", 4.0, 1.0, LIMITS)
    b.offer("primary_pressure", 2e6, 1.0, (0.0, 1e7))
    assert not b.take(1.5, 0.5, "zero_torque").stale                  # exactly the timeout: not yet
    a = b.take(1.6, 0.5, "zero_torque")
    assert a.stale and a.became_stale and b.counts.stale_events == 1
    assert a.values["primary_torque"] == 0.0 and a.values["primary_pressure"] == 2e6     # torques zero, pressures held
    assert not b.take(1.7, 0.5, "zero_torque").became_stale                 # one event per episode
    b.offer("primary_torque", 3.0, 1.8, LIMITS)
    a = b.take(1.8, 0.5, "zero_torque")
    assert not a.stale and a.became_fresh and a.values["primary_torque"] == 3.0


def test_hold_keeps_every_value_and_a_timeout_of_zero_never_goes_stale():
    b = CommandBook(Log())
    b.offer("load_torque", 7.0, 0.0, LIMITS)
    assert b.take(1.0, 0.5, "hold").values["load_torque"] == 7.0
    b2 = CommandBook(Log())
    b2.offer("load_torque", 7.0, 0.0, LIMITS)
    assert not b2.take(1e6, 0.0, "zero_torque").stale


def test_a_reset_forgets_the_commands_so_nothing_is_stale_after_it():
    b = CommandBook(Log())
    b.offer("primary_torque", 4.0, 1.0, LIMITS)
    b.clear()
    a = b.take(10.0, 0.5, "zero_torque")
    assert not a.stale and a.values["primary_torque"] is None


def test_apply_writes_only_commanded_values():
    from cvt_sim.model import Inputs
    inp = Inputs()
    inp.primary_pressure_Pa = 1e6
    apply_to_inputs(inp, {"primary_torque": 5.0, "load_torque": None, "primary_pressure": None,
                          "secondary_pressure": 2e6}, "torque", 0.0)
    assert (inp.primary_torque_Nm, inp.load_torque_Nm, inp.primary_pressure_Pa, inp.secondary_pressure_Pa) == \
        (5.0, 0.0, 1e6, 2e6)


def test_actuators_carry_the_four_commands_each_checked_like_its_topic():
    limits = {"primary_torque": LIMITS, "load_torque": LIMITS, "primary_pressure": (0.0, 1e7),
              "secondary_pressure": (0.0, 1e7)}
    names = {n: f"limits.{n}" for n in limits}
    b = CommandBook(Log())
    assert b.offer_all([5.0, 1.0, 2e6, 3e6], 0.1, limits, names) == 4
    assert b.offer_all([6.0, math.nan, -1.0, 4e6], 0.2, limits, names) == 2          # NaN and < 0 rejected
    v = b.take(0.2, 0.5, "zero_torque").values
    assert v == {"primary_torque": 6.0, "load_torque": 1.0, "primary_pressure": 2e6, "secondary_pressure": 4e6}
    assert b.offer_all([1.0, 2.0, 3.0], 0.3, limits, names) == 0                   # not four values: whole
    c = b.counts
    assert (c.rejected_nonfinite, c.rejected_out_of_range, c.rejected_malformed, c.rejected) == (1, 1, 1, 3)


def test_unreadable_actuators_bytes_are_counted_malformed_and_warned_once_per_burst():
    log = Log()
    b = CommandBook(log)
    b.reject_actuators("bytes that are no readable message (not a Float64MultiArray message (3 bytes))")
    b.reject_actuators("bytes that are no readable message (not a Float64MultiArray message (3 bytes))")
    assert (b.counts.rejected_malformed, b.counts.rejected) == (2, 2)
    warned = [m for k, m in log.lines if k == "warning"]
    assert len(warned) == 1 and warned[0].startswith("rejected cmd/actuators with bytes that are no readable message")
    assert all(s.value is None for s in b.slots.values())                    # nothing taken
