"""``cvt-sim session``: the whole product on a scenario -- plant, mock controller, logger -- then a summary.

    cvt-sim session [--scenario default] [--mode realtime] [--rrd out/session.rrd]

Starts ``rerun_logger`` (saving the recording), then ``sim_node`` and ``tcu_node`` from the
launch file's command lines (:func:`cvt_sim.ros.bringup.plan`, the processes of
``cvt-sim ros up --logger``), with ``tcu_node`` playing the scenario and exiting when it has
played.  A progress bar follows the simulated time.  Then the plant and, last, the logger are
stopped (SIGINT to each process group), and the summary is computed from the recording
itself: ratio tracking error against the controller's setpoint, efficiency, slip, real-time
factor, messages lost.  Ctrl-C stops everything the same way and keeps the recording valid.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..telemetry.offline import StopFlag

LOGGER_READY_S = 120.0        # the logger's first progress file (imports + DDS set-up on a loaded machine)
STALL_S = 30.0                # wall seconds without simulated time advancing (after it first did): the plant stopped
STOP_GRACE_S = 30.0           # SIGINT, then SIGKILL
SPIN_UP_S = 1.0               # tracking statistics skip the scenario's first second (torque ramps in)
REALTIME_HELD_RTF = 0.99      # "real time held": the run's own real-time factor at least this, and no re-anchor
DIAG_RTF_WARN = 0.98          # a diagnostics window below this is "behind real time" (the plant's WARN threshold)
SESSION_RT_PRIORITY = 80      # the plant's SCHED_FIFO priority in the main job (the HIL recipe of docs/ros.md)


CAP_IPC_LOCK = 14              # <linux/capability.h>: lock memory beyond RLIMIT_MEMLOCK


def _has_capability(bit: int, status: str = "/proc/self/status") -> bool:
    """Whether this process's effective capabilities (``CapEff`` in ``status``) hold ``bit``; False where unreadable."""
    try:
        with open(status) as f:
            for line in f:
                if line.startswith("CapEff:"):
                    return bool(int(line.split()[1], 16) >> bit & 1)
    except (OSError, ValueError, IndexError):
        pass
    return False


def realtime_overrides(mode: str, cpus=None, memlock_unlimited: bool | None = None) -> list[str]:
    """The plant's real-time parameters for the main job in ``realtime`` mode, the HIL recipe of docs/ros.md: its
    outputs written by a child process, its stepping thread alone on the last of this process's CPUs (``cpus``,
    default the affinity mask) at ``SCHED_FIFO`` ``SESSION_RT_PRIORITY``, and its memory locked where no memlock
    limit applies (``memlock_unlimited``; default: ``RLIMIT_MEMLOCK`` unlimited, or ``CAP_IPC_LOCK``, which lifts
    it).  Under a finite limit that the process fits at start, ``mlockall``'s future pages would make a later
    allocation fail.  Where the system refuses the priority the plant says so and runs on at normal priority.
    Nothing on one CPU (the plant would pin itself onto the controller's and the logger's only core) or outside
    realtime mode."""
    import resource
    cpus = sorted(os.sched_getaffinity(0) if cpus is None else cpus)
    if mode != "realtime" or len(cpus) < 2:
        return []
    if memlock_unlimited is None:
        memlock_unlimited = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0] == resource.RLIM_INFINITY \
            or _has_capability(CAP_IPC_LOCK)
    return ["publisher:=process", f"cpu:={cpus[-1]}", f"rt_priority:={SESSION_RT_PRIORITY}",
            *(["lock_memory:=true"] if memlock_unlimited else [])]


# sim_node's qos_depth comes from the launch file: with the logger its output writers keep 2000 samples (2 s
# at 1 kHz).  The contract's depth of 10 loses samples for a reader 10 ms behind (seen on a loaded machine:
# 425 of ~5000 in one session); the same reliability with a deep history lets the logger catch up, so
# "messages lost: 0".


class SessionError(ValueError):
    pass


def _stop(proc: subprocess.Popen, sig=signal.SIGINT, grace: float = STOP_GRACE_S) -> int:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode


