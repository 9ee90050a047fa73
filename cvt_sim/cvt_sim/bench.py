"""``cvt-sim bench``: stepping speed of each integrator, and (``--accuracy``) its accuracy against converged RK4.

Speed (default): each integrator at its computed step limit from the settled state, the
median of three timed runs; the secondary chain torque is a time average over a fixed
simulated window (not a snapshot after a machine-dependent number of steps).

Accuracy (``--accuracy``): from ONE settled state and the inputs it was balanced with, each
integrator at its default step (its limit) and at any steps given with ``--fractions``
runs a burn-in and then a measurement window; the time averages over the window are
compared with RK4 at half its limit (the reference, which agrees with RK4 at its limit to
3-4 digits).  The real-time factor beside each is the simulated time over the wall time of
the stepping alone (sampling excluded), measured in the same process one run after the
other; the CPU-time figure beside it is less disturbed by a loaded machine.  The goal
check uses the wall-time figure.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from . import jsonsafe
from .params import load_config, parse_set_args

BENCH_REPEATS = 3      # the median of three timed runs: a shared VM's neighbours make single runs noisy
BENCH_MAX_SIM_S = 0.5  # each timed run restarts from the settled state and simulates at most this long: with
                       # constant clamp pressures and no ratio controller the ratio creeps towards a stop
TORQUE_AVG_WINDOW_S = 0.05   # secondary chain torque of the speed bench: mean over this simulated window

# ---- accuracy bench ----------------------------------------------------------------------------------
ACCURACY_BURN_IN_S = 0.2     # each integrator's own steady state differs from the settled (semi-implicit)
                             # one by a few %; the tensions relax within ~0.15 s (settling reports)
ACCURACY_WINDOW_S = 0.6      # 150 pitch passes for the order amplitudes; the fitted creep slope of two RK4
                             # runs (dt and dt/2) differed by 2e-5 /s, 5 % of the converged 4e-4 /s
ACCURACY_RECORD_DT_S = 1e-4  # 10 kHz: span-force orders up to 20 at 2.3 m/s
REFERENCE_FRACTION = 0.5     # reference: RK4 at half its limit
POLYGONAL_ORDERS = (1, 2, 3)
# the accuracy goal of the physical set's default integrator (relative errors unless noted)
GOAL = {"creep_rate_per_s": 0.20, "slip_fraction": 0.15, "span_tension_upper_N": 0.03,
        "span_tension_lower_N": 0.03, "friction_loss_W": 0.05, "efficiency": 0.005,
        "secondary_torque_Nm": 0.01}
ABSOLUTE_ERRORS = {"efficiency"}          # points, not relative
GOAL_RTF = 1.0


def _machine() -> dict:
    return {"python": platform.python_version(), "machine": platform.machine(), "cpu": _cpu_name(),
            "cores_visible": os.cpu_count(), "numba_threads": 1, "load_average": _loadavg()}


def _loadavg() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


# ---- speed -------------------------------------------------------------------------------------------
def bench_one(cfg, method: str, seconds: float, settled=None) -> dict:
    """Speed of one integrator at its limit; ``settled = (state, inputs, report)`` reuses one settling."""
    from .simulate import Simulator, settle_with_report
    state, inputs, report = settled if settled is not None else settle_with_report(cfg)
    sim = Simulator.from_config(cfg, method=method, settled=state, inputs=inputs)
    sim.settle_report = report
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
    cpus = []
    for _ in range(BENCH_REPEATS):
        sim.reset(start)
        t0, c0 = time.perf_counter(), time.process_time()
        sim.advance(n_meas)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    w = float(np.median(walls))
    cpu = float(np.median(cpus))
    o = sim.outputs()
    # torque and pin states: time averages over a fixed simulated window from the settled state
    sim.reset(start)
    n_avg = max(1, int(round(TORQUE_AVG_WINDOW_S / sim.dt)))
    every = max(1, n_avg // 100)
    tq, stick, slip = [], [], []
    for _ in range(n_avg // every):
        sim.advance(every)
        oo = sim.outputs()
        tq.append(oo.chain_torque_Nm)
        stick.append(int((oo.stick == 2).sum()))
        slip.append(int((oo.stick == 1).sum()))
    return {"config": cfg.name, "n_elements": cfg.chain.n_elements, "integrator": method, "dt_s": sim.dt,
            "steps": n_meas, "repeats": BENCH_REPEATS, "wall_s": w, "steps_per_s": n_meas / w,
            "us_per_step": 1e6 * w / n_meas, "real_time_factor": n_meas * sim.dt / w,
            "real_time_factor_min": n_meas * sim.dt / max(walls), "real_time_factor_max": n_meas * sim.dt / min(walls),
            "real_time_factor_cpu": n_meas * sim.dt / cpu if cpu > 0 else float("nan"),
            "pins_in_contact": int((o.pulley > 0).sum()), "pins_stick": float(np.mean(stick)),
            "pins_slip": float(np.mean(slip)), "chain_speed_m_per_s": o.chain_speed_m_per_s,
            "chain_torque_Nm": np.mean(tq, axis=0).tolist(), "average_window_s": n_avg * sim.dt,
            "settle": sim.settle_report.as_dict() if sim.settle_report else None}


def _scaled(cfg, n: int):
    s = n / cfg.chain.n_elements
    # the involute base radius is a design radius of the pulley, so it scales with the radii too
    return cfg.with_overrides({"chain.n_elements": n,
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


SPEED_ORDER = ("linear_implicit", "semi_implicit", "rk4", "linear_implicit_stick", "linear_implicit_synced",
               "linear_implicit_2", "linear_implicit_2d")


def _methods(a, cfg) -> list[str]:
    """``--method`` choices, else the config's integrator first and then the others."""
    if a.methods:
        return list(a.methods)
    return [cfg.integrator.method] + [m for m in SPEED_ORDER if m != cfg.integrator.method]


