"""Parameter specifications of the cvt_sim nodes, without ROS: the table a node declares from, its ranges
and checks, and the error a refused start-up raises (``runtime.declare`` turns a spec into a typed ROS
parameter with a descriptor; :mod:`cvt_sim.ros.runtime` re-exports these names)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable


class StartupError(Exception):
    """A parameter or configuration problem found before the node starts working."""


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: name, default, description; ``check`` returns an error text or None.

    ``range``: ``(min, max)`` (inclusive) of a number, or a function of the values declared before it
    returning one; it becomes the descriptor's ``FloatingPointRange`` / ``IntegerRange`` (``ros2 param
    describe`` shows it, rclpy enforces it) and is checked at start-up with the parameter's name.
    """

    name: str
    default: Any
    description: str
    check: Callable[[Any], str | None] | None = None
    read_only: bool = False
    type_name: str | None = None     # 'string_array' / 'double_array' for defaults that are empty
    range: tuple[float, float] | Callable[[dict], tuple[float, float]] | None = None
    range_note: str = ""             # why the range is what it is (appended to a refusal)

    def bounds(self, declared: dict) -> tuple[float, float] | None:
        return self.range(declared) if callable(self.range) else self.range

    @property
    def is_double(self) -> bool:
        return isinstance(self.default, float) or self.type_name == "double_array" or (
            isinstance(self.default, list) and bool(self.default) and all(isinstance(x, float) for x in self.default))


def range_error(spec: ParamSpec, value: Any, declared: dict) -> str | None:
    """The range check of ``spec`` (None when in range or without one)."""
    b = spec.bounds(declared)
    if b is None or isinstance(value, (list, str, bool)):
        return None
    lo, hi = b
    note = f" ({spec.range_note})" if spec.range_note else ""
    return None if lo <= value <= hi else f"must lie in [{lo:g}, {hi:g}]{note}"


def as_double(value: Any) -> Any:
    """An integer (or integer array) given for a double parameter, as float: ``rate_status:=500``."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return float(value)
    if isinstance(value, (list, tuple)) and value and all(isinstance(x, int) and not isinstance(x, bool)
                                                         for x in value):
        return [float(x) for x in value]
    return value


def params_file_spec() -> "ParamSpec":
    """``params_file``: the parameter file the launch file loads, passed again by name so that a missing
    one stops the node (``ros2 launch`` only warns about a ``<param from>`` it cannot read)."""
    return ParamSpec("params_file", "", "parameter file this node was started with (launch argument params; "
                     "checked to exist: '' = none)", lambda v: None if v == "" or Path(v).is_file() else
                     f"parameter file {v} does not exist (launch argument params)", read_only=True)


# ---- small checks shared by the nodes -------------------------------------------------------
def one_of(*allowed: str) -> Callable[[Any], str | None]:
    return lambda v: None if v in allowed else f"must be one of {', '.join(allowed)}"


def positive(v: Any) -> str | None:
    return None if isinstance(v, (int, float)) and v > 0 and v == v and v != float("inf") else "must be > 0 and finite"


def non_negative(v: Any) -> str | None:
    return None if isinstance(v, (int, float)) and v >= 0 and v != float("inf") else "must be >= 0 and finite"


def interval(v: Any) -> str | None:
    try:
        lo, hi = (float(x) for x in v)
    except (TypeError, ValueError):
        return "must be [min, max]"
    if not (lo == lo and hi == hi and lo < hi):
        return "must be [min, max] with min < max"
    return None
