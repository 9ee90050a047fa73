"""V8: dynamic involute vs pinned polygonal action, averaged over operating points (thesis Figs. 30-34).

Set-up (validation-targets.md, "V8 in detail"): the physical parameter sets of the
two variants (75 elements, physical element inertia 4.83e-7 kg m^2), 1:1, no
load, the primary held at the speed that gives each chain speed, the secondary
free; both variants clamped identically by the configured, equal pressures
(243 psi each; never the settle-derived ratio-holding pressure, which differs
between the variants).  ``n_speeds`` chain speeds from ``speed_min`` to
``speed_max``; per run a warm-up, then an analysis window recorded at
``record_dt`` (:func:`cvt_sim.analysis.study.run_point`).

Choices, measured (``python -m cvt_sim.sweep.v8_convergence``; docs: polygonal action and V8):

* speeds 1.65-3.15 m/s, 7 speeds (0.25 m/s apart): the spec's "e.g. 1.4-3.4 m/s" less its
  two ends, because there the variants are *not steady* by the spec's own criteria -- the
  pinned chain resonates with a span mode (2nd near 1.4 m/s, 5th near 3.4 m/s) and its span
  tension sits 26-33 % (1.4 m/s) and 16-17 % (3.4 m/s) below the involute's under the same
  clamp pressure, at every warm-up (0.3, 0.8, 1.3 s) and window (0.5, 1, 2 s) tried; at
  1.4 m/s its speed also wanders by 0.8-1.3 %.  Every speed of 1.65-3.15 m/s is steady.
  Fixed sheaves (the spec's other identical clamp) leave the chain slack (6-99 N), no V8
  state.  The resonance map (``cvt-sim polygonal-sweep``) still shows 1.4-3.4 m/s.
* window 0.5 s: over these speeds, doubling it to 1 s changes every asserted
  geometric-mean ratio by <= 3.7 % (RK4; semi-implicit: <= 2.2 %, and 1 s -> 2 s
  <= 4.0 %), under the spec's 5 %.  Over 1.4-3.4 m/s it moved them by up to 13 %:
  the unsteady ends;
* RK4 at half its step limit (dt = 2.1e-6 s): halving the step again changes every asserted
  geometric-mean ratio by <= 2.7 % and the span tensions by <= 0.4 %.  Semi-implicit Euler
  (first order) is not converged at half or a quarter of its limit: 0.5 -> 0.25 moved the
  order-2 ratios by 23-27 % and the span tensions by 1-3 %, which shifts ``f_n`` against
  ``f_p`` where a span mode is near; RK4 at half its limit costs about what semi-implicit at
  a quarter of its limit does.

Checks:
* steady: over the window the chain speed (50 ms block means) stays within 0.5 %
  of its mean, the speed ratio drifts < 0.1 % (first to last block), and at every speed the two variants' span tensions
  agree within 10 %;
* polygonal frequency ``f_p`` counted from pitch passings at mid-span; the span
  force spectrum has its line within 2 % of it, searched in a +-3 % band;
* span transverse displacement and force at mid-span and +-``span_offset``:
  band-power amplitudes at orders 1 and 2; geometric mean of the involute/pinned
  ratio over speeds x points <= 0.8 at each order, and the involute lower in
  more than half of the speed x point cases at order 1 and in >= 2/3 of them at
  order 2 (validation-targets, revised 2026-12-18; never a single point);
* secondary chain-torque ripple RMS: geometric-mean ratio <= 0.8 (the thesis's
  "more than halved" is reported, not asserted);
* landing dh of the pins entering the secondary pulley, averaged over the
  speeds, within +-0.05 mm of the discrete static model at the same contact
  radius and element geometry (per speed in the note).

Friction: Table 5's ``mu_s = 0.21``, ``mu_d = 0.20`` explicitly (case parameters ``mu_static``,
``mu_dynamic``): V8 compares with the thesis, whose runs use that friction; the physical sets
themselves run lubricated (``mu`` 0.09, model-spec §11), and every figure of the V8 study was
measured at Table 5's friction.

Inequalities are encoded as checks with ``expected`` the ideal and an absolute
tolerance: a ratio ``r <= 0.8`` is ``|r - 0| <= 0.8``; a share ``f >= 2/3`` is
``|f - 1| <= 1/3``; "more than half" of ``N`` cases is at least ``(N + 1) / 2``, i.e.
``|f - 1| <= 1/2 - 1/(2N)``.  Every ratio per speed and point is in the notes.
"""
from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from ..analysis.polygonal import ORDER_BAND_REL, SPAN_POINTS_M, TORQUE_CUTOFF_HZ
from ..analysis.study import (DEFAULT_RECORD_DT_S, STEADY_RATIO_REL, STEADY_SPEED_REL, STEADY_TENSION_REL,
                              compare, geomean, make_points, run_local)
