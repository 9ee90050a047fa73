"""``cvt-sim``: headless runs, validation, benchmarks and static design studies.

Subcommands::

    cvt-sim run --config NAME|FILE [--duration S] [--ratio R] [--set key=value ...] --out FILE.npz
    cvt-sim validate [--case V3] [--set name=value ...] [--json]
    cvt-sim bench [--json] [--seconds S] [--no-scaling] [--accuracy [--fractions F ...]]
    cvt-sim static --rb 0,56.2327e-3,75e-3 --radius 34.9e-3:78e-3:2e-3 [--config FILE] --out DIR
    cvt-sim configs            # list the shipped parameter sets
    cvt-sim analyze FILE --out DIR / compare A B --out DIR / polygonal-sweep --speeds 1.4:3.4:0.25 --out DIR

Every bad input -- unknown config key, wrong unit, unphysical value, a step above
the stability limit, an unknown case parameter -- is reported as one line
``cvt-sim: error: ...`` naming what was wrong, with exit status 2.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from . import __version__

from .params import INTEGRATORS as INTEGRATOR_NAMES
from .params import ConfigError, load_config, parse_set_args, shipped_configs

EXIT_USAGE = 2
PROGRESS_MIN_STEPS = 20000        # show a progress bar for runs longer than this
RECORD_EVERY_STEP_MAX = 20000     # longer runs record at DEFAULT_RECORD_DT_S unless --record-dt is given
DEFAULT_RECORD_DT_S = 1e-4        # 10 kHz: polygonal orders up to ~20 at 2.3 m/s, ~7 kB a record


def _err(msg: str) -> int:
    print(f"cvt-sim: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def _progress(total_label: str, enabled: bool):
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm
    bar = tqdm(total=1000, desc=total_label, unit="‰", leave=False, file=sys.stderr)
    state = {"last": 0}

    def cb(frac: float) -> None:
        k = int(frac * 1000)
        if k > state["last"]:
            bar.update(k - state["last"])
            state["last"] = k

    return cb, bar.close


# ---- run -----------------------------------------------------------------------
def cmd_run(a: argparse.Namespace) -> int:
    from .model import ChainState
    from .simulate import Simulator, simulate
    cfg = load_config(a.config, parse_set_args(a.set))
    if a.duration <= 0 or not math.isfinite(a.duration):
        return _err(f"--duration must be positive, got {a.duration}")
    settled = inputs = None
    if a.load_state:
        from .model import ChainModel
        settled = ChainState.load(a.load_state, ChainModel.from_config(cfg))
        inputs = ChainState.load_inputs(a.load_state)
    t0 = time.perf_counter()
    sim = Simulator.from_config(cfg, ratio=a.ratio, dt=a.dt, method=a.method, settled=settled, inputs=inputs)
    t_setup = time.perf_counter() - t0
    if a.save_state:
        sim.state.save(a.save_state, sim.model, sim.inputs)
    n_steps = int(round(a.duration / sim.dt))
    record_dt = a.record_dt
    if record_dt is None and n_steps > RECORD_EVERY_STEP_MAX:
        record_dt = DEFAULT_RECORD_DT_S
    every = max(1, int(round(record_dt / sim.dt))) if record_dt else 1
    cb, close = _progress("simulating", n_steps >= PROGRESS_MIN_STEPS and not a.quiet)
    t0 = time.perf_counter()
    try:
        res = simulate(sim, a.duration, record_every=every, progress=cb, elements=not a.no_elements)
    finally:
        close()
    wall = time.perf_counter() - t0
    res.meta.update(config_file=cfg.source_file, ratio_requested=a.ratio if a.ratio else cfg.initial.ratio,
                    wall_s=wall, setup_s=t_setup, overrides=parse_set_args(a.set))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    res.save_npz(out)
    if res.meta.get("interrupted"):
        print(f"cvt-sim: interrupted at t = {sim.state.t:.6g} s; wrote the {len(res.t)} records so far to {out}",
              file=sys.stderr)
        return 130
    o = sim.outputs()
    lim = sim.limit.as_dict() if sim.limit else {}
    summary = {
        "config": cfg.name, "integrator": sim.integrator.name, "dt_s": sim.dt,
        "dt_limit_s": lim.get("dt_limit_s"), "omega_max_rad_per_s": lim.get("omega_max_rad_per_s"),
        "duration_s": sim.state.t, "steps": sim.state.steps, "wall_s": wall, "setup_s": t_setup,
        "real_time_factor": sim.state.t / wall if wall > 0 else float("nan"),
        "chain_speed_m_per_s": o.chain_speed_m_per_s, "ratio_speed": o.ratio_speed,
        "ratio_geometric": o.ratio_geometric,
        "pulley_speed_rad_per_s": o.pulley_speed_rad_per_s.tolist(),
        "chain_torque_Nm": o.chain_torque_Nm.tolist(), "clamp_force_N": o.clamp_force_N.tolist(),
        "tension_N_min_max": [float(o.tension_N.min()), float(o.tension_N.max())],
        "pins_in_contact": int((o.pulley > 0).sum()),
        "pins_stick_slip": [int((o.stick == 2).sum()), int((o.stick == 1).sum())],
        "energy_J": o.energy_J, "efficiency": o.efficiency, "out": str(out),
        "settle": sim.settle_report.as_dict() if sim.settle_report else None,
    }
    if a.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"cvt-sim run: {cfg.name} ({cfg.source_file})")
        if sim.settle_report:
            print(f"  {sim.settle_report.summary()}")
        print(f"  integrator {sim.integrator.name}, dt = {sim.dt:.4g} s (limit {lim.get('dt_limit_s')}, "
              f"omega_max = {lim.get('omega_max_rad_per_s', float('nan')):.4g} rad/s)")
        print(f"  simulated {sim.state.t:.4f} s in {sim.state.steps} steps, wall {wall:.2f} s "
              f"(setup {t_setup:.2f} s), real-time factor {summary['real_time_factor']:.3f} including "
              f"{len(res.t)} records (cvt-sim bench measures stepping alone)")
        print(f"  chain speed {o.chain_speed_m_per_s:.4f} m/s, speed ratio {o.ratio_speed:.4f}, "
              f"geometric ratio {o.ratio_geometric:.4f}")
        print(f"  pulley speeds {o.pulley_speed_rad_per_s.round(3).tolist()} rad/s, chain torques "
              f"{o.chain_torque_Nm.round(3).tolist()} N m, clamp forces {o.clamp_force_N.round(1).tolist()} N")
        print(f"  tension {o.tension_N.min():.1f} .. {o.tension_N.max():.1f} N, pins in contact "
              f"{summary['pins_in_contact']} (stick {summary['pins_stick_slip'][0]}, slip {summary['pins_stick_slip'][1]})")
        e = o.energy_J
        print(f"  energy: in {e['E_in']:.4g} J, out {e['E_out']:.4g} J, friction {e['E_friction']:.4g} J "
              f"(stick work {e['E_stick']:.4g} J), "
              f"damping {e['E_damp_joint'] + e['E_damp_contact'] + e['E_bearing'] + e['E_sheave']:.4g} J, "
              f"numerical dissipation {e['E_numerical']:.4g} J, efficiency {_efficiency_text(o)}")
        print(f"  wrote {out} ({len(res.t)} records)")
    return 0


def _efficiency_text(o) -> str:
    """Cumulative efficiency, or why there is none (no output power: no load, or no input yet)."""
    if not (o.energy_J["E_out"] > 0 and o.energy_J["E_in"] > 0):
        return "n/a (no load)" if o.energy_J["E_out"] <= 0 else "n/a (no input)"
    return f"{o.efficiency:.4f}"


# ---- validate ------------------------------------------------------------------
def cmd_validate(a: argparse.Namespace) -> int:
    from .validation import CaseParamError, all_cases, run_case
    cases = all_cases()
    ids = [c.upper() for c in a.case] if a.case else list(cases)
    unknown = [c for c in ids if c not in cases]
    if unknown:
        return _err(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(cases)}")
    overrides = parse_set_args(a.set)
    results = []
    for cid in ids:
        case = cases[cid]
        mine = {k: v for k, v in overrides.items() if k in case.defaults}
        if len(ids) == 1:
            mine = overrides
        try:
            results.append(run_case(case, mine))
        except CaseParamError as exc:
            return _err(str(exc))
    stray = set(overrides) - set().union(*(cases[c].defaults for c in ids))
    if stray:
        return _err(f"--set {', '.join(sorted(stray))}: no selected case has such a parameter")
    ok = all(r.passed for r in results)
    if a.json:
        print(json.dumps([r.to_json() for r in results], indent=2))
    else:
        for r in results:
            print(f"{r.id}  {r.title}: {'PASS' if r.passed else 'FAIL'}")
            for c in r.checks:
                kind = "rel" if c.relative else "abs"
                print(f"    {c.quantity:<34} measured {c.measured:<12.6g} expected {c.expected:<12.6g} "
                      f"error {c.error:.3g} ({kind}, tol {c.tolerance:.3g})  {'ok' if c.passed else 'FAIL'}")
    return 0 if ok else 1


def cmd_configs(a: argparse.Namespace) -> int:
    for name in shipped_configs():
        cfg = load_config(name)
        print(f"{name:<20} {cfg.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="cvt-sim", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Run 'cvt-sim SUBCOMMAND --help' for the options of each subcommand.")
    ap.add_argument("--version", action="version", version=f"cvt-sim {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    r = sub.add_parser("run", help="headless simulation written to .npz (units in the metadata)")
    r.add_argument("--config", default="thesis_involute", help="shipped set name or YAML file")
    r.add_argument("--duration", type=float, default=0.05, help="simulated time [s] after settling")
    r.add_argument("--ratio", type=float, default=None, help="geometric ratio to wrap at (default: config)")
    r.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE", help="override a config value (SI)")
    r.add_argument("--method", choices=INTEGRATOR_NAMES, default=None, help="integrator (default: config)")
    r.add_argument("--dt", type=float, default=None, help="step [s]; refused above the stability limit")
    r.add_argument("--record-dt", type=float, default=None,
                   help=f"record interval [s] (default: every step up to {RECORD_EVERY_STEP_MAX} steps, "
                        f"else {DEFAULT_RECORD_DT_S:g} s)")
    r.add_argument("--no-elements", action="store_true", help="record global series only")
    r.add_argument("--save-state", help="save the settled initial state (.npz)")
    r.add_argument("--load-state", help="start from a saved settled state instead of settling")
    r.add_argument("--out", required=True, help="output .npz")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="run the thesis validation cases V1-V8")
    v.add_argument("--case", action="append", help="case id (repeatable); default: all")
    v.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a case parameter (SI)")
    v.add_argument("--json", action="store_true", help="machine-readable results")
    v.set_defaults(func=cmd_validate)

    from . import bench
    bench.add_parser(sub)

    c = sub.add_parser("configs", help="list the shipped parameter sets")
    c.set_defaults(func=cmd_configs)

    try:
        from .static import cli as static_cli
        static_cli.add_parser(sub)
    except ImportError:      # static models not installed in this build
        pass
    from .analysis import cli as analysis_cli
    analysis_cli.add_parser(sub)
    from .sweep import cli as sweep_cli
    sweep_cli.add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    from .initial import WrapError
    from .simulate import SimulationDiverged
    from .steplimit import StepTooLargeError
    ap = build_parser()
    a = ap.parse_args(argv)
    try:
        return int(a.func(a) or 0)
    except (ConfigError, WrapError, StepTooLargeError, SimulationDiverged) as exc:
        return _err(str(exc))
    except ValueError as exc:
        if os.environ.get("CVT_SIM_DEBUG"):
            raise
        return _err(str(exc))
    except KeyboardInterrupt:
        print("cvt-sim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:          # output piped into e.g. `head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