def cmd_speed(a, cfg) -> int:
    methods = _methods(a, cfg)
    from .simulate import settle_with_report
    settled = settle_with_report(cfg)           # one settled state for every integrator
    rows = [bench_one(cfg, m, a.seconds, settled) for m in methods]
    scaling = []
    if not a.no_scaling:
        base = rows[0]["us_per_step"]
        for n in (25, 75, 150):
            r = bench_one(_scaled(cfg, n), rows[0]["integrator"], a.seconds / 2)
            r["cost_ratio_vs_75"] = r["us_per_step"] / base
            scaling.append(r)
    machine = _machine()
    if a.json:
        print(jsonsafe.dumps({"machine": machine, "integrators": rows, "scaling": scaling}, indent=2))
        return 0
    print(f"cvt-sim bench: {cfg.name}, {cfg.chain.n_elements} elements, {cfg.contact.law} contact, "
          f"{cfg.friction.law} friction, sheaves {cfg.sheaves.mode}; one core of {machine['cpu']}, "
          f"load average {machine['load_average']}")
    for r in rows:
        print(f"  {r['integrator']:<16} dt {r['dt_s']:.4g} s  {r['steps_per_s']:>10.0f} steps/s  "
              f"{r['us_per_step']:.2f} us/step  real-time factor {r['real_time_factor']:.3f} "
              f"[{r['real_time_factor_min']:.3f}..{r['real_time_factor_max']:.3f}], CPU time "
              f"{r['real_time_factor_cpu']:.3f}  (pins stick {r['pins_stick']:.1f}, slip {r['pins_slip']:.1f}; secondary torque "
              f"{r['chain_torque_Nm'][1]:.3f} N m, mean over {r['average_window_s']:.3g} s)")
    if scaling:
        print(f"  element-count scaling ({rows[0]['integrator']}, centre distance, radii, Rb scaled with N/75):")
        for r in scaling:
            print(f"    N = {r['n_elements']:>3}: {r['us_per_step']:.2f} us/step, {r['us_per_step'] / r['n_elements'] * 1e3:.0f} "
                  f"ns/element/step, cost x{r['cost_ratio_vs_75']:.2f} of N = 75, real-time factor "
                  f"{r['real_time_factor']:.3f}")
    return 0


