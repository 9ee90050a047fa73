"""``cvt-sim analyze``, ``cvt-sim compare`` and ``cvt-sim polygonal-sweep`` (polygonal action, thesis Figs. 30-34).

::

    cvt-sim analyze FILE.npz|FILE.rrd --out DIR [--t-start S] [--t-end S] [--points -0.04,0,0.04] [--json]
                    [--log-rrd [FILE.rrd]]
    cvt-sim compare A.npz B.npz --out DIR [--json]
    cvt-sim polygonal-sweep --speeds 1.4:3.4:0.25 [--ratio R] [--workers N] --out DIR

``analyze`` writes Figs. 30-34 (PNG, a CSV beside each) and ``summary.json``, and with
``--log-rrd`` the results as their own entities into a recording with the analysed
recording's id (:mod:`cvt_sim.analysis.rrd_log`; default ``DIR/analysis.rrd``);
``compare`` the same figures with both runs and ``compare.json`` with the
ratios A/B; ``polygonal-sweep`` runs the involute and pinned physical sets over
the chain speeds (V8 set-up: no load, equal clamp pressures, physical inertia)
on the sweep engine (parallel worker processes, resumable: runs already in
``DIR/runs`` are not repeated) and draws the resonance map and landing dh against speed
(``sweep.json``, ``resonance_map.png/.csv``, ``landing_dh.png/.csv``).
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import jsonsafe
from .io import RunReadError, load_run
from .polygonal import ORDER_BAND_REL, SPAN_POINTS_M, TORQUE_CUTOFF_HZ, analyze

SUMMARY_JSON = "summary.json"
COMPARE_JSON = "compare.json"
SWEEP_JSON = "sweep.json"
ANALYSIS_RRD = "analysis.rrd"


def dump_json(obj, path: Path) -> None:
    """Write a result document by the one JSON convention (:mod:`cvt_sim.jsonsafe`)."""
    jsonsafe.write(path, obj, indent=2)


def _floats(text: str, arg: str) -> list[float]:
    try:
        vals = [float(t) for t in text.split(",")]
    except ValueError:
        raise RunReadError(f"{arg}: {text!r} is not a comma-separated list of numbers") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise RunReadError(f"{arg}: {text!r}: need finite numbers")
    return vals


def parse_speeds(text: str) -> list[float]:
    """``START:STOP:STEP`` (stop included) or a comma-separated list [m/s]."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise RunReadError(f"--speeds: expected START:STOP:STEP, got {text!r}")
        lo, hi, step = _floats(",".join(parts), "--speeds")
        if step <= 0 or hi < lo:
            raise RunReadError(f"--speeds: need STEP > 0 and STOP >= START, got {text!r}")
        n = int(math.floor((hi - lo) / step + 1e-9)) + 1
        vals = [lo + k * step for k in range(n)]
    else:
        vals = _floats(text, "--speeds")
    if any(v <= 0 for v in vals):
        raise RunReadError(f"--speeds: chain speeds must be positive, got {text!r}")
    return [round(v, 12) for v in vals]


def _analysis_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--t-start", type=float, default=None, help="start of the analysis window [s] (default: first record)")
    p.add_argument("--t-end", type=float, default=None, help="end of the analysis window [s] (default: last record)")
    p.add_argument("--points", default=",".join(f"{x:g}" for x in SPAN_POINTS_M),
                   help="span observation points, metres from mid-span along travel (default %(default)s)")
    p.add_argument("--band", type=float, default=ORDER_BAND_REL, help="order band half-width, relative (default %(default)s)")
    p.add_argument("--torque-cutoff", type=float, default=TORQUE_CUTOFF_HZ,
                   help="low-pass cut-off of the torque peak-to-peak [Hz] (default %(default)s)")
    p.add_argument("--no-static", action="store_true", help="skip the static-model landing beside the dynamic one")
    p.add_argument("--json", action="store_true", help="print the summary JSON")


def _analyze_file(path: str, a: argparse.Namespace):
    run = load_run(path)
    return analyze(run, a.t_start, a.t_end, _floats(a.points, "--points"), a.band, a.torque_cutoff,
                   with_static=not a.no_static)


