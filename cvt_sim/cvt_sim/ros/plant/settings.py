"""``sim_node``'s parameters (types, ranges, read-only flags) and the rules that turn them into periods.

The table :func:`specs` is the one definition: ``runtime.declare`` makes typed ROS parameters with
descriptors from it (``ros2 param describe`` shows the ranges), the node's on-set callback checks a
change against it (:func:`validate`), the post-set callback applies it.
"""
from __future__ import annotations

import math

from ...period import STEP_HEADROOM, steps_per_period  # noqa: F401  (the node's rule is the core's)
from ..realtime import MAX_PRIORITY, check_cpu, check_priority
from .paramspec import interval, non_negative, one_of, params_file_spec, ParamSpec, positive

MODES = ("realtime", "fast", "lockstep")
SAFE_ACTIONS = ("zero_torque", "hold")
PUBLISHERS = ("inline", "thread", "process")
RATE_PARAMS = ("rate_joint_states", "rate_ratio", "rate_status", "rate_chain")
LIMIT_PARAMS = {"primary_torque": "limits.primary_torque", "load_torque": "limits.load_torque",
                "primary_pressure": "limits.primary_pressure", "secondary_pressure": "limits.secondary_pressure"}

RATE_ROUND_REL = 1e-9          # a rate within this of a whole number of periods is not "rounded"
MAX_RATIO = 3.0                # geometric ratios the wrap can hold lie well inside (0, 3]
MAX_DT_S = 1e-3                # no explicit or implicit integrator of the model is stable above this
CONTROL_PERIOD_RANGE_S = (1e-5, 1.0)
TIMEOUT_RANGE_S = (0.0, 3600.0)
MAX_PRIMARY_SPEED = 2000.0     # rad/s (19 000 rpm: above any CVT input)
QOS_DEPTH_RANGE = (1, 100000)
MAX_CPU_ID = 1023              # CPU_SETSIZE - 1 (the machine's own CPUs are checked by check_cpu)


def _methods() -> tuple[str, ...]:
    from ...integrators import INTEGRATORS
    return ("", *INTEGRATORS)


RATE_NOTE = "at most the control rate 1 / control_period: outputs are published at control ticks"


def _rate_range(declared: dict) -> tuple[float, float]:
    return (0.0, 1.0 / declared["control_period"])