def summarize(rrd: str | Path, spin_up_s: float = SPIN_UP_S, scenario=None) -> dict:
    """The session's figures, read back from the recording (``load_run`` and the logger's final counts); with the
    ``scenario`` played, also the controller's shift figures (``sil.shift_figures``, as ``cvt-sim run --scenario``
    and the TCU tests judge them)."""
    from ..telemetry.reader import load_run
    r = load_run(rrd)
    s, t = r.series, r.t
    out: dict = {"recording": str(rrd), "sim_time_s": float(t[-1] - t[0]) if len(t) else 0.0,
                 "status_records": int(len(t))}
    counts = r.meta.get("counts", {})
    out["messages_received"] = counts.get("received")
    out["messages_lost"] = counts.get("missed")
    out["bag"] = counts.get("bag")                 # the rosbag2 bag beside the recording (None: --no-bag)
    out["real_time_factor"] = counts.get("real_time_factor")
    if "ratio_setpoint" in s and "ratio_geometric" in s and len(t):
        ts = s.get("ratio_setpoint_t", t)
        sp = np.interp(t, ts, s["ratio_setpoint"], left=np.nan, right=np.nan)
        skip = min(spin_up_s, 0.2 * float(ts[-1] - ts[0]))      # short (test) scenarios: a fifth of them
        keep = np.isfinite(sp) & (t >= ts[0] + skip) & np.isfinite(s["ratio_geometric"])
        err = s["ratio_geometric"][keep] - sp[keep]
        if err.size:
            out["ratio_error_rms"] = float(np.sqrt(np.mean(err ** 2)))
            out["ratio_error_max"] = float(np.max(np.abs(err)))
            out["ratio_range"] = [float(np.min(s["ratio_geometric"][keep])), float(np.max(s["ratio_geometric"][keep]))]
        if scenario is not None and "ratio_speed" in s:
            from ..sil import shift_figures
            fig = shift_figures({"t": t, "ratio_setpoint": np.interp(t, ts, s["ratio_setpoint"]),
                                 "ratio_measured": s["ratio_geometric"], "ratio_geometric": s["ratio_geometric"],
                                 "ratio_speed": s["ratio_speed"]}, scenario)
            out["shift_figures"] = fig.as_dict()
    if "efficiency" in s and len(t):
        out["efficiency"] = float(s["efficiency"][-1])
    if "power_in_W" in s and "power_out_W" in s:
        p_in, p_out = s["power_in_W"], s["power_out_W"]
        on = p_in > 0.05 * np.nanmax(p_in) if np.any(p_in > 0) else np.zeros_like(p_in, dtype=bool)
        if on.any():
            out["efficiency_mean_under_load"] = float(np.mean(p_out[on]) / np.mean(p_in[on]))
    if "pin_counts" in s and len(t):
        pc = s["pin_counts"]
        out["pins_slipping_mean"] = float(np.mean(pc[:, 1]))
        out["pins_in_contact_mean"] = float(np.mean(pc[:, 2]))
    if "chain_slip_m_per_s" in s:
        out["chain_slip_mean_m_per_s"] = float(np.mean(np.abs(s["chain_slip_m_per_s"])))
    out["realtime"] = _realtime(s, out.get("real_time_factor"))
    return out


def _realtime(s: dict, rtf: float | None) -> dict:
    """Whether the plant held real time over the run, and why not, from its /diagnostics in the recording."""
    d = {}
    if "diag_real_time_factor" in s and len(s["diag_real_time_factor"]):
        w = s["diag_real_time_factor"][1:]          # the first window follows the start (not judged by the plant)
        d["windows"] = int(len(w))
        d["windows_behind"] = int(np.sum(w < DIAG_RTF_WARN))
    for k in ("reanchors", "overruns", "overrun_episodes"):
        v = s.get(f"diag_{k}")
        if v is not None and len(v):
            d[k] = int(v[-1] - v[0])
    ws, sw = s.get("diag_wall_s"), s.get("diag_stepping_wall_s")
    if ws is not None and sw is not None and len(ws) > 1 and ws[-1] > ws[0]:
        d["stepping_fraction"] = float((sw[-1] - sw[0]) / (ws[-1] - ws[0]))
    pc = s.get("diag_process_cpu_s")
    if pc is not None and ws is not None and len(pc) > 1 and ws[-1] > ws[0]:
        d["plant_cpu_per_wall"] = float((pc[-1] - pc[0]) / (ws[-1] - ws[0]))
    # the stepping thread's CPU time per step: against `cvt-sim bench`'s figure for the core alone, it tells a
    # kernel slowed by the machine (its other load, the VM) from a plant that lost its time to telemetry
    sc, st, dt = s.get("diag_stepping_cpu_s"), s.get("diag_sim_time_s"), s.get("diag_dt_s")
    if sc is not None and st is not None and dt is not None and len(sc) > 1 and len(st) == len(sc) \
            and st[-1] > st[0] and dt[-1] > 0:
        d["stepping_cpu_us_per_step"] = float(1e6 * (sc[-1] - sc[0]) / ((st[-1] - st[0]) / dt[-1]))
    lag = s.get("diag_output_backlog_max_s")           # publisher:=process: the output process's largest lag
    if lag is not None and len(lag):
        d["output_backlog_max_s"] = float(lag[-1])
    d["held"] = bool(rtf is not None and rtf >= REALTIME_HELD_RTF and d.get("reanchors", 0) == 0)
    return d


