"""``cvt-sim ros up | bench | status``: the ROS 2 command line (registered by :func:`cvt_sim.cli.build_parser`).

One module for the whole ``cvt-sim ros`` group: :mod:`.bringup` (the launch file's processes) and
:mod:`.bench` (the speed benchmark) know nothing of argparse and nothing of each other.
"""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def cmd_up(a: argparse.Namespace) -> int:
    from . import bringup
    over = {}
    for item in a.arg or []:
        k, eq, v = item.partition(":=") if ":=" in item else item.partition("=")
        if not eq:
            raise bringup.BringupError(f"--arg {item!r}: expected name:=value")
        over[k] = v
    for key in ("mode", "scenario", "namespace", "params"):
        v = getattr(a, key)
        if v is not None:
            over[key] = str(Path(v).resolve()) if key == "params" else v
    if a.logger:
        over["logger"] = "true"
    cmds = bringup.plan(a.launch, over)
    if a.print:
        for c in cmds:
            print(" ".join(shlex.quote(x) for x in c))
        return 0
    return bringup.run(cmds)


def cmd_bench(a: argparse.Namespace) -> int:
    from .bench import cmd_bench as run
    return run(a)


def _guard(fn):
    def wrapped(a):
        from .bringup import BringupError
        try:
            return fn(a)
        except BringupError as exc:
            print(f"cvt-sim: error: {exc}", file=sys.stderr)
            return 2
    return wrapped


def add_parser(sub) -> None:
    r = sub.add_parser("ros", help="ROS 2: bring up the plant and controller, ROS speed benchmark")
    rs = r.add_subparsers(dest="ros_command", required=True, metavar="ROS_COMMAND")
    u = rs.add_parser("up", help="start sim_node + tcu_node (+ rerun_logger) from the launch file; Ctrl-C stops all")
    u.add_argument("--mode", choices=("realtime", "fast", "lockstep"), help="timing mode (launch arg mode)")
    u.add_argument("--scenario", help="scenario for tcu_node ('' = follow cmd/ratio, cmd/torque_demand)")
    u.add_argument("--namespace", help="topic namespace (default cvt)")
    u.add_argument("--params", help="ROS parameter file (default configs/ros/default.yaml)")
    u.add_argument("--logger", action="store_true", help="also start rerun_logger")
    u.add_argument("--arg", action="append", metavar="NAME:=VALUE", help="any other launch argument")
    u.add_argument("--launch", help="launch file (default: the shipped cvt.launch.xml)")
    u.add_argument("--print", action="store_true", help="print the command lines instead of running them")
    u.set_defaults(func=_guard(cmd_up))

    b = rs.add_parser("bench", help="sim_node real-time factor (fast mode, full telemetry) beside the core's")
    b.add_argument("--config", default="physical_involute")
    b.add_argument("--seconds", type=float, default=10.0, help="wall time of the core and fast-mode windows")
    b.add_argument("--realtime-seconds", type=float, default=60.0, help="realtime-mode window (0 = skip)")
    b.add_argument("--no-product", action="store_true",
                   help="skip the runs with the main job's traffic (tcu_node commanding every period, rerun_logger as a "
                        "second reader; fast and lockstep)")
    b.add_argument("--probe-seconds", type=float, default=10.0,
                   help="machine wake-up latency probe before the realtime window (0 = skip)")
    b.add_argument("--paced-seconds", type=float, default=10.0,
                   help="the core alone (no ROS) paced at real time with the node's cpu and rt_priority, before the "
                        "realtime window: the plant's own floor of overruns (0 = skip)")
    b.add_argument("--topics", help="comma-separated topics the benchmark subscribes to (default: every output), "
                   "e.g. status for a plant that serves only a controller")
    b.add_argument("--method", help="integrator of the core and the node (default: the configuration's)")
    b.add_argument("--param", action="append", metavar="NAME:=VALUE",
                   help="further sim_node parameter (repeatable), e.g. publisher:=process")
    b.add_argument("--qos-depth", type=int, default=0,
                   help="history depth of the node's writers (default: the contract's 10) and the benchmark's readers "
                        "(which take in batches and keep at least 200); a writer whose readers must receive "
                        "everything on a busy machine needs more, e.g. 1000")
    b.add_argument("--deserialize", action="store_true",
                   help="the subscriber builds every message as a Python object (default: counts raw messages)")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench)

    from . import status_view                     # `cvt-sim ros status` (the human-readable view of the records)
    status_view.add_parser(rs)
