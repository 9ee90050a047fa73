"""``cvt-sim sweep`` and ``cvt-sim map``: design sweeps and efficiency maps on Dask.

::

    cvt-sim sweep SPEC.yaml --out DIR [--scheduler tcp://host:8786] [--workers N] [--serial]
    cvt-sim map --config physical_involute --torque 20,60,100 --speed 30,60 --ratio 0.8,1,1.25 --out DIR

Default executor: a ``distributed.LocalCluster`` with one single-threaded worker process per
core; ``--scheduler`` runs on an existing Dask cluster instead (its workers need this package
installed, the same version, and a writable ``NUMBA_CACHE_DIR``).  A rerun with the same
``--out`` skips the points already there.  Bad input is one ``cvt-sim: error: ...`` line,
exit status 2; Ctrl-C keeps every finished point (exit status 130, rerun to resume).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SCHEDULER_CONNECT_TIMEOUT_S = 20     # a wrong address fails within this, with the address named


def _err(msg: str) -> int:
    print(f"cvt-sim: error: {msg}", file=sys.stderr)
    return 2


def _check_executor(a: argparse.Namespace) -> str | None:
    if a.workers is not None and a.workers < 1:
        return f"--workers must be >= 1, got {a.workers}"
    if a.scheduler and (a.workers is not None or a.serial):
        return "--scheduler uses the cluster's own workers: drop --workers/--serial"
    if a.serial and a.workers is not None:
        return "--serial runs in this process: drop --workers"
    return None


def _run(spec, a: argparse.Namespace):
    from .sweep import run_sweep
    try:
        return run_sweep(spec, a.out, scheduler=a.scheduler, workers=a.workers, serial=a.serial,
                         progress=not a.quiet)
    except OSError as exc:           # distributed raises OSError/TimeoutError for an unreachable scheduler
        if a.scheduler:
            raise ValueError(f"--scheduler {a.scheduler}: cannot reach the Dask scheduler ({exc})") from None
        raise


def _summary(run, out: Path, label: str) -> dict:
    from .sweep import status_counts
    t = run.table
    return {"sweep": label, "points": int(len(t)), "ran": run.ran, "skipped": run.skipped,
            "status": status_counts(t), "wall_s": run.wall_s, "workers": run.workers,
            "interrupted": run.interrupted,
            "results": [str(out / "results.parquet"), str(out / "results.csv")]}


def _print_summary(s: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(s, indent=2))
        return
    counts = ", ".join(f"{v} {k}" for k, v in s["status"].items())
    print(f"cvt-sim {s['sweep']}: {s['points']} points ({counts}); ran {s['ran']}, skipped {s['skipped']} "
          f"already stored; {s['wall_s']:.1f} s wall on {s['workers']} worker(s)")
    for f in s["results"] + s.get("files", []):
        print(f"  wrote {f}")


def cmd_sweep(a: argparse.Namespace) -> int:
    from .spec import load_spec
    bad = _check_executor(a)
    if bad:
        return _err(bad)
    spec = load_spec(a.spec)
    out = Path(a.out)
    run = _run(spec, a)
    s = _summary(run, out, f"sweep {spec.name}")
    if run.interrupted:
        print(f"cvt-sim: interrupted; the finished points are in {out}: rerun the same command to resume",
              file=sys.stderr)
        return 130
    _print_summary(s, a.json)
    return 0


def cmd_map(a: argparse.Namespace) -> int:
    from .map import build_map_spec, write_map_outputs
    bad = _check_executor(a)
    if bad:
        return _err(bad)
    spec = build_map_spec(a)
    out = Path(a.out)
    run = _run(spec, a)
    if run.interrupted:
        print(f"cvt-sim: interrupted; the finished points are in {out}: rerun the same command to resume",
              file=sys.stderr)
        return 130
    files = write_map_outputs(spec, run.table, out)
    s = _summary(run, out, f"map {spec.name}")
    s["files"] = [str(f) for f in files]
    _print_summary(s, a.json)
    return 0


def _executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="results directory (a rerun resumes)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="existing Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes, one thread each (default: one per core)")
    p.add_argument("--serial", action="store_true", help="run the points in this process, without Dask")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def add_parser(subparsers) -> None:
    """Add the ``sweep`` and ``map`` subcommands."""
    from .map import add_map_arguments
    s = subparsers.add_parser("sweep", help="parameter study from a YAML spec, on Dask (Parquet + CSV)",
                              description=__doc__.split("\n\n")[0])
    s.add_argument("spec", help="sweep spec YAML (see cvt_sim/sweep/spec.py and the README)")
    _executor_args(s)
    s.set_defaults(func=cmd_sweep)
    m = subparsers.add_parser("map", help="efficiency map: input torque x input speed x ratio, controlled clamping")
    add_map_arguments(m)
    _executor_args(m)
    m.set_defaults(func=cmd_map)