def _outputs_late(rt: dict) -> str:
    from .plant.diagnostics import OUTPUT_LAG_WARN_S
    lag = rt.get("output_backlog_max_s")
    if lag is None or lag <= OUTPUT_LAG_WARN_S:
        return ""
    return (f"the outputs ran up to {1e3 * lag:.0f} ms behind the plant at worst (its output process was held up; "
            "diagnostics WARN)")


def print_summary(sm: dict, out=sys.stdout) -> None:
    def f(k, fmt):
        v = sm.get(k)
        return "n/a" if v is None else format(v, fmt)
    print("cvt-sim session: summary (read back from the recording)", file=out)
    print(f"  simulated {f('sim_time_s', '.3f')} s, {sm.get('status_records')} status records, real-time factor "
          f"{f('real_time_factor', '.3f')} (simulated over wall time from the first period on: start-up not counted)",
          file=out)
    rt = sm.get("realtime") or {}
    if sm.get("mode", "realtime") == "realtime":
        late = _outputs_late(rt)
        if rt.get("held"):
            print(f"  real time: held (real-time factor >= {REALTIME_HELD_RTF:g}, {rt.get('reanchors', 0)} re-anchors, "
                  f"{rt.get('overruns', 'n/a')} late periods)" + (f"; but {late}" if late else ""), file=out)
        else:
            why = []
            if rt.get("windows"):
                why.append(f"the plant's diagnostics were behind real time (< {DIAG_RTF_WARN:g}) in "
                           f"{rt['windows_behind']} of {rt['windows']} windows")
            if rt.get("reanchors"):
                why.append(f"it re-anchored its clock {rt['reanchors']} times (diagnostics ERROR)")
            if "stepping_fraction" in rt:
                per_step = (f" ({rt['stepping_cpu_us_per_step']:.1f} us of CPU a step; `cvt-sim bench` gives the core "
                            "alone)" if "stepping_cpu_us_per_step" in rt else "")
                why.append(f"the core's stepping took {100 * rt['stepping_fraction']:.0f} % of the wall time{per_step}, the "
                           f"plant process {rt.get('plant_cpu_per_wall', float('nan')):.2f} cores"
                           + ("; the machine is too slow or too loaded for this plant" if rt["stepping_fraction"] > 0.9
                              else "; the rest went to telemetry and waiting for the CPU"))
            if late:
                why.append(late)
            print("  real time: NOT held" + (": " + "; ".join(why) if why else " (no diagnostics in the recording)"),
                  file=out)
            print("    the commands reached the plant late, so the figures below are the rig's, not the controller's; "
                  "on this machine run '--mode lockstep' for the controller's own", file=out)
    print(f"  ratio tracking error: rms {f('ratio_error_rms', '.4f')}, max {f('ratio_error_max', '.4f')} "
          f"(geometric ratio vs the controller's setpoint, spin-up skipped; the steps' transients included)", file=out)
    if sm.get("shift_figures"):
        from ..sil import describe_shift_figures
        print("  shift figures: " + describe_shift_figures(sm["shift_figures"]), file=out)
    print(f"  efficiency: {f('efficiency', '.4f')} cumulative, {f('efficiency_mean_under_load', '.4f')} mean "
          "under load", file=out)
    print(f"  slip: {f('pins_slipping_mean', '.1f')} of {f('pins_in_contact_mean', '.1f')} pins in contact "
          f"slipping on average, mean pin slip speed {f('chain_slip_mean_m_per_s', '.3g')} m/s", file=out)
    print(f"  messages: {sm.get('messages_received')} received, lost: {sm.get('messages_lost')}", file=out)
    print(f"  recording: {sm['recording']}  (open it with: rerun {sm['recording']})", file=out)
    if sm.get("bag"):
        print(f"  rosbag2 bag: {sm['bag']}  (ros2 bag info / play, Foxglove, PlotJuggler)", file=out)


