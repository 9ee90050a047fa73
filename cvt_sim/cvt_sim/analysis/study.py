"""The involute-vs-pinned polygonal study at one operating point (V8 set-up), and over chain speeds.

One operating point (validation-targets.md, "V8 in detail"): 75 elements, the
physical parameter set of each variant, no load, the primary held at the speed
that gives the requested chain speed at the wrapped ratio, the secondary free
(torque mode, zero load), physical element inertia.  Both variants are clamped
*identically*: the configured, equal primary and secondary pressures (never the
ratio-holding pressure that settling derives, which differs between variants),
or ``clamp="fixed"``: both sheaves held at their wrapped positions.  After a
warm-up the run is recorded over the analysis window and analysed in the
worker; only the JSON-ready summary travels back.  :func:`polygonal_point` is the
point function of a study: :func:`run_local` runs a list of points in worker processes
(what the V8 validation case uses: it needs no sweep engine), and
:func:`cvt_sim.sweep.polygonal.run_study` on the sweep engine (resumable; what
``cvt-sim polygonal-sweep`` and the V8 convergence benchmark use).  :func:`compare`
gives the involute/pinned ratios of a study's summaries.
"""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..initial import wrap_chain
from ..model import ChainModel, Inputs
from ..params import load_config
from ..simulate import Simulator, simulate
from .io import Run
from .polygonal import ORDER_BAND_REL, SPAN_POINTS_M, TORQUE_CUTOFF_HZ, analyze

VARIANTS = ("involute", "pinned")
STEADY_SPEED_REL = 5e-3        # validation-targets V8: chain speed steady within 0.5 % over the window
STEADY_RATIO_REL = 1e-3        # ... and the ratio drifts < 0.1 % (the sweep row's "not steady" status)
STEADY_TENSION_REL = 0.10      # ... and the two variants' span tensions agree within 10 % (resonance map)
DEFAULT_RECORD_DT_S = 1e-4     # 10 kHz: order 2 of f_p up to ~800 Hz and the 2 kHz torque low-pass
# V8 compares with the thesis at its friction (Table 5), not the physical sets' lubricated default
# (model-spec §11): every polygonal study runs at these unless told otherwise
STUDY_MU_STATIC, STUDY_MU_DYNAMIC = 0.21, 0.20


def config_name(variant: str) -> str:
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return f"physical_{variant}"


def operating_point_config(variant: str, speed_m_per_s: float, ratio: float = 1.0, clamp: str = "pressure",
                           overrides: dict[str, Any] | None = None, mu_static: float = STUDY_MU_STATIC,
                           mu_dynamic: float = STUDY_MU_DYNAMIC):
    """The configuration of one V8 run, the primary speed set-point and the overrides applied.

    The friction is set explicitly (default Table 5's, as the thesis's runs): the physical sets'
    own friction is the lubricated one; so is the clamp (the ideal pressure source, no valve).
    """
    if not (math.isfinite(speed_m_per_s) and speed_m_per_s > 0):
        raise ValueError(f"chain speed must be positive, got {speed_m_per_s!r}")
    if clamp not in ("pressure", "fixed"):
        raise ValueError(f"clamp must be 'pressure' or 'fixed', got {clamp!r}")
    base = {"drive.load_torque_Nm": 0.0, "drive.primary_mode": "speed", "drive.secondary_mode": "torque",
            "initial.chain_speed_m_per_s": speed_m_per_s, "initial.ratio": ratio,
            "friction.mu_static": float(mu_static), "friction.mu_dynamic": float(mu_dynamic),
            "hydraulics.mode": "ideal"}      # the thesis's clamp: the configured pressure acts at once
    if clamp == "fixed":
        base["sheaves.mode"] = "fixed"
    base.update(overrides or {})
    cfg = load_config(config_name(variant), base)
    wr = wrap_chain(ChainModel.from_config(cfg), ratio, speed_m_per_s)
    omega = speed_m_per_s / wr.joint_radius_m[0]
    base["drive.primary_speed_rad_per_s"] = omega
    cfg = cfg.with_overrides({"drive.primary_speed_rad_per_s": omega})
    return cfg, omega, base