from .base import Case, CaseParamError, Check

# --- tolerances (validation-targets.md, V8 in detail) --------------------------
# steadiness: chain speed within 0.5 %, ratio drift < 0.1 % over the window, the variants' span tensions
# within 10 % -- one definition, the study's (its rows are flagged "not steady" by the same numbers)
SPEED_STEADY_TOL = STEADY_SPEED_REL
RATIO_DRIFT_TOL = STEADY_RATIO_REL
TENSION_AGREE_TOL = STEADY_TENSION_REL
LINE_FREQ_TOL = 0.02             # a spectral line within 2 % of the counted f_p
GEOMEAN_RATIO_MAX = 0.8          # geometric-mean involute/pinned ratio at orders 1, 2 and torque RMS
SHARE_LOWER_MIN_ORDER2 = 2.0 / 3.0   # order 2: involute lower in >= 2/3 of the speed x point cases
SHARE_LOWER_MORE_THAN = {"order1": 0.5}  # order 1: in more than half of them (revised 2026-12-18)
THESIS_MU_STATIC, THESIS_MU_DYNAMIC = 0.21, 0.20   # Table 5: V8 keeps the thesis's friction
LANDING_DH_TOL_M = 5e-5          # dynamic landing dh within +-0.05 mm of the static model
THESIS_TORQUE_RATIO = 0.5        # thesis: secondary peak-to-peak torque "more than halved" (reported only)
MIN_SPEEDS = 7                   # V8: a sweep of >= 7 chain speeds

INTEGRATOR_CODES = {0: "rk4", 1: "semi_implicit", 2: "linear_implicit"}


def speeds_of(params: dict[str, float]) -> np.ndarray:
    n = int(round(params["n_speeds"]))
    if n != params["n_speeds"] or n < MIN_SPEEDS:
        raise CaseParamError(f"V8: n_speeds must be an integer >= {MIN_SPEEDS} (never assert on a single point)")
    lo, hi = params["speed_min_m_per_s"], params["speed_max_m_per_s"]
    if not 0.0 < lo < hi:
        raise CaseParamError("V8: need 0 < speed_min_m_per_s < speed_max_m_per_s")
    return np.linspace(lo, hi, n)


def point_kwargs(params: dict[str, float]) -> dict[str, Any]:
    code = int(params["integrator"])
    if code not in INTEGRATOR_CODES or code != params["integrator"]:
        raise CaseParamError(f"V8: integrator must be one of {INTEGRATOR_CODES}")
    for key in ("warmup_s", "window_s", "record_dt_s", "dt_fraction", "span_offset_m", "band_rel",
                "torque_cutoff_Hz"):
        if not params[key] > 0:
            raise CaseParamError(f"V8: {key} must be positive")
    if params["warmup_s"] < 0.3 or params["window_s"] < 0.5:
        raise CaseParamError("V8: warm-up >= 0.3 s and analysis window >= 0.5 s (validation-targets.md)")
    if not 0.0 <= params["mu_dynamic"] <= params["mu_static"] < 2.0:
        raise CaseParamError("V8: need 0 <= mu_dynamic <= mu_static < 2")
    off = params["span_offset_m"]
    return {"mu_static": params["mu_static"], "mu_dynamic": params["mu_dynamic"], "method": INTEGRATOR_CODES[code], "dt_fraction": params["dt_fraction"],
            "dt_s": params["dt_s"] if params["dt_s"] > 0 else None,
            "warmup_s": params["warmup_s"], "window_s": params["window_s"], "record_dt_s": params["record_dt_s"],
            "points_m": (-off, 0.0, off), "band_rel": params["band_rel"],
            "torque_cutoff_Hz": params["torque_cutoff_Hz"]}


def run_sweep(params: dict[str, float], variants=("involute", "pinned")) -> list[dict[str, Any]]:
    """Every (speed, variant) run of the case, in worker processes; summaries in speed-major order."""
    kw = point_kwargs(params)
    pts = make_points(speeds_of(params), params["ratio"], kw, variants)
    workers = int(params["workers"]) if params["workers"] >= 1 else min(2, os.cpu_count() or 1)
    return run_local(pts, workers=workers)


