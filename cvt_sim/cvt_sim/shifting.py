"""Open-loop shift speed: the ratio rate dr/dt after a thrust-ratio step (how fast the plant can shift).

From a settled state, the two clamp forces are set to a thrust ratio ``kappa = F_p / F_s`` with
the weaker pulley at the clamping rule's slip-safe force (``control.ClampRule``; the stronger
one ``kappa`` or ``1 / kappa`` times it), as the ratio controller commands them, and the
geometric ratio's rate is fitted over a window after the step.  ``python -m cvt_sim.shifting``
prints the table of the issue "A plant a transmission engineer would trust" (1:1, 100 rad/s,
20 N m) for the configuration given.

This module is core-level (model, simulate, control): no ROS, no sweep engine.
"""
from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np

from .control import ClampRule
from .model import Inputs
from .params import Config, load_config, parse_set_args
from .simulate import SimulationDiverged, Simulator, settle

DEFAULT_KAPPAS = (0.1, 0.3, 0.6, 1.5, 3.0, 10.0)
DEFAULT_SPEED_RAD_PER_S = 100.0
DEFAULT_TORQUE_NM = 20.0
DEFAULT_DURATION_S = 0.3        # long enough for the slowest realistic rate (0.05 /s) to move r by 1e-2
FIT_START_S = 0.02              # past the pressure transient and the first sheave motion
RECORD_DT_S = 1e-3
STOP_MARGIN_M = 1e-4            # a sheave within 0.1 mm of a travel stop "reached the stop"


@dataclass(frozen=True)
class ShiftRate:
    kappa: float
    rate_per_s: float             # least-squares slope of the geometric ratio over the fit window
    peak_rate_per_s: float        # largest |dr/dt| of the 10 ms block slopes, signed
    ratio_start: float
    ratio_end: float
    fit_window_s: tuple[float, float]
    hit_stop: bool                # a sheave reached a travel stop (runaway)
    pressures_Pa: tuple[float, float]


def thrust_pressures(rule: ClampRule, kappa: float, torque_Nm: float, primary_radius_m: float) -> tuple[float, float]:
    """(p_p, p_s) for a thrust ratio with the weaker pulley at the clamping rule's force."""
    if not (kappa > 0 and math.isfinite(kappa)):
        raise ValueError(f"thrust ratio must be positive, got {kappa!r}")
    f_min = rule.secondary_force_N(torque_Nm, primary_radius_m)
    f_s = f_min if kappa >= 1.0 else f_min / kappa
    f_p = kappa * f_s
    return f_p / rule.piston_area_primary_m2, f_s / rule.piston_area_secondary_m2


def operating_config(cfg: Config, speed_rad_per_s: float, torque_Nm: float, ratio: float, *,
                     rule: ClampRule | None = None) -> Config:
    """The configuration at the operating point: primary speed-held, secondary loaded.

    With ``rule``, the secondary is clamped at the rule's force for ``torque_Nm`` while settling (as the
    TCU holds it), so settling balances the primary against the clamp the thrust-ratio steps start from;
    without it, at the configuration's pressures.
    """
    r_p = _joint_radius_guess(cfg, ratio)
    over = {"drive.primary_mode": "speed", "drive.secondary_mode": "torque",
            "drive.primary_speed_rad_per_s": speed_rad_per_s,
            "drive.load_torque_Nm": torque_Nm * ratio, "initial.ratio": ratio,
            "initial.chain_speed_m_per_s": speed_rad_per_s * r_p}
    if rule is not None:
        r_pin = r_p + (cfg.chain.pulley_contact_m[1] - cfg.chain.rear_contact_m[1])
        over["drive.secondary_pressure_Pa"] = rule.secondary_pressure_Pa(torque_Nm, r_pin)
    return cfg.with_overrides(over)


def _joint_radius_guess(cfg: Config, ratio: float) -> float:
    from .initial import wrap_chain
    from .model import ChainModel
    return float(wrap_chain(ChainModel.from_config(cfg), ratio, 1.0).joint_radius_m[0])