def record_point(variant: str, speed_m_per_s: float, ratio: float = 1.0, *, method: str = "semi_implicit",
                 dt_s: float | None = None, dt_fraction: float = 1.0, warmup_s: float = 0.3, window_s: float = 0.5,
                 record_dt_s: float = DEFAULT_RECORD_DT_S, clamp: str = "pressure",
                 overrides: dict[str, Any] | None = None, save_npz: str | None = None,
                 mu_static: float = STUDY_MU_STATIC, mu_dynamic: float = STUDY_MU_DYNAMIC) -> tuple[Run, dict[str, Any]]:
    """Simulate one variant at one operating point: the recorded window as a :class:`Run`, and its set-up.

    ``dt_s`` fixes the step; otherwise ``dt_fraction`` of the method's limit at the settled state.
    """
    t0 = time.perf_counter()
    cfg, omega, applied = operating_point_config(variant, speed_m_per_s, ratio, clamp, overrides, mu_static, mu_dynamic)
    probe = Simulator.from_config(cfg, ratio=ratio, method=method, inputs=Inputs.from_config(cfg))
    lim = probe.limit.dt_limit_s[method]
    dt = dt_s if dt_s is not None else dt_fraction * lim
    sim = Simulator(probe.model, probe.state, probe.inputs, method, dt, probe.limit) if dt != probe.dt else probe
    sim.advance_time(warmup_s)
    every = max(1, int(round(record_dt_s / sim.dt)))
    res = simulate(sim, window_s, record_every=every)
    res.meta.update(config=cfg.name, overrides=applied, label=f"{variant} {speed_m_per_s:g} m/s")
    if save_npz:
        res.save_npz(save_npz)
    setup = {"variant": variant, "config": cfg.name, "speed_m_per_s": speed_m_per_s, "ratio": ratio,
             "primary_speed_rad_per_s": omega, "method": method, "dt_s": sim.dt, "dt_limit_s": lim,
             "warmup_s": warmup_s, "window_s": window_s, "record_dt_s": every * sim.dt, "clamp": clamp,
             "pressures_Pa": [sim.inputs.primary_pressure_Pa, sim.inputs.secondary_pressure_Pa],
             "element_inertia_kgm2": cfg.chain.inertia_kgm2, "load_torque_Nm": 0.0,
             "mu_static": cfg.friction.mu_static, "mu_dynamic": cfg.friction.mu_dynamic,
             "wall_s": time.perf_counter() - t0}
    return Run.from_result(res, cfg), setup


def run_point(variant: str, speed_m_per_s: float, ratio: float = 1.0, *, method: str = "semi_implicit",
              dt_s: float | None = None, dt_fraction: float = 1.0, warmup_s: float = 0.3, window_s: float = 0.5,
              record_dt_s: float = DEFAULT_RECORD_DT_S, clamp: str = "pressure",
              overrides: dict[str, Any] | None = None, save_npz: str | None = None,
              mu_static: float = STUDY_MU_STATIC, mu_dynamic: float = STUDY_MU_DYNAMIC,
              with_static: bool = True, points_m=SPAN_POINTS_M, band_rel: float = ORDER_BAND_REL,
              torque_cutoff_Hz: float = TORQUE_CUTOFF_HZ) -> dict[str, Any]:
    """Simulate one variant at one operating point and return its analysis summary (JSON-ready).

    ``dt_s`` fixes the step; otherwise ``dt_fraction`` of the method's limit at the settled state.
    """
    t0 = time.perf_counter()
    run, setup = record_point(variant, speed_m_per_s, ratio, method=method, dt_s=dt_s, dt_fraction=dt_fraction,
                              warmup_s=warmup_s, window_s=window_s, record_dt_s=record_dt_s, clamp=clamp,
                              overrides=overrides, save_npz=save_npz, mu_static=mu_static, mu_dynamic=mu_dynamic)
    an = analyze(run, points_m=points_m, band_rel=band_rel, torque_cutoff_Hz=torque_cutoff_Hz,
                 with_static=with_static)
    out = an.summary()
    setup["wall_s"] = time.perf_counter() - t0          # simulation and analysis
    out["setup"] = setup
    out["analysis"] = an       # dropped by callers that pickle or print (see strip)
    return out


