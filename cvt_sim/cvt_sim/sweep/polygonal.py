"""Polygonal studies on the sweep engine (``cvt-sim polygonal-sweep``): resumable, parallel, on any Dask cluster.

:func:`run_study` runs the points of :func:`cvt_sim.analysis.study.make_points` with
:func:`cvt_sim.analysis.study.polygonal_point` on :func:`cvt_sim.sweep.run_points` (the V8 convergence
benchmark, :mod:`cvt_sim.sweep.v8_convergence`, has its own point function).  The analysis itself lives in
:mod:`cvt_sim.analysis`, which never imports the engine.
"""
from __future__ import annotations

from typing import Any

import argparse
import os
from pathlib import Path

import numpy as np

from ..analysis.cli import SWEEP_JSON, dump_json, parse_speeds
from ..analysis.io import RunReadError
from ..analysis.study import compare, make_points, point_columns, polygonal_point
from .engine import run_points
from .point import warm_kernel
from .spec import point_key


def run_study(points: list[dict[str, Any]], out_dir, *, workers: int | None = None,
              progress: bool = False) -> list[dict[str, Any]]:
    """Run the points on the sweep engine (resumable in ``out_dir``); summaries in the points' order."""
    import json
    run = run_points(points, polygonal_point, out_dir, workers=workers, serial=workers == 1, warm=warm_kernel,
                     progress=progress, desc="polygonal sweep", flatten=point_columns)
    if run.interrupted:
        raise KeyboardInterrupt
    rows = {r["point_id"]: r for r in run.table.to_dict("records")}
    out = []
    for p in points:
        r = rows.get(p.get("point_id") or point_key(p))
        if r is None or r.get("status") not in ("ok", "not steady") or not isinstance(r.get("summary_json"), str):
            msg = r.get("message") if r else "no result"
            raise RuntimeError(f"polygonal run {p['variant']} at {p['speed_m_per_s']:g} m/s failed: {msg}")
        out.append(json.loads(r["summary_json"]))
    return out


# ---- polygonal sweep ---------------------------------------------------------
def cmd_polygonal_sweep(a: argparse.Namespace) -> int:
    from ..analysis.figures import resonance_map
    speeds = parse_speeds(a.speeds)
    if len(speeds) < 2:
        raise RunReadError("--speeds: a sweep needs at least two speeds")
    if not (0.3 <= a.ratio <= 3.0):
        raise RunReadError(f"--ratio: {a.ratio} outside [0.3, 3]")
    if a.warmup <= 0 or a.window <= 0:
        raise RunReadError("--warmup and --window must be positive")
    workers = a.workers if a.workers and a.workers > 0 else min(2, os.cpu_count() or 1)
    kw = {"method": a.method, "warmup_s": a.warmup, "window_s": a.window, "record_dt_s": a.record_dt,
          "dt_fraction": a.dt_fraction}
    out = Path(a.out)
    if a.save_runs:
        kw["save_npz_dir"] = str(out / "npz")
    summaries = run_study(make_points(speeds, a.ratio, kw), out / "runs", workers=workers, progress=not a.quiet)
    cmp = compare(summaries)
    figs = resonance_map(cmp, summaries, out)
    dump_json({"speeds_m_per_s": speeds, "ratio": a.ratio, "settings": kw, "workers": workers, "comparison": cmp,
               "runs": summaries, "figures": [p.name for p in figs]}, out / SWEEP_JSON)
    g = cmp["geomean"]
    print(f"polygonal sweep: {len(speeds)} speeds x 2 variants at ratio {a.ratio:g} ({a.method}, {workers} workers)")
    print("  speed   f_p/f1  ratio o1 disp  o2 disp  o1 force  o2 force  torque RMS")
    for j, v in enumerate(cmp["speeds_m_per_s"]):
        gm = [float(np.exp(np.mean(np.log(cmp["ratios"][k][j])))) for k in
              ("order1_displacement_m", "order2_displacement_m", "order1_force_N", "order2_force_N")]
        print(f"  {v:5.2f}  {cmp['f_p_over_f1']['involute'][j]:6.2f}  " + "  ".join(f"{x:8.3f}" for x in gm)
              + f"  {cmp['torque_rms_ratio'][j]:8.3f}")
    print(f"  geometric mean: o1 disp {g['order1_displacement_m']:.3f}, o2 disp {g['order2_displacement_m']:.3f}, "
          f"o1 force {g['order1_force_N']:.3f}, o2 force {g['order2_force_N']:.3f}, torque RMS {g['torque_rms']:.3f}")
    print(f"  wrote {', '.join(p.name for p in figs)} (+ CSV) and {SWEEP_JSON} to {out}")
    return 0


def add_parser(sub) -> None:
    """``cvt-sim polygonal-sweep`` (registered by cli.build_parser)."""
    s = sub.add_parser("polygonal-sweep", help="involute vs pinned over chain speeds: resonance map, landing dh")
    s.add_argument("--speeds", default="1.4:3.4:0.25", help="START:STOP:STEP or a list [m/s] (default %(default)s)")
    s.add_argument("--ratio", type=float, default=1.0, help="geometric ratio (default %(default)s)")
    s.add_argument("--method", choices=("rk4", "semi_implicit", "linear_implicit"), default="rk4",
                   help="integrator (default %(default)s, as V8: at half its limit, halving the step moves the "
                        "ratios <= 2.7 %%; semi-implicit Euler is not converged there, see the docs, Polygonal action and V8)")
    s.add_argument("--dt-fraction", type=float, default=0.5,
                   help="step as a fraction of the method's limit (default %(default)s, as V8)")
    s.add_argument("--warmup", type=float, default=0.3, help="warm-up before the window [s]")
    s.add_argument("--window", type=float, default=0.5, help="analysis window [s]")
    s.add_argument("--record-dt", type=float, default=1e-4, help="record interval [s]")
    s.add_argument("--workers", type=int, default=0, help="processes (default: min(2, CPUs))")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--save-runs", action="store_true",
                   help="also keep every run's recorded window as DIR/npz/VARIANT_SPEED.npz (for analyze / compare)")
    s.set_defaults(func=cmd_polygonal_sweep)
