"""Benchmark of streamed recordings: ``python -m cvt_sim.telemetry.bench [--duration 60]``.

Runs ``cvt-sim run --rrd`` at its default settings in a child process and prints the figures
the README quotes: peak resident memory of that process, wall time spent recording (taking
the outputs, buffering, logging, closing) as a share of the run's wall time, real-time factor,
file size and records.  Goals: under 500 MB resident for a 60 s run, recording under 20 %.

Then (``--baseline``, the default) the same steps from the same settled state without recording, in
this process, in the same chunks: the run's real-time factor against that one is the recording's
whole cost, the Rerun SDK's own encoder and writer threads included (they share the cores).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

RSS_GOAL_MB = 500.0
RECORD_SHARE_GOAL = 0.20


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cvt_sim.telemetry.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="physical_involute")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    ap.add_argument("--keep", help="keep the recording at this path")
    ap.add_argument("--no-baseline", dest="baseline", action="store_false",
                    help="skip the same run without recording")
    ap.add_argument("extra", nargs="*", help="further 'cvt-sim run' options (after --)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(a.keep) if a.keep else Path(tmp) / "bench.rrd"
        state = Path(tmp) / "settled.npz"
        cmd = [sys.executable, "-m", "cvt_sim.cli", "run", "--config", a.config, "--duration", str(a.duration),
               "--rrd", str(rrd), "--json", "--quiet", "--save-state", str(state), *a.extra]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            print(p.stderr, file=sys.stderr)
            return p.returncode
        s = json.loads(p.stdout)
        size = rrd.stat().st_size
        base = _baseline(a.config, state, s["steps"], s["records"]) if a.baseline else None
    load = os.getloadavg()
    ok_rss = s["peak_rss_MB"] < RSS_GOAL_MB
    ok_rec = s["record_fraction_of_wall"] < RECORD_SHARE_GOAL
    print(f"recording benchmark: {a.config}, {s['duration_s']:.1f} s simulated, {s['records']} records "
          f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    print(f"  wall {s['wall_s']:.1f} s, real-time factor {s['real_time_factor']:.3f}")
    print(f"  peak resident memory {s['peak_rss_MB']:.0f} MB (goal < {RSS_GOAL_MB:.0f}: {'ok' if ok_rss else 'MISSED'})")
    print(f"  recording {s['record_s']:.1f} s = {100 * s['record_fraction_of_wall']:.1f} % of the wall time "
          f"(goal < {100 * RECORD_SHARE_GOAL:.0f} %: {'ok' if ok_rec else 'MISSED'})")
    print(f"  file {size / 1e6:.1f} MB")
    if "cpu_s" in s:
        other = s["cpu_s"] - s["main_thread_cpu_s"]
        print(f"  CPU time of the run: {s['cpu_s']:.1f} s, of which the stepping thread {s['main_thread_cpu_s']:.1f} s "
              f"and the other threads (Rerun SDK encoding and writing) {other:.1f} s = "
              f"{100 * other / s['main_thread_cpu_s']:.1f} % of the stepping thread's")
    if base is not None:
        cost = 1.0 - s["real_time_factor"] / base
        print(f"  the same steps without recording (this process, just after): real-time factor {base:.3f} -> the "
              f"recording costs {100 * cost:.1f} % of the run's speed, its SDK threads included")
    return 0


def _baseline(config: str, state: Path, steps: int, records: int) -> float:
    """Real-time factor of the same steps from the same settled state, in the run's chunks, nothing recorded."""
    import time

    from ..model import ChainModel, ChainState
    from ..params import load_config
    from ..simulate import Simulator
    cfg = load_config(config)
    settled = ChainState.load(state, ChainModel.from_config(cfg))
    sim = Simulator.from_config(cfg, settled=settled, inputs=ChainState.load_inputs(state))
    every = max(1, steps // max(1, records - 1))
    w = time.perf_counter()
    done = 0
    while done < steps:
        m = min(every, steps - done)
        sim.advance(m)
        done += m
    return sim.state.t / (time.perf_counter() - w)


if __name__ == "__main__":
    sys.exit(main())