def strip(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without the in-memory :class:`Analysis` (for JSON and for the sweep engine's rows)."""
    return {k: v for k, v in summary.items() if k != "analysis"}


# ---- points of a study (the sweep engine's, and run_local's) -----------------
POINT_KEYS = ("method", "dt_s", "dt_fraction", "warmup_s", "window_s", "record_dt_s", "clamp", "points_m",
              "band_rel", "torque_cutoff_Hz", "save_npz_dir", "mu_static", "mu_dynamic")


def npz_name(variant: str, speed_m_per_s: float) -> str:
    """File name of a point's recorded window under ``save_npz_dir`` (``polygonal-sweep --save-runs``)."""
    return f"{variant}_{speed_m_per_s:g}.npz"


def make_points(speeds, ratio: float, kw: dict[str, Any], variants=VARIANTS) -> list[dict[str, Any]]:
    """Sweep-engine points (JSON-serialisable), speed-major, one per variant and speed."""
    unknown = set(kw) - set(POINT_KEYS)
    if unknown:
        raise ValueError(f"unknown run settings {sorted(unknown)}; known: {', '.join(POINT_KEYS)}")
    pts = []
    for v in speeds:
        for var in variants:
            p = {"study": "polygonal", "variant": var, "speed_m_per_s": float(v), "ratio": float(ratio)}
            p.update({k: (list(x) if isinstance(x, tuple) else x) for k, x in kw.items()})
            pts.append(p)
    return pts


def polygonal_point(point: dict[str, Any]) -> dict[str, Any]:
    """Point function of a study: one variant at one speed; the summary travels as JSON text.

    Runs with one BLAS thread (the step limit's eigenvalues and the wrap go through LAPACK, whose last bits
    depend on the thread count), so a point gives the same bits in any process, serial or on a worker.
    """
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"):
        return _polygonal_point(point)


def _polygonal_point(point: dict[str, Any]) -> dict[str, Any]:
    import json
    kw = {k: (tuple(point[k]) if k == "points_m" else point[k]) for k in POINT_KEYS if k in point}
    save_dir = kw.pop("save_npz_dir", None)
    if save_dir:
        from pathlib import Path
        Path(save_dir).mkdir(parents=True, exist_ok=True)
        kw["save_npz"] = str(Path(save_dir) / npz_name(point["variant"], point["speed_m_per_s"]))
    s = strip(run_point(point["variant"], point["speed_m_per_s"], point["ratio"], **kw))
    st = s["steadiness"]
    steady = st["speed_rel_dev"] <= STEADY_SPEED_REL and st["ratio_rel_drift"] <= STEADY_RATIO_REL
    return {"status": "ok" if steady else "not steady",
            "message": "" if steady else (f"chain speed within {st['speed_rel_dev']:.2%}, ratio drift "
                                          f"{st['ratio_rel_drift']:.2%} over the window"), "f_p_Hz": s["polygonal"]["f_p_Hz"],
            "f_p_over_f1": s["span_modes"]["f_p_over_f1"], "span_tension_N": s["span_modes"]["tension_N"],
            "speed_rel_dev": st["speed_rel_dev"], "ratio_rel_drift": st["ratio_rel_drift"],
            "wall_s": s["setup"]["wall_s"], "summary_json": json.dumps(s, default=float)}


def point_columns(point: dict[str, Any]) -> dict[str, Any]:
    """The input columns of a point in the sweep table (scalars; the id is the row's own)."""
    return {k: v for k, v in point.items() if k != "point_id" and isinstance(v, (int, float, str, bool))}


def run_local(points: list[dict[str, Any]], workers: int = 1) -> list[dict[str, Any]]:
    """Run the points in ``workers`` processes (1: in this process); summaries in the points' order.

    No sweep engine: nothing is stored, a failing point raises.  The summaries are those the engine gives
    for the same points (:func:`polygonal_point` fixes the BLAS thread count).
    """
    import json
    if workers <= 1:
        rows = [polygonal_point(p) for p in points]
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as ex:
            rows = list(ex.map(polygonal_point, points))
    out = []
    for p, r in zip(points, rows):
        if r.get("status") not in ("ok", "not steady"):
            raise RuntimeError(f"polygonal run {p['variant']} at {p['speed_m_per_s']:g} m/s failed: {r.get('message')}")
        out.append(json.loads(r["summary_json"]))
    return out


# ---- involute against pinned ------------------------------------------------------
def geomean(x) -> float:
    """Geometric mean of positive values (NaN if any is not positive, or none is given)."""
    x = np.asarray(x, dtype=float)
    return float(np.exp(np.mean(np.log(x)))) if x.size and np.all(x > 0) else math.nan


def compare(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """Involute/pinned ratios per speed and point from the run summaries of both variants."""
    by = {}
    for s in summaries:
        by.setdefault(s["setup"]["speed_m_per_s"], {})[s["variant"]] = s
    speeds = sorted(by)
    out: dict[str, Any] = {"speeds_m_per_s": speeds, "f_p_over_f1": {}, "ratios": {}, "torque_rms_ratio": [],
                           "torque_pp_lowpass_ratio": []}
    for var in ("involute", "pinned"):
        out["f_p_over_f1"][var] = [by[v][var]["span_modes"]["f_p_over_f1"] for v in speeds]
    for order in ("order1", "order2"):
        for q in ("displacement_m", "force_N"):
            out["ratios"][f"{order}_{q}"] = [
                list(np.asarray(by[v]["involute"]["amplitudes"][order][q]) /
                     np.asarray(by[v]["pinned"]["amplitudes"][order][q])) for v in speeds]
        for q in ("lagrangian_displacement_m", "lagrangian_force_N"):
            out["ratios"][f"{order}_{q}"] = [by[v]["involute"]["amplitudes"][order][q] /
                                             by[v]["pinned"]["amplitudes"][order][q] for v in speeds]
    for v in speeds:
        ti, tp = by[v]["involute"]["torque_secondary"], by[v]["pinned"]["torque_secondary"]
        out["torque_rms_ratio"].append(ti["rms_Nm"] / tp["rms_Nm"])
        out["torque_pp_lowpass_ratio"].append(ti["pp_lowpass_Nm"] / tp["pp_lowpass_Nm"])
    out["geomean"] = {k: geomean(np.ravel(v)) for k, v in out["ratios"].items()}
    out["share_lower"] = {k: float(np.mean(np.ravel(v) < 1.0)) for k, v in out["ratios"].items()}
    out["geomean"]["torque_rms"] = geomean(out["torque_rms_ratio"])
    out["geomean"]["torque_pp_lowpass"] = geomean(out["torque_pp_lowpass_ratio"])
    return out
