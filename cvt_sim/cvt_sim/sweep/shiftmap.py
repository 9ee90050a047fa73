"""``cvt-sim shiftmap``: the open-loop shift rate dr/dt over thrust ratio x ratio x primary speed x input
torque, on the sweep engine, and the reduced-order ratio model fitted to it.

One sweep point per operating point (ratio, primary speed, input torque): the chain is settled there
with the primary sheave held at the ratio and the secondary at the clamping rule's force (the TCU's
rule, :class:`cvt_sim.control.ClampRule`), so settling finds the ratio-holding primary pressure; then
each thrust ratio ``kappa = F_p / F_s`` is stepped from that state with the weaker pulley at the rule's
force (:func:`cvt_sim.shifting.measure`, ``release=False``), and the geometric ratio's rate is fitted
over the window after the step.

The fit (:func:`fit_shift_model`) is the reduced-order ratio model of the CVT control literature
(Ide et al.): per (ratio, torque), ``dr/dt = -k omega_p g(kappa, kappa*)`` with the two parameters
``kappa*`` (the thrust ratio that holds the ratio) and ``k`` identified by linear least squares, in
three forms of ``g``:

* ``force``: ``(F_p - kappa* F_s) / F_ref`` -- Ide's form on the commanded forces (``F_ref`` the
  clamping rule's force, so ``k`` is in 1/rad);
* ``log``: ``ln(kappa / kappa*)``;
* ``linear``: ``kappa - kappa*``.

Writes, beside the sweep's ``results.parquet`` / ``results.csv``: ``shift_rates.csv`` (one row per
operating point and thrust ratio), ``shiftmap_lookup.json`` (the rate array over the four axes, the
fit of every form, the configuration and the protocol), ``shift_map.png`` (dr/dt vs kappa per ratio,
and kappa*(r, tau)) and, with ``--write-kappa-map FILE``, the kappa* map the TCU loads
(:mod:`cvt_sim.kappa_map`).
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from .. import jsonsafe
from ..control import DEFAULT_MIN_CLAMP_FORCE_N, DEFAULT_SAFETY_FACTOR
from ..params import INTEGRATORS, load_config, parse_set_args
from .spec import SpecError, config_fingerprint

DEFAULT_RATIOS = (0.5, 0.7, 1.0, 1.4, 2.0)
DEFAULT_SPEEDS = (100.0, 200.0)
DEFAULT_TORQUES = (20.0, 50.0, 80.0)
DEFAULT_KAPPAS = (0.2, 0.5, 0.8, 1.0, 1.25, 1.6, 2.0, 5.0)
DEFAULT_FIT_KAPPA_RANGE = (0.5, 2.0)   # the small-signal band: beyond it the valves' flow cap saturates the rate
                                       # (at kappa 0.2 and 5 the rate is 1-4 /s whatever the ratio), which no
                                       # form linear in its two parameters follows; those steps are measured and
                                       # shown, not fitted
DEFAULT_SETTLE_MAX_S = 2.0    # the held-sheave settle: 1 s (the configuration's) left a third of the points
                              # 1-3 % from stationary
DEFAULT_DURATION_S = 0.08     # 0.02 s past the valve lag (8 ms) + 60 ms fit window: 1.5 periods of the
                              # 25 Hz span-tension oscillation, and short enough that a 2 /s shift moves r by < 0.12
FIT_FORMS = ("force", "log", "linear")
STATUS_OK = "ok"
STATUS_NOT_SETTLED = "not settled"
STATUS_ERROR = "error"
STATUS_DIVERGED = "diverged"


def _floats(text: str, arg: str, positive: bool = True) -> list[float]:
    from .map import _floats as floats
    out = floats(text, arg)
    if positive and any(v <= 0 for v in out):
        raise SpecError(f"{arg}: values must be > 0, got {text!r}")
    return out


def add_shiftmap_arguments(p: argparse.ArgumentParser) -> None:
    j = lambda v: ",".join(f"{x:g}" for x in v)   # noqa: E731
    p.add_argument("--config", default="physical_involute", help="shipped set name or YAML file")
    p.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE", help="override a config value (SI)")
    p.add_argument("--ratio", default=j(DEFAULT_RATIOS), help=f"geometric ratios, increasing (default {j(DEFAULT_RATIOS)})")
    p.add_argument("--speed", default=j(DEFAULT_SPEEDS), help=f"primary speeds [rad/s] (default {j(DEFAULT_SPEEDS)})")
    p.add_argument("--torque", default=j(DEFAULT_TORQUES), help=f"input torques [N m] (default {j(DEFAULT_TORQUES)})")
    p.add_argument("--kappa", default=j(DEFAULT_KAPPAS),
                   help=f"thrust ratios F_p/F_s stepped from each point, increasing (default {j(DEFAULT_KAPPAS)})")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION_S,
                   help=f"simulated time after each step [s] (default {DEFAULT_DURATION_S:g}; the rate is fitted from 0.02 s)")
    p.add_argument("--fit-kappa-range", default=j(DEFAULT_FIT_KAPPA_RANGE), metavar="LO,HI",
                   help=f"thrust ratios used by the fit (default {j(DEFAULT_FIT_KAPPA_RANGE)}: the steps beyond are "
                   "flow-limited)")
    p.add_argument("--settle-max-time", type=float, default=DEFAULT_SETTLE_MAX_S,
                   help=f"longest held-sheave settle per point [s] (default {DEFAULT_SETTLE_MAX_S:g}; "
                   "initial.settle_max_time for these runs)")
    p.add_argument("--safety-factor", type=float, default=DEFAULT_SAFETY_FACTOR,
                   help=f"clamp safety factor of the rule (default {DEFAULT_SAFETY_FACTOR})")
    p.add_argument("--min-clamp-force", type=float, default=DEFAULT_MIN_CLAMP_FORCE_N,
                   help=f"floor of the rule's clamp force [N] (default {DEFAULT_MIN_CLAMP_FORCE_N:g})")
    p.add_argument("--method", choices=INTEGRATORS, default=None, help="integrator (default: the configuration's)")
    p.add_argument("--fit", choices=FIT_FORMS, default=None,
                   help="form whose kappa* goes into the map file (default: the one with the smallest residual)")
    p.add_argument("--write-kappa-map", metavar="FILE.yaml", default=None,
                   help="write the kappa*(ratio, torque) map the TCU loads (tcu_node parameter thrust_ratio.map)")
    p.add_argument("--figure", metavar="FILE.png", default=None, help="also write the figure here (e.g. for the docs)")


def build_points(a: argparse.Namespace) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The sweep points (one per ratio x speed x torque) and the grid, validated."""
    ratios = _floats(a.ratio, "--ratio")
    speeds = _floats(a.speed, "--speed")
    torques = _floats(a.torque, "--torque")
    kappas = _floats(a.kappa, "--kappa")
    if not (a.duration > 0.03 and math.isfinite(a.duration)):
        raise SpecError(f"--duration must be > 0.03 s (the rate is fitted from 0.02 s), got {a.duration}")
    fit_range = _floats(a.fit_kappa_range, "--fit-kappa-range")
    if len(fit_range) != 2:
        raise SpecError(f"--fit-kappa-range: give LO,HI, got {a.fit_kappa_range!r}")
    if not (a.settle_max_time > 0 and math.isfinite(a.settle_max_time)):
        raise SpecError(f"--settle-max-time must be > 0, got {a.settle_max_time}")
    if not a.safety_factor >= 1:
        raise SpecError(f"--safety-factor must be >= 1, got {a.safety_factor}")
    if not a.min_clamp_force >= 0:
        raise SpecError(f"--min-clamp-force must be >= 0, got {a.min_clamp_force}")
    over = parse_set_args(a.set)
    cfg = load_config(a.config, over)          # ConfigError: one line naming key and file
    if cfg.sheaves.mode != "pressure":
        raise SpecError(f"{a.config}: sheaves.mode is {cfg.sheaves.mode!r}; the shift map needs pressure-driven "
                        "sheaves (sheaves.mode: pressure)")
    from ..initial import WrapError, wrap_chain
    from ..model import ChainModel
    model = ChainModel.from_config(cfg)
    for r in ratios:
        try:
            wrap_chain(model, r, 1.0)
        except WrapError as exc:
            raise SpecError(f"--ratio {r:g}: the chain cannot be wrapped there ({exc})") from None
    digest = config_fingerprint(cfg)
    proto = {"method": a.method, "duration_s": float(a.duration), "safety_factor": float(a.safety_factor),
             "min_force_N": float(a.min_clamp_force), "kappas": kappas,
             "settle_max_time_s": float(a.settle_max_time), "fit_kappa_range": fit_range}
    points = [{"config": a.config, "config_name": cfg.name, "config_digest": digest, "set": dict(over),
               "ratio": r, "primary_speed_rad_per_s": w, "input_torque_Nm": t, "protocol": proto}
              for r in ratios for w in speeds for t in torques]
    grid = {"ratio": ratios, "primary_speed_rad_per_s": speeds, "input_torque_Nm": torques, "kappa": kappas}
    return points, {"grid": grid, "config": cfg, "digest": digest, "protocol": proto, "set": dict(over)}