def specs() -> list[ParamSpec]:
    return [
        params_file_spec(),
        ParamSpec("config", "physical_involute", "shipped parameter set name or YAML file", read_only=True),
        ParamSpec("overrides", [], "configuration overrides 'section.field=value' (SI), like cvt-sim run --set",
                  read_only=True, type_name="string_array"),
        ParamSpec("ratio", 0.0, "geometric ratio to wrap and settle at (0 = the configuration's; the value in use: "
                  "diagnostics ratio_initial)", non_negative, read_only=True, range=(0.0, MAX_RATIO)),
        ParamSpec("method", "", "integrator ('' = the configuration's; the one in use: diagnostics method)",
                  one_of(*_methods()), read_only=True),
        ParamSpec("dt", 0.0, "step [s]; 0 = the largest step within the stability limit that divides "
                  "control_period (the step in use: diagnostics dt_s)", non_negative, read_only=True,
                  range=(0.0, MAX_DT_S)),
        ParamSpec("control_period", 0.001, "control period [s of simulated time]: commands are applied and "
                  "/clock published once per period", positive, read_only=True, range=CONTROL_PERIOD_RANGE_S),
        ParamSpec("mode", "realtime", "timing mode: realtime, fast or lockstep", one_of(*MODES)),
        ParamSpec("rate_joint_states", 1000.0, "pulleys/joint_states rate [Hz of simulated time], 0 = off; "
                  "rounded to a whole number of control periods", non_negative, range=_rate_range, range_note=RATE_NOTE),
        ParamSpec("rate_ratio", 100.0, "ratio rate [Hz of simulated time], 0 = off; rounded to a whole number "
                  "of control periods", non_negative, range=_rate_range, range_note=RATE_NOTE),
        ParamSpec("rate_status", 1000.0, "status rate [Hz of simulated time], 0 = off; rounded to a whole number "
                  "of control periods", non_negative, range=_rate_range, range_note=RATE_NOTE),
        ParamSpec("rate_chain", 50.0, "chain/poses and chain/elements rate [Hz of simulated time], 0 = off; "
                  "rounded to a whole number of control periods", non_negative, range=_rate_range, range_note=RATE_NOTE),
        ParamSpec("publish_clock", True, "publish /clock (simulated time) once per control period"),
        ParamSpec("primary_mode", "torque", "primary drive: torque (cmd/primary_torque) or speed (held at "
                  "primary_speed by the configuration's PI loop)", one_of("torque", "speed")),
        ParamSpec("primary_speed", 0.0, "primary speed [rad/s] in speed mode (0 = the configuration's)",
                  non_negative, range=(0.0, MAX_PRIMARY_SPEED)),
        ParamSpec("limits.primary_torque", [-500.0, 500.0], "accepted cmd/primary_torque range [N m]", interval),
        ParamSpec("limits.load_torque", [-500.0, 500.0], "accepted cmd/load_torque range [N m]", interval),
        ParamSpec("limits.primary_pressure", [0.0, 1.0e7], "accepted cmd/primary_pressure range [Pa]", interval),
        ParamSpec("limits.secondary_pressure", [0.0, 1.0e7], "accepted cmd/secondary_pressure range [Pa]",
                  interval),
        ParamSpec("command_timeout", 0.5, "commands older than this [s of simulated time] trigger safe_action "
                  "(0 = never; only once commands have flowed)", non_negative, range=TIMEOUT_RANGE_S),
        ParamSpec("safe_action", "zero_torque", "on stale commands: zero_torque (torques to zero, pressures "
                  "held) or hold (keep every last value)", one_of(*SAFE_ACTIONS)),
        ParamSpec("ready_timeout", 1.0, "lockstep: WARN after this long [s, wall clock] without cmd/ready",
                  positive, range=(1e-3, 3600.0)),
        ParamSpec("diagnostics_period", 1.0, "/diagnostics period [s, wall clock]", positive, range=(0.01, 3600.0)),
        ParamSpec("qos_depth", 10, "history depth of the output writers (contract: 10); a subscriber that must "
                  "not lose samples in fast mode may ask for more, e.g. 1000", read_only=True, range=QOS_DEPTH_RANGE),
        ParamSpec("wait_for_subscribers", 0, "before the first period, wait until status has this many subscribers "
                  "(a logger and a controller that must see the run from its start; 0 = start at once)",
                  read_only=True, range=(0, 100)),
        ParamSpec("wait_for_subscribers_timeout", 30.0, "the longest wait for them [s, wall clock]; then a warning "
                  "and the run starts", positive, read_only=True, range=(0.1, 3600.0)),
        ParamSpec("frame_id", "cvt", "frame of poses and clouds (the earth frame, z up)", read_only=True),
        ParamSpec("publisher", "inline", "who writes the outputs: inline (the stepping thread), thread (a publisher "
                  "thread of the node) or process (a child process fed through shared memory)",
                  one_of(*PUBLISHERS), read_only=True),
        ParamSpec("cpu", -1, "run the stepping thread alone on this CPU and every other thread of the node on the "
                  "others (-1 = no pinning)", check_cpu, read_only=True,
                  range=(-1, MAX_CPU_ID)),
        ParamSpec("rt_priority", 0, "SCHED_FIFO priority of the stepping thread in realtime mode (1..99; 0 = normal "
                  "scheduling); the OS may refuse it (a warning, the node runs on)", check_priority, read_only=True,
                  range=(0, MAX_PRIORITY)),
        ParamSpec("lock_memory", False, "mlockall the node's memory (no page faults in a period)", read_only=True),
        ParamSpec("step_limit_recheck", 0.5, "recheck the step limit when a pressure changed by more than this "
                  "fraction since the last check (0 = never)", non_negative, range=(0.0, 100.0)),
    ]


def rate_error(rate: float, period: float) -> str | None:
    if rate > 0 and rate * period > 1.0 + 1e-9:
        return f"{rate:g} Hz is above the control rate {1.0 / period:g} Hz (outputs are published at control ticks)"
    return None


def rate_divisor(rate: float, period: float) -> int:
    """Publish every this many control periods (0 = off): the whole number nearest to the rate's."""
    return 0 if rate <= 0 else max(1, int(round(1.0 / (rate * period))))


def rate_rounding(name: str, rate: float, period: float) -> str | None:
    """A warning text when ``rate`` is not a whole number of control periods (None when it is)."""
    d = rate_divisor(rate, period)
    if d == 0:
        return None
    actual = 1.0 / (d * period)
    if abs(actual - rate) <= RATE_ROUND_REL * rate:
        return None
    return (f"{name} = {rate:g} Hz is not a whole number of control periods ({period:g} s): publishing every "
            f"{d} periods, at {actual:.6g} Hz")


def validate(new: dict, spec_by_name: dict[str, ParamSpec], changed: list[str], period: float) -> str | None:
    """The reason a parameter change is refused (None: accepted); ``new`` holds every value after it."""
    from .paramspec import range_error
    for r in RATE_PARAMS:
        err = rate_error(new[r], period)
        if err:
            return f"{r}: {err}"
    for name in changed:
        s = spec_by_name.get(name)
        if s is None:
            return f"unknown parameter {name!r}"
        v = new[name]
        err = range_error(s, v, {**new, "control_period": period}) or (s.check(v) if s.check else None)
        if err:
            return f"{name} = {v!r}: {err}"
    return None