# ---- accuracy ----------------------------------------------------------------------------------------
def measure_run(sim, burn_in_s: float, window_s: float, record_dt_s: float = ACCURACY_RECORD_DT_S) -> dict:
    """Time averages of one run over ``[burn_in, burn_in + window]`` and the wall time of its stepping."""
    from .spectra import order_amplitude, span_force_spectrum
    from .kernel import layout as L
    from .simulate import Result, span_tensions
    every = max(1, int(round(record_dt_s / sim.dt)))
    n_burn = int(round(burn_in_s / sim.dt))
    n_rec = int(round(window_s / (every * sim.dt)))
    wall = 0.0
    cpu = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    sim.advance(n_burn)
    wall += time.perf_counter() - t0
    cpu += time.process_time() - c0
    e0 = dict(sim.outputs().energy_J)
    rows = {k: [] for k in ("t", "ratio", "up", "lo", "slipfrac", "tq", "poses", "jf", "v", "cr", "pul", "om")}
    for _ in range(n_rec):
        t0, c0 = time.perf_counter(), time.process_time()
        sim.advance(every)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        o = sim.outputs()
        up, lo = span_tensions(sim.model, sim.state, sim.element_table)
        inc = o.pulley > 0
        rows["t"].append(o.t)
        rows["ratio"].append(o.ratio_speed)
        rows["up"].append(up)
        rows["lo"].append(lo)
        rows["slipfrac"].append(float(np.mean(o.stick[inc] == L.MODE_SLIP)) if inc.any() else 0.0)
        rows["tq"].append(o.chain_torque_Nm[1])
        rows["poses"].append(o.poses)
        rows["jf"].append(o.joint_force_N)
        rows["v"].append(o.chain_speed_m_per_s)
        rows["cr"].append(o.contact_radius_m)            # the span frame and counted f_p of cvt_sim.analysis
        rows["pul"].append(o.pulley)
        rows["om"].append(o.pulley_speed_rad_per_s)
    e1 = sim.outputs().energy_J
    t = np.asarray(rows["t"])
    span = t[-1] - t[0] + every * sim.dt
    d_in = e1["E_in"] - e0["E_in"]
    d_out = e1["E_out"] - e0["E_out"]
    creep = float(np.polyfit(t - t[0], np.asarray(rows["ratio"]), 1)[0])
    tq = np.asarray(rows["tq"])
    res = Result(sim.model.config.name, sim.integrator.name, sim.dt, t,
                 {"poses": np.asarray(rows["poses"]), "joint_force_N": np.asarray(rows["jf"]),
                  "chain_speed_m_per_s": np.asarray(rows["v"]), "contact_radius_m": np.asarray(rows["cr"]),
                  "pulley": np.asarray(rows["pul"]), "pulley_speed_rad_per_s": np.asarray(rows["om"])})
    spec = span_force_spectrum(res, sim.model.config.chain.pitch_m)
    orders = {str(k): order_amplitude(spec, k)[0] for k in POLYGONAL_ORDERS}
    sim_time = (n_burn + n_rec * every) * sim.dt
    return {
        "integrator": sim.integrator.name, "dt_s": sim.dt, "steps": n_burn + n_rec * every,
        "creep_rate_per_s": creep,
        "span_tension_upper_N": float(np.mean(rows["up"])), "span_tension_lower_N": float(np.mean(rows["lo"])),
        "slip_fraction": float(np.mean(rows["slipfrac"])),
        "friction_loss_W": (e1["E_friction"] - e0["E_friction"]) / span,
        "efficiency": d_out / d_in if d_in > 0 else float("nan"),
        "secondary_torque_Nm": float(tq.mean()), "torque_ripple_rms_Nm": float(tq.std()),
        "span_force_order_amplitude_N": orders,
        "wall_s": wall, "us_per_step": 1e6 * wall / max(1, n_burn + n_rec * every),
        "real_time_factor": sim_time / wall if wall > 0 else float("nan"),
        # CPU time of this process: on a loaded machine closer to what an idle core gives than wall time
        "cpu_s": cpu, "real_time_factor_cpu": sim_time / cpu if cpu > 0 else float("nan"),
    }