def shift_point(point: Mapping[str, Any]) -> dict[str, Any]:
    """One operating point: settle, step every kappa; a plain row (lists per kappa). Never raises for physics."""
    from threadpoolctl import threadpool_limits
    from ..control import ClampRule
    from ..initial import WrapError
    from ..params import ConfigError
    from ..shifting import measure
    from ..simulate import SimulationDiverged
    from ..steplimit import StepTooLargeError
    t0 = time.perf_counter()
    proto = point["protocol"]
    row: dict[str, Any] = {"point_id": point["point_id"], "status": STATUS_ERROR, "message": ""}
    try:
        with threadpool_limits(limits=1, user_api="blas"):      # bit-identical on any worker (see sweep.point)
            cfg = load_config(point["config"], dict(point["set"],
                                                    **{"initial.settle_max_time_s": proto["settle_max_time_s"]}))
            rule = ClampRule.from_config(cfg, safety_factor=proto["safety_factor"], min_force_N=proto["min_force_N"])
            rows, info = measure(cfg, tuple(proto["kappas"]), speed_rad_per_s=point["primary_speed_rad_per_s"],
                                 torque_Nm=point["input_torque_Nm"], ratio=point["ratio"],
                                 duration_s=proto["duration_s"], method=proto["method"], settle_at_rule=True,
                                 release=False, rule=rule)
        rep = info["settle_report"]
        ph = rep.phases[0] if rep.phases else {}
        w = ph.get("window_means") or []
        drift = (abs(w[-1][2] - w[-2][2]) / max(abs(w[-1][2]), 1.0)) if len(w) >= 2 else math.nan
        row.update({
            "method": info["method"], "dt_s": info["dt_s"], "settle_wall_s": info["settle_wall_s"],
            "settled_after_s": float(rep.time_s), "settle_stationary": bool(rep.stationary),
            "held_force_drift_rel": float(drift),
            "ratio_geometric": rows[0].ratio_start if rows else math.nan,
            "kappa_hold": float(info["kappa_hold"]),
            "primary_pressure_hold_Pa": float(info["settled_pressures_Pa"][0]),
            "secondary_pressure_Pa": float(info["settled_pressures_Pa"][1]),
            "rule_force_N": float(info["rule_force_N"]),
            "kappa": [s.kappa for s in rows], "rate_per_s": [s.rate_per_s for s in rows],
            "peak_rate_per_s": [s.peak_rate_per_s for s in rows], "ratio_end": [s.ratio_end for s in rows],
            "hit_stop": [bool(s.hit_stop) for s in rows],
            "force_primary_N": [s.pressures_Pa[0] * cfg.sheaves.piston_area_primary_m2 for s in rows],
            "force_secondary_N": [s.pressures_Pa[1] * cfg.sheaves.piston_area_secondary_m2 for s in rows]})
        row["status"] = STATUS_OK if rep.stationary else STATUS_NOT_SETTLED
        if not rep.stationary:
            row["message"] = f"settling not stationary: {rep.summary()}"
    except SimulationDiverged as exc:
        row.update(status=STATUS_DIVERGED, message=str(exc))
    except (WrapError, ConfigError, ValueError, StepTooLargeError) as exc:
        row.update(status=STATUS_ERROR, message=str(exc))
    row["wall_s"] = time.perf_counter() - t0
    return row