def _print_summary(s: dict[str, Any]) -> None:
    po, md = s["polygonal"], s["span_modes"]
    print(f"{s['label']} ({s['variant']}), window {s['window_s'][0]:.4g}-{s['window_s'][1]:.4g} s")
    print(f"  f_p = {po['f_p_Hz']:.2f} Hz counted ({po['n_passings']} passings; pulley {po['f_pulley_Hz']:.2f} Hz, "
          f"mean-speed v/p {po['f_mean_speed_Hz']:.2f} Hz, {po['mean_speed_bias']:+.2%})")
    print(f"  span: T = {md['tension_N']:.1f} N, v = {md['speed_m_per_s']:.4f} m/s, l = {md['length_m'] * 1e3:.2f} mm, "
          f"f_1 = {md['f_n_Hz'][0]:.1f} Hz, f_p/f_1 = {md['f_p_over_f1']:.3f}")
    for o in ("order1", "order2"):
        a = s["amplitudes"][o]
        print(f"  {o}: displacement " + ", ".join(f"{x * 1e6:.2f}" for x in a["displacement_m"]) + " um, force "
              + ", ".join(f"{x:.3f}" for x in a["force_N"]) + f" N at {s['span_points_m']} m; following elements "
              f"{a['lagrangian_displacement_m'] * 1e6:.2f} um, {a['lagrangian_force_N']:.3f} N")
    tq = s["torque_secondary"]
    print(f"  secondary torque: mean {tq['mean_Nm']:.3f}, RMS ripple {tq['rms_Nm']:.3f}, p-p (<= {tq['cutoff_Hz']:g} Hz) "
          f"{tq['pp_lowpass_Nm']:.3f} N m (raw {tq['pp_raw_Nm']:.3f})")
    ld, st = s["landing"], s.get("landing_static")
    line = (f"  landing: dh {ld['dh_mean_m'] * 1e3:.4f} +- {ld['dh_std_m'] * 1e3:.4f} mm, incidence "
            f"{math.degrees(ld['incidence_mean_rad']):.2f} deg over {ld['n']} pins")
    if st:
        line += f"; static model at R = {st['radius_m'] * 1e3:.3f} mm: dh {st['dh_m'] * 1e3:.4f} mm, " \
                f"incidence {math.degrees(st['incidence_rad']):.2f} deg"
    print(line)


def cmd_analyze(a: argparse.Namespace) -> int:
    from .figures import all_figures
    out = Path(a.out)
    log_rrd = None
    if a.log_rrd is not None:
        from ..telemetry.recording import check_writable
        log_rrd = check_writable(a.log_rrd or out / ANALYSIS_RRD, "--log-rrd")     # before the analysis
    an = _analyze_file(a.file, a)
    figs = all_figures([an], out)
    s = an.summary()
    s["source"] = str(a.file)
    s["figures"] = [p.name for p in figs]
    if log_rrd is not None:
        from .rrd_log import log_analysis
        log_analysis(an, log_rrd, a.file, s)
        s["analysis_rrd"] = str(log_rrd)
    dump_json(s, out / SUMMARY_JSON)
    if a.json:
        print(jsonsafe.dumps(s, indent=2))
    else:
        _print_summary(s)
        print(f"  wrote {len(figs)} figures (PNG + CSV) and {SUMMARY_JSON} to {out}")
        if log_rrd is not None:
            print(f"  logged the analysis under /analysis to {log_rrd} (same recording id as {a.file}; "
                  f"open both: rerun {a.file} {log_rrd})")
    return 0


def _ratio(x, y):
    if isinstance(x, list):
        return [_ratio(u, v) for u, v in zip(x, y)]
    return x / y if y not in (0, 0.0) and y is not None and x is not None else math.nan


