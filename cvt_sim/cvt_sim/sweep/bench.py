"""``cvt-sim sweep-bench``: points per minute, serial against a LocalCluster, and Dask's own overhead.

Runs the same ``N`` physical points (``physical_involute`` at 1:1, load torques spread over
10-30 N m, the given warm-up and window) three ways and prints what each costs:

* serial, in this process (kernel already loaded: its load time is reported apart);
* on a fresh ``LocalCluster`` of ``W`` single-threaded worker processes: cluster start, kernel
  warm-up per worker (the worker plugin), and the points;
* the per-point overhead of Dask alone: ``M`` no-op points through the same engine path
  (scheduling, serialisation of the point and its row, the client writing the row), and the
  pickled sizes of a point and of a result row.
"""
from __future__ import annotations

import os
import pickle
import platform
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping

from .engine import run_points
from .point import simulate_point, warm_kernel
from .spec import build_spec

NOOP_POINTS = 200


def noop_point(point: Mapping[str, Any]) -> dict[str, Any]:
    """A point that does nothing: what remains of its wall time is the engine's and Dask's."""
    return {"status": "ok"}


def timed_warm() -> float:
    t0 = time.perf_counter()
    warm_kernel()
    return time.perf_counter() - t0


def _points(n: int, warmup: float, window: float) -> list[dict[str, Any]]:
    torques = [10.0 + 20.0 * k / max(1, n - 1) for k in range(n)]
    spec = build_spec({"name": "bench", "config": "physical_involute", "points": [
        {"ratio": 1.0, "load_torque_Nm": t} for t in torques],
        "protocol": {"warmup_s": warmup, "window_s": window}}, "sweep-bench")
    return spec.points


def run_bench(n_points: int = 8, workers: int | None = None, warmup: float = 0.02, window: float = 0.05,
              noop_points: int = NOOP_POINTS) -> dict[str, Any]:
    from distributed import Client
    from .engine import local_cluster

    workers = workers or os.cpu_count() or 1
    pts = _points(n_points, warmup, window)
    res: dict[str, Any] = {"n_points": n_points, "workers": workers, "warmup_s": warmup, "window_s": window,
                           "machine": {"python": platform.python_version(), "cores": os.cpu_count(),
                                       "load_average_start": os.getloadavg()}}
    with tempfile.TemporaryDirectory() as tmp:
        res["kernel_load_in_process_s"] = timed_warm()         # first call in this process loads the cache
        t0 = time.perf_counter()
        serial = run_points(pts, simulate_point, Path(tmp) / "serial", serial=True, progress=False)
        ws = time.perf_counter() - t0
        res["serial"] = {"wall_s": ws, "points_per_min": 60.0 * n_points / ws,
                         "mean_point_wall_s": float(serial.table["wall_s"].mean())}
        t0 = time.perf_counter()
        with local_cluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cl, \
                Client(cl) as client:
            t_start = time.perf_counter() - t0
            warm_times = list(client.run(timed_warm).values())      # first load in each fresh worker
            t1 = time.perf_counter()
            dask = run_points(pts, simulate_point, Path(tmp) / "dask", scheduler=cl.scheduler_address,
                              warm=warm_kernel, progress=False)
            wd = time.perf_counter() - t1
            noop_pts = [{"i": k} for k in range(noop_points)]
            t2 = time.perf_counter()
            run_points(noop_pts, noop_point, Path(tmp) / "noop", scheduler=cl.scheduler_address, progress=False)
            wn = time.perf_counter() - t2
        compute = float(dask.table["wall_s"].sum())
        res["cluster"] = {
            "start_s": t_start, "kernel_load_per_worker_s": warm_times, "wall_s": wd,
            "points_per_min": 60.0 * n_points / wd,
            "points_per_min_incl_start": 60.0 * n_points / (wd + t_start + max(warm_times)),
            "mean_point_wall_s": float(dask.table["wall_s"].mean()),
            "parallel_efficiency": compute / (wd * workers),
            "identical_to_serial": bool(serial.table.drop(columns=["wall_s", "setup_s", "worker"]).equals(
                dask.table.drop(columns=["wall_s", "setup_s", "worker"]))),
        }
        res["dask_overhead"] = {
            "noop_points": noop_points, "wall_s": wn, "per_point_ms": 1e3 * wn / noop_points,
            "point_pickle_bytes": len(pickle.dumps(pts[0])),
            "row_pickle_bytes": len(pickle.dumps(dask.table.iloc[0].to_dict())),
        }
    res["machine"]["load_average_end"] = os.getloadavg()
    return res


def print_bench(r: dict[str, Any]) -> None:
    s, c, o = r["serial"], r["cluster"], r["dask_overhead"]
    print(f"cvt-sim sweep-bench: {r['n_points']} physical points (warm-up {r['warmup_s']} s, window "
          f"{r['window_s']} s), {r['workers']} workers, {r['machine']['cores']} cores; load average "
          f"{r['machine']['load_average_start'][0]:.1f} -> {r['machine']['load_average_end'][0]:.1f}")
    print(f"  kernel load from the cache: {r['kernel_load_in_process_s']:.1f} s in this process, per worker "
          + ", ".join(f"{t:.1f}" for t in c["kernel_load_per_worker_s"]) + " s (once per worker, not per point)")
    print(f"  serial:  {s['points_per_min']:.1f} points/min ({s['mean_point_wall_s']:.2f} s per point)")
    print(f"  cluster: {c['points_per_min']:.1f} points/min ({c['mean_point_wall_s']:.2f} s per point on a worker; "
          f"parallel efficiency {c['parallel_efficiency']:.2f}); {c['points_per_min_incl_start']:.1f} points/min "
          f"counting the cluster start {c['start_s']:.1f} s and the kernel load")
    print(f"  Dask per-point overhead: {o['per_point_ms']:.1f} ms ({o['noop_points']} no-op points: scheduling, "
          f"serialisation, the row written), point {o['point_pickle_bytes']} B, row {o['row_pickle_bytes']} B pickled")
    print(f"  identical to serial: {c['identical_to_serial']}")