def errors_against(run: dict, ref: dict) -> dict:
    """Errors of ``run`` against ``ref``: relative, except efficiency (absolute, fraction)."""
    err = {}
    for k in GOAL:
        a, b = run[k], ref[k]
        err[k] = float(a - b) if k in ABSOLUTE_ERRORS else float((a - b) / b) if b != 0 else float("nan")
    # the converged creep at 1:1 is small (4e-4 /s): its absolute error says more than the relative one
    err["creep_rate_abs_per_s"] = float(run["creep_rate_per_s"] - ref["creep_rate_per_s"])
    err["torque_ripple_rms_Nm"] = float((run["torque_ripple_rms_Nm"] - ref["torque_ripple_rms_Nm"])
                                        / ref["torque_ripple_rms_Nm"])
    for k, v in ref["span_force_order_amplitude_N"].items():
        err[f"order_{k}_amplitude"] = float((run["span_force_order_amplitude_N"][k] - v) / v)
    return err


def within_goal(err: dict) -> dict[str, bool]:
    return {k: bool(abs(err[k]) <= tol) for k, tol in GOAL.items()}


def _reference_key(cfg, state, inputs, burn_in, window, method, dt) -> str:
    h = hashlib.sha256()
    h.update(json.dumps([cfg.name, cfg.source_file, burn_in, window, method, dt, ACCURACY_RECORD_DT_S]).encode())
    h.update(state.y.tobytes())
    h.update(state.mode.tobytes())
    h.update(inputs.u.tobytes())
    return h.hexdigest()[:16]


def accuracy(cfg, runs: list[tuple[str, float | None]], burn_in_s: float = ACCURACY_BURN_IN_S,
             window_s: float = ACCURACY_WINDOW_S, reference_cache: str | None = None,
             progress=None) -> dict:
    """Accuracy bench: ``runs`` are ``(integrator, fraction of its limit or None = its default step)``."""
    from .simulate import Simulator, settle_with_report
    from .steplimit import step_limit
    from .model import ChainModel
    t0 = time.perf_counter()
    state, inputs, rep = settle_with_report(cfg)
    limit = step_limit(ChainModel.from_config(cfg), state, inputs)
    t_settle = time.perf_counter() - t0

    def make(method: str, frac: float | None):
        sim = Simulator.from_config(cfg, method=method, settled=state, inputs=inputs,
                                    dt=None if frac is None else frac * limit.dt_limit_s[method])
        return sim

    ref_dt = REFERENCE_FRACTION * limit.dt_limit_s["rk4"]
    key = _reference_key(cfg, state, inputs, burn_in_s, window_s, "rk4", ref_dt)
    ref = None
    if reference_cache:
        p = Path(reference_cache)
        if p.is_file():
            cached = json.loads(p.read_text())
            if cached.get("key") == key:
                ref = cached["reference"]
                ref["cached"] = True
    if ref is None:
        ref = measure_run(make("rk4", REFERENCE_FRACTION), burn_in_s, window_s)
        if reference_cache:
            Path(reference_cache).parent.mkdir(parents=True, exist_ok=True)
            Path(reference_cache).write_text(json.dumps({"key": key, "reference": ref}))
    rows = []
    for method, frac in runs:
        if progress:
            progress(f"{method} at {'its limit' if frac is None else f'{frac:g} x its limit'}")
        r = measure_run(make(method, frac), burn_in_s, window_s)
        r["fraction_of_limit"] = 1.0 if frac is None else frac
        r["errors"] = errors_against(r, ref)
        r["within_goal"] = within_goal(r["errors"])
        r["meets_goal"] = all(r["within_goal"].values()) and r["real_time_factor"] >= GOAL_RTF
        rows.append(r)
    return {"config": cfg.name, "machine": _machine(), "settle": rep.as_dict(), "settle_wall_s": t_settle,
            "burn_in_s": burn_in_s, "window_s": window_s, "record_dt_s": ACCURACY_RECORD_DT_S,
            "reference": dict(ref, fraction_of_limit=REFERENCE_FRACTION),
            "goal": {"errors": GOAL, "absolute": sorted(ABSOLUTE_ERRORS), "real_time_factor": GOAL_RTF,
                     "integrator": cfg.integrator.method},
            "runs": rows}


