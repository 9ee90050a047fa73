"""The ``/diagnostics`` status of the plant: level, message and values, from the loop's state.

Levels (``diagnostic_msgs/DiagnosticStatus``): OK; WARN for anything a user must know but the plant runs
on (stale commands, a silent lockstep controller, realtime below ``RTF_WARN`` of real time, ...); ERROR
when realtime re-anchored in the window (it fell so far behind that it gave up catching up) and when
stepping stopped on a fault.  The keys are ``cvt_msgs_py.topics.DIAG_KEYS`` (the node publishes them in
that order; a key missing here fails there, tested).
"""
from __future__ import annotations

from dataclasses import dataclass, field

OK, WARN, ERROR = 0, 1, 2      # DiagnosticStatus levels (bytes on the wire)
OUTPUT_LAG_WARN_S = 0.02       # publisher:=process: outputs this far (simulated s) behind the plant in a window: WARN
RTF_WARN = 0.98                # realtime below this fraction of real time over a diagnostics window: WARN
RTF_MIN_WINDOW_S = 0.1         # a shorter window (the first record after a start, pause or reset) is not judged


@dataclass
class Window:
    """What happened since the previous diagnostics record."""

    rtf: float
    reanchors: int
    wall_s: float


@dataclass
class Report:
    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


def window_rtf(t: float, t_prev: float, wall: float, wall_prev: float) -> float:
    span = wall - wall_prev
    return (t - t_prev) / span if span > 0 else 0.0


def assess(mode: str, win: Window, *, stale: bool, safe_action: str, waiting_s: float | None, ready_timeout: float,
           t: float, wrong_types: list[str], dt: float, dt_limit: float, publish_errors: list[str], paused: bool,
           fault: str | None, output_lag_s: float = 0.0) -> tuple[int, str]:
    """The level and message of one diagnostics record."""
    warn, errors = [], []
    msg = "paused (~/pause)" if paused else "running"
    if stale:
        warn.append(f"commands stale (safe action: {safe_action})")
    if waiting_s is not None and waiting_s > ready_timeout:
        warn.append(f"lockstep: no cmd/ready for t = {t:.6f} s for {waiting_s:.1f} s; paused")
    if wrong_types:
        warn.append("publisher(s) of the wrong type on " + ", ".join(wrong_types))
    if dt_limit == dt_limit and dt > dt_limit:
        warn.append(f"dt {dt:.4g} s above the current step limit {dt_limit:.4g} s")
    warn += publish_errors
    if output_lag_s > OUTPUT_LAG_WARN_S:
        warn.append(f"outputs late: the output process ran up to {1e3 * output_lag_s:.0f} ms behind the plant")
    running_realtime = mode == "realtime" and not paused and fault is None
    if running_realtime and win.reanchors > 0:
        errors.append(f"realtime lost: re-anchored {win.reanchors} time(s) in the last {win.wall_s:.1f} s "
                      f"(real-time factor {win.rtf:.3f})")
    elif running_realtime and win.rtf < RTF_WARN and win.wall_s >= RTF_MIN_WINDOW_S:
        warn.append(f"behind real time: real-time factor {win.rtf:.3f} (< {RTF_WARN:g})")
    if fault:
        return ERROR, f"fault: {fault}; stepping stopped, call ~/reset"
    if errors:
        return ERROR, "; ".join(errors + warn)
    if warn:
        return WARN, "; ".join(warn)
    return OK, msg


def flag(v: bool) -> str:
    return "true" if v else "false"