def run_session(scenario: str, rrd: Path, *, mode: str = "realtime", params: str | None = None,
                timeout_s: float | None = None, progress: bool = True, env: dict | None = None,
                err=sys.stderr, stall_s: float = STALL_S, rt_scheduling: bool = True) -> tuple[int, dict | None]:
    """Run the product on ``scenario``; (exit status, summary).  Status 130 after a signal.

    ``rt_scheduling``: in realtime mode with the shipped parameter file (no ``params``), the plant gets
    :func:`realtime_overrides`; a parameter file of one's own keeps its scheduling values."""
    from ..params import ConfigError
    from . import bringup
    from ..scenario import load_scenario
    try:
        sc = load_scenario(scenario)
    except ConfigError as exc:
        raise SessionError(str(exc)) from None
    over = {"scenario": str(Path(scenario).resolve()) if Path(scenario).suffix in (".yaml", ".yml") else scenario,
            "mode": mode, "logger": "true"}
    if params:
        over["params"] = str(Path(params).resolve())
    try:
        cmds = bringup.plan(None, over)
    except bringup.BringupError as exc:
        raise SessionError(str(exc)) from None
    env = dict(env if env is not None else os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    tmp = Path(tempfile.mkdtemp(prefix="cvt_session_"))
    prog_file, sum_file = tmp / "progress.json", tmp / "counts.json"
    by_name = {Path(c[0]).name: c for c in cmds}
    logger_cmd = by_name["rerun_logger"] + ["-p", f"save:={rrd}", "-p", f"progress_file:={prog_file}",
                                             "-p", f"summary_file:={sum_file}"]
    sched = realtime_overrides(mode) if rt_scheduling and not params else []
    plant_cmd = by_name["sim_node"] + [a for prm in sched for a in ("-p", prm)]
    tcu_cmd = by_name["tcu_node"] + ["-p", "exit_after_scenario:=true"]
    procs: dict[str, subprocess.Popen] = {}
    logs = {name: open(tmp / f"{name}.log", "w") for name in ("rerun_logger", "sim_node", "tcu_node")}
    rc = 0
    bar = None
    with StopFlag() as stop:
        try:
            procs["rerun_logger"] = subprocess.Popen(logger_cmd, env=env, stdout=logs["rerun_logger"],
                                                     stderr=subprocess.STDOUT, start_new_session=True)
            t0 = time.monotonic()
            while not prog_file.exists() and not stop and procs["rerun_logger"].poll() is None:
                if time.monotonic() - t0 > LOGGER_READY_S:
                    raise SessionError(f"rerun_logger did not start within {LOGGER_READY_S:g} s")
                time.sleep(0.1)
            if procs["rerun_logger"].poll() is not None:
                raise SessionError("rerun_logger stopped at start-up: "
                                   + (tmp / "rerun_logger.log").read_text().strip().splitlines()[-1:][0]
                                   if (tmp / "rerun_logger.log").read_text().strip() else "rerun_logger stopped")
            for name, cmd in (("sim_node", plant_cmd), ("tcu_node", tcu_cmd)):
                procs[name] = subprocess.Popen(cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT,
                                               start_new_session=True)
            print(f"cvt-sim session: scenario {sc.name} ({sc.duration_s:g} s simulated, mode {mode}); "
                  f"recording to {rrd}", file=err, flush=True)
            if sched:
                print(f"cvt-sim session: plant scheduling {' '.join(sched)} (--plain-scheduling: none)", file=err,
                      flush=True)
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=round(sc.duration_s, 3), desc="simulated time", unit="s", file=err, mininterval=0.5,
                           bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
            t_start = time.monotonic()
            first_t = None
            last_t, last_change = None, t_start
            while not stop:
                if procs["tcu_node"].poll() is not None:         # scenario played (or the controller failed)
                    if procs["tcu_node"].returncode != 0:
                        rc = procs["tcu_node"].returncode
                    break
                dead = [n for n in ("sim_node", "rerun_logger") if procs[n].poll() is not None]
                if dead:
                    rc = procs[dead[0]].returncode or 1
                    print(f"cvt-sim session: {dead[0]} stopped (status {procs[dead[0]].returncode})", file=err)
                    break
                if timeout_s is not None and time.monotonic() - t_start > timeout_s:
                    rc = 124
                    print(f"cvt-sim session: timed out after {timeout_s:g} s", file=err)
                    break
                try:
                    sim_t = json.loads(prog_file.read_text())["sim_time_s"]
                except (OSError, ValueError, KeyError):
                    sim_t = None
                now = time.monotonic()
                if sim_t and sim_t != last_t:
                    last_t, last_change = sim_t, now
                elif last_t is not None and now - last_change > stall_s:
                    rc = 1
                    print(f"cvt-sim session: the plant stopped advancing at t = {last_t:.3f} s (no new status for "
                          f"{stall_s:g} s of wall time; its last log line follows)", file=err)
                    break
                if bar is not None and sim_t:
                    first_t = first_t if first_t is not None else sim_t
                    n = round(min(bar.total, max(0.0, sim_t - first_t)), 2)
                    if n > bar.n:
                        bar.update(n - bar.n)
                time.sleep(0.2)
            if stop:
                rc = 130
        finally:
            if bar is not None:
                bar.close()
            for name in ("tcu_node", "sim_node", "rerun_logger"):      # the logger last: it sees everything
                if name in procs:
                    code = _stop(procs[name])
                    if name == "rerun_logger" and code not in (0, None):
                        rc = rc or code
            for f in logs.values():
                f.close()
    if rc not in (0, 130):
        for name in ("sim_node", "tcu_node", "rerun_logger"):
            text = (tmp / f"{name}.log").read_text().strip().splitlines()
            if text:
                print(f"  {name}: {text[-1]}", file=err)
    if sched:       # what the system refused of the scheduling asked for (the plant ran on without it)
        for line in (tmp / "sim_node.log").read_text(errors="replace").splitlines():
            if "refused" in line:
                print(f"cvt-sim session: the plant: {line.split(']: ', 1)[-1]}", file=err)
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)
    if not rrd.exists():
        return rc or 1, None
    sm = summarize(rrd, scenario=sc)
    sm["mode"] = mode
    if stop.signum is not None:
        sm["interrupted"] = True
    return rc, sm


