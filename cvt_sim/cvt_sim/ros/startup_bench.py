"""How fast does ``sim_node`` start, and how fast does it stop when interrupted during start-up?

    python -m cvt_sim.ros.startup_bench [--runs 3] [--config physical_involute] [--interrupt-at 0.3 1 3]

1. cold: an empty settled-state cache (a fresh ``CVT_SIM_CACHE_DIR``), then warm runs on that cache:
   wall time from starting the process to the first ``pulleys/joint_states`` a subscriber receives;
   with the node's CPU time by then (user + system, all its threads: near the wall time on a quiet machine);
2. SIGINT and SIGTERM at given moments of a cold start-up: wall time from the signal to the process's
   exit, and its exit status.

Isolated on a random ROS domain (localhost).  The compiled kernel's cache (``NUMBA_CACHE_DIR``) is left as
it is: a first run after installing compiles too (minutes on a loaded machine) -- run this twice.
Printed with the load average: on a shared machine the figures are noisy.
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FIRST_MESSAGE_TIMEOUT_S = 600.0
EXIT_TIMEOUT_S = 60.0


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process and its reaped children so far (/proc)."""
    with open(f"/proc/{pid}/stat") as f:
        v = f.read().rsplit(")", 1)[1].split()
    return sum(int(x) for x in v[11:15]) / os.sysconf("SC_CLK_TCK")


def _first_joint_states(env: dict, config: str, log: Path) -> tuple[float, float, subprocess.Popen]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from cvt_msgs_py import topics as T
    from .runtime import find_executable
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("cvt_startup_bench", namespace="/cvt", context=ctx)
    got: list[tuple[float, float]] = []
    node.create_subscription(JointState, T.PULLEY_JOINT_STATES,
                             lambda m: got or got.append((time.perf_counter(), _cpu_s(proc.pid))), T.OUTPUT_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    t0 = time.perf_counter()
    proc = subprocess.Popen([find_executable("cvt_sim", "sim_node"), "--ros-args", "-p", "mode:=fast", "-p",
                             f"config:={config}"], env=env, start_new_session=True, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT)
    try:
        while not got:
            if proc.poll() is not None:
                raise RuntimeError(f"sim_node exited with {proc.returncode}: {log.read_text()[-2000:]}")
            if time.perf_counter() - t0 > FIRST_MESSAGE_TIMEOUT_S:
                raise RuntimeError(f"no joint_states within {FIRST_MESSAGE_TIMEOUT_S:g} s")
            ex.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return got[0][0] - t0, got[0][1], proc


def _stop(proc: subprocess.Popen, sig=signal.SIGINT) -> tuple[float, int]:
    t = time.perf_counter()
    os.killpg(proc.pid, sig)
    try:
        rc = proc.wait(EXIT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        rc = proc.wait()
    return time.perf_counter() - t, rc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cvt_sim.ros.startup_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="warm runs after the cold one")
    ap.add_argument("--config", default="physical_involute")
    ap.add_argument("--interrupt-at", type=float, nargs="*", default=[0.3, 1.0, 3.0],
                    help="seconds into a cold start-up at which SIGINT, then SIGTERM, is sent")
    a = ap.parse_args(argv)
    from .runtime import find_executable, quiet_rosidl_import
    quiet_rosidl_import()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 100)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   ROS_LOG_DIR=str(Path(tmp) / "roslog"), CVT_SIM_CACHE_DIR=str(Path(tmp) / "cache"))
        load0 = os.getloadavg()
        times, cpus = [], []
        for i in range(1 + a.runs):
            s, c, proc = _first_joint_states(env, a.config, Path(tmp) / f"run{i}.log")
            times.append(s)
            cpus.append(c)
            _stop(proc)
        stops = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            for at in a.interrupt_at:
                cold = dict(env, CVT_SIM_CACHE_DIR=str(Path(tmp) / f"cold_{sig}_{at}"))
                proc = subprocess.Popen([find_executable("cvt_sim", "sim_node")], env=cold, start_new_session=True,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                time.sleep(at)
                dt, rc = _stop(proc, sig)
                stops.append((signal.Signals(sig).name, at, dt, rc))
    load1 = os.getloadavg()
    print(f"sim_node start-up ({a.config}; load average {load0[0]:.2f} at start, {load1[0]:.2f} at end, "
          f"{os.cpu_count()} cores)")
    print(f"  cold (empty settled-state cache) to the first joint_states: {times[0]:.2f} s wall, "
          f"{cpus[0]:.2f} s CPU of the node")
    if a.runs:
        warm = sorted(times[1:])
        print(f"  warm ({a.runs} runs): {', '.join(f'{t:.2f}' for t in times[1:])} s wall (median "
              f"{warm[len(warm) // 2]:.2f} s); CPU of the node {', '.join(f'{c:.2f}' for c in cpus[1:])} s "
              "(what a quiet machine needs at most, one core)")
    for name, at, dt, rc in stops:
        print(f"  {name} {at:g} s into a cold start-up: exited after {dt:.3f} s with status {rc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
