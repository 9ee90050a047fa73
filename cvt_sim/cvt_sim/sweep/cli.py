"""``cvt-sim sweep`` and ``cvt-sim map``: design sweeps and efficiency maps on Dask.

::

    cvt-sim sweep SPEC.yaml --out DIR [--scheduler tcp://host:8786] [--workers N] [--serial]
    cvt-sim map --config physical_involute --torque 20,60,100 --speed 30,60 --ratio 0.8,1,1.25 --out DIR

Default executor: a ``distributed.LocalCluster`` with one single-threaded worker process per
core; ``--scheduler`` runs on an existing Dask cluster instead (its workers need this package
installed, the same version, and a writable ``NUMBA_CACHE_DIR``).  A rerun with the same
``--out`` skips the points already there.  Bad input is one ``cvt-sim: error: ...`` line,
exit status 2; Ctrl-C or SIGTERM keeps every finished point (exit status 130, rerun to resume).
"""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from .. import jsonsafe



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


def _terminate(signum, frame):
    raise KeyboardInterrupt          # a batch system's SIGTERM stops the sweep like Ctrl-C: finished points kept


def _run(spec, a: argparse.Namespace):
    from .sweep import run_sweep
    try:
        previous = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:               # not the main thread: leave signals alone
        previous = None
    try:
        return run_sweep(spec, a.out, scheduler=a.scheduler, workers=a.workers, serial=a.serial,
                         progress=not a.quiet, connect_timeout_s=a.connect_timeout)
    except OSError as exc:           # distributed raises OSError/TimeoutError for an unreachable scheduler
        if a.scheduler:
            raise ValueError(f"--scheduler {a.scheduler}: cannot reach the Dask scheduler ({exc})") from None
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run_points_cli(points, point_fn, out: Path, a: argparse.Namespace, *, warm=None, desc: str = "sweep"):
    """``run_points`` with the executor options, SIGTERM as Ctrl-C and an unreachable scheduler as one line."""
    from .engine import run_points
    try:
        previous = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:
        previous = None
    try:
        return run_points(points, point_fn, out, scheduler=a.scheduler, workers=a.workers, serial=a.serial,
                          warm=warm, progress=not a.quiet, desc=desc, connect_timeout_s=a.connect_timeout)
    except OSError as exc:
        if a.scheduler:
            raise ValueError(f"--scheduler {a.scheduler}: cannot reach the Dask scheduler ({exc})") from None
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _summary(run, out: Path, label: str) -> dict:
    from .sweep import status_counts
    t = run.table
    return {"sweep": label, "points": int(len(t)), "ran": run.ran, "skipped": run.skipped,
            "status": status_counts(t), "wall_s": run.wall_s, "workers": run.workers,
            "interrupted": run.interrupted,
            "results": [str(out / "results.parquet"), str(out / "results.csv")]}


def _print_summary(s: dict, as_json: bool) -> None:
    if as_json:
        print(jsonsafe.dumps(s, indent=2))
        return
    counts = ", ".join(f"{v} {k}" for k, v in s["status"].items())
    print(f"cvt-sim {s['sweep']}: {s['points']} points ({counts}); ran {s['ran']}, skipped {s['skipped']} "
          f"already stored; {s['wall_s']:.1f} s wall on {s['workers']} worker(s)")
    for f in s["results"] + s.get("files", []):
        print(f"  wrote {f}")


def _integrator_note(table) -> str:
    from .map import integrator_statement
    st = integrator_statement(table)
    dt = f", dt {st['dt_s_min']:.3g}-{st['dt_s_max']:.3g} s" if st["dt_s_min"] else ""
    return ("" if st["meets_accuracy_tolerances"] else "WARNING: ") + st["accuracy"] + dt


def cmd_sweep(a: argparse.Namespace) -> int:
    from .figures import parse_plot, plot_study
    from .spec import load_spec
    bad = _check_executor(a)
    if bad:
        return _err(bad)
    spec = load_spec(a.spec)
    plots = [parse_plot(p) for p in a.plot or []]
    out = Path(a.out)
    run = _run(spec, a)
    s = _summary(run, out, f"sweep {spec.name}")
    if run.interrupted:
        print(f"cvt-sim: interrupted; the finished points are in {out}: rerun the same command to resume",
              file=sys.stderr)
        return 130
    files = []
    for x, series, ys in plots:
        files += plot_study(run.table, x, series, ys, out, spec.name,
                            _integrator_note(run.table))
    s["files"] = [str(f) for f in files]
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


def cmd_shiftmap(a: argparse.Namespace) -> int:
    import time
    from .point import warm_kernel
    from .shiftmap import build_points, report, shift_point
    bad = _check_executor(a)
    if bad:
        return _err(bad)
    if a.write_kappa_map and not str(a.write_kappa_map).endswith((".yaml", ".yml")):
        return _err(f"--write-kappa-map {a.write_kappa_map}: expected a .yaml file")
    points, meta = build_points(a)
    out = Path(a.out)
    t0 = time.perf_counter()
    run = _run_points_cli(points, shift_point, out, a, warm=warm_kernel, desc="shiftmap")
    if run.interrupted:
        print(f"cvt-sim: interrupted; the finished points are in {out}: rerun the same command to resume",
              file=sys.stderr)
        return 130
    return report(a, run, meta, out, t0)


def cmd_sweep_bench(a: argparse.Namespace) -> int:
    from .bench import print_bench, run_bench
    if a.points < 1 or (a.workers is not None and a.workers < 1):
        return _err("--points and --workers must be >= 1")
    r = run_bench(a.points, a.workers, a.warmup, a.window)
    if a.json:
        print(jsonsafe.dumps(r, indent=2))
    else:
        print_bench(r)
    return 0


def _executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="results directory (a rerun resumes)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="existing Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster)")
    p.add_argument("--connect-timeout", type=float, default=20.0, metavar="S",
                   help="seconds to try to reach --scheduler (default 20)")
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
    s.add_argument("spec", help="sweep spec YAML (see the docs, Sweeps and maps)")
    s.add_argument("--plot", action="append", metavar="X:SERIES:Y1,Y2",
                   help="line plots of the results, e.g. ratio:chain.base_radius_m:efficiency (repeatable)")
    _executor_args(s)
    s.set_defaults(func=cmd_sweep)
    m = subparsers.add_parser("map", help="efficiency map: input torque x input speed x ratio, controlled clamping")
    add_map_arguments(m)
    _executor_args(m)
    m.set_defaults(func=cmd_map)
    from .shiftmap import add_shiftmap_arguments
    sm = subparsers.add_parser("shiftmap", help="shift-speed map dr/dt over thrust ratio x ratio x speed x torque, "
                               "the reduced-order ratio model fitted to it, and the TCU's kappa* map")
    add_shiftmap_arguments(sm)
    _executor_args(sm)
    sm.set_defaults(func=cmd_shiftmap)
    b = subparsers.add_parser("sweep-bench", help="points/min serial vs LocalCluster, per-point Dask overhead")
    b.add_argument("--points", type=int, default=8, help="physical points per run (default 8)")
    b.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: one per core)")
    b.add_argument("--warmup", type=float, default=0.02, help="simulated warm-up per point [s]")
    b.add_argument("--window", type=float, default=0.05, help="analysis window per point [s]")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_sweep_bench)
