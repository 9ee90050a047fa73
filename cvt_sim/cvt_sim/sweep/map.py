"""``cvt-sim map``: efficiency maps over input torque x input speed x ratio, on the sweep engine.

Each point is clamped the way a controlled transmission is (``clamp.strategy: rule``): the
secondary clamp force from the input torque by :class:`cvt_sim.control.ClampRule` (the mock
TCU's rule and safety factor), the primary pressure from the ratio-holding balance settling
finds at that point.  The load torque is ``T_in x ratio`` (lossless nominal); the measured
input and output torques are in the table too.

Writes, beside the sweep's ``results.parquet`` / ``results.csv``:

* ``map_lookup.json`` -- axis vectors with units, an N-D array (axes in the order
  ``input_torque_Nm, input_speed_rad_per_s, ratio``, C order) per quantity with its unit,
  the status array, the configuration (name, digest, overrides, every value), the clamping
  rule, the run protocol and the integrator with its accuracy statement;
* ``map_lookup.csv`` -- the same table flattened: one row per grid point, axes first;
* ``map_ratio_<r>.png`` -- per ratio, efficiency and slip-fraction heat maps over input speed
  x input torque with contours; points that are not ``ok`` are crossed out.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import jsonsafe
from ..control import DEFAULT_MIN_CLAMP_FORCE_N, DEFAULT_SAFETY_FACTOR
from ..params import INTEGRATORS, load_config, parse_set_args
from .metrics import unit_of
from .spec import SpecError, SweepSpec, build_spec

MAP_AXES = ("input_torque_Nm", "primary_speed_rad_per_s", "ratio")
AXIS_LABELS = {"input_torque_Nm": ("input_torque_Nm", "N*m", "input torque"),
               "primary_speed_rad_per_s": ("input_speed_rad_per_s", "rad/s", "input speed"),
               "ratio": ("ratio", "-", "geometric ratio R_s/R_p")}
MAP_QUANTITIES = (
    "efficiency", "power_in_W", "power_out_W", "power_loss_total_W", "power_balance_rel",
    "loss_friction_W", "loss_damp_joint_W", "loss_damp_contact_W", "loss_bearing_W", "loss_sheave_W",
    "loss_numerical_W",
    "slip_fraction", "slip_fraction_primary", "slip_fraction_secondary", "speed_loss",
    "clamp_force_primary_N", "clamp_force_secondary_N", "primary_pressure_Pa", "secondary_pressure_Pa",
    "input_torque_measured_Nm", "output_torque_measured_Nm", "input_speed_measured_rad_per_s",
    "output_speed_measured_rad_per_s", "ratio_geometric_mean", "ratio_speed_mean", "creep_geometric_per_s",
    "tension_tight_N", "tension_slack_N", "torque_ripple_rms_secondary_Nm",
)
MAP_METRICS = ["efficiency", "losses", "slip", "tensions", "creep", "ripple", "clamp"]
USABLE_STATUS = ("ok", "not steady")   # values kept in the lookup arrays (status array says which)

# Each integrator's accuracy against converged RK4, measured with this engine (docs, "Sweeps and maps":
# docs/sweeps/integrator_accuracy.yaml, physical_involute as shipped -- lubricated mu 0.09, valve-actuated
# clamp -- 60 N m, 40 rad/s, ratios 1.0 and 1.4, 0.2 s warm-up, 0.1 s window; re-measured 2026-12-18).
# Tolerances as in the fidelity issue: creep 20 %, slip fraction 15 %, span tensions 3 %, friction loss 5 %,
# efficiency 0.5 points.  A map made with an integrator that misses them says so on the figure and in the JSON.
INTEGRATOR_ACCURACY = {
    "rk4": (True, "rk4 at its stability limit: converged (half the step changes the creep by < 0.3 %, "
                  "every other metric by < 1.1 %, efficiency by < 1e-5)"),
    "linear_implicit": (False, "linear_implicit MISSES the accuracy tolerances vs converged RK4: slip fraction "
                               "1.5-1.7x, ratio creep off (-6.2x..1.07x), span tension +6-10 %, friction loss "
                               "-14..+4 %"),
    "semi_implicit": (False, "semi_implicit at its limit MISSES the creep tolerance vs converged RK4 (-0.04x at "
                             "1:1, 1.19x at 1.4); slip fraction +2 %, tension +0.3 %, friction loss +2 %, "
                             "efficiency within 0.02 points"),
    "linear_implicit_2d": (True, "linear_implicit_2d (the physical sets' default) at its stability limit: within "
                                 "every tolerance vs converged RK4 at 1:1 and 1.4 (creep +4 / -1 %, slip fraction "
                                 "+2 / +3 %, tension +0.3 / +0.1 %, friction loss +0.7 / +0.5 %, efficiency within "
                                 "0.003 points)"),
    "linear_implicit_stick": (False, "linear_implicit_stick MISSES the accuracy tolerances vs converged RK4: "
                                     "friction loss 8.8-16x, ratio creep -12x..9.9x, efficiency +0.4..-3.9 points"),
}


def _floats(text: str, arg: str) -> list[float]:
    items = [t.strip() for t in str(text).split(",")]
    if not items or any(not t for t in items):
        raise SpecError(f"{arg}: malformed list {text!r}; expected comma-separated numbers (SI)")
    out = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise SpecError(f"{arg}: {t!r} is not a number") from None
        if not math.isfinite(v):
            raise SpecError(f"{arg}: {t!r} is not finite")
        out.append(v)
    if len(set(out)) != len(out):
        raise SpecError(f"{arg}: repeated value in {text!r}")
    if out != sorted(out):
        raise SpecError(f"{arg}: give the values in increasing order, got {text!r}")
    return out


def add_map_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default="physical_involute", help="shipped set name or YAML file")
    p.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE", help="override a config value (SI)")
    p.add_argument("--torque", required=True, help="input torques [N m], comma-separated, increasing")
    p.add_argument("--speed", required=True, help="input (primary) speeds [rad/s], comma-separated, increasing")
    p.add_argument("--ratio", required=True, help="geometric ratios R_s/R_p, comma-separated, increasing")
    p.add_argument("--safety-factor", type=float, default=DEFAULT_SAFETY_FACTOR,
                   help=f"clamp safety factor of the secondary rule (default {DEFAULT_SAFETY_FACTOR})")
    p.add_argument("--min-clamp-force", type=float, default=DEFAULT_MIN_CLAMP_FORCE_N,
                   help=f"floor of the secondary clamp force [N] (default {DEFAULT_MIN_CLAMP_FORCE_N:g})")
    p.add_argument("--method", choices=INTEGRATORS, default=None,
                   help="integrator (default: the configuration's)")
    p.add_argument("--dt", type=float, default=None, help="step [s] (default: the stability limit)")
    p.add_argument("--settle-time", type=float, default=None, help="settling time [s] (default: config)")
    p.add_argument("--warmup", type=float, default=0.2, help="simulated time before the window [s]")
    p.add_argument("--window", type=float, default=0.2, help="analysis window [s]")
    p.add_argument("--record-dt", type=float, default=1e-4, help="record interval in the window [s]")
    p.add_argument("--steady-tolerance", type=float, default=0.01,
                   help="largest relative drift of output speed/torque between window halves")
    p.add_argument("--name", default=None, help="map name (default: the config name)")


def build_map_spec(a: argparse.Namespace) -> SweepSpec:
    """The map as a validated sweep spec (grid torque x speed x ratio, clamp rule)."""
    proto: dict[str, Any] = {"method": a.method, "dt": "auto" if a.dt is None else a.dt,
                             "settle_time_s": a.settle_time, "warmup_s": a.warmup, "window_s": a.window,
                             "record_dt_s": a.record_dt, "steady_tolerance": a.steady_tolerance}
    name = a.name or f"map_{Path(str(a.config)).stem}"
    raw = {
        "name": name, "config": a.config, "set": parse_set_args(a.set),
        "grid": {"input_torque_Nm": _floats(a.torque, "--torque"),
                 "primary_speed_rad_per_s": _floats(a.speed, "--speed"),
                 "ratio": _floats(a.ratio, "--ratio")},
        "clamp": {"strategy": "rule", "safety_factor": a.safety_factor, "min_force_N": a.min_clamp_force},
        "protocol": proto, "metrics": MAP_METRICS,
    }
    if any(t < 0 for t in raw["grid"]["input_torque_Nm"]):
        raise SpecError("--torque: input torques must be >= 0 (drive-positive)")
    if any(w <= 0 for w in raw["grid"]["primary_speed_rad_per_s"]):
        raise SpecError("--speed: input speeds must be > 0")
    bad = [r for r in raw["grid"]["ratio"] if not 0.3 <= r <= 3.0]
    if bad:
        raise SpecError(f"--ratio: {bad} outside [0.3, 3]")
    return build_spec(raw, source="cvt-sim map", base_dir=Path.cwd())


def lookup_arrays(spec: SweepSpec, table: pd.DataFrame) -> tuple[list[np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """Axis vectors, ``{quantity: N-D array}`` (NaN where a point failed) and the status array."""
    axes = [np.asarray(spec.axes[k], float) for k in MAP_AXES]
    shape = tuple(len(v) for v in axes)
    n = int(np.prod(shape))
    by_index = table.set_index("index") if "index" in table else table
    status = np.full(n, "missing", dtype=object)
    quantities = {q: np.full(n, np.nan) for q in MAP_QUANTITIES}
    for i in range(n):                      # build_spec lists the grid in C order of MAP_AXES
        if i not in by_index.index:
            continue
        r = by_index.loc[i]
        status[i] = str(r["status"])
        if status[i] not in USABLE_STATUS:
            continue
        for q in MAP_QUANTITIES:
            if q in r.index and r[q] is not None and pd.notna(r[q]):
                quantities[q][i] = float(r[q])
    return axes, {q: v.reshape(shape) for q, v in quantities.items()}, status.reshape(shape)


def _nan_to_none(a: np.ndarray) -> Any:
    if a.dtype == object:
        return a.tolist()
    return [_nan_to_none(x) for x in a] if a.ndim > 1 else [None if not math.isfinite(x) else float(x) for x in a]


def integrator_statement(table: pd.DataFrame) -> dict[str, Any]:
    """Integrator and step of the map (from the rows) and its accuracy statement."""
    methods = sorted({str(m) for m in table.get("method", pd.Series(dtype=str)).dropna()})
    dts = table["dt_s"].dropna() if "dt_s" in table else pd.Series(dtype=float)
    meets = all(INTEGRATOR_ACCURACY.get(m, (False, ""))[0] for m in methods) if methods else False
    notes = [f"{m}: {INTEGRATOR_ACCURACY.get(m, (False, 'accuracy unknown'))[1]}" for m in methods]
    return {"methods": methods, "dt_s_min": float(dts.min()) if len(dts) else None,
            "dt_s_max": float(dts.max()) if len(dts) else None, "meets_accuracy_tolerances": meets,
            "accuracy": "; ".join(notes)}


def write_map_outputs(spec: SweepSpec, table: pd.DataFrame, out: str | Path) -> list[Path]:
    """Lookup table (JSON + CSV) and one heat-map PNG per ratio; returns the files written."""
    out = Path(out)
    axes, q, status = lookup_arrays(spec, table)
    integ = integrator_statement(table)
    cfg = load_config(spec.config, spec.base_set)
    cfg_values = dataclasses.asdict(cfg)
    cfg_values.pop("source_file", None)
    p0 = spec.points[0]
    doc = {
        "format": "cvt_sim efficiency map, version 1",
        "axes": [{"name": AXIS_LABELS[k][0], "unit": AXIS_LABELS[k][1], "values": v.tolist()}
                 for k, v in zip(MAP_AXES, axes)],
        "array_order": "C (row-major) over the axes in the order listed",
        "quantities": {k: {"unit": unit_of(k), "values": _nan_to_none(v)} for k, v in q.items()},
        "status": status.tolist(),
        "status_note": "values are kept for 'ok' and 'not steady' points, null for failed ones",
        "config": {"name": cfg.name, "digest": p0["config_digest"], "overrides": spec.base_set,
                   "values_SI": cfg_values},
        "clamping": {"secondary": "cvt_sim.control.ClampRule: F_s = SF |T_in| cos(beta) / (2 mu R_p), floored",
                     "primary": "ratio-holding balance found by settling at each point",
                     "load_torque": "T_in x ratio (lossless nominal); measured torques in the table",
                     **spec.clamp},
        "protocol": spec.protocol, "integrator": integ,
    }
    files = [out / "map_lookup.json", out / "map_lookup.csv"]
    files[0].write_text(jsonsafe.dumps(doc, indent=1, default=repr))
    grid = np.meshgrid(*axes, indexing="ij")
    flat = {AXIS_LABELS[k][0]: g.ravel() for k, g in zip(MAP_AXES, grid)}
    flat["status"] = status.ravel()
    flat.update({k: v.ravel() for k, v in q.items()})
    pd.DataFrame(flat).to_csv(files[1], index=False)
    for k, r in enumerate(axes[2]):
        files.append(_heatmap(out / f"map_ratio_{r:.3g}.png", axes[0], axes[1], {n: v[:, :, k] for n, v in q.items()},
                              status[:, :, k], r, cfg.name, integ, spec.clamp))
    return files


def _heatmap(path: Path, torque: np.ndarray, speed: np.ndarray, q2: dict[str, np.ndarray], status: np.ndarray,
             ratio: float, cfg_name: str, integ: dict[str, Any], clamp: dict[str, Any]) -> Path:
    """Efficiency and slip fraction over (input speed, input torque) at one ratio; ``q2`` holds 2-D slices."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.8), constrained_layout=True)
    panels = (("efficiency", "efficiency [-]", "viridis"), ("slip_fraction", "slip fraction of pins in contact [-]",
                                                             "magma"))
    for ax, (name, label, cmap) in zip(axs, panels):
        z = np.ma.masked_where(status != "ok", np.ma.masked_invalid(q2[name]))   # drifting points: crossed out
        m = ax.pcolormesh(speed, torque, z, shading="nearest", cmap=cmap)
        fig.colorbar(m, ax=ax, label=label)
        if z.count() >= 4 and len(speed) >= 2 and len(torque) >= 2 and z.max() > z.min():
            cs = ax.contour(speed, torque, z, levels=6, colors="white", linewidths=0.8)
            ax.clabel(cs, fmt="%.3g", fontsize=7)
        for i, t in enumerate(torque):
            for j, w in enumerate(speed):
                if status[i, j] != "ok":
                    ax.plot(w, t, "rx", ms=9)
                    ax.annotate(str(status[i, j]), (w, t), fontsize=6, color="red", xytext=(3, 3),
                                textcoords="offset points")
        ax.set_xlabel("input speed [rad/s]")
        ax.set_ylabel("input torque [N m]")
        ax.set_title(f"{label.split(' [')[0]}, ratio {ratio:.3g}")
    dt = integ["dt_s_min"]
    title = f"{cfg_name}: secondary clamp rule SF = {clamp['safety_factor']:g} (floor {clamp['min_force_N']:g} N)"
    if dt:
        title += f"; {', '.join(integ['methods'])}, dt = {dt:.3g} s"
    fig.suptitle(title, fontsize=10)
    ok = integ["meets_accuracy_tolerances"]
    fig.get_layout_engine().set(rect=(0, 0.06, 1, 0.94))
    fig.text(0.01, 0.01, ("" if ok else "WARNING: ") + (integ["accuracy"] or "integrator accuracy unknown"),
             fontsize=7.5, color="black" if ok else "red")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