def cmd_session(a) -> int:
    from ..telemetry.recording import check_writable
    try:
        rrd = check_writable(a.rrd, "--rrd")
        if not (a.stall > 0):
            raise SessionError(f"--stall {a.stall}: must be a positive number of seconds")
        rc, sm = run_session(a.scenario, rrd, mode=a.mode, params=a.params, timeout_s=a.timeout,
                             progress=not a.quiet, stall_s=a.stall, rt_scheduling=not a.plain_scheduling)
    except SessionError as exc:
        print(f"cvt-sim: error: {exc}", file=sys.stderr)
        return 2
    if sm is not None:
        if a.json:
            print(json.dumps(sm, indent=2))
        else:
            if sm.get("interrupted"):
                print("cvt-sim session: interrupted; the recording holds everything up to the stop")
            print_summary(sm)
    return rc


def add_parser(sub) -> None:
    """``cvt-sim session`` (registered by cli.build_parser)."""
    s = sub.add_parser("session", help="the whole product on a scenario: plant + mock controller + Rerun logger, "
                                       "then a summary from the recording")
    s.add_argument("--scenario", default="default", help="shipped scenario name or YAML file")
    s.add_argument("--mode", choices=("realtime", "fast", "lockstep"), default="realtime")
    s.add_argument("--rrd", default=str(Path("out") / "session.rrd"), help="recording to write")
    s.add_argument("--params", help="ROS parameter file (default: the shipped configs/ros/default.yaml)")
    s.add_argument("--plain-scheduling", action="store_true",
                   help="realtime mode: leave the plant at normal scheduling (by default, with the shipped parameter "
                        "file, it writes its outputs from a child process and its stepping thread runs alone on the "
                        "last CPU at SCHED_FIFO 80 with its memory locked, where the system allows)")
    s.add_argument("--timeout", type=float, default=None, help="stop after this many wall seconds")
    s.add_argument("--stall", type=float, default=STALL_S, help="end with an error (status 1) when the plant's "
                   "simulated time has not advanced for this many wall seconds (a paused or faulted plant)")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_session)