def share_tolerance(order: str, n_cases: int) -> float:
    """Tolerance of the share check ``|share - 1| <= tol`` at ``order``: "more than half" of ``n_cases``
    at order 1 (at least ``(n + 1) / 2`` cases: one half-case margin), ``>= 2/3`` at order 2."""
    if order in SHARE_LOWER_MORE_THAN:
        return 1.0 - SHARE_LOWER_MORE_THAN[order] - 0.5 / n_cases
    return 1.0 - SHARE_LOWER_MIN_ORDER2


def checks_of(params: dict[str, float], summaries: list[dict[str, Any]]) -> list[Check]:
    cmp = compare(summaries)
    speeds = cmp["speeds_m_per_s"]
    setup = summaries[0]["setup"]
    how = (f"{len(speeds)} speeds {speeds[0]:.3g}-{speeds[-1]:.3g} m/s at ratio {params['ratio']:g}; "
           f"{setup['method']} at dt = {setup['dt_s']:.3g} s; warm-up {setup['warmup_s']:g} s, window "
           f"{setup['window_s']:g} s at {1 / setup['record_dt_s']:.0f} Hz; equal pressures "
           f"{setup['pressures_Pa'][0]:.4g} / {setup['pressures_Pa'][1]:.4g} Pa; I = {setup['element_inertia_kgm2']:.4g} kg m^2; "
           f"mu_s / mu_d = {setup.get('mu_static', float('nan')):g} / {setup.get('mu_dynamic', float('nan')):g}")
    checks: list[Check] = []
    # --- steadiness ---------------------------------------------------------------
    sp = max(s["steadiness"]["speed_rel_dev"] for s in summaries)
    dr = max(s["steadiness"]["ratio_rel_drift"] for s in summaries)
    by = {}
    for s in summaries:
        by.setdefault(s["setup"]["speed_m_per_s"], {})[s["variant"]] = s
    tens = [abs(by[v]["involute"]["span_modes"]["tension_N"] / by[v]["pinned"]["span_modes"]["tension_N"] - 1.0)
            for v in speeds]
    steady_note = "not steady" if (sp > SPEED_STEADY_TOL or dr > RATIO_DRIFT_TOL or max(tens) > TENSION_AGREE_TOL) \
        else "steady"
    checks += [
        Check("steady_chain_speed_deviation", sp, 0.0, SPEED_STEADY_TOL, relative=False,
              note=f"{steady_note}; worst max |block - mean| / mean of {summaries[0]['steadiness']['block_s'] * 1e3:.0f} ms "
                   f"block means over the window; {how}"),
        Check("steady_ratio_drift", dr, 0.0, RATIO_DRIFT_TOL, relative=False, note=steady_note),
        Check("steady_span_tension_mismatch", max(tens), 0.0, TENSION_AGREE_TOL, relative=False,
              note=f"{steady_note}; |T_inv / T_pin - 1| per speed: " + ", ".join(f"{x:.3f}" for x in tens)),
    ]
    # --- polygonal frequency --------------------------------------------------------
    worst, where = 0.0, ""
    for s in summaries:
        fp = s["polygonal"]["f_p_Hz"]
        for f in s["lines"]["order1"]["force_line_Hz"]:
            e = abs(f / fp - 1.0) if math.isfinite(f) else math.inf
            if e > worst:
                worst, where = e, f"{s['variant']} {s['setup']['speed_m_per_s']:.3g} m/s"
    bias = [s["polygonal"]["mean_speed_bias"] for s in summaries]
    checks.append(Check("polygonal_line_offset", worst, 0.0, LINE_FREQ_TOL, relative=False,
                        note=f"worst |f_line / f_p - 1| (span force, 3 points, +-{params['band_rel']:.0%} search) "
                             f"at {where}; f_p counted from pitch passings; v/p from the mean speed is biased "
                             f"{min(bias):+.2%} .. {max(bias):+.2%}"))
    # --- span quantity ----------------------------------------------------------------
    fpf1 = ", ".join(f"{v:.3g}: {a:.2f}" for v, a in zip(speeds, cmp["f_p_over_f1"]["involute"]))
    for order in ("order1", "order2"):
        for q, qname in (("displacement_m", "displacement"), ("force_N", "force")):
            key = f"{order}_{q}"
            per = "; ".join(f"{v:.3g} m/s [" + ", ".join(f"{x:.2f}" for x in r) + "]"
                            for v, r in zip(speeds, cmp["ratios"][key]))
            lag = cmp["geomean"][f"{order}_lagrangian_{q}"]
            checks.append(Check(f"geomean_ratio_{order}_{qname}", cmp["geomean"][key], 0.0, GEOMEAN_RATIO_MAX,
                                relative=False,
                                note=f"involute/pinned band-power amplitude at points (-{params['span_offset_m']:g}, 0, "
                                     f"+{params['span_offset_m']:g}) m per speed: {per}; following single elements: "
                                     f"geometric mean {lag:.3f}; f_p/f_1 (involute) per speed: {fpf1}"))
            n_cases = int(np.size(cmp["ratios"][key]))
            tol = share_tolerance(order, n_cases)
            want = (f"more than {SHARE_LOWER_MORE_THAN[order]:g} (>= {(1 - tol) * n_cases:.0f} of {n_cases})"
                    if order in SHARE_LOWER_MORE_THAN else f">= {SHARE_LOWER_MIN_ORDER2:.3g}")
            checks.append(Check(f"share_involute_lower_{order}_{qname}", cmp["share_lower"][key], 1.0,
                                tol, relative=False,
                                note=f"share of the {n_cases} speed x point cases with ratio < 1 "
                                     f"({int(round(cmp['share_lower'][key] * n_cases))} of {n_cases}); wanted {want}"))
    # --- torque ----------------------------------------------------------------------
    per = ", ".join(f"{x:.2f}" for x in cmp["torque_rms_ratio"])
    pp = cmp["geomean"]["torque_pp_lowpass"]
    checks.append(Check("geomean_ratio_torque_rms", cmp["geomean"]["torque_rms"], 0.0, GEOMEAN_RATIO_MAX,
                        relative=False,
                        note=f"secondary chain torque RMS involute/pinned per speed: {per}; low-passed "
                             f"(<= {params['torque_cutoff_Hz']:g} Hz) peak-to-peak geometric mean {pp:.3f} (thesis "
                             f"<= {THESIS_TORQUE_RATIO:g}: {'met' if pp <= THESIS_TORQUE_RATIO else 'not met'}; "
                             "reported, not asserted)"))
    # --- landing kinematics: speed-averaged, like the span quantity (never a single point) ---
    for var in ("involute", "pinned"):
        rows = [(s["landing"]["dh_mean_m"], s["landing_static"]["dh_m"], s["setup"]["speed_m_per_s"])
                for s in summaries if s["variant"] == var]
        dyn = float(np.mean([a for a, _, _ in rows]))
        stat = float(np.mean([b for _, b, _ in rows]))
        off = [v for a, b, v in rows if abs(a - b) > LANDING_DH_TOL_M]
        per = ", ".join(f"{v:.3g}: {a * 1e3:.3f}/{b * 1e3:.3f}" for a, b, v in rows)
        checks.append(Check(f"landing_dh_{var}_m", dyn, stat, LANDING_DH_TOL_M, relative=False,
                            note=f"mean over the speeds of the mean landing dh; dynamic/static [mm] per speed "
                                 f"{per}; {len(off)} of {len(rows)} speeds alone are off by more than "
                                 f"{LANDING_DH_TOL_M * 1e3:g} mm (the span vibration moves the entry)"))
    return checks


