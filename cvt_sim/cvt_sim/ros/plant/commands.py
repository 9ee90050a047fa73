"""Commands to the plant: the range check, the latest valid value of each, staleness and the safe action.

Contract (``cvt_msgs_py`` / docs "ROS 2"): a command that is NaN, infinite or outside the configured
limits is rejected -- the previous value stays, one warning per burst, a count in diagnostics.  Commands
older than ``command_timeout`` of simulated time trigger the safe action, but only once commands have
flowed: a plant that nobody has commanded yet (at start, after a reset) is in its initial state, not
in a fault.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

COMMANDS = ("primary_torque", "load_torque", "primary_pressure", "secondary_pressure")
REJECT_BURST_GAP_S = 1.0       # a rejection after this long without one starts a new burst (one warning each)
STALE_EPS_S = 1e-12            # simulated-time comparison slack of the timeout


def check_command(name: str, value: float, limits: tuple[float, float], limit_param: str = "") -> str | None:
    """Why ``value`` for command ``name`` is refused (None: accepted).  ``limits``: inclusive ``[lo, hi]``."""
    lo, hi = limits
    if not math.isfinite(value):
        return f"rejected {name} = {value} (not finite); the previous value holds"
    if not lo <= value <= hi:
        where = f", parameter {limit_param}" if limit_param else ""
        return f"rejected {name} = {value:g} (outside [{lo:g}, {hi:g}]{where}); the previous value holds"
    return None


@dataclass
class Slot:
    """Latest valid value of one command and the simulated time it arrived."""

    value: float | None = None
    t_arrival: float | None = None


@dataclass
class CommandCounts:
    received: int = 0
    rejected_nonfinite: int = 0
    rejected_out_of_range: int = 0
    rejected_malformed: int = 0          # cmd/actuators messages without exactly four values
    stale_events: int = 0

    @property
    def rejected(self) -> int:
        return self.rejected_nonfinite + self.rejected_out_of_range + self.rejected_malformed


@dataclass
class Applied:
    """What :meth:`CommandBook.take` decided for one period."""

    values: dict[str, float | None]
    stale: bool
    became_stale: bool = False
    became_fresh: bool = False
    age_s: float = 0.0


class CommandBook:
    """The commands' latest valid values (written by the executor thread, read by the stepping thread)."""

    def __init__(self, log, burst_gap_s: float = REJECT_BURST_GAP_S):
        self.log = log
        self.lock = threading.Lock()
        self.slots = {n: Slot() for n in COMMANDS}
        self.counts = CommandCounts()
        self.stale = False
        self._burst_last: dict[str, float] = {}
        self._burst_gap_s = burst_gap_s

    def offer(self, name: str, value: float, t_now: float, limits: tuple[float, float], limit_param: str = "") -> bool:
        """A command arrived at simulated time ``t_now``: keep it if valid, else count and warn (per burst)."""
        self.counts.received += 1
        v = float(value)
        why = check_command(name, v, limits, limit_param)
        if why is not None:
            if math.isfinite(v):
                self.counts.rejected_out_of_range += 1
            else:
                self.counts.rejected_nonfinite += 1
            self._warn_burst(name, why)
            return False
        with self.lock:
            s = self.slots[name]
            s.value, s.t_arrival = v, t_now
        return True

    def offer_all(self, values, t_now: float, limits: dict[str, tuple[float, float]],
                  limit_params: dict[str, str]) -> int:
        """``cmd/actuators``: the four commands of one period in ``COMMANDS`` order, each checked like its single
        topic (an invalid value is rejected, the others are taken); a message of another length is rejected
        whole.  The number of values taken."""
        values = list(values)
        if len(values) != len(COMMANDS):
            self.reject_actuators(f"{len(values)} values (expected {len(COMMANDS)}: {', '.join(COMMANDS)})")
            return 0
        return sum(self.offer(n, v, t_now, limits[n], limit_params[n]) for n, v in zip(COMMANDS, values))

    def reject_actuators(self, why: str) -> None:
        """A ``cmd/actuators`` message that carries no four commands (``why``): counted, warned once per burst."""
        self.counts.rejected_malformed += 1
        self._warn_burst("actuators", f"rejected cmd/actuators with {why}; the previous values hold")

    def _warn_burst(self, name: str, msg: str) -> None:
        now = time.monotonic()
        last = self._burst_last.get(name, -math.inf)
        self._burst_last[name] = now
        if now - last > self._burst_gap_s:
            self.log.warning(msg + " (further rejections in this burst are only counted in /diagnostics)")

    def clear(self) -> None:
        """Back to 'never commanded' (a reset)."""
        with self.lock:
            for s in self.slots.values():
                s.value, s.t_arrival = None, None
            self.stale = False

    def take(self, t: float, timeout: float, safe_action: str) -> Applied:
        """The values to apply at simulated time ``t`` (None: not commanded yet, keep the input), after the
        staleness rule: stale when commands have flowed and none arrived for more than ``timeout``."""
        with self.lock:
            arrivals = [s.t_arrival for s in self.slots.values() if s.t_arrival is not None]
            age = t - max(arrivals) if arrivals else 0.0
            stale = bool(arrivals) and timeout > 0 and age > timeout + STALE_EPS_S
            became_stale = stale and not self.stale
            if became_stale:
                self.counts.stale_events += 1
                if safe_action == "zero_torque":
                    for name in ("primary_torque", "load_torque"):
                        self.slots[name].value = 0.0
            out = Applied({k: s.value for k, s in self.slots.items()}, stale, became_stale,
                          self.stale and not stale, age)
            self.stale = stale
        return out


def apply_to_inputs(inputs, values: dict[str, float | None], primary_mode: str, primary_speed: float) -> None:
    """Write the commanded values (those not None) and the drive mode into the core's ``Inputs``."""
    if values["primary_torque"] is not None:
        inputs.primary_torque_Nm = values["primary_torque"]
    if values["load_torque"] is not None:
        inputs.load_torque_Nm = values["load_torque"]
    if values["primary_pressure"] is not None:
        inputs.primary_pressure_Pa = values["primary_pressure"]
    if values["secondary_pressure"] is not None:
        inputs.secondary_pressure_Pa = values["secondary_pressure"]
    inputs.primary_mode = primary_mode
    if primary_speed > 0:
        inputs.primary_speed_rad_per_s = primary_speed


def stale_text(age: float, timeout: float, safe_action: str) -> str:
    what = "torques set to zero, pressures held" if safe_action == "zero_torque" else "every last value held"
    return f"commands stale: none for {age:.3g} s of simulated time (command_timeout {timeout:g} s): {what}"
