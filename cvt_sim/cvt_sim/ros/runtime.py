"""What every cvt_sim ROS executable shares: start-up errors, signals, parameter reading.

A node refuses bad parameters at start-up with one line ``<node>: error: ...`` and exit
status 2 (no traceback); SIGINT and SIGTERM end it cleanly with exit status 0.
"""
from __future__ import annotations

import signal
import sys
import threading
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Sequence

EXIT_USAGE = 2


class StartupError(Exception):
    """A parameter or configuration problem found before the node starts working."""


def quiet_rosidl_import() -> None:
    """``rosidl_generator_py`` imports ``lark``, which imports the deprecated ``sre_parse``:
    silence that one third-party warning so that ``-W error`` runs stay clean."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="module 'sre_.*' is deprecated", category=DeprecationWarning)
        try:
            import rosidl_generator_py  # noqa: F401
        except ImportError:
            pass


class StopFlag:
    """Set by SIGINT / SIGTERM; the node's loop polls it and shuts down in order."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: int | None = None

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def _handler(self, signum, frame) -> None:
        self.signal = signum
        self.event.set()

    def __bool__(self) -> bool:
        return self.event.is_set()


def start_ros(args: list[str]) -> StopFlag:
    """The nodes' common start: our own SIGINT / SIGTERM handling (a stop flag the loop polls), then
    ``rclpy.init`` without rclpy's signal handlers."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    stop = StopFlag()
    stop.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    return stop


def shutdown_ros(executor, node) -> None:
    """The nodes' common end, in order: the executor, the node, the rclpy context (each only if it exists)."""
    import rclpy
    if executor is not None:
        executor.shutdown(timeout_sec=1.0)
    if node is not None:
        node.destroy_node()
    if rclpy.ok():
        rclpy.try_shutdown()


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: name, default, description; ``check`` returns an error text or None."""

    name: str
    default: Any
    description: str
    check: Callable[[Any], str | None] | None = None
    read_only: bool = False
    type_name: str | None = None     # 'string_array' / 'double_array' for defaults that are empty


def declare(node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node``, refuse unknown or mistyped overrides, return the values.

    Raises :class:`StartupError` naming the parameter.
    """
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    known = {s.name for s in specs} | {"use_sim_time", "start_type_description_service"}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise StartupError(f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(s.name for s in specs)}")
    values: dict[str, Any] = {}
    for s in specs:
        desc = ParameterDescriptor(description=s.description, read_only=s.read_only)
        default = s.default
        if s.type_name == "string_array" and not default:
            default = Parameter.Type.STRING_ARRAY
        elif s.type_name == "double_array" and not default:
            default = Parameter.Type.DOUBLE_ARRAY
        try:
            p = node.declare_parameter(s.name, default, desc)
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise StartupError(f"parameter {s.name!r}: {_short(exc)}") from None
        v = p.value
        if v is None and s.type_name in ("string_array", "double_array"):
            v = []
        if isinstance(v, (tuple,)) or type(v).__name__ == "array":
            v = list(v)
        err = s.check(v) if s.check else None
        if err:
            raise StartupError(f"parameter {s.name!r} = {v!r}: {err}")
        values[s.name] = v
    return values


def _short(exc: Exception) -> str:
    return " ".join(str(exc).split())


def report_startup_error(prog: str, msg: str) -> int:
    print(f"{prog}: error: {msg}", file=sys.stderr, flush=True)
    return EXIT_USAGE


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
