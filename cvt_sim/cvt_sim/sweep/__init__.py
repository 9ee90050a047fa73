"""Design sweeps and efficiency maps on Dask (``cvt-sim sweep``, ``cvt-sim map``).

Python API (stable; other studies run on it)::

    from cvt_sim.sweep import load_spec, run_sweep, run_points, simulate_point, warm_kernel
    spec = load_spec("study.yaml")                       # validated, every point resolved
    run = run_sweep(spec, "out/study")                   # LocalCluster, one worker per core
    run = run_points(points, my_point_fn, "out/mine", scheduler="tcp://host:8786", warm=warm_kernel)
    run.table                                            # pandas DataFrame, one row per point

Sits on top of ``cvt_sim.simulate``; nothing below imports it.
"""
from .engine import SweepRun, consolidate, run_points, stored_rows
from .point import STATUSES, point_config, simulate_point, warm_kernel
from .spec import POINT_AXES, SpecError, SweepSpec, build_spec, load_spec, point_key
from .sweep import flatten_point, run_sweep, sweep_units

__all__ = [
    "SweepRun", "consolidate", "run_points", "stored_rows",
    "STATUSES", "point_config", "simulate_point", "warm_kernel",
    "POINT_AXES", "SpecError", "SweepSpec", "build_spec", "load_spec", "point_key",
    "flatten_point", "run_sweep", "sweep_units",
]
