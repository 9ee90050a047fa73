"""``cvt-sim static``: discrete static model sweeps over base radius and contact radius.

::

    cvt-sim static --rb 0,56.2327e-3,75e-3 --radius 34.9e-3:78e-3:2e-3 [--config FILE] --out DIR

writes into ``DIR``:

* ``static_solves.csv`` -- one row per solve (every rotation step of every chain
  and radius): pulley position, convergence flag, residual norm, the 16
  unknowns and all element poses;
* ``static_summary.csv`` -- one row per chain and radius: impact point, ``dh``,
  angle of incidence, element-5 amplitudes, convergence and largest residual;
* the figures of thesis Figs. 9, 11, 12, 13, 14 and 15 (PNG).

Values in the files are SI (m, rad).  Bad arguments print
``cvt-sim static: error: ...`` and return exit code 2.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import Sequence

from ..params import ConfigError, load_config
from .discrete import (DEFAULT_ROTATION_STEPS, N_ELEMENTS, EntranceSweep, StaticArgumentError, check_base_radius,
                       check_radii, design_sweep, radius_range)

DEFAULT_RB = "0,56.2327e-3,75e-3"
DEFAULT_RADIUS = "34.9e-3:78e-3:2e-3"
DEFAULT_CONFIG = "thesis_involute"
DEFAULT_STEPS = DEFAULT_ROTATION_STEPS
SOLVES_CSV = "static_solves.csv"
SUMMARY_CSV = "static_summary.csv"


def _number(text: str, arg: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise StaticArgumentError(f"{arg}: {text.strip()!r} is not a number (SI units, e.g. 34.9e-3)") from None
    if not math.isfinite(v):
        raise StaticArgumentError(f"{arg}: {text.strip()!r} is not finite")
    return v


def parse_list(text: str, arg: str) -> list[float]:
    """Parse a comma-separated list of numbers; empty items are errors."""
    items = [t for t in text.split(",")]
    if not text.strip() or any(not t.strip() for t in items):
        raise StaticArgumentError(f"{arg}: malformed list {text!r}; expected comma-separated numbers, e.g. 0,56.2327e-3")
    return [_number(t, arg) for t in items]


def parse_radii(text: str) -> list[float]:
    """Parse ``--radius``: ``START:STOP:STEP`` (stop included) or a comma-separated list [m]."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3 or any(not p.strip() for p in parts):
            raise StaticArgumentError(f"--radius: malformed range {text!r}; expected START:STOP:STEP in metres")
        start, stop, step = (_number(p, "--radius") for p in parts)
        return [float(r) for r in radius_range(start, stop, step)]
    return parse_list(text, "--radius")


