"""A validated :class:`SweepSpec` run on the engine: input columns, units, the run record."""
from __future__ import annotations

import platform
from pathlib import Path
from typing import Any, Mapping

import pandas as pd

from .. import jsonsafe
from .. import __version__
from .engine import SweepRun, run_points
from .metrics import unit_of
from .point import simulate_point, warm_kernel
from .spec import SweepSpec

SPEC_RECORD = "sweep.json"


def flatten_point(point: Mapping[str, Any]) -> dict[str, Any]:
    """The input columns of a point: axes, every configuration override, clamping, protocol."""
    row: dict[str, Any] = {"config_name": point["config_name"], "config_digest": point["config_digest"][:16]}
    row.update({k: point[k] for k in ("ratio", "primary_speed_rad_per_s", "load_torque_Nm", "input_torque_Nm")})
    for k in ("load_torque_Nm", "input_torque_Nm"):
        if row[k] is None:
            row[k] = float("nan")
    row.update({k: v for k, v in point["set"].items()})
    row["clamp_strategy"] = point["clamp"]["strategy"]
    row["clamp_safety_factor"] = float(point["clamp"]["safety_factor"])
    proto = point["protocol"]
    row.update({"protocol_warmup_s": proto["warmup_s"], "protocol_window_s": proto["window_s"],
                "protocol_method": proto["method"] or "config", "protocol_dt": str(proto["dt"])})
    return row


def sweep_units(columns) -> dict[str, str]:
    return {c: unit_of(c) for c in columns}


def run_sweep(spec: SweepSpec, out_dir: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              serial: bool = False, progress: bool = True, connect_timeout_s: float = 20.0) -> SweepRun:
    """Run every point of ``spec`` not yet stored in ``out_dir``; write the tables and ``sweep.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    record = {"spec": spec.to_json(), "cvt_sim_version": __version__, "python": platform.python_version(),
              "n_points": len(spec.points)}
    (out / SPEC_RECORD).write_text(jsonsafe.dumps(record, indent=1, default=repr))
    run = run_points(spec.points, simulate_point, out, scheduler=scheduler, workers=workers, serial=serial,
                     warm=warm_kernel, progress=progress, flatten=flatten_point, units=unit_of, desc=spec.name,
                     connect_timeout_s=connect_timeout_s)
    return run


def status_counts(table: pd.DataFrame) -> dict[str, int]:
    return {str(k): int(v) for k, v in table["status"].value_counts().items()} if "status" in table else {}
