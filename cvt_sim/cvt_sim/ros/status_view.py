"""``cvt-sim ros status``: the plant's ``status`` and the controller's ``tcu/status``, field by field, with units.

Both topics are one-record ``sensor_msgs/PointCloud2`` messages (named FLOAT64 fields: a layout any
ROS tool reads without a custom message), so ``ros2 topic echo`` shows their bytes.  This is the
human-readable view of them::

    cvt-sim ros status                  # live: redrawn every --period s until Ctrl-C
    cvt-sim ros status --once           # the first record of each topic, then exit (scripts, tests)
    cvt-sim ros status --once --json    # the same as JSON: {"status": {"t": ..., "fields": {name: {value, unit}}}}

It subscribes best effort with a history of one (a viewer must never hold the plant back) and takes
the messages serialized; only the newest is decoded, at each refresh, so a 1 kHz topic costs it
next to nothing.  The ROS domain is the environment's (``ROS_DOMAIN_ID``, ...).
"""
from __future__ import annotations

import json
import os
import sys
import time

STARTUP_WAIT_S = 30.0        # --once: how long to wait for the first record of each topic
REFRESH_S = 0.5              # live: wall seconds between redraws
STALE_S = 2.0                # live: a topic whose newest record is older (wall) than this is marked stale


class _Latest:
    def __init__(self):
        self.raw: bytes | None = None
        self.arrived = 0.0
        self.count = 0

    def __call__(self, raw: bytes) -> None:
        self.raw, self.arrived = raw, time.monotonic()
        self.count += 1


def _sections(which: str):
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    out = []
    if which in ("all", "status"):
        out.append((T.STATUS, "plant (sim_node)", C.status_from_msg, C.STATUS_FIELDS, C.STATUS_UNITS))
    if which in ("all", "tcu"):
        out.append((T.TCU_STATUS, "controller (tcu_node)", C.tcu_status_from_msg, C.TCU_STATUS_FIELDS,
                    C.TCU_STATUS_UNITS))
    return out


def _unit(units: dict, name: str) -> tuple[str, str]:
    """``"m (v_chain / |omega|)"`` -> ("m", "v_chain / |omega|")."""
    text = units.get(name, "")
    unit, _, note = text.partition(" (")
    return unit, note.rstrip(")")


def _fmt(v: float) -> str:
    return f"{v:.7g}"


def render(records: list, now: float | None = None, namespace: str = "/cvt") -> str:
    """Text of one refresh: per topic a header (sim time, age) and one line per field: name, value, unit."""
    lines = []
    for (topic, who, _, fields, units), rec, arrived in records:
        name = f"{namespace.rstrip('/')}/{topic}"
        if rec is None:
            lines.append(f"{name}  [{who}]  no message yet")
            lines.append("")
            continue
        age = "" if now is None else f"  age {now - arrived:.1f} s" + \
            ("  STALE" if now - arrived > STALE_S else "")
        lines.append(f"{name}  [{who}]  t = {rec.t:.6f} s (sim){age}")
        width = max(len(f) for f in fields)
        for f in fields:
            unit, note = _unit(units, f)
            v = rec.values.get(f, float("nan"))
            lines.append(f"  {f:<{width}}  {_fmt(v):>16}  {unit}" + (f"  ({note})" if note else ""))
        lines.append("")
    return "\n".join(lines)


def as_json(records: list) -> dict:
    out = {}
    for (topic, who, _, fields, units), rec, _arrived in records:
        key = topic.replace("/", "_")
        out[key] = None if rec is None else {
            "topic": topic, "t": rec.t,
            "fields": {f: {"value": rec.values.get(f), "unit": _unit(units, f)[0]} for f in fields}}
    return out


def cmd_status(a) -> int:
    from ..ros.runtime import early_stop_flag, quiet_rosidl_import
    # Ctrl-C / SIGTERM: during start-up the process ends at once (status 0); then they only set the flag the
    # loop polls, so no KeyboardInterrupt lands inside rclpy's executor (a CI run once hung 30 s there)
    stop = early_stop_flag()
    quiet_rosidl_import()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import PointCloud2
    sections = _sections(a.only)
    ctx = rclpy.Context()
    rclpy.init(args=None, context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("cvt_sim_status_view", namespace=a.namespace, context=ctx,
                             start_parameter_services=False)
    qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
    latest = [_Latest() for _ in sections]
    for s, cb in zip(sections, latest):
        node.create_subscription(PointCloud2, s[0], cb, qos, raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    tty = sys.stdout.isatty() and not a.once

    def snapshot():
        out = []
        for s, lt in zip(sections, latest):
            rec = None
            if lt.raw is not None:
                try:
                    rec = s[2](deserialize_message(lt.raw, PointCloud2))
                except (ValueError, KeyError) as exc:     # a cloud that is not this record layout
                    raise SystemExit(f"cvt-sim: error: {node.get_namespace().rstrip('/')}/{s[0]}: {exc}")
            out.append((s, rec, lt.arrived))
        return out

    stop.started()
    try:
        if a.once:
            deadline = time.monotonic() + a.timeout
            while any(lt.raw is None for lt in latest) and time.monotonic() < deadline:
                if stop:
                    return 0
                ex.spin_once(timeout_sec=0.05)
            missing = [f"{node.get_namespace().rstrip('/')}/{s[0]}" for s, lt in zip(sections, latest)
                       if lt.raw is None]
            if missing:
                print(f"cvt-sim: error: no message on {', '.join(missing)} within {a.timeout:g} s "
                      f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; is the node running?)",
                      file=sys.stderr)
                return 1
            snap = snapshot()
            if a.json:
                print(json.dumps(as_json(snap), indent=2))
            else:
                print(render(snap, None, node.get_namespace()))
            return 0
        next_draw = 0.0
        while not stop:
            ex.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now >= next_draw:
                text = render(snapshot(), now, node.get_namespace())
                if tty:
                    sys.stdout.write("\x1b[H\x1b[2J" + text + "\n(Ctrl-C to stop)\n")
                else:
                    sys.stdout.write(text + "\n")
                sys.stdout.flush()
                next_draw = now + a.period
        return 0
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def add_parser(ros_sub) -> None:
    """``cvt-sim ros status`` on the ``cvt-sim ros`` subcommands (``ros_sub``: their add_subparsers action)."""
    p = ros_sub.add_parser("status", help="the plant's status and the controller's tcu/status, named fields "
                                          "with units (live, or --once)",
                           description="The plant's status and the controller's tcu/status (one-record PointCloud2 "
                                       "messages), field by field with units.")
    p.add_argument("--namespace", default="/cvt", help="namespace of the topics (default /cvt)")
    p.add_argument("--only", choices=("all", "status", "tcu"), default="all",
                   help="status (sim_node), tcu (tcu_node) or all (default)")
    p.add_argument("--once", action="store_true", help="print the first record of each topic and exit")
    p.add_argument("--json", action="store_true", help="with --once: JSON (values and units) instead of text")
    p.add_argument("--timeout", type=float, default=STARTUP_WAIT_S,
                   help=f"with --once: seconds to wait for the records (default {STARTUP_WAIT_S:g}); exit 1 if none")
    p.add_argument("--period", type=float, default=REFRESH_S, help=f"live: seconds between redraws "
                                                                   f"(default {REFRESH_S:g})")
    p.set_defaults(func=cmd_status)