# ---- the table and the fit -------------------------------------------------------------------
def long_table(table: pd.DataFrame) -> pd.DataFrame:
    """One row per operating point and thrust ratio (points with no per-kappa results are left out)."""
    recs = []
    for _, p in table.iterrows():
        ks = p.get("kappa")
        if not isinstance(ks, (list, tuple, np.ndarray)) or len(ks) == 0:
            continue
        for i, k in enumerate(ks):
            recs.append({"ratio": p["ratio"], "primary_speed_rad_per_s": p["primary_speed_rad_per_s"],
                         "input_torque_Nm": p["input_torque_Nm"], "status": p["status"],
                         "ratio_geometric": p["ratio_geometric"], "kappa_hold": p["kappa_hold"],
                         "rule_force_N": p["rule_force_N"], "kappa": float(k),
                         "force_primary_N": float(p["force_primary_N"][i]),
                         "force_secondary_N": float(p["force_secondary_N"][i]),
                         "rate_per_s": float(p["rate_per_s"][i]), "peak_rate_per_s": float(p["peak_rate_per_s"][i]),
                         "ratio_end": float(p["ratio_end"][i]), "hit_stop": bool(p["hit_stop"][i])})
    return pd.DataFrame.from_records(recs)


def _regressors(form: str, d: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """dr/dt = a X1 + b X2 with a = k, b = k kappa* (force, linear) or k ln kappa* (log)."""
    w = d["primary_speed_rad_per_s"].to_numpy()
    if form == "force":
        f_ref = d["rule_force_N"].to_numpy()
        return -w * d["force_primary_N"].to_numpy() / f_ref, w * d["force_secondary_N"].to_numpy() / f_ref
    if form == "log":
        return -w * np.log(d["kappa"].to_numpy()), w
    return -w * d["kappa"].to_numpy(), w


def model_rate(form: str, d: pd.DataFrame, k: float, kappa_star: float) -> np.ndarray:
    x1, x2 = _regressors(form, d)
    b = k * (math.log(kappa_star) if form == "log" else kappa_star)
    return k * x1 + b * x2


def fit_shift_model(long: pd.DataFrame, form: str, by_speed: bool = False,
                    kappa_range: tuple[float, float] | None = None) -> pd.DataFrame:
    """Per (ratio, torque) [and speed]: kappa*, k and the residuals of ``form``; samples of points not ``ok``,
    that hit a stop, above the supply pressure or outside ``kappa_range`` are left out."""
    keys = ["ratio", "input_torque_Nm"] + (["primary_speed_rad_per_s"] if by_speed else [])
    use = long[(long["status"] == STATUS_OK) & ~long["hit_stop"] & np.isfinite(long["rate_per_s"])]
    if kappa_range is not None:
        use = use[(use["kappa"] >= kappa_range[0]) & (use["kappa"] <= kappa_range[1])]
    if "above_supply" in use:
        use = use[~use["above_supply"]]
    out = []
    for key, g in use.groupby(keys, sort=True):
        rec = dict(zip(keys, key))
        rec.update(n=len(g), ratio_geometric=float(g["ratio_geometric"].mean()),
                   kappa_hold=float(g["kappa_hold"].mean()))
        x1, x2 = _regressors(form, g)
        y = g["rate_per_s"].to_numpy()
        if len(g) >= 3 and np.ptp(g["kappa"]) > 0:
            (a, b), *_ = np.linalg.lstsq(np.column_stack([x1, x2]), y, rcond=None)
            ks = (math.exp(b / a) if form == "log" else b / a) if a > 0 else math.nan
            res = y - (a * x1 + b * x2)
            rec.update(k=float(a), kappa_star=float(ks), rms_residual_per_s=float(np.sqrt(np.mean(res ** 2))),
                       rms_rate_per_s=float(np.sqrt(np.mean(y ** 2))),
                       max_abs_residual_per_s=float(np.max(np.abs(res))))
            # the bracketing thrust ratios: where the measured rate changes sign
            # (of the rate averaged over the speeds at each kappa)
            gs = g.groupby("kappa", sort=True)["rate_per_s"].mean()
            sgn = np.sign(gs.to_numpy())
            idx = np.nonzero(np.diff(sgn) < 0)[0]
            rec["kappa_sign_change"] = ([float(gs.index[idx[0]]), float(gs.index[idx[0] + 1])]
                                        if len(idx) else None)
        else:
            rec.update(k=math.nan, kappa_star=math.nan, rms_residual_per_s=math.nan, rms_rate_per_s=math.nan,
                       max_abs_residual_per_s=math.nan, kappa_sign_change=None)
        out.append(rec)
    return pd.DataFrame.from_records(out)


def fit_summary(fit: pd.DataFrame) -> dict[str, float]:
    """Fit quality over all groups: RMS residual / RMS rate (pooled), worst group's."""
    f = fit[np.isfinite(fit["rms_residual_per_s"])]
    if f.empty:
        return {"relative_rms_residual": math.nan, "worst_group_relative_rms_residual": math.nan}
    pooled = math.sqrt(float((f["rms_residual_per_s"] ** 2 * f["n"]).sum() / f["n"].sum()))
    rms = math.sqrt(float((f["rms_rate_per_s"] ** 2 * f["n"]).sum() / f["n"].sum()))
    return {"relative_rms_residual": pooled / rms if rms > 0 else math.nan, "rms_residual_per_s": pooled,
            "worst_group_relative_rms_residual": float((f["rms_residual_per_s"] / f["rms_rate_per_s"]).max())}


def speed_scaling(long: pd.DataFrame, form: str, kappa_range=None) -> dict[str, Any]:
    """Does the rate scale with omega_p? k fitted per speed (same ratio, torque): the ratios k(w) / k(w_min)."""
    per = fit_shift_model(long, form, by_speed=True, kappa_range=kappa_range)
    per = per[np.isfinite(per["k"])]
    speeds = sorted(per["primary_speed_rad_per_s"].unique())
    if len(speeds) < 2:
        return {"speeds": speeds, "note": "one speed only: scaling not checked"}
    w0 = speeds[0]
    ratios = {}
    for w in speeds[1:]:
        a = per[per["primary_speed_rad_per_s"] == w0].set_index(["ratio", "input_torque_Nm"])["k"]
        b = per[per["primary_speed_rad_per_s"] == w].set_index(["ratio", "input_torque_Nm"])["k"]
        q = (b / a).dropna()
        ratios[f"{w:g}"] = {"median": float(q.median()), "min": float(q.min()), "max": float(q.max())}
    return {"speeds": speeds, "reference_speed": w0,
            "k_ratio_to_reference": ratios,
            "note": "k is per unit omega_p: a ratio of 1 means dr/dt scales with the primary speed"}


# ---- outputs ------------------------------------------------------------------------------------
def write_outputs(table: pd.DataFrame, meta: dict[str, Any], out: Path, *, fit_form: str | None = None,
                  kappa_map: str | None = None, figure: str | None = None,
                  command: str = "") -> tuple[list[Path], dict[str, Any]]:
    """shift_rates.csv, shiftmap_lookup.json, shift_map.png (+ the kappa* map); returns files and the fit doc."""
    from .map import integrator_statement
    long = long_table(table)
    cfg = meta["config"]
    if not long.empty:
        # a step whose commanded pressure exceeds the supply cannot be delivered by the valve (and the TCU's
        # pressure limit stops short of it): its rate is supply-limited, not the thrust ratio's; left out of the fit
        p_cmd = np.maximum(long["force_primary_N"] / cfg.sheaves.piston_area_primary_m2,
                           long["force_secondary_N"] / cfg.sheaves.piston_area_secondary_m2)
        long["above_supply"] = (p_cmd > cfg.hydraulics.supply_pressure_Pa) if cfg.hydraulics.mode == "valve" else False
    files = [out / "shift_rates.csv"]
    long.to_csv(files[0], index=False)
    kr = tuple(meta["protocol"].get("fit_kappa_range") or (0.0, math.inf))
    fits = {f: fit_shift_model(long, f, kappa_range=kr) if not long.empty else pd.DataFrame() for f in FIT_FORMS}
    quality = {f: fit_summary(d) if not d.empty else {"relative_rms_residual": math.nan} for f, d in fits.items()}
    best = fit_form or min(FIT_FORMS, key=lambda f: (quality[f]["relative_rms_residual"]
                                                      if math.isfinite(quality[f]["relative_rms_residual"]) else 1e9))
    integ = integrator_statement(table)
    excluded = [{"ratio": r["ratio"], "primary_speed_rad_per_s": r["primary_speed_rad_per_s"],
                 "input_torque_Nm": r["input_torque_Nm"], "status": r["status"], "message": r["message"]}
                for _, r in table.iterrows() if r["status"] != STATUS_OK]
    cols = ["ratio", "primary_speed_rad_per_s", "input_torque_Nm", "kappa"]
    stops = long[long["hit_stop"]][cols].to_dict("records") if not long.empty else []
    above = long[long["above_supply"]][cols].to_dict("records") if not long.empty else []
    g = meta["grid"]
    rate = np.full([len(g[k]) for k in ("ratio", "primary_speed_rad_per_s", "input_torque_Nm", "kappa")], np.nan)
    for _, r in long.iterrows():
        ix = (g["ratio"].index(r["ratio"]), g["primary_speed_rad_per_s"].index(r["primary_speed_rad_per_s"]),
              g["input_torque_Nm"].index(r["input_torque_Nm"]), g["kappa"].index(r["kappa"]))
        rate[ix] = r["rate_per_s"]
    doc = {
        "format": "cvt_sim shift-speed map, version 1",
        "axes": [{"name": "ratio", "unit": "-", "values": g["ratio"]},
                 {"name": "primary_speed_rad_per_s", "unit": "rad/s", "values": g["primary_speed_rad_per_s"]},
                 {"name": "input_torque_Nm", "unit": "N*m", "values": g["input_torque_Nm"]},
                 {"name": "kappa", "unit": "-", "values": g["kappa"]}],
        "array_order": "C (row-major) over the axes in the order listed",
        "rate_per_s": _none(rate), "rate_note": "least-squares slope of the geometric ratio from 0.02 s to "
                                                "duration_s after the step; null: not ok or hit a travel stop",
        "fit": {f: {"quality": quality[f], "groups": jsonsafe.loads(d.to_json(orient="records"))}
                for f, d in fits.items()},
        "fit_form_used": best,
        "speed_scaling": speed_scaling(long, best, kr) if not long.empty else {},
        "excluded_points": excluded, "steps_that_hit_a_travel_stop": stops,
        "steps_above_the_supply_pressure": above,
        "config": {"name": cfg.name, "digest": meta["digest"], "overrides": meta["set"]},
        "protocol": meta["protocol"], "integrator": integ, "command": command,
    }
    files.append(out / "shiftmap_lookup.json")
    files[-1].write_text(jsonsafe.dumps(doc, indent=1, default=repr))
    if not long.empty:
        png = _figure(out / "shift_map.png", long, fits[best], best, quality[best], cfg.name, integ, meta)
        files.append(png)
        if figure:
            import shutil
            shutil.copyfile(png, figure)
            files.append(Path(figure))
    if kappa_map:
        from ..kappa_map import write_kappa_map
        write_kappa_map(kappa_map, fits[best], form=best, quality=quality[best], config_name=cfg.name,
                        config_digest=meta["digest"], overrides=meta["set"], integrator=integ,
                        command=command, protocol=meta["protocol"],
                        speed_scaling=doc["speed_scaling"], excluded=excluded,
                        date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"))
        files.append(Path(kappa_map))
    return files, doc


def _none(a: np.ndarray):
    return [None if not math.isfinite(v) else float(v) for v in a.ravel()] if a.ndim == 1 else [_none(x) for x in a]


def _figure(path: Path, long: pd.DataFrame, fit: pd.DataFrame, form: str, quality: dict, cfg_name: str,
            integ: dict, meta: dict) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
    ok = long[long["status"] == STATUS_OK]
    speeds = sorted(ok["primary_speed_rad_per_s"].unique())
    torques = sorted(ok["input_torque_Nm"].unique())
    w0 = speeds[0] if speeds else None
    t0 = torques[len(torques) // 2] if torques else None
    cmap = plt.get_cmap("viridis")
    ratios = sorted(long["ratio"].unique())
    for i, r in enumerate(ratios):
        c = cmap(i / max(1, len(ratios) - 1))
        d = ok[(ok["ratio"] == r) & (ok["primary_speed_rad_per_s"] == w0) & (ok["input_torque_Nm"] == t0)]
        if d.empty:
            continue
        d = d.sort_values("kappa")
        lab = f"r = {d['ratio_geometric'].iloc[0]:.3g}"
        a0.plot(d["kappa"][~d["hit_stop"]], d["rate_per_s"][~d["hit_stop"]], "o", color=c, label=lab)
        a0.plot(d["kappa"][d["hit_stop"]], d["rate_per_s"][d["hit_stop"]], "x", color=c, ms=9)
        f = fit[(fit["ratio"] == r) & (fit["input_torque_Nm"] == t0)]
        if len(f) and math.isfinite(f["k"].iloc[0]):
            kk = np.geomspace(d["kappa"].min(), d["kappa"].max(), 60)
            dd = pd.DataFrame({"kappa": kk, "primary_speed_rad_per_s": w0,
                               "rule_force_N": d["rule_force_N"].iloc[0],
                               "force_primary_N": np.where(kk >= 1, kk, 1.0) * d["rule_force_N"].iloc[0],
                               "force_secondary_N": np.where(kk >= 1, 1.0, 1.0 / kk) * d["rule_force_N"].iloc[0]})
            a0.plot(kk, model_rate(form, dd, f["k"].iloc[0], f["kappa_star"].iloc[0]), "-", color=c, lw=1)
    kr = meta["protocol"].get("fit_kappa_range")
    if kr:
        a0.axvspan(kr[0], kr[1], color="0.92", zorder=0, label="fitted band")
    a0.axhline(0, color="0.5", lw=0.6)
    a0.set_xscale("log")
    from matplotlib.ticker import NullFormatter
    ks_all = sorted(long["kappa"].unique())
    a0.set_xticks(ks_all, [f"{k:g}" for k in ks_all])
    a0.xaxis.set_minor_formatter(NullFormatter())
    a0.set_xlabel("thrust ratio kappa = F_p / F_s [-]")
    a0.set_ylabel("dr/dt [1/s]")
    a0.set_title(f"shift rate after a kappa step, {w0:g} rad/s, {t0:g} N m (x: reached a travel stop)", fontsize=9)
    a0.legend(fontsize=8)
    a0.grid(alpha=0.3, which="both")
    for j, t in enumerate(torques):
        f = fit[fit["input_torque_Nm"] == t].sort_values("ratio")
        line, = a1.plot(f["ratio_geometric"], f["kappa_star"], "-o", label=f"kappa* (fit), {t:g} N m")
        a1.plot(f["ratio_geometric"], f["kappa_hold"], "s", mfc="none", color=line.get_color(),
                label=f"held-sheave balance, {t:g} N m")
    a1.set_xlabel("geometric ratio r = R_s / R_p [-]")
    a1.set_ylabel("kappa* (holds the ratio) [-]")
    a1.set_title(f"kappa*(r, tau): {form} form, RMS residual {quality['relative_rms_residual']:.1%} of the RMS rate",
                 fontsize=9)
    a1.legend(fontsize=7)
    a1.grid(alpha=0.3)
    fig.suptitle(f"{cfg_name}: open-loop shift speed; clamp rule SF {meta['protocol']['safety_factor']:g}; "
                 f"{', '.join(integ['methods'])}, dt {integ['dt_s_min']:.3g} s", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# ---- the command ----------------------------------------------------------------------------------
def report(a: argparse.Namespace, run, meta: dict[str, Any], out: Path, t0: float) -> int:
    """Write the outputs of a finished ``cvt-sim shiftmap`` run and print its summary (``sweep.cli`` runs it)."""
    argv = getattr(a, "argv", None) or sys.argv[1:]
    command = "cvt-sim " + " ".join(shlex.quote(x) for x in argv)
    files, doc = write_outputs(run.table, meta, out, fit_form=a.fit, kappa_map=a.write_kappa_map,
                               figure=a.figure, command=command)
    counts = run.table["status"].value_counts().to_dict()
    if a.json:
        print(jsonsafe.dumps({"points": len(run.table), "status": counts, "wall_s": run.wall_s,
                              "workers": run.workers, "fit_form_used": doc["fit_form_used"],
                              "fit": {f: v["quality"] for f, v in doc["fit"].items()},
                              "files": [str(f) for f in files]}, indent=2))
        return 0
    print(f"cvt-sim shiftmap: {len(run.table)} points ({', '.join(f'{v} {k}' for k, v in counts.items())}); "
          f"ran {run.ran}, skipped {run.skipped}; {time.perf_counter() - t0:.1f} s wall on {run.workers} worker(s)")
    for f in FIT_FORMS:
        q = doc["fit"][f]["quality"]
        print(f"  fit {f:6s}: RMS residual {q['relative_rms_residual']:.1%} of the RMS rate "
              f"(worst (ratio, torque) {q.get('worst_group_relative_rms_residual', math.nan):.1%})"
              + ("   <- used" if f == doc["fit_form_used"] else ""))
    print("  kappa*(r, tau) [" + doc["fit_form_used"] + "]:")
    for grp in doc["fit"][doc["fit_form_used"]]["groups"]:
        print(f"    r {grp['ratio']:g} (geometric {grp['ratio_geometric']:.4g}), {grp['input_torque_Nm']:g} N m: "
              f"kappa* {grp['kappa_star']:.4g}, k {grp['k']:.4g}, held-sheave balance {grp['kappa_hold']:.4g}, "
              f"sign change between {grp['kappa_sign_change']}")
    for e in doc["excluded_points"]:
        print(f"  excluded: r {e['ratio']:g}, {e['primary_speed_rad_per_s']:g} rad/s, {e['input_torque_Nm']:g} N m: "
              f"{e['status']} ({e['message'][:160]})")
    for f in [out / "results.parquet", out / "results.csv"] + files:
        print(f"  wrote {f}")
    return 0
