"""Does ``rerun_logger`` keep up?  ``python -m cvt_sim.ros.logger_bench [--seconds 20] [--mode realtime]``

Two runs of ``sim_node`` at its default publish rates (isolated on a random ROS domain, localhost):

1. alone: the plant's real-time factor from its own ``/diagnostics`` (this process subscribes to
   nothing else);
2. with ``rerun_logger`` saving a recording (and its rosbag2 bag): the plant's real-time factor
   again, and the logger's messages received per second of wall time against those published (the
   stamped streams' slots at their rates over the simulated span), its missed count, its CPU over the
   window (cores, and CPU seconds per simulated second at the plant's real-time factor), its peak
   resident memory (``VmHWM``) and the sizes of the recording and the bag;
3. with ``--compare-bag``: the same without the bag (``--no-bag``), to show what the bag costs.

Printed with the load average: on a shared machine the figures are noisy.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STARTUP_TIMEOUT_S = 300.0
WARMUP_S = 3.0


def _diag_rtf(env: dict, seconds: float, stop_when, cpu_pid: int | None = None):
    """Spin a diagnostics-only subscriber; (sim time at start, at end of the window, last plant RTF, CPU
    seconds of process ``cpu_pid`` over the window) or None."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from .runtime import process_cpu_s
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("cvt_logger_bench", context=ctx)
    seen: list[tuple[float, dict]] = []
    node.create_subscription(DiagnosticArray, T.DIAGNOSTICS,
                             lambda m: (lambda d: d and seen.append((time.monotonic(), d)))(C.diagnostic_values(m)),
                             T.DIAGNOSTICS_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        t_end = time.monotonic() + STARTUP_TIMEOUT_S
        while not seen and time.monotonic() < t_end and not stop_when():
            ex.spin_once(timeout_sec=0.1)
        w0 = time.monotonic() + WARMUP_S
        while time.monotonic() < w0 and not stop_when():
            ex.spin_once(timeout_sec=0.05)
        cpu0 = process_cpu_s(cpu_pid)
        while time.monotonic() < w0 + seconds and not stop_when():
            ex.spin_once(timeout_sec=0.05)
        cpu1 = process_cpu_s(cpu_pid)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    win = [d for t, d in seen if t >= w0]
    if len(win) < 2:
        return None
    a, b = win[0], win[-1]
    return float(a["sim_time_s"]), float(b["sim_time_s"]), float(b.get("real_time_factor", "nan")), cpu1 - cpu0


def _peak_rss_mb(pid: int) -> float | None:
    try:
        for ln in Path(f"/proc/{pid}/status").read_text().splitlines():
            if ln.startswith("VmHWM:"):
                return int(ln.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def _size_mb(path: Path) -> float:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.iterdir()) / 1e6
    return path.stat().st_size / 1e6 if path.exists() else 0.0


def _run(env, tmp: Path, seconds: float, mode: str, with_logger: bool, bag: bool = True) -> dict:
    from .runtime import find_executable
    ns = "/cvt"
    procs = []
    prog = tmp / "progress.json"
    if with_logger:
        for old in (tmp / "b.rrd", tmp / "b"):
            if old.is_dir():
                for f in old.iterdir():
                    f.unlink()
            elif old.exists():
                old.unlink()
        procs.append(subprocess.Popen([find_executable("cvt_sim", "rerun_logger"), "--save", str(tmp / "b.rrd"),
                                       *([] if bag else ["--no-bag"]),
                                       "--ros-args", "-r", f"__ns:={ns}", "-p", f"progress_file:={prog}"],
                                      env=env, start_new_session=True, stdout=open(tmp / "logger.log", "w"),
                                      stderr=subprocess.STDOUT))
    plant = subprocess.Popen([find_executable("cvt_sim", "sim_node"), "--ros-args", "-r", f"__ns:={ns}", "-p",
                              f"mode:={mode}"], env=env, start_new_session=True,
                             stdout=open(tmp / "sim_node.log", "w"), stderr=subprocess.STDOUT)
    procs.append(plant)
    try:
        t_start = time.monotonic()
        res = _diag_rtf(env, seconds, lambda: plant.poll() is not None, procs[0].pid if with_logger else None)
        wall = time.monotonic() - t_start
        peak = _peak_rss_mb(procs[0].pid) if with_logger else None
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(60)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
    out = {"with_logger": with_logger, "bag": with_logger and bag, "wall_s": wall}
    if res is not None:
        s0, s1, rtf, cpu = res
        out.update(sim_window_s=s1 - s0, plant_rtf_window=(s1 - s0) / seconds, plant_rtf_diag=rtf)
        if with_logger:
            out["logger_cores"] = cpu / seconds
            out["logger_cpu_s_per_sim_s"] = cpu / seconds / rtf if rtf > 0 else math.nan
    if with_logger:
        out["logger"] = json.loads(prog.read_text()) if prog.exists() else None
        out["logger_peak_rss_mb"] = peak
        out["rrd_mb"] = _size_mb(tmp / "b.rrd")
        out["bag_mb"] = _size_mb(tmp / "b") if bag else 0.0
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cvt_sim.ros.logger_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measured wall seconds per run")
    ap.add_argument("--mode", default="realtime", choices=("realtime", "fast"))
    ap.add_argument("--compare-bag", action="store_true", help="a third run: the logger without its rosbag2 bag")
    a = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 100)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        env["ROS_LOG_DIR"] = str(Path(tmp) / "roslog")
        alone = _run(env, Path(tmp), a.seconds, a.mode, False)
        logged = [_run(env, Path(tmp), a.seconds, a.mode, True)]
        if a.compare_bag:
            logged.append(_run(env, Path(tmp), a.seconds, a.mode, True, bag=False))
    load = os.getloadavg()
    print(f"rerun_logger benchmark: sim_node {a.mode}, default publish rates, {a.seconds:g} s windows "
          f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    for r in (alone, *logged):
        what = "with the logger" + (" and its bag" if r["bag"] else " (no bag)") if r["with_logger"] else \
            "without the logger"
        print(f"  plant {what}: real-time factor "
              f"{r.get('plant_rtf_window', float('nan')):.3f} over the window (diagnostics: "
              f"{r.get('plant_rtf_diag', float('nan')):.3f})")
    for r in logged:
        _report_logger(r)
    return 0


def _report_logger(r: dict) -> None:
    lg = r.get("logger") or {}
    if lg:
        per = lg["per_topic"]
        from .plant.settings import specs
        d = {s.name: s.default for s in specs()}          # the plant runs at its default rates here
        rates = {"status": d["rate_status"], "pulleys/joint_states": d["rate_joint_states"],
                 "/clock": 1.0 / d["control_period"], "ratio": d["rate_ratio"],
                 "chain/elements": d["rate_chain"], "chain/poses": d["rate_chain"]}
        span = lg["sim_time_s"]
        published = sum(rates[k] * span for k in rates)
        received = sum(per[k]["received"] for k in rates)
        print(f"  logger{' + bag' if r['bag'] else ' (no bag)'}: {received} of about {published:.0f} plant "
              f"messages over {span:.2f} s simulated ({received / max(published, 1):.3f}), missed {lg['missed']}, "
              f"real-time factor while logging {lg.get('real_time_factor') or float('nan'):.3f}; peak resident "
              f"memory {r.get('logger_peak_rss_mb') or float('nan'):.0f} MB; recording {r['rrd_mb']:.1f} MB"
              + (f", bag {r['bag_mb']:.1f} MB ({lg.get('bag_messages', 0)} messages)" if r["bag"] else ""))
    if "logger_cores" in r:
        print(f"    its CPU over the window: {r['logger_cores']:.3f} cores, "
              f"{r['logger_cpu_s_per_sim_s']:.3f} CPU-s per simulated second")


if __name__ == "__main__":
    sys.exit(main())
