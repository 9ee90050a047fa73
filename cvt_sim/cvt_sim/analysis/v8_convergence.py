"""V8 window, warm-up and step convergence: a benchmark that prints figures (not a test).

One long recording per (variant, speed, integrator, step) is analysed over several
windows cut from it, so that "the window doubled" is the *same* trajectory analysed
over twice the time (the simulation is deterministic: the first 1 s of a 2 s
recording is the 1 s recording).  For every window the script prints V8's
geometric-mean involute/pinned ratios (:func:`cvt_sim.analysis.study.compare`, what the V8 case asserts on) and the
steadiness figures per speed, and the relative change of every ratio between a
window and its double, or between two steps on the same window.

    python -m cvt_sim.analysis.v8_convergence run --out DIR --speeds 1.4:3.4:0.25 \\
        --record-s 2.0 --windows 0.3:0.8,0.3:1.3,0.3:2.3
    python -m cvt_sim.analysis.v8_convergence report --out DIR --speeds 1.65:3.15:0.25 \\
        --pair 0.3:1.3,0.3:2.3
    python -m cvt_sim.analysis.v8_convergence report --out DIR --step 0.5,0.25 --window 0.3:1.3

Runs go through the sweep engine (resumable: stored runs in ``DIR`` are not run again).
Window bounds are seconds after the end of the settle (``a:b`` = from ``a`` to ``b``; the
warm-up is ``a``); the recording starts at the smallest ``a`` and by default ends at the
largest ``b``.  ``report --step fa,fb`` compares two step fractions (``--method-b`` another
integrator) on one window; ``--out`` takes a comma-separated list of result directories.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any

import numpy as np

from .polygonal import ORDER_BAND_REL, SPAN_POINTS_M, TORQUE_CUTOFF_HZ
from .study import DEFAULT_RECORD_DT_S, STEADY_RATIO_REL, STEADY_SPEED_REL, STEADY_TENSION_REL, compare

# the V8 case's analysis settings (cvt_sim.validation.v8 takes the same constants)
V8_ANALYSIS = {"record_dt_s": DEFAULT_RECORD_DT_S, "span_offset_m": SPAN_POINTS_M[-1], "band_rel": ORDER_BAND_REL,
               "torque_cutoff_Hz": TORQUE_CUTOFF_HZ}

RATIO_KEYS = ("order1_displacement_m", "order1_force_N", "order2_displacement_m", "order2_force_N",
              "torque_rms", "torque_pp_lowpass")
WINDOW_CHANGE_TOL = 0.05     # validation-targets V8: doubling the windows changes the ratios by < 5 %


def _range(text: str) -> list[float]:
    if ":" in text:
        lo, hi, step = (float(x) for x in text.split(":"))
        n = int(round((hi - lo) / step)) + 1
        return [round(lo + k * step, 6) for k in range(n)]
    return [float(x) for x in text.split(",")]


def _windows(text: str) -> list[tuple[float, float]]:
    out = []
    for w in text.split(","):
        a, b = (float(x) for x in w.split(":"))
        if not 0.0 <= a < b:
            raise SystemExit(f"window {w!r}: need 0 <= start < end")
        out.append((a, b))
    return out


def convergence_point(point: dict[str, Any]) -> dict[str, Any]:
    """Sweep-engine point: one long recording, analysed over every listed window (seconds after settling)."""
    from .polygonal import analyze
    from .study import record_point, strip
    wins = [tuple(w) for w in point["windows"]]
    a0 = min(a for a, _ in wins)
    run, setup = record_point(point["variant"], point["speed_m_per_s"], point["ratio"], method=point["method"],
                              dt_fraction=point["dt_fraction"], warmup_s=a0, window_s=point["record_s"],
                              record_dt_s=point["record_dt_s"], clamp=point.get("clamp", "pressure"))
    t_rec = float(run.t[0])                     # time of the first record = a0 after settling
    out = []
    for a, b in wins:
        an = analyze(run, t_rec + (a - a0), t_rec + (b - a0), points_m=tuple(point["points_m"]),
                     band_rel=point["band_rel"], torque_cutoff_Hz=point["torque_cutoff_Hz"])
        s = strip(an.summary())
        s["setup"] = dict(setup, warmup_s=a, window_s=b - a)
        out.append(s)
    return {"status": "ok", "message": "", "wall_s": setup["wall_s"],
            "summaries_json": json.dumps(out, default=float)}


def make_points(speeds, windows, record_s, method="semi_implicit", dt_fraction=0.5, ratio=1.0,
                defaults=None, clamp="pressure") -> list[dict[str, Any]]:
    d = dict(V8_ANALYSIS if defaults is None else defaults)
    pts = []
    for v in speeds:
        for var in ("involute", "pinned"):
            pts.append({"study": "v8-convergence", "variant": var, "speed_m_per_s": float(v), "ratio": ratio,
                        "method": method, "dt_fraction": dt_fraction, "record_s": record_s,
                        "windows": [list(w) for w in windows], "record_dt_s": d["record_dt_s"],
                        "points_m": [-d["span_offset_m"], 0.0, d["span_offset_m"]], "band_rel": d["band_rel"],
                        "torque_cutoff_Hz": d["torque_cutoff_Hz"]})
            if clamp != "pressure":                  # (pressure-clamped point ids stay those already stored)
                pts[-1]["clamp"] = clamp
    return pts


def load(out_dirs) -> list[dict[str, Any]]:
    """Every stored summary in the (comma-separated) result directories: one per (run, window)."""
    from ..sweep.engine import stored_rows
    rows = {}
    for d in str(out_dirs).split(","):
        rows.update(stored_rows(d))
    summ = []
    for r in rows.values():
        if r.get("status") != "ok":
            continue
        for s in json.loads(r["summaries_json"]):
            summ.append(s)
    return summ


def select(summ, speeds, window, method="semi_implicit", dt_fraction=0.5, clamp="pressure"):
    a, b = window
    pick = {}
    for s in summ:
        st = s["setup"]
        if (st["method"] == method and st.get("clamp", "pressure") == clamp and abs(st["dt_s"] / st["dt_limit_s"] - dt_fraction) < 1e-9
                and abs(st["warmup_s"] - a) < 1e-9 and abs(st["window_s"] - (b - a)) < 1e-9
                and any(abs(st["speed_m_per_s"] - v) < 1e-9 for v in speeds)):
            pick[(st["speed_m_per_s"], st["variant"])] = s
    missing = [(v, var) for v in speeds for var in ("involute", "pinned")
               if not any(abs(k[0] - v) < 1e-9 and k[1] == var for k in pick)]
    if missing:
        raise SystemExit(f"no stored run for {missing[:4]}{' ...' if len(missing) > 4 else ''} "
                         f"({method}, {dt_fraction:g} of the limit, window {a:g}:{b:g} s)")
    return list(pick.values())


def steadiness_rows(summaries) -> list[dict[str, Any]]:
    by = {}
    for s in summaries:
        by.setdefault(s["setup"]["speed_m_per_s"], {})[s["variant"]] = s
    rows = []
    for v in sorted(by):
        i, p = by[v]["involute"], by[v]["pinned"]
        ti, tp = i["span_modes"]["tension_N"], p["span_modes"]["tension_N"]
        rows.append({"speed": v, "speed_dev_inv": i["steadiness"]["speed_rel_dev"],
                     "speed_dev_pin": p["steadiness"]["speed_rel_dev"],
                     "drift_inv": i["steadiness"]["ratio_rel_drift"], "drift_pin": p["steadiness"]["ratio_rel_drift"],
                     "T_inv": ti, "T_pin": tp, "tension_mismatch": abs(ti / tp - 1.0),
                     "fp_f1_inv": i["span_modes"]["f_p_over_f1"], "fp_f1_pin": p["span_modes"]["f_p_over_f1"]})
    return rows


def print_steadiness(summaries) -> bool:
    print("  speed  |dv|/v inv  pin   drift inv  pin    T inv   T pin  mismatch  f_p/f1 inv pin  steady")
    ok_all = True
    for r in steadiness_rows(summaries):
        ok = (max(r["speed_dev_inv"], r["speed_dev_pin"]) <= STEADY_SPEED_REL
              and max(r["drift_inv"], r["drift_pin"]) <= STEADY_RATIO_REL
              and r["tension_mismatch"] <= STEADY_TENSION_REL)
        ok_all &= ok
        print(f"  {r['speed']:5.3g}  {r['speed_dev_inv']:7.2%} {r['speed_dev_pin']:7.2%}  {r['drift_inv']:7.3%} "
              f"{r['drift_pin']:7.3%}  {r['T_inv']:6.0f}  {r['T_pin']:6.0f}  {r['tension_mismatch']:7.1%}   "
              f"{r['fp_f1_inv']:5.2f} {r['fp_f1_pin']:5.2f}  {'yes' if ok else 'NO'}")
    return ok_all


def geomeans(summaries) -> dict[str, Any]:
    cmp = compare(summaries)
    g = {k: cmp["geomean"][k] for k in RATIO_KEYS}
    g["share"] = {k: cmp["share_lower"][k] for k in RATIO_KEYS[:4]}
    g["cmp"] = cmp
    return g


def print_geomeans(label: str, g) -> None:
    print(f"  {label:24s} " + "  ".join(f"{g[k]:.3f}" for k in RATIO_KEYS)
          + "   share lower " + " ".join(f"{g['share'][k]:.2f}" for k in RATIO_KEYS[:4]))


def print_change(la: str, ga, lb: str, gb, tol: float = WINDOW_CHANGE_TOL) -> float:
    ch = {k: gb[k] / ga[k] - 1.0 for k in RATIO_KEYS}
    worst = max(abs(ch[k]) for k in RATIO_KEYS[:5])       # the pp torque ratio is reported, not asserted
    print(f"  {la} -> {lb}: " + "  ".join(f"{k} {ch[k]:+.1%}" for k in RATIO_KEYS)
          + f"   worst asserted |change| {worst:.1%} ({'<' if worst < tol else '>='} {tol:.0%})")
    return worst


def print_pointwise(sa, sb) -> None:
    """Per speed and point: the ratio under a and under b (where does the geometric mean move?)."""
    ca, cb = compare(sa), compare(sb)
    for key in RATIO_KEYS[:4]:
        print(f"  {key}:")
        for v, ra, rb in zip(ca["speeds_m_per_s"], ca["ratios"][key], cb["ratios"][key]):
            print(f"    {v:5.3g} m/s  " + "  ".join(f"{x:.3f}->{y:.3f}" for x, y in zip(ra, rb)))


def print_amplitudes(sa, sb, key="order1", q="displacement_m", scale=1e6, unit="um") -> None:
    """Per run and point: the amplitude under a and under b."""
    ia = {(s["setup"]["speed_m_per_s"], s["variant"]): s for s in sa}
    for s in sorted(sb, key=lambda s: (s["setup"]["speed_m_per_s"], s["variant"])):
        k = (s["setup"]["speed_m_per_s"], s["variant"])
        a, b = ia[k]["amplitudes"][key][q], s["amplitudes"][key][q]
        print(f"    {k[0]:5.3g} {k[1]:8s} " + "  ".join(f"{x * scale:8.2f}->{y * scale:8.2f}" for x, y in zip(a, b))
              + f" {unit}")


def cmd_run(a) -> int:
    from ..sweep import warm_kernel
    from ..sweep.engine import run_points
    wins = _windows(a.windows)
    a0, b1 = min(w[0] for w in wins), max(w[1] for w in wins)
    record_s = a.record_s if a.record_s else b1 - a0
    if a0 + record_s < b1 - 1e-9:
        raise SystemExit(f"--record-s {record_s:g} does not reach the window end {b1:g} s")
    pts = make_points(_range(a.speeds), wins, record_s, a.method, a.dt_fraction, clamp=a.clamp)
    print(f"load average at start: {os.getloadavg()}", flush=True)
    run = run_points(pts, convergence_point, a.out, workers=a.workers, serial=a.workers == 1,
                     warm=warm_kernel, progress=True, desc="v8 convergence")
    walls = [w for w in run.table.get("wall_s", []) if isinstance(w, float) and math.isfinite(w)]
    print(f"ran {run.ran}, stored before {run.skipped}; {run.wall_s:.0f} s wall; per run "
          f"{np.mean(walls) if walls else math.nan:.0f} s; load average at end: {os.getloadavg()}")
    bad = [r for r in run.table.to_dict("records") if r.get("status") != "ok"]
    for r in bad:
        print("FAILED", r.get("point_id"), r.get("message"))
    return 1 if bad or run.interrupted else 0


def cmd_report(a) -> int:
    summ = load(a.out)
    speeds = _range(a.speeds)
    print(f"speeds {speeds[0]:g}-{speeds[-1]:g} m/s ({len(speeds)}); columns: " + ", ".join(RATIO_KEYS))
    if a.step:
        fa, fb = (float(x) for x in a.step.split(","))
        (w,) = _windows(a.window)
        sa = select(summ, speeds, w, a.method, fa)
        mb = a.method_b or a.method
        sb = select(summ, speeds, w, mb, fb)
        ga, gb = geomeans(sa), geomeans(sb)
        la, lb = f"{a.method} {fa:g} limit", f"{mb} {fb:g} limit"
        print_geomeans(la, ga)
        print_geomeans(lb, gb)
        print_change(la, ga, lb, gb)
        print_pointwise(sa, sb)
        print("  order-1 displacement amplitudes per run and point:")
        print_amplitudes(sa, sb)
        print("  span tension [N]: " + "; ".join(
            f"{r['speed']:.3g} {r['T_inv']:.0f}/{r['T_pin']:.0f} -> {q['T_inv']:.0f}/{q['T_pin']:.0f}"
            for r, q in zip(steadiness_rows(sa), steadiness_rows(sb))))
        return 0
    wins = _windows(a.windows) if a.windows else sorted({(s["setup"]["warmup_s"],
                                                          s["setup"]["warmup_s"] + s["setup"]["window_s"])
                                                         for s in summ})
    gm = {}
    for w in wins:
        try:
            sel = select(summ, speeds, w, a.method, a.dt_fraction, a.clamp)
        except SystemExit as exc:
            print(f"  window {w[0]:g}:{w[1]:g}: {exc}")
            continue
        print(f"window {w[0]:g}:{w[1]:g} s (warm-up {w[0]:g} s, {w[1] - w[0]:g} s)")
        steady = print_steadiness(sel)
        gm[w] = geomeans(sel)
        print_geomeans("geometric means", gm[w])
        print(f"  all steady: {steady}")
    for pair in (a.pair or []):
        wa, wb = _windows(pair)
        if wa in gm and wb in gm:
            print_change(f"{wa[0]:g}:{wa[1]:g}", gm[wa], f"{wb[0]:g}:{wb[1]:g}", gm[wb])
            if a.pointwise:
                print_pointwise(select(summ, speeds, wa, a.method, a.dt_fraction, a.clamp),
                                select(summ, speeds, wb, a.method, a.dt_fraction, a.clamp))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m cvt_sim.analysis.v8_convergence", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the recordings (resumable)")
    r.add_argument("--out", required=True)
    r.add_argument("--speeds", default="1.4:3.4:0.25", help="lo:hi:step or a comma list [m/s]")
    r.add_argument("--windows", default="0.3:0.8,0.3:1.3,0.3:2.3", help="a:b,... seconds after settling")
    r.add_argument("--record-s", type=float, default=0.0, help="recording length (default: to the last window end)")
    r.add_argument("--method", default="semi_implicit")
    r.add_argument("--dt-fraction", type=float, default=0.5)
    r.add_argument("--clamp", choices=("pressure", "fixed"), default="pressure")
    r.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    q = sub.add_parser("report", help="print the figures of the stored runs")
    q.add_argument("--out", required=True, help="result directory (or a comma-separated list)")
    q.add_argument("--speeds", default="1.4:3.4:0.25")
    q.add_argument("--windows", default="")
    q.add_argument("--pair", action="append", help="a:b,c:d - print the change from window a:b to c:d")
    q.add_argument("--pointwise", action="store_true")
    q.add_argument("--method", default="semi_implicit")
    q.add_argument("--method-b", default="", help="with --step: the second run set's method")
    q.add_argument("--dt-fraction", type=float, default=0.5)
    q.add_argument("--clamp", choices=("pressure", "fixed"), default="pressure")
    q.add_argument("--step", default="", help="fa,fb: compare dt fractions fa and fb on --window")
    q.add_argument("--window", default="0.3:1.3")
    a = p.parse_args(argv)
    return cmd_run(a) if a.cmd == "run" else cmd_report(a)


if __name__ == "__main__":
    sys.exit(main())
