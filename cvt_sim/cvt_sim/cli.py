"""``cvt-sim``: headless runs, validation, benchmarks and static design studies.

Subcommands::

    cvt-sim run --config NAME|FILE [--duration S] [--ratio R] [--set key=value ...] --out FILE.npz
    cvt-sim validate [--case V3] [--set name=value ...] [--json]
    cvt-sim bench [--json] [--seconds S] [--no-scaling]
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
import platform
import sys
import time
from pathlib import Path

from . import __version__
import numpy as np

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
    }
    if a.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"cvt-sim run: {cfg.name} ({cfg.source_file})")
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
        print(f"  energy: in {e['E_in']:.4g} J, out {e['E_out']:.4g} J, friction {e['E_friction']:.4g} J, "
              f"damping {e['E_damp_joint'] + e['E_damp_contact'] + e['E_bearing'] + e['E_sheave']:.4g} J, "
              f"efficiency {o.efficiency:.4f}")
        print(f"  wrote {out} ({len(res.t)} records)")
    return 0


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


# ---- bench ---------------------------------------------------------------------
BENCH_REPEATS = 3      # the median of three timed runs: a shared VM's neighbours make single runs noisy
BENCH_MAX_SIM_S = 0.5  # each timed run restarts from the settled state and simulates at most this long: with
                       # constant clamp pressures and no ratio controller the ratio creeps towards a stop


def _bench_one(cfg, method: str, seconds: float) -> dict:
    from .simulate import Simulator
    sim = Simulator.from_config(cfg, method=method)
    start = sim.state.copy()
    n_cap = max(1, int(BENCH_MAX_SIM_S / sim.dt))
    sim.advance(200)                       # warm caches; compiled code is loaded already
    n = 2000
    while True:                            # calibrate a run of about `seconds`
        sim.reset(start)
        t0 = time.perf_counter()
        sim.advance(min(n, n_cap))
        w = time.perf_counter() - t0
        if w > 0.1 * seconds or n >= n_cap:
            n = min(n, n_cap)
            break
        n *= 4
    n_meas = max(1, min(n_cap, int(n * seconds / BENCH_REPEATS / max(w, 1e-9))))
    walls = []
    for _ in range(BENCH_REPEATS):
        sim.reset(start)
        t0 = time.perf_counter()
        sim.advance(n_meas)
        walls.append(time.perf_counter() - t0)
    w = float(np.median(walls))
    o = sim.outputs()
    return {"config": cfg.name, "n_elements": cfg.chain.n_elements, "integrator": method, "dt_s": sim.dt,
            "steps": n_meas, "repeats": BENCH_REPEATS, "wall_s": w, "steps_per_s": n_meas / w,
            "us_per_step": 1e6 * w / n_meas, "real_time_factor": n_meas * sim.dt / w,
            "real_time_factor_min": n_meas * sim.dt / max(walls), "real_time_factor_max": n_meas * sim.dt / min(walls),
            "pins_in_contact": int((o.pulley > 0).sum()), "pins_stick": int((o.stick == 2).sum()),
            "pins_slip": int((o.stick == 1).sum()), "chain_speed_m_per_s": o.chain_speed_m_per_s,
            "chain_torque_Nm": o.chain_torque_Nm.tolist()}


def cmd_bench(a: argparse.Namespace) -> int:
    cfg = load_config(a.config, parse_set_args(a.set))
    rows = [_bench_one(cfg, m, a.seconds) for m in ("linear_implicit", "semi_implicit", "rk4")]
    scaling = []
    if not a.no_scaling:
        base = rows[0]["us_per_step"]
        for n in (25, 75, 150):
            s = n / cfg.chain.n_elements
            # the involute base radius is a design radius of the pulley, so it scales with the radii too
            c = cfg.with_overrides({"chain.n_elements": n,
                                    "pulleys.centre_distance_m": cfg.pulleys.centre_distance_m * s,
                                    "chain.base_radius_m": cfg.chain.base_radius_m * s,
                                    # groove offset so that the pins touch at the scaled radius
                                    "pulleys.z0_ref_m": cfg.pulleys.pin_half_length_m
                                    - (cfg.pulleys.pin_half_length_m - cfg.pulleys.z0_ref_m) * s,
                                    # same load per pin: clamp force with the pins on the arc, torque with radius too
                                    "drive.primary_pressure_Pa": cfg.drive.primary_pressure_Pa * s,
                                    "drive.secondary_pressure_Pa": cfg.drive.secondary_pressure_Pa * s,
                                    "drive.load_torque_Nm": cfg.drive.load_torque_Nm * s * s,
                                    "drive.primary_speed_rad_per_s": cfg.drive.primary_speed_rad_per_s / s,
                                    "sheaves.travel_min_m": cfg.sheaves.travel_min_m * s,
                                    "sheaves.travel_max_m": cfg.sheaves.travel_max_m * s})
            r = _bench_one(c, rows[0]["integrator"], a.seconds / 2)
            r["cost_ratio_vs_75"] = r["us_per_step"] / base
            scaling.append(r)
    machine = {"python": platform.python_version(), "machine": platform.machine(), "cpu": _cpu_name(),
               "cores_visible": os.cpu_count(), "numba_threads": 1}
    if a.json:
        print(json.dumps({"machine": machine, "integrators": rows, "scaling": scaling}, indent=2))
        return 0
    print(f"cvt-sim bench: {cfg.name}, {cfg.chain.n_elements} elements, {cfg.contact.law} contact, "
          f"{cfg.friction.law} friction, sheaves {cfg.sheaves.mode}; one core of {machine['cpu']}")
    for r in rows:
        print(f"  {r['integrator']:<14} dt {r['dt_s']:.4g} s  {r['steps_per_s']:>10.0f} steps/s  "
              f"{r['us_per_step']:.2f} us/step  real-time factor {r['real_time_factor']:.3f} "
              f"[{r['real_time_factor_min']:.3f}..{r['real_time_factor_max']:.3f}]  "
              f"(pins stick {r['pins_stick']}, slip {r['pins_slip']})")
    if scaling:
        print(f"  element-count scaling ({rows[0]['integrator']}, centre distance, radii, Rb scaled with N/75):")
        for r in scaling:
            print(f"    N = {r['n_elements']:>3}: {r['us_per_step']:.2f} us/step, {r['us_per_step'] / r['n_elements'] * 1e3:.0f} "
                  f"ns/element/step, cost x{r['cost_ratio_vs_75']:.2f} of N = 75, real-time factor "
                  f"{r['real_time_factor']:.3f}")
    return 0


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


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
    r.add_argument("--method", choices=("rk4", "semi_implicit", "linear_implicit"), default=None, help="integrator (default: config)")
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

    b = sub.add_parser("bench", help="steps/s and real-time factor of each integrator at its step limit")
    b.add_argument("--config", default="physical_involute")
    b.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE")
    b.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement")
    b.add_argument("--no-scaling", action="store_true", help="skip the N = 25/75/150 scaling runs")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench)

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