def parse_rbs(text: str) -> list[float]:
    """Parse ``--rb``: comma-separated base radii [m], each >= 0; duplicates dropped."""
    out: list[float] = []
    for v in parse_list(text, "--rb"):
        rb = check_base_radius(v)
        if rb not in out:
            out.append(rb)
    return out


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``static`` subcommand to an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser(
        "static", help="discrete static model: dh, incidence and span amplitude vs radius and Rb (thesis Figs. 9-15)",
        description=__doc__.split("::")[0].strip(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rb", default=DEFAULT_RB,
                   help=f"involute base radii [m], comma-separated; 0 = pinned chain (default {DEFAULT_RB})")
    p.add_argument("--radius", default=DEFAULT_RADIUS,
                   help=f"contact radii [m]: START:STOP:STEP (stop included) or a list (default {DEFAULT_RADIUS})")
    p.add_argument("--config", default=DEFAULT_CONFIG,
                   help=f"parameter set (shipped name or YAML file) giving the element geometry (default {DEFAULT_CONFIG})")
    p.add_argument("--steps", default=str(DEFAULT_STEPS),
                   help=f"solves per pitch of pulley rotation, >= 2 (default {DEFAULT_STEPS})")
    p.add_argument("--out", required=True, help="output directory (created)")
    p.set_defaults(func=main)
    return p


def _steps(text: str) -> int:
    try:
        n = int(str(text))
    except ValueError:
        raise StaticArgumentError(f"--steps: {text!r} is not an integer") from None
    if n < 2:
        raise StaticArgumentError(f"--steps: need at least 2 solves per pitch, got {n}")
    return n


def _solve_rows(sweeps: Sequence[EntranceSweep]) -> tuple[list[str], list[list]]:
    head = ["rb_m", "radius_m", "step", "rotation_rad", "pulley_angle_rad", "converged", "residual_norm_m",
            "nfev", "pitch_angle_rad", "line_of_action_m"]
    for k in range(1, N_ELEMENTS + 1):
        head += [f"pin{k}_x_m", f"pin{k}_y_m", f"centre{k}_x_m", f"centre{k}_y_m", f"theta{k}_rad"]
    rows = []
    for sw in sweeps:
        for i, s in enumerate(sw.solves):
            row = [sw.base_radius_m, sw.radius_m, i, float(sw.rotation_rad[i]), s.pulley_angle_rad, int(s.converged),
                   s.residual_norm_m, s.nfev, s.pitch_angle_rad, s.line_of_action_m]
            for k in range(N_ELEMENTS):
                row += [s.pin_m[k, 0], s.pin_m[k, 1], s.centre_m[k, 0], s.centre_m[k, 1], s.theta_rad[k]]
            rows.append(row)
        if not sw.solves:
            # a sweep without any usable solve still leaves a trace
            rows.append([sw.base_radius_m, sw.radius_m, -1, math.nan, math.nan, 0, sw.max_residual_m, 0]
                        + [math.nan] * (len(head) - 8))
    return head, rows


def _summary_rows(sweeps: Sequence[EntranceSweep]) -> tuple[list[str], list[list]]:
    head = ["rb_m", "radius_m", "converged", "max_residual_m", "n_solves", "pitch_angle_rad", "impact_x_m",
            "impact_y_m", "impact_polar_rad", "dh_m", "incidence_rad", "element5_amplitude_m",
            "element5_pin_amplitude_m", "min_clearance_m", "message"]
    rows = [[s.base_radius_m, s.radius_m, int(s.converged), s.max_residual_m, s.n_solves, s.wrap.pitch_angle_rad,
             s.impact_m[0], s.impact_m[1], s.impact_polar_rad, s.dh_m, s.incidence_rad, s.element5_amplitude_m,
             s.element5_pin_amplitude_m, s.min_clearance_m, s.message] for s in sweeps]
    return head, rows


def _write_csv(path: Path, head: list[str], rows: list[list]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head)
        for r in rows:
            w.writerow([repr(v) if isinstance(v, float) else v for v in r])


def run_static(rbs: Sequence[float], radii: Sequence[float], config: str, out_dir: Path,
               n_steps: int = DEFAULT_STEPS) -> tuple[list[EntranceSweep], list[Path]]:
    """Run the sweep and write the CSV files and figures; returns the sweeps and the written paths."""
    from .figures import write_figures  # matplotlib only when figures are made

    cfg = load_config(config)
    check_radii(radii, cfg)
    sweeps = design_sweep(cfg, rbs, radii, n_steps)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (head, rows) in ((SOLVES_CSV, _solve_rows(sweeps)), (SUMMARY_CSV, _summary_rows(sweeps))):
        _write_csv(out_dir / name, head, rows)
        written.append(out_dir / name)
    written += write_figures(sweeps, rbs, cfg.chain.base_radius_m, out_dir)
    return sweeps, written


def main(args: argparse.Namespace) -> int:
    """Entry point of ``cvt-sim static`` (``args`` from :func:`add_parser`); returns the exit code."""
    try:
        rbs = parse_rbs(args.rb)
        radii = parse_radii(args.radius)
        n_steps = _steps(args.steps)
        sweeps, written = run_static(rbs, radii, args.config, Path(args.out), n_steps)
    except (StaticArgumentError, ConfigError) as exc:
        print(f"cvt-sim static: error: {exc}", file=sys.stderr)
        return 2
    print(f"{'Rb [mm]':>9} {'R [mm]':>8} {'dh [mm]':>9} {'incid. [deg]':>12} {'amp5 [mm]':>10} {'max resid [m]':>14}  status")
    for s in sweeps:
        status = "ok" if s.converged else f"NOT CONVERGED: {s.message}"
        print(f"{s.base_radius_m * 1e3:9.4f} {s.radius_m * 1e3:8.3f} {s.dh_m * 1e3:9.4f} "
              f"{math.degrees(s.incidence_rad):12.3f} {s.element5_amplitude_m * 1e3:10.4f} "
              f"{s.max_residual_m:14.3e}  {status}")
    n_bad = sum(not s.converged for s in sweeps)
    for p in written:
        print(f"wrote {p}")
    if n_bad:
        print(f"cvt-sim static: {n_bad} of {len(sweeps)} sweeps did not converge (flagged in the CSV, "
              "not drawn in the figures)", file=sys.stderr)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    """A stand-alone ``cvt-sim`` parser with only this subcommand (tests, ``python -m``)."""
    parser = argparse.ArgumentParser(prog="cvt-sim")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    return parser


def run(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (``static ...``) and run; returns the exit code."""
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(run())