def compare_summaries(sa: dict[str, Any], sb: dict[str, Any]) -> dict[str, Any]:
    """Ratios A/B of the polygonal amplitudes, torque ripple and landing dh of two run summaries."""
    amps = {o: {q: _ratio(sa["amplitudes"][o][q], sb["amplitudes"][o][q]) for q in sa["amplitudes"][o]}
            for o in sa["amplitudes"]}
    ta, tb = sa["torque_secondary"], sb["torque_secondary"]
    return {"a": sa["label"], "b": sb["label"], "ratio_a_over_b": {
        "amplitudes": amps, "torque_rms": _ratio(ta["rms_Nm"], tb["rms_Nm"]),
        "torque_pp_lowpass": _ratio(ta["pp_lowpass_Nm"], tb["pp_lowpass_Nm"]),
        "landing_dh": _ratio(sa["landing"]["dh_mean_m"], sb["landing"]["dh_mean_m"])},
        "f_p_over_f1": [sa["span_modes"]["f_p_over_f1"], sb["span_modes"]["f_p_over_f1"]],
        "span_tension_N": [sa["span_modes"]["tension_N"], sb["span_modes"]["tension_N"]]}


def cmd_compare(a: argparse.Namespace) -> int:
    from .figures import all_figures
    an_a, an_b = _analyze_file(a.a, a), _analyze_file(a.b, a)
    out = Path(a.out)
    figs = all_figures([an_a, an_b], out)
    sa, sb = an_a.summary(), an_b.summary()
    doc = {"runs": [dict(sa, source=str(a.a)), dict(sb, source=str(a.b))], "comparison": compare_summaries(sa, sb),
           "figures": [p.name for p in figs]}
    dump_json(doc, out / COMPARE_JSON)
    if a.json:
        print(jsonsafe.dumps(doc, indent=2))
    else:
        _print_summary(sa)
        _print_summary(sb)
        r = doc["comparison"]["ratio_a_over_b"]
        for o in ("order1", "order2"):
            print(f"  A/B {o}: displacement " + ", ".join(f"{x:.3f}" for x in r["amplitudes"][o]["displacement_m"])
                  + ", force " + ", ".join(f"{x:.3f}" for x in r["amplitudes"][o]["force_N"]))
        print(f"  A/B torque RMS {r['torque_rms']:.3f}, p-p low-passed {r['torque_pp_lowpass']:.3f}, "
              f"landing dh {r['landing_dh']:.3f}")
        print(f"  wrote {len(figs)} figures (PNG + CSV) and {COMPARE_JSON} to {out}")
    return 0


# ---- polygonal sweep ---------------------------------------------------------
def cmd_polygonal_sweep(a: argparse.Namespace) -> int:
    from .figures import resonance_map
    from .study import compare, make_points
    from .sweep_study import run_study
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
    p = sub.add_parser("analyze", help="polygonal-action analysis of a recorded run (Figs. 30-34, JSON summary)")
    p.add_argument("file", help="run recorded by 'cvt-sim run' (.npz) or a Rerun recording (.rrd)")
    p.add_argument("--out", required=True, help="output directory")
    _analysis_args(p)
    p.add_argument("--log-rrd", nargs="?", const="", default=None, metavar="FILE.rrd",
                   help="also log the results as entities under /analysis into a recording with the analysed "
                        f"recording's id (default DIR/{ANALYSIS_RRD})")
    p.set_defaults(func=cmd_analyze)

    c = sub.add_parser("compare", help="two runs side by side (e.g. involute vs pinned) with ratios A/B")
    c.add_argument("a", help="run A (.npz/.rrd)")
    c.add_argument("b", help="run B (.npz/.rrd)")
    c.add_argument("--out", required=True, help="output directory")
    _analysis_args(c)
    c.set_defaults(func=cmd_compare)

    s = sub.add_parser("polygonal-sweep", help="involute vs pinned over chain speeds: resonance map, landing dh")
    s.add_argument("--speeds", default="1.4:3.4:0.25", help="START:STOP:STEP or a list [m/s] (default %(default)s)")
    s.add_argument("--ratio", type=float, default=1.0, help="geometric ratio (default %(default)s)")
    s.add_argument("--method", choices=("rk4", "semi_implicit", "linear_implicit"), default="rk4",
                   help="integrator (default %(default)s, as V8: at half its limit, halving the step moves the "
                        "ratios <= 2.7 %%; semi-implicit Euler is not converged there, see README)")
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
