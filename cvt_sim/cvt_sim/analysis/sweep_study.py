"""Polygonal studies on the sweep engine: resumable, parallel, on any Dask cluster.

:func:`run_study` runs the points of :func:`cvt_sim.analysis.study.make_points` with
:func:`cvt_sim.analysis.study.polygonal_point` on ``cvt_sim.sweep.run_points``
(``cvt-sim polygonal-sweep``; the V8 convergence benchmark has its own point function).
"""
from __future__ import annotations

from typing import Any

from .study import point_columns, polygonal_point


def run_study(points: list[dict[str, Any]], out_dir, *, workers: int | None = None,
              progress: bool = False) -> list[dict[str, Any]]:
    """Run the points on the sweep engine (resumable in ``out_dir``); summaries in the points' order."""
    import json
    from ..sweep import run_points, warm_kernel
    run = run_points(points, polygonal_point, out_dir, workers=workers, serial=workers == 1, warm=warm_kernel,
                     progress=progress, desc="polygonal sweep", flatten=point_columns)
    if run.interrupted:
        raise KeyboardInterrupt
    rows = {r["point_id"]: r for r in run.table.to_dict("records")}
    from ..sweep import point_key
    out = []
    for p in points:
        r = rows.get(p.get("point_id") or point_key(p))
        if r is None or r.get("status") not in ("ok", "not steady") or not isinstance(r.get("summary_json"), str):
            msg = r.get("message") if r else "no result"
            raise RuntimeError(f"polygonal run {p['variant']} at {p['speed_m_per_s']:g} m/s failed: {msg}")
        out.append(json.loads(r["summary_json"]))
    return out
