"""What every cvt_sim ROS executable shares: start-up errors, signals, parameter reading, executables.

A node refuses bad parameters at start-up with one line ``<node>: error: ...`` and exit
status 2 (no traceback); SIGINT and SIGTERM end it cleanly with exit status 0, at any moment:
during start-up (imports, compilation, settling) the signal ends the process at once
(:meth:`StopFlag.install`, :func:`run_interruptible`), afterwards the node's loop stops in order.
"""
from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Sequence

from .plant.paramspec import (as_double, interval, non_negative, one_of, params_file_spec, ParamSpec,  # noqa: F401
                              positive, range_error, StartupError)

EXIT_USAGE = 2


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
    """Set by SIGINT / SIGTERM; the node's loop polls it and shuts down in order.

    Until :meth:`started` is called the process is starting up (imports, building the simulator): there
    is nothing to shut down in order yet, and a signal ends the process at once with status 0.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: int | None = None
        self.starting = False

    def install(self, starting: bool = False) -> None:
        self.starting = starting
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def started(self) -> None:
        """From now on a signal only sets the flag (the node's loop then stops in order)."""
        self.starting = False

    def _handler(self, signum, frame) -> None:
        self.signal = signum
        self.event.set()
        if self.starting:
            for f in (sys.stdout, sys.stderr):
                try:
                    f.flush()
                except (OSError, ValueError, RuntimeError):
                    pass
            os._exit(0)

    def __bool__(self) -> bool:
        return self.event.is_set()


def early_stop_flag() -> StopFlag:
    """The first thing a node's ``main`` does: SIGINT / SIGTERM end the start-up at once (status 0)."""
    stop = StopFlag()
    stop.install(starting=True)
    return stop


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments inside the ``--ros-args`` sections of a command line."""
    out, inside = [], False
    for i, a in enumerate(args):
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a == "--params-file" and i + 1 < len(args):
            out.append(args[i + 1])
    return out


def check_params_file(path: str, what: str = "--params-file") -> None:
    """Raise :class:`StartupError` unless ``path`` is a readable YAML mapping (what rcl would choke on)."""
    p = Path(path)
    if not p.is_file():
        raise StartupError(f"{what} {path}: no such file")
    try:
        import yaml
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise StartupError(f"{what} {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise StartupError(f"{what} {path}: not valid YAML ({_short(exc)})") from None
    if not isinstance(doc, dict):
        raise StartupError(f"{what} {path}: expected a mapping of node names to ros__parameters")


def start_ros(args: list[str], stop: StopFlag | None = None) -> StopFlag:
    """The nodes' common start: our own SIGINT / SIGTERM handling (a stop flag the loop polls), the
    parameter files checked, then ``rclpy.init`` without rclpy's signal handlers.  A bad parameter file
    or ROS argument ends the process with one line ``<prog>: error: ...`` and status 2 (no traceback)."""
    if stop is None:
        stop = StopFlag()
        stop.install()
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    try:
        for f in params_files(args):
            check_params_file(f)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:          # rclpy's RCLError (a bad --ros-args section)
            raise StartupError(f"ROS arguments: {_short(exc).split(', at ')[0]}") from None
    except StartupError as exc:
        raise SystemExit(report_startup_error(Path(args[0]).name if args else "node", str(exc))) from None
    return stop


def run_interruptible(fn: Callable[[], Any], stop: StopFlag, on_wait: Callable[[float], None] | None = None,
                      slice_s: float = 0.05) -> Any:
    """``fn()`` on a worker thread while the main thread waits in short slices, so that a signal during a
    long compiled call (compilation, settling) is handled at once (:class:`StopFlag` in start-up mode);
    ``on_wait(elapsed_s)`` is called at every slice (progress).  Re-raises ``fn``'s exception."""
    out: dict[str, Any] = {}

    def work() -> None:
        try:
            out["value"] = fn()
        except BaseException as exc:      # handed to the main thread
            out["error"] = exc
    th = threading.Thread(target=work, name="start-up", daemon=True)
    t0 = time.monotonic()
    th.start()
    while th.is_alive():
        th.join(slice_s)
        if on_wait is not None and th.is_alive():
            on_wait(time.monotonic() - t0)
    if "error" in out:
        raise out["error"]
    return out.get("value")


class ExecutableNotFound(LookupError):
    """An executable of a package that is not installed."""


def find_executable(pkg: str, exe: str) -> str:
    """``lib/<pkg>/<exe>`` under each AMENT_PREFIX_PATH prefix (what ``ros2 run`` does), then the
    scripts directory of this Python (a pip set-up), then PATH."""
    looked = []
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        cand = Path(prefix) / "lib" / pkg / exe
        looked.append(str(cand.parent))
        if cand.is_file() and os.access(cand, os.X_OK):
            return str(cand)
    bindir = Path(sys.executable).parent
    cand = bindir / exe
    looked.append(str(bindir))
    if cand.is_file() and os.access(cand, os.X_OK):
        return str(cand)
    found = shutil.which(exe)
    if found:
        return found
    raise ExecutableNotFound(f"executable {exe!r} of package {pkg} is not installed (looked in "
                             f"{', '.join(looked)} and PATH)")


def make_executor(context=None):
    """rclpy's C++ events executor (of ``context``, else the default one) where this rclpy has it (Jazzy:
    ``rclpy.experimental``), else the Python ``SingleThreadedExecutor``.  The Python executor rebuilds its wait
    set from every subscription, service and QoS event handler of the node for each message: at the 1 kHz of
    the control period that took 0.3 of a core in the plant (one command message a period), in the mock TCU
    and in the logger.  The events executor hands each message to its callback from C++."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


_NEVER = None          # the Future no slice waits for (spin_slice)


def spin_slice(executor, seconds: float) -> None:
    """Hand the messages that arrive to their callbacks for up to ``seconds``.

    The events executor runs one call for the whole slice: ``spin_once`` per message cost about 35 us a
    message (the logger's 5 000 a second took a fifth of a core that way).  The Python executor takes one
    callback per ``spin_once`` (its ``spin_until_future_complete`` would leave two callbacks on the waited
    future per call)."""
    global _NEVER
    from rclpy.executors import Executor
    if isinstance(executor, Executor):
        executor.spin_once(timeout_sec=seconds)
        return
    if _NEVER is None:
        from rclpy.task import Future
        _NEVER = Future()
    executor.spin_until_future_complete(_NEVER, timeout_sec=seconds)


def shutdown_ros(executor, node) -> None:
    """The nodes' common end, in order: the executor, the node, the rclpy context (each only if it exists)."""
    import rclpy
    if executor is not None:
        executor.shutdown(timeout_sec=1.0)
    if node is not None:
        node.destroy_node()
    if rclpy.ok():
        rclpy.try_shutdown()


def process_cpu_s(pid: int | None) -> float:
    """CPU seconds (user + system) the process ``pid`` has used so far, from /proc; NaN where that is not
    readable (no pid, the process gone, no /proc)."""
    if pid is None:
        return float("nan")
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def polled_node(name: str, **kwargs):
    """An rclpy node whose subscriptions made by :func:`polled_subscription` are left out of every executor:
    the owner's loop takes their samples in batches (:func:`take_in_arrival_order`).

    An executor wakes a thread for every sample it hands over: on the 2-core development VM that cost a
    reader about 20 us a message beside the ~20 us of Fast DDS's own receive thread (docs/benchmarks.md,
    "fourth pass"), a tenth of a core for the logger's ~5 000 messages a second.  A recorder needs every
    sample, not its callback at once; a plant needs its commands at the start of a period.  The
    subscriptions stay the node's own in the ROS graph (``ros2 node info``) and are destroyed with it;
    services, parameters and timers run on the executor as usual."""
    from rclpy.node import Node

    class PolledNode(Node):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self._polled: set = set()

        @property
        def subscriptions(self):
            return (s for s in super().subscriptions if s not in self._polled)

    return PolledNode(name, **kwargs)


def polled_subscription(node, msg_type, topic: str, qos, *, raw: bool = True):
    """A subscription of a :func:`polled_node` that no executor takes from (its callback never runs)."""
    if not hasattr(node, "_polled"):
        raise TypeError(f"a polled subscription ({topic}) needs a node made by cvt_sim.ros.runtime.polled_node, "
                        f"not {type(node).__name__}")
    sub = node.create_subscription(msg_type, topic, _never_called, qos, raw=raw)
    node._polled.add(sub)
    return sub


def _never_called(msg) -> None:
    raise RuntimeError("a polled subscription's callback ran: it was handed to an executor")


def take_in_arrival_order(subscriptions: dict) -> list[tuple[int, Any, Any]]:
    """Every sample the subscriptions (``{key: Subscription}``) hold, as ``(received_ns, key, message)``
    sorted by the time DDS received it (``received_timestamp``, ns since the epoch; where the middleware
    gives none, 0, the time of the take), i.e. in the order an executor would have handed them over."""
    out = []
    for key, sub in subscriptions.items():
        h = sub.handle
        with h:
            while (got := h.take_message(sub.msg_type, sub.raw)) is not None:
                out.append((got[1].get("received_timestamp") or time.time_ns(), key, got[0]))
    out.sort(key=lambda r: r[0])
    return out


def _descriptor(spec: ParamSpec, declared: dict):
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    b = spec.bounds(declared)
    if b is not None and isinstance(spec.default, bool):
        b = None
    if b is not None and isinstance(spec.default, int):
        d.integer_range = [IntegerRange(from_value=int(b[0]), to_value=int(b[1]), step=0)]
    elif b is not None and isinstance(spec.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(b[0]), to_value=float(b[1]), step=0.0)]
    return d


def coerce_doubles(params, specs: Sequence[ParamSpec]):
    """``Parameter`` objects with integers for double parameters turned into doubles (a pre-set
    callback: ``ros2 param set /cvt/sim_node rate_status 500`` is 500.0, as a user means it)."""
    from rclpy.parameter import Parameter
    doubles = {s.name for s in specs if s.is_double}
    out = []
    for p in params:
        if p.name in doubles and p.type_ in (Parameter.Type.INTEGER, Parameter.Type.INTEGER_ARRAY):
            v = as_double(p.value if p.type_ == Parameter.Type.INTEGER else list(p.value))
            p = Parameter(p.name, Parameter.Type.DOUBLE if isinstance(v, float) else Parameter.Type.DOUBLE_ARRAY, v)
        out.append(p)
    return out


def declare(node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` (typed, with ranges), refuse unknown or mistyped overrides, return the values.

    Raises :class:`StartupError` naming the parameter.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    known = {s.name for s in specs} | {"use_sim_time", "start_type_description_service"}
    # rclpy keeps the command line's and the parameter file's values here (no public accessor)
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise StartupError(f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(s.name for s in specs)}")
    for s in specs:          # -p rate_status:=500 is a double to whoever typed it
        if s.name in overrides:
            overrides[s.name] = coerce_doubles([overrides[s.name]], [s])[0]
    values: dict[str, Any] = {}
    for s in specs:
        # our own words first (rclpy's refusal of a range is long-winded): the value it will get
        v = overrides[s.name].value if s.name in overrides else s.default
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            err = range_error(s, v, values)
            if err:
                raise StartupError(f"parameter {s.name!r} = {v!r}: {err}")
        desc = _descriptor(s, values)
        default = s.default
        array_type = {"string_array": Parameter.Type.STRING_ARRAY, "double_array": Parameter.Type.DOUBLE_ARRAY}.get(
            s.type_name)
        if array_type is not None and not default:
            default = array_type
        try:
            p = node.declare_parameter(s.name, default, desc)
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise StartupError(f"parameter {s.name!r}: {_short(exc)}") from None
        v = p.value
        if v is None and array_type is not None:
            # a type-only declaration leaves the value NOT_SET, which the get_parameters service (ros2 param
            # dump) then leaves out, and rclpy types a [] default as a byte array: store the typed empty array
            v = []
            node._parameters[s.name] = Parameter(s.name, array_type, [])
        if isinstance(v, (tuple,)) or type(v).__name__ == "array":
            v = list(v)
        err = range_error(s, v, values) or (s.check(v) if s.check else None)
        if err:
            raise StartupError(f"parameter {s.name!r} = {v!r}: {err}")
        values[s.name] = v
    return values


def _short(exc: Exception) -> str:
    return " ".join(str(exc).split())


def report_startup_error(prog: str, msg: str) -> int:
    print(f"{prog}: error: {msg}", file=sys.stderr, flush=True)
    return EXIT_USAGE


