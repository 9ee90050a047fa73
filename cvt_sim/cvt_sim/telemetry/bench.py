"""Benchmark of streamed recordings: ``python -m cvt_sim.telemetry.bench [--duration 60]``.

Runs ``cvt-sim run --rrd`` at its default settings in a child process and prints the figures
the README quotes: peak resident memory of that process, wall time spent recording (taking
the outputs, buffering, logging, closing) as a share of the run's wall time, real-time factor,
file size and records.  Goals: under 500 MB resident for a 60 s run, recording under 20 %.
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
    ap.add_argument("extra", nargs="*", help="further 'cvt-sim run' options (after --)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(a.keep) if a.keep else Path(tmp) / "bench.rrd"
        cmd = [sys.executable, "-m", "cvt_sim.cli", "run", "--config", a.config, "--duration", str(a.duration),
               "--rrd", str(rrd), "--json", "--quiet", *a.extra]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            print(p.stderr, file=sys.stderr)
            return p.returncode
        s = json.loads(p.stdout)
        size = rrd.stat().st_size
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
