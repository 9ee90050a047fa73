"""``cvt-sim``: headless runs, validation, benchmarks and static design studies.

Subcommands::

    cvt-sim run --config NAME|FILE [--duration S] [--ratio R] [--set key=value ...] [--out FILE.npz] [--rrd FILE.rrd]
    cvt-sim session [--scenario default] [--rrd out/session.rrd]   # plant + controller + logger (ROS 2)
    cvt-sim validate [--case V3] [--set name=value ...] [--json]   # V1-V7 and conservation
    cvt-sim bench [--json] [--seconds S] [--no-scaling] [--accuracy [--fractions F ...]]
    cvt-sim static --rb 0,56.2327e-3,75e-3 --radius 34.9e-3:78e-3:2e-3 [--config FILE] --out DIR
    cvt-sim configs            # list the shipped parameter sets
    cvt-sim fmu export --config NAME [--set ...] --out cvt_plant.fmu / fmu bench   # FMI 3.0 co-simulation FMU
    cvt-sim analyze FILE --out DIR / compare A B --out DIR / polygonal-sweep --speeds 1.4:3.4:0.25 --out DIR

Every bad input -- unknown config key, wrong unit, unphysical value, a step above
the stability limit, an unknown case parameter -- is reported as one line
``cvt-sim: error: ...`` naming what was wrong, with exit status 2.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

from . import jsonsafe
from . import __version__

from .params import INTEGRATORS as INTEGRATOR_NAMES
from .params import ConfigError, load_config, parse_set_args, shipped_configs

EXIT_USAGE = 2
PROGRESS_MIN_STEPS = 20000        # show a progress bar for runs longer than this
RECORD_EVERY_STEP_MAX = 20000     # longer runs record at DEFAULT_RECORD_DT_S unless --record-dt is given
DEFAULT_RECORD_DT_S = 1e-4        # 10 kHz: polygonal orders up to ~20 at 2.3 m/s, ~7 kB a record
RRD_DEFAULT_RECORD_DT_S = 1e-3    # --rrd alone: 1 kHz scalars (the ROS node's status rate), recording < 20 % of wall
RRD_DEFAULT_ELEMENT_DT_S = 5e-3   # and 200 Hz element frames (the node's chain/* rate)


def _writable(path: str, suffix: str, what: str) -> Path:
    from .paths import ensure_writable
    p = Path(path)
    if p.suffix != suffix:
        raise ValueError(f"{what} {p}: expected a {suffix} file")
    return ensure_writable(p, what)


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
DEFAULT_RUN_DURATION_S = 0.05


def cmd_run_scenario(a: argparse.Namespace) -> int:
    """``cvt-sim run --scenario NAME``: plant and the mock TCU's law in one process (cvt_sim.sil)."""
    from .scenario import load_scenario
    from .sil import run_scenario, tcu_parameters
    tcu = tcu_parameters({k: _tcu_value(v) for k, v in parse_set_args(a.tcu_set).items()})
    cfg = load_config(a.config or tcu["config"], parse_set_args(a.set))
    scenario = load_scenario(a.scenario)
    if not (a.period > 0 and math.isfinite(a.period)):
        return _err(f"--period must be positive, got {a.period}")
    out = _writable(a.out, ".npz", "--out") if a.out else None
    from .kappa_map import AUTO, KappaMapError, load_kappa_map, resolve_map_path
    try:                             # the TCU's thrust_ratio.map, missing or malformed: stop before settling
        map_path = resolve_map_path(tcu.get("thrust_ratio.map", AUTO), cfg.name)
        if map_path is not None:
            load_kappa_map(map_path)
    except KappaMapError as exc:
        print(f"cvt-sim run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    sink_factory = None
    if a.rrd:
        rrd = _writable(a.rrd, ".rrd", "--rrd")
        element_dt = a.element_dt if a.element_dt is not None else RRD_DEFAULT_ELEMENT_DT_S
        from .telemetry.sil_rrd import sil_sink

        def sink_factory(sim):
            return sil_sink(rrd, sim, element_every=max(1, int(round(element_dt / a.period))),
                            meta={"config": cfg.name, "scenario": scenario.name, "period_s": a.period,
                                  "source": "cvt-sim run --scenario"})
    res = run_scenario(cfg, scenario, tcu, period_s=a.period, method=a.method,
                       duration_s=a.duration, sink_factory=sink_factory)
    if out is not None:
        res.save_npz(out)
    from .sil import describe_shift_figures, shift_figures
    figures = shift_figures(res.series, scenario).as_dict()
    summary = dict(res.meta, **res.summary(), shift_figures=figures, out=str(out) if out else None)
    if a.json:
        print(jsonsafe.dumps(summary, indent=2))
    else:
        print(f"cvt-sim run: scenario {scenario.name} on {cfg.name}, TCU period {a.period:g} s, "
              f"{res.meta['integrator']} dt = {res.meta['dt_s']:.4g} s ({res.meta['steps_per_period']} steps a period)")
        print(f"  {summary['duration_s']:.3f} s simulated in {res.meta['wall_s']:.1f} s wall; ratio error after the "
              f"spin-up (the steps' transients included): max {summary['ratio_error_max_rel']:.2%}, RMS "
              f"{summary['ratio_error_rms_rel']:.2%}; thrust ratio commanded "
              f"{summary['thrust_ratio_command_range'][0]:.3g}-{summary['thrust_ratio_command_range'][1]:.3g}")
        print(f"  shift figures: {describe_shift_figures(figures)}")
        if out is not None:
            print(f"  wrote {out}")
        if a.rrd:
            print(f"  wrote {a.rrd} (open with 'rerun {a.rrd}')")
    return 0


def _tcu_value(v: str):
    import yaml
    try:
        x = yaml.safe_load(v)
    except yaml.YAMLError:
        raise ValueError(f"--tcu-set: cannot parse {v!r}") from None
    if isinstance(x, list):
        return [float(e) if isinstance(e, (int, float, str)) and not isinstance(e, bool) else e for e in x]
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else x


def cmd_run(a: argparse.Namespace) -> int:
    if a.scenario:
        return cmd_run_scenario(a)
    if a.duration is None:
        a.duration = DEFAULT_RUN_DURATION_S
    from .model import ChainState
    from .simulate import Simulator
    from .telemetry.offline import NPZ_MAX_BYTES, NpzSink, StopFlag, npz_bytes_estimate, record, run_units
    from .telemetry.recording import check_writable
    cfg = load_config(a.config or "thesis_involute", parse_set_args(a.set))
    if a.duration <= 0 or not math.isfinite(a.duration):
        return _err(f"--duration must be positive, got {a.duration}")
    if a.out is None and a.rrd is None:
        return _err("give --out FILE.npz (in memory, short runs) and/or --rrd FILE.rrd (streamed)")
    if a.element_dt is not None and not (a.element_dt > 0 and math.isfinite(a.element_dt)):
        return _err(f"--element-dt must be positive, got {a.element_dt}")
    out = _writable(a.out, ".npz", "--out") if a.out else None
    rrd = check_writable(a.rrd, "--rrd") if a.rrd else None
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
    if record_dt is None and a.out is None:
        record_dt = RRD_DEFAULT_RECORD_DT_S
    if record_dt is None and n_steps > RECORD_EVERY_STEP_MAX:
        record_dt = DEFAULT_RECORD_DT_S
    every = max(1, int(round(record_dt / sim.dt))) if record_dt else 1
    element_dt = a.element_dt or (RRD_DEFAULT_ELEMENT_DT_S if out is None else None)
    element_every = max(1, int(round(element_dt / (every * sim.dt)))) if element_dt else 1
    if out is not None:
        need = npz_bytes_estimate(n_steps // every + 1, sim.model.n, not a.no_elements)
        if need > NPZ_MAX_BYTES:
            return _err(f"--out {out}: an .npz run keeps every record in memory, about {need / 1e9:.1f} GB for "
                        f"{n_steps // every + 1} records; record to --rrd FILE.rrd (streamed to disk as the run "
                        "goes), or thin the records with --record-dt or --no-elements")
    base_meta = dict(config=cfg.name, config_file=cfg.source_file, integrator=sim.integrator.name, dt_s=sim.dt,
                     ratio_requested=a.ratio if a.ratio else cfg.initial.ratio, setup_s=t_setup,
                     overrides=parse_set_args(a.set), record_every=every, units=run_units(),
                     step_limit=sim.limit.as_dict() if sim.limit else None, n_elements=sim.model.n)
    sinks = []
    if out is not None:
        sinks.append(NpzSink(out, sim, elements=not a.no_elements))
    if rrd is not None:
        from .telemetry.recording import Recording
        from .telemetry.writer import RrdSink
        sinks.append(RrdSink(Recording(save=rrd), sim, element_every=element_every, elements=not a.no_elements,
                             meta=base_meta))
    cb, close = _progress("simulating", n_steps >= PROGRESS_MIN_STEPS and not a.quiet)
    t0 = time.perf_counter()
    cpu0, main0 = time.process_time(), time.thread_time()
    info = {"interrupted": False}
    try:
        with StopFlag() as stop:
            info = record(sim, a.duration, sinks, record_every=every, progress=cb, stop=stop,
                          elements=not a.no_elements)
    finally:
        close()
        t_close = time.perf_counter()
        end = dict(base_meta, wall_s=t_close - t0, interrupted=bool(info.get("interrupted")), t_end_s=sim.state.t,
                   steps=sim.state.steps)
        for s in sinks:               # also after an exception: what was recorded stays readable
            s.close(end)
        wall = time.perf_counter() - t0
        cpu_all, cpu_main = time.process_time() - cpu0, time.thread_time() - main0
        record_s = info.get("record_s", 0.0) + time.perf_counter() - t_close
    n_rec = sinks[0].n_records
    written = " and ".join(str(p) for p in (out, rrd) if p is not None)
    if info["interrupted"]:
        print(f"cvt-sim: interrupted at t = {sim.state.t:.6g} s; wrote the {n_rec} records so far to {written}",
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
        "energy_J": o.energy_J, "efficiency": o.efficiency, "out": str(out) if out else None,
        "rrd": str(rrd) if rrd else None, "records": n_rec, "record_s": record_s,
        "record_fraction_of_wall": record_s / wall if wall > 0 else float("nan"),
        "cpu_s": cpu_all, "main_thread_cpu_s": cpu_main,       # the rest: the Rerun SDK's encoder / writer threads
        "peak_rss_MB": _peak_rss_mb(),
        "settle": sim.settle_report.as_dict() if sim.settle_report else None,
    }
    if a.json:
        print(jsonsafe.dumps(summary, indent=2))
    else:
        print(f"cvt-sim run: {cfg.name} ({cfg.source_file})")
        if sim.settle_report:
            print(f"  {sim.settle_report.summary()}")
        print(f"  integrator {sim.integrator.name}, dt = {sim.dt:.4g} s (limit {lim.get('dt_limit_s')}, "
              f"omega_max = {lim.get('omega_max_rad_per_s', float('nan')):.4g} rad/s)")
        print(f"  simulated {sim.state.t:.4f} s in {sim.state.steps} steps, wall {wall:.2f} s "
              f"(setup {t_setup:.2f} s), real-time factor {summary['real_time_factor']:.3f} including "
              f"{n_rec} records (cvt-sim bench measures stepping alone)")
        print(f"  recording took {record_s:.2f} s ({100 * summary['record_fraction_of_wall']:.1f} % of the wall "
              f"time); peak resident memory {summary['peak_rss_MB']:.0f} MB")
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
        print(f"  wrote {written} ({n_rec} records)")
        if rrd is not None:
            print(f"  open the recording with: rerun {rrd}")
    return 0


def _efficiency_text(o) -> str:
    """Cumulative efficiency, or why there is none (no output power: no load, or no input yet)."""
    if not (o.energy_J["E_out"] > 0 and o.energy_J["E_in"] > 0):
        return "n/a (no load)" if o.energy_J["E_out"] <= 0 else "n/a (no input)"
    return f"{o.efficiency:.4f}"


# ---- validate ------------------------------------------------------------------
def cmd_validate(a: argparse.Namespace) -> int:
    """Run the implemented cases (default: every one); specified but missing cases are reported as such."""
    from .validation import CaseParamError, all_cases, missing_cases, not_implemented_json, run_case
    cases = all_cases()
    missing = missing_cases()
    ids = [c.upper() if c.upper() in cases or c.upper() in missing else c for c in a.case] if a.case else list(cases)
    not_impl = [c for c in ids if c in missing]
    if not_impl:
        return _err(f"case(s) {', '.join(not_impl)} are specified in validation-targets.md but not implemented yet")
    unknown = [c for c in ids if c not in cases]
    if unknown:
        return _err(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(cases)}")
    overrides = parse_set_args(a.set)
    stray = set(overrides) - set().union(*(cases[c].defaults for c in ids))
    if stray and len(ids) > 1:
        return _err(f"--set {', '.join(sorted(stray))}: no selected case has such a parameter")
    results = []
    for cid in ids:
        case = cases[cid]
        mine = overrides if len(ids) == 1 else {k: v for k, v in overrides.items() if k in case.defaults}
        try:
            results.append(run_case(case, mine))
        except CaseParamError as exc:
            return _err(str(exc))
    ok = all(r.passed for r in results)
    # without --case every specified case is accounted for: the missing ones are listed, never implied
    absent = missing if not a.case else {}
    if a.json:
        doc = [r.to_json() for r in results] + [not_implemented_json(cid, t) for cid, t in absent.items()]
        print(jsonsafe.dumps(doc, indent=2))
    else:
        for r in results:
            print(f"{r.id}  {r.title}: {'PASS' if r.passed else 'FAIL'}")
            for c in r.checks:
                kind = "rel" if c.relative else "abs"
                print(f"    {c.quantity:<44} measured {c.measured:<12.6g} expected {c.expected:<12.6g} "
                      f"error {c.error:.3g} ({kind}, tol {c.tolerance:.3g})  {'ok' if c.passed else 'FAIL'}")
        for cid, title in absent.items():
            print(f"{cid}  {title}: NOT IMPLEMENTED (not run)")
        ran = ", ".join(r.id for r in results)
        verdict = "all passed" if ok else "FAILED"
        tail = f"; not implemented: {', '.join(absent)}" if absent else ""
        print(f"cvt-sim validate: {len(results)} case(s) run ({ran}): {verdict}{tail}")
    return 0 if ok else 1


def _peak_rss_mb() -> float:
    """Peak resident set size of this process [MB] (Linux reports kB, macOS bytes)."""
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1e6 if sys.platform == "darwin" else r / 1e3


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
    r.add_argument("--config", default=None, help="shipped set name or YAML file (default: thesis_involute; "
                                                   "with --scenario the controller's plant, tcu_node's config)")
    r.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] after settling (default 0.05; with --scenario: the scenario's length)")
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
    r.add_argument("--out", help="output .npz (every record in memory until the end: short runs)")
    r.add_argument("--rrd", help="Rerun recording .rrd, streamed to disk as the run goes (bounded memory); "
                                 "open with 'rerun FILE.rrd'")
    r.add_argument("--element-dt", type=float, default=None,
                   help=f"interval [s] of the element frames in the .rrd (default: {RRD_DEFAULT_ELEMENT_DT_S:g} s "
                        "with --rrd alone, else every record)")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--scenario", default=None,
                   help="software in the loop: play this scenario (shipped name or YAML file) with the mock TCU's "
                        "law (the code tcu_node runs) on the plant, one process, deterministic")
    r.add_argument("--period", type=float, default=0.001, help="--scenario: TCU control period [s]")
    r.add_argument("--tcu-set", action="append", metavar="NAME=VALUE",
                   help="--scenario: override a tcu_node parameter of configs/ros/default.yaml (e.g. kp=20)")
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="run the validation cases (V1-V8, conservation)")
    v.add_argument("--case", action="append",
                   help="case id (repeatable); default: every implemented case, the missing ones listed")
    v.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a case parameter (SI)")
    v.add_argument("--json", action="store_true", help="machine-readable results")
    v.set_defaults(func=cmd_validate)

    from . import bench
    bench.add_parser(sub)

    c = sub.add_parser("configs", help="list the shipped parameter sets")
    c.set_defaults(func=cmd_configs)

    from .ros import session
    session.add_parser(sub)
    from .telemetry import repair as rrd_cli          # `cvt-sim rrd repair`
    rrd_cli.add_parser(sub)
    try:
        from .static import cli as static_cli
        static_cli.add_parser(sub)
    except ImportError:      # static models not installed in this build
        pass
    from .ros import cli as ros_cli          # `cvt-sim ros up | bench` (ROS imported only when run)
    ros_cli.add_parser(sub)
    from .ros import bag as bag_cli            # `cvt-sim bag repair` (no ROS import: mcap and yaml)
    bag_cli.add_parser(sub)
    from .fmu import cli as fmu_cli          # `cvt-sim fmu export | bench` (pythonfmu3 / fmpy imported only when run)
    fmu_cli.add_parser(sub)
    from .analysis import cli as analysis_cli
    analysis_cli.add_parser(sub)
    from .sweep import cli as sweep_cli
    from .sweep import polygonal as polygonal_sweep
    polygonal_sweep.add_parser(sub)
    sweep_cli.add_parser(sub)
    return ap


def _ament_prefix_default() -> None:
    """The pip set-up's ROS wheels install their ament index into this environment's prefix: without a sourced
    ROS (``AMENT_PREFIX_PATH`` unset) the ROS commands and the nodes they start look there (message definitions
    for the bag, the package share), as ``python3 dev.py`` sets it; a sourced ROS keeps its own."""
    if not os.environ.get("AMENT_PREFIX_PATH") and (Path(sys.prefix) / "share" / "ament_index").is_dir():
        os.environ["AMENT_PREFIX_PATH"] = sys.prefix


def main(argv: list[str] | None = None) -> int:
    from .initial import WrapError
    from .simulate import SimulationDiverged
    from .steplimit import StepTooLargeError
    ap = build_parser()
    a = ap.parse_args(argv)
    a.argv = list(sys.argv[1:] if argv is None else argv)
    _ament_prefix_default()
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