def _fmt_err(k: str, v: float) -> str:
    return f"{100 * v:+.2f} pt" if k in ABSOLUTE_ERRORS else f"{100 * v:+.1f} %"


def cmd_accuracy(a, cfg) -> int:
    methods = _methods(a, cfg)
    runs: list[tuple[str, float | None]] = [(m, None) for m in methods]
    for f in a.fractions or []:
        runs += [(m, f) for m in methods]
    quiet = a.json
    doc = accuracy(cfg, runs, a.burn_in, a.window, a.reference_cache,
                   progress=None if quiet else (lambda s: print(f"  running {s} ...", flush=True)))
    if a.json:
        print(jsonsafe.dumps(doc, indent=2, default=float))
        return 0
    ref = doc["reference"]
    print(f"cvt-sim bench --accuracy: {cfg.name}; {doc['settle']['time_s']:.3f} s settling "
          f"({'stationary' if doc['settle']['stationary'] else 'NOT stationary'}), burn-in {doc['burn_in_s']:g} s, "
          f"window {doc['window_s']:g} s; reference RK4 at {REFERENCE_FRACTION:g} x its limit (dt {ref['dt_s']:.4g} s)")
    print(f"  one core of {doc['machine']['cpu']}, load average {doc['machine']['load_average']}")
    keys = list(GOAL) + ["torque_ripple_rms_Nm"]
    print("  reference: " + ", ".join(f"{k} {ref[k]:.5g}" for k in keys) + ", orders "
          + ", ".join(f"{k}: {v:.4g} N" for k, v in ref["span_force_order_amplitude_N"].items()))
    for r in doc["runs"]:
        e = r["errors"]
        flag = "MEETS the goal" if r["meets_goal"] else "misses the goal"
        print(f"  {r['integrator']:<16} dt {r['dt_s']:.4g} s ({r['fraction_of_limit']:g} x limit): RTF "
              f"{r['real_time_factor']:.3f} wall, {r['real_time_factor_cpu']:.3f} CPU time "
              f"({r['us_per_step']:.2f} us/step wall) -- {flag}")
        print("      " + ", ".join(f"{k} {r[k]:.5g} ({_fmt_err(k, e[k])}{'' if r['within_goal'].get(k, True) else ' !'})"
                                   for k in keys))
        print("      orders " + ", ".join(f"{k}: {v:.4g} N ({100 * e['order_' + k + '_amplitude']:+.1f} %)"
                                          for k, v in r["span_force_order_amplitude_N"].items()))
    return 0


def cmd_bench(a) -> int:
    cfg = load_config(a.config, parse_set_args(a.set))
    if a.accuracy:
        return cmd_accuracy(a, cfg)
    return cmd_speed(a, cfg)


def add_parser(sub) -> None:
    from .integrators import INTEGRATORS
    b = sub.add_parser("bench", help="steps/s and real-time factor of each integrator at its step limit; "
                                     "--accuracy: errors against converged RK4 beside the real-time factor")
    b.add_argument("--config", default="physical_involute")
    b.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE")
    b.add_argument("--method", dest="methods", action="append", choices=tuple(INTEGRATORS),
                   help="integrator (repeatable; default: the config's, then the others)")
    b.add_argument("--seconds", type=float, default=3.0, help="wall time per speed measurement")
    b.add_argument("--no-scaling", action="store_true", help="skip the N = 25/75/150 scaling runs")
    b.add_argument("--accuracy", action="store_true",
                   help="time averages against RK4 at half its limit, errors and real-time factor")
    b.add_argument("--fractions", type=float, action="append", metavar="F",
                   help="--accuracy: also run each integrator at F x its limit (repeatable)")
    b.add_argument("--burn-in", type=float, default=ACCURACY_BURN_IN_S, help="--accuracy: burn-in [s]")
    b.add_argument("--window", type=float, default=ACCURACY_WINDOW_S, help="--accuracy: averaging window [s]")
    b.add_argument("--reference-cache", metavar="FILE.json",
                   help="--accuracy: reuse the reference run stored here (same settled state, window, step)")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench)
