"""Realtime pacing: deadlines on the wall clock, lateness, overruns, their episodes and re-anchoring."""
from __future__ import annotations

import time
from dataclasses import dataclass

OVERRUN_JITTER = 0.2           # a realtime period counts as overrun when it ends later than its deadline by more
                               # than this fraction of a period (the wake-up jitter of a sleeping thread)
REANCHOR_PERIODS = 50          # further behind than this many periods: stop catching up, run on from now


@dataclass
class Lateness:
    """Counts of the realtime loop's late periods."""

    overruns: int = 0
    overrun_episodes: int = 0      # runs of consecutive overrun periods (one stall makes many late periods)
    in_overrun: bool = False
    reanchors: int = 0
    max_lateness_s: float = 0.0


def count_lateness(c: Lateness, late: float, period: float) -> bool:
    """Count one realtime period that ended ``late`` seconds after its deadline (negative: early) into
    ``c``: overruns (later than ``OVERRUN_JITTER`` periods), their episodes (runs of consecutive overruns)
    and the largest lateness.  True when the loop is to re-anchor (further behind than
    ``REANCHOR_PERIODS``), which is counted too."""
    if late < 0:
        c.in_overrun = False
        return False
    c.max_lateness_s = max(c.max_lateness_s, late)
    over = late > OVERRUN_JITTER * period
    if over:
        c.overruns += 1
        c.overrun_episodes += not c.in_overrun
    c.in_overrun = over
    if late > REANCHOR_PERIODS * period:
        c.reanchors += 1
        return True
    return False


class Pacer:
    """Simulated time follows the wall clock from an anchor (``anchor`` after a pause, reset, mode change)."""

    def __init__(self, period: float, clock=time.monotonic):
        self.period = period
        self.clock = clock
        self.late = Lateness()
        self._wall0 = 0.0
        self._t0 = 0.0

    def anchor(self, t: float) -> None:
        self._wall0, self._t0 = self.clock(), t

    def after_period(self, t: float) -> float:
        """Account the period that ended at simulated time ``t``; the seconds to sleep (0: none)."""
        late = self.clock() - (self._wall0 + (t - self._t0))
        if count_lateness(self.late, late, self.period):
            self.anchor(t)
            return 0.0
        return -late if late < 0 else 0.0