def run(params: dict[str, float]) -> list[Check]:
    return checks_of(params, run_sweep(params))


CASE = Case(
    id="V8",
    title="Dynamic involute vs pinned: polygonal action averaged over chain speeds (thesis Figs. 30-34)",
    defaults={
        "speed_min_m_per_s": 1.65,      # V8: "e.g. 1.4-3.4 m/s"; its ends are not steady (module doc)
        "speed_max_m_per_s": 3.15,
        "n_speeds": 7.0,                # >= 7; 0.25 m/s steps
        "ratio": 1.0,                   # 1:1
        "mu_static": THESIS_MU_STATIC,  # Table 5, explicitly (the physical sets run lubricated)
        "mu_dynamic": THESIS_MU_DYNAMIC,
        "warmup_s": 0.3,                # >= 0.3 s
        "window_s": 0.5,                # >= 0.5 s; doubling it moves the ratios <= 3.7 % (module doc)
        "record_dt_s": DEFAULT_RECORD_DT_S,   # 10 kHz: order 2 up to ~730 Hz, torque low-pass at 2 kHz
        "integrator": 0.0,              # 0 rk4, 1 semi_implicit, 2 linear_implicit: RK4 (module doc)
        "dt_fraction": 0.5,             # of the method's step limit: halving it moves the ratios <= 2.7 %
        "dt_s": 0.0,                    # > 0: a fixed step instead
        "span_offset_m": SPAN_POINTS_M[-1],   # observation points: mid-span and +- this
        "band_rel": ORDER_BAND_REL,     # order band +-3 % (at least the window's main lobe)
        "torque_cutoff_Hz": TORQUE_CUTOFF_HZ,
        "workers": 0.0,                 # processes; 0 = min(2, CPUs)
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run", "run_sweep", "compare", "checks_of", "geomean"]
