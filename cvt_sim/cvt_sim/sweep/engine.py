"""The sweep engine: run independent points on Dask, record every outcome, resume by key.

::

    from cvt_sim.sweep import run_points, simulate_point, warm_kernel
    table = run_points(spec.points, simulate_point, "out/study", warm=warm_kernel)

``point_fn`` is a picklable module-level function ``point -> dict`` of plain values
(it records its own failures in a ``status`` field and never raises for a physics
outcome); each ``point`` is a JSON-serialisable mapping with a ``point_id`` (the hash
of its full inputs, :func:`cvt_sim.sweep.spec.point_key`).

Execution: by default a ``distributed.LocalCluster`` with one single-threaded worker
process per core (the kernel is single-threaded); ``scheduler="tcp://host:port"``
uses an existing cluster instead; ``serial=True`` runs in this process without Dask.
``warm`` runs once per worker process (a Dask worker plugin, so workers that join later
get it too), not once per point.

Storage in ``out_dir``: every finished point is written at once to
``points/<point_id>.json`` (atomically, by the client: works with remote workers),
so a sweep interrupted or killed loses only the points in flight; at the end (and on
Ctrl-C) all points of the sweep are gathered into ``results.parquet`` and
``results.csv`` (one row per point, in point order).  A rerun skips every point whose
``point_id`` is already stored.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd
from distributed.diagnostics.plugin import WorkerPlugin

from .. import jsonsafe
from .spec import point_key

POINTS_DIR = "points"
RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"
STATUS_ERROR = "error"          # an unexpected exception or a lost worker (the message says which)
DASK_KEY_PREFIX = "cvt-point-"


@dataclass
class SweepRun:
    """What :func:`run_points` did: the table of every point of the sweep and the counts."""

    table: pd.DataFrame
    ran: int                 # points run (and stored) by this call
    skipped: int             # points found stored already
    wall_s: float
    interrupted: bool = False
    workers: int = 0


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)


def stored_rows(out_dir: str | Path) -> dict[str, dict[str, Any]]:
    """Rows already in ``out_dir`` (per-point files, and the consolidated Parquet), by point id."""
    out = Path(out_dir)
    rows: dict[str, dict[str, Any]] = {}
    pq = out / RESULTS_PARQUET
    if pq.exists():
        for r in pd.read_parquet(pq).to_dict("records"):
            rows[str(r["point_id"])] = r
    pdir = out / POINTS_DIR
    if pdir.is_dir():
        for f in sorted(pdir.glob("*.json")):
            try:
                r = jsonsafe.loads(f.read_text())
            except (OSError, json.JSONDecodeError):
                continue            # a file cut by a kill: the point runs again
            rows[str(r["point_id"])] = r
    return rows


def _error_row(point: Mapping[str, Any], msg: str) -> dict[str, Any]:
    return {"point_id": point["point_id"], "status": STATUS_ERROR, "message": msg, "wall_s": float("nan")}


def _safe_call(point_fn: Callable[[Mapping[str, Any]], dict], point: Mapping[str, Any]) -> dict[str, Any]:
    """Call ``point_fn``; an exception it lets through becomes an ``error`` row, never a lost sweep."""
    t0 = time.perf_counter()
    try:
        row = dict(point_fn(point))
    except Exception as exc:  # noqa: BLE001 - recorded with its traceback; the sweep goes on
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        row = _error_row(point, f"{tb} (in {getattr(point_fn, '__name__', point_fn)})")
    row["point_id"] = point["point_id"]
    row.setdefault("wall_s", time.perf_counter() - t0)
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


class WarmPlugin(WorkerPlugin):
    """Dask worker plugin: run ``fn`` once per worker process (at registration, and on workers that join later)."""

    def __init__(self, fn: Callable[[], Any]):
        self.fn = fn
        self.name = f"cvt-sim-warm-{getattr(fn, '__module__', '')}.{getattr(fn, '__qualname__', repr(fn))}"

    def setup(self, worker=None) -> None:
        self.fn()


def _progress_bar(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="point", file=sys.stderr, leave=True)


def consolidate(out_dir: str | Path, points: Sequence[Mapping[str, Any]],
                flatten: Callable[[Mapping[str, Any]], dict] | None = None,
                units: Mapping[str, str] | Callable[[str], str] | None = None) -> pd.DataFrame:
    """Gather the stored rows of ``points`` (in their order) into ``results.parquet`` and ``results.csv``.

    ``flatten`` turns a point into its input columns (default: the point's scalar values);
    ``units`` (column -> unit, or a function of the column name) go into the Parquet schema metadata and ``units.json``.
    """
    out = Path(out_dir)
    stored = stored_rows(out)
    recs = []
    for i, p in enumerate(points):
        row = stored.get(p["point_id"])
        if row is None:
            continue
        inputs = flatten(p) if flatten else {k: v for k, v in p.items() if isinstance(v, (int, float, str, bool))}
        rec = {"index": i, **inputs}
        # the inputs are the point's own (same id); a stored Parquet row repeats them, and its index
        rec.update({k: v for k, v in row.items() if k not in rec})
        recs.append(rec)
    df = pd.DataFrame.from_records(recs)
    if not df.empty:
        front = [c for c in ("index", "point_id", "status", "message", "wall_s") if c in df.columns]
        df = df[front + [c for c in df.columns if c not in front]]
    import pyarrow as pa
    import pyarrow.parquet as pq
    if callable(units):
        units = {c: units(c) for c in df.columns}
    tbl = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(tbl.schema.metadata or {})
    meta[b"cvt_sim.units"] = json.dumps(dict(units or {})).encode()
    tbl = tbl.replace_schema_metadata(meta)
    tmp = out / f".{RESULTS_PARQUET}.partial"
    pq.write_table(tbl, tmp)
    os.replace(tmp, out / RESULTS_PARQUET)
    tmp = out / f".{RESULTS_CSV}.partial"
    df.to_csv(tmp, index=False)       # floats written round-trip (repr)
    os.replace(tmp, out / RESULTS_CSV)
    if units:
        _atomic_write(out / "units.json", json.dumps(dict(units), indent=1, sort_keys=True))
    return df


def restore_environ(kept: dict[str, str]) -> None:
    """Make ``os.environ`` ``kept`` again (variables added since removed, changed ones restored)."""
    for k in set(os.environ) - set(kept):
        del os.environ[k]
    os.environ.update(kept)


@contextlib.contextmanager
def local_cluster(**kwargs):
    """A ``distributed.LocalCluster`` (closed on leaving) that leaves this process's environment as it was.

    Its nannies set their ``pre-spawn-environ`` (``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``,
    ``OPENBLAS_NUM_THREADS`` = 1, ``MALLOC_TRIM_THRESHOLD_``) in the parent's ``os.environ`` to spawn the
    workers, and leave them there: every process the parent starts afterwards (a node, a benchmark's
    subprocess) then ran its BLAS on one thread.  The workers have them; this process gets its own back once
    the cluster has started, and again after it closed (a nanny restarted mid-run sets them again)."""
    from distributed import LocalCluster
    kept = dict(os.environ)
    try:
        cluster = LocalCluster(**kwargs)
    finally:
        restore_environ(kept)
    try:
        with cluster:
            yield cluster
    finally:
        restore_environ(kept)


def run_points(points: Sequence[Mapping[str, Any]], point_fn: Callable[[Mapping[str, Any]], dict],
               out_dir: str | Path, *, scheduler: str | None = None, workers: int | None = None,
               serial: bool = False, warm: Callable[[], Any] | None = None, progress: bool = True,
               flatten: Callable[[Mapping[str, Any]], dict] | None = None,
               units: Mapping[str, str] | Callable[[str], str] | None = None, desc: str = "sweep",
               connect_timeout_s: float = 20.0) -> SweepRun:
    """Run ``point_fn`` on every point not already stored in ``out_dir``; return the whole table.

    Parameters
    ----------
    points : JSON-serialisable mappings; a missing ``point_id`` is filled with :func:`point_key`.
    point_fn : picklable module-level function ``point -> dict`` (plain values; ``status``, metrics).
    out_dir : results directory (created); points stored there are skipped (resume).
    scheduler : address of an existing Dask scheduler (``tcp://host:port``); None = a LocalCluster.
    workers : LocalCluster worker processes (one thread each); None = one per core.
    serial : run in this process, in order, without Dask (reference runs, debugging).
    warm : called once per worker process before its first point (e.g. load the compiled kernel).
    connect_timeout_s : how long to try to reach ``scheduler`` before an ``OSError``.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    (out / POINTS_DIR).mkdir(parents=True, exist_ok=True)
    pts = []
    for p in points:
        p = dict(p)
        p.setdefault("point_id", point_key(p))
        pts.append(p)
    ids = [p["point_id"] for p in pts]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise ValueError(f"the sweep lists the same point more than once (point ids {', '.join(dup[:5])})")
    done = stored_rows(out)
    todo = [p for p in pts if p["point_id"] not in done]
    skipped = len(pts) - len(todo)
    bar = _progress_bar(len(pts), progress, desc)
    if bar is not None and skipped:
        bar.update(skipped)

    ran = [0]

    def store(row: dict[str, Any]) -> None:
        ran[0] += 1
        _atomic_write(out / POINTS_DIR / f"{row['point_id']}.json", jsonsafe.dumps(row, default=repr))
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(str(row.get("status")))

    interrupted = False
    n_workers = 0 if not todo else 1
    try:
        if not todo:
            pass
        elif serial:
            if warm is not None:
                warm()
            for p in todo:
                store(_safe_call(point_fn, p))
        else:
            n_workers = _run_dask(todo, point_fn, store, scheduler, workers, warm, connect_timeout_s)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    table = consolidate(out, pts, flatten, units)
    return SweepRun(table, ran[0], skipped, time.perf_counter() - t_start, interrupted, n_workers)


def _run_dask(todo: list[dict[str, Any]], point_fn, store, scheduler: str | None, workers: int | None,
              warm: Callable[[], Any] | None, connect_timeout_s: float) -> int:
    from distributed import Client, as_completed

    with contextlib.ExitStack() as stack:
        if scheduler is None:
            n = workers or os.cpu_count() or 1
            # processes, one thread each: the kernel is single-threaded and holds the GIL
            cluster = stack.enter_context(local_cluster(n_workers=n, threads_per_worker=1, processes=True,
                                                        dashboard_address=":0"))
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=connect_timeout_s)
        stack.callback(client.close)            # before the cluster closes
        if warm is not None:
            client.register_plugin(WarmPlugin(warm))
        n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {})) or 1
        futs = client.map(_safe_call, [point_fn] * len(todo), todo,
                          key=[f"{DASK_KEY_PREFIX}{p['point_id']}" for p in todo], pure=False)
        by_key = {f.key: p for f, p in zip(futs, todo)}
        for fut in as_completed(futs):
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker (KilledWorker), serialisation...
                row = _error_row(by_key[fut.key], f"{type(exc).__name__}: {exc}")
            store(row)
        return n_workers