def measure(cfg: Config, kappas=DEFAULT_KAPPAS, *, speed_rad_per_s: float = DEFAULT_SPEED_RAD_PER_S,
            torque_Nm: float = DEFAULT_TORQUE_NM, ratio: float = 1.0, duration_s: float = DEFAULT_DURATION_S,
            method: str | None = None, settle_at_rule: bool = False, release: bool = True,
            rule: ClampRule | None = None) -> tuple[list[ShiftRate], dict]:
    """Settle once at the operating point, then step each thrust ratio from that state.

    ``settle_at_rule``: settle with the secondary at the clamping rule's force (``operating_config``).
    ``release=False``: settle only with the primary sheave held (phase 1 of :func:`settle`), so every step
    starts at the wrapped ratio exactly, with the valves and cylinders at the balanced pressures (the
    ratio-holding thrust ratio ``info["kappa_hold"]``); with ``release`` both sheaves settle free too, and
    the ratio may creep away from ``ratio`` while they do (no self-locking below tan beta).
    ``rule``: the clamping rule (default: the configuration's friction, the default safety factor).
    ``info`` carries the settle report (``settle_report``) and the settled pressures.
    """
    from .kernel import layout as L
    rule = rule or ClampRule.from_config(cfg)
    op = operating_config(cfg, speed_rad_per_s, torque_Nm, ratio, rule=rule if settle_at_rule else None)
    # the pin radius of the wrap: the clamp rule's radius for settling (settle_at_rule) and for the steps then
    r_pin_wrap = _joint_radius_guess(cfg, ratio) + (cfg.chain.pulley_contact_m[1] - cfg.chain.rear_contact_m[1])
    t0 = time.perf_counter()
    state, balanced, report = settle(op, release_primary=release)
    pp0, ps0 = balanced.primary_pressure_Pa, balanced.secondary_pressure_Pa
    if not release:          # the TCU held the balance: valves and cylinders at the balanced pressures
        o = L.state_offsets(state.n)
        state.y[o["hyd"] + L.H_VALVE:o["hyd"] + L.H_VALVE + 2] = (pp0, ps0)
        state.y[o["hyd"] + L.H_CYL:o["hyd"] + L.H_CYL + 2] = (pp0, ps0)
    info = {"settle_wall_s": time.perf_counter() - t0, "config": cfg.name, "speed_rad_per_s": speed_rad_per_s,
            "torque_Nm": torque_Nm, "ratio": ratio, "settle_report": report, "settled_pressures_Pa": (pp0, ps0),
            "rule_force_N": rule.secondary_force_N(torque_Nm, r_pin_wrap),
            "kappa_hold": (pp0 * op.sheaves.piston_area_primary_m2) / (ps0 * op.sheaves.piston_area_secondary_m2)}
    out = []
    limit = None
    for kappa in kappas:
        # the step limit of the settled state (the same for every step): computed once
        sim = Simulator.from_config(op, settled=state, inputs=balanced, method=method, limit=limit)
        limit = sim.limit
        info["method"], info["dt_s"] = sim.integrator.name, sim.dt
        # the rule's radius: the wrap's pin radius with settle_at_rule (the running radius of a held, just-settled
        # chain is not a radius at ratio 2: v_chain / omega of a slipping chain), else the running radius
        r_p = r_pin_wrap if settle_at_rule else float(sim.outputs().running_radius_m[0])
        p_p, p_s = thrust_pressures(rule, kappa, torque_Nm, r_p)
        sim.inputs.primary_pressure_Pa = p_p
        sim.inputs.secondary_pressure_Pa = p_s
        every = max(1, int(round(RECORD_DT_S / sim.dt)))
        n_rec = int(round(duration_s / (every * sim.dt)))
        t = np.empty(n_rec + 1)
        r = np.empty(n_rec + 1)
        z = np.empty((n_rec + 1, 2))
        o = sim.outputs()
        t[0], r[0], z[0] = 0.0, o.ratio_geometric, o.sheave_travel_m
        m = n_rec
        hit = False
        lo, hi = op.sheaves.travel_min_m + STOP_MARGIN_M, op.sheaves.travel_max_m - STOP_MARGIN_M
        for i in range(1, n_rec + 1):
            try:
                sim.advance(every)
            except SimulationDiverged:
                m, hit = i - 1, True
                break
            o = sim.outputs()
            t[i], r[i], z[i] = i * every * sim.dt, o.ratio_geometric, o.sheave_travel_m
            if np.any(z[i] < lo) or np.any(z[i] > hi):
                m, hit = i, True
                break
        t, r = t[:m + 1], r[:m + 1]
        sel = t >= min(FIT_START_S, 0.5 * t[-1])
        rate = float(np.polyfit(t[sel], r[sel], 1)[0]) if sel.sum() >= 3 else math.nan
        blk = max(1, int(round(0.01 / (every * sim.dt))))
        slopes = [(r[j + blk] - r[j]) / (t[j + blk] - t[j]) for j in range(0, len(t) - blk, blk)]
        peak = float(max(slopes, key=abs)) if slopes else math.nan
        out.append(ShiftRate(float(kappa), rate, peak, float(r[0]), float(r[-1]), (float(t[sel][0]), float(t[-1])),
                             hit, (p_p, p_s)))
    return out, info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cvt_sim.shifting", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="physical_involute")
    ap.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE")
    ap.add_argument("--kappa", type=float, action="append", help="thrust ratio (repeatable)")
    ap.add_argument("--speed", type=float, default=DEFAULT_SPEED_RAD_PER_S, help="primary speed [rad/s]")
    ap.add_argument("--torque", type=float, default=DEFAULT_TORQUE_NM, help="input torque [N m]")
    ap.add_argument("--ratio", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=DEFAULT_DURATION_S)
    ap.add_argument("--method", default=None)
    a = ap.parse_args(argv)
    cfg = load_config(a.config, parse_set_args(a.set))
    rows, info = measure(cfg, tuple(a.kappa or DEFAULT_KAPPAS), speed_rad_per_s=a.speed, torque_Nm=a.torque,
                         ratio=a.ratio, duration_s=a.duration, method=a.method)
    import os
    print(f"{info['config']}: mu_s/mu_d {cfg.friction.mu_static:g}/{cfg.friction.mu_dynamic:g}, ratio {a.ratio:g}, "
          f"{a.speed:g} rad/s, {a.torque:g} N m, {info['method']} dt {info['dt_s']:.3g} s; settled in "
          f"{info['settle_wall_s']:.0f} s wall; load average {os.getloadavg()[0]:.1f}")
    print("kappa   dr/dt [1/s]  peak 10 ms [1/s]  r start -> end     window [s]     p_p / p_s [MPa]   stop")
    for s in rows:
        print(f"{s.kappa:5.2f}  {s.rate_per_s:+11.4f}  {s.peak_rate_per_s:+15.4f}  {s.ratio_start:.4f} -> {s.ratio_end:.4f}"
              f"  {s.fit_window_s[0]:.3f}-{s.fit_window_s[1]:.3f}  {s.pressures_Pa[0] / 1e6:6.3f} / {s.pressures_Pa[1] / 1e6:6.3f}"
              f"   {'yes' if s.hit_stop else 'no'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
