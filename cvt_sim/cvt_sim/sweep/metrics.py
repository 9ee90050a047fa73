"""Per-point metrics from the recorded analysis window (``Simulator.outputs()`` series of a ``Result``).

Every function takes the window's :class:`cvt_sim.simulate.Result` (energy accumulators reset at
the window start) and returns a flat ``{name: value}`` of plain floats, units in the names.
Energies are integrated with the state, so the efficiency and the loss terms are exact
window integrals, not averages of sampled powers.
"""
from __future__ import annotations

import math

import numpy as np

from ..spectra import order_amplitude, span_force_spectrum, torque_ripple
from ..simulate import Result

LOSS_TERMS = {             # accumulator -> loss column stem
    "E_friction": "friction", "E_damp_joint": "damp_joint", "E_damp_contact": "damp_contact",
    "E_bearing": "bearing", "E_sheave": "sheave",
}
NOT_LOSSES = ("E_in", "E_out", "E_pressure", "E_kin", "E_pot", "E_stick")   # every other accumulator is a loss
PARTS = {"E_stick": "friction_stick"}   # reported on their own, already inside a loss (stick work: in E_friction)


def loss_terms(res: Result) -> dict[str, str]:
    """Accumulator -> column stem of every loss term the run records (the five above, and any
    the kernel adds later, e.g. numerical dissipation, so the balance keeps closing)."""
    acc = [k[len("energy_"):-len("_J")] for k in res.series if k.startswith("energy_E_") and k.endswith("_J")]
    out = {k: v for k, v in LOSS_TERMS.items() if k in acc}
    out.update({k: k[2:].lower() for k in acc if k not in NOT_LOSSES and k not in LOSS_TERMS})
    return out
POLYGONAL_ORDERS = (1, 2, 3)
STICK_SLIP, STICK_TRANSITION = 1, 3     # Outputs.stick codes of a pin not held by static friction
TORQUE_FLOOR_NM = 1.0                   # steadiness of a near-zero torque is judged against 1 N m


def _e(res: Result, name: str) -> np.ndarray:
    return res.series[f"energy_{name}_J"]


def window_s(res: Result) -> float:
    return float(res.t[-1] - res.t[0])


def efficiency_metrics(res: Result) -> dict[str, float]:
    """Efficiency ``E_out / E_in`` over the window and the power-balance residual.

    ``power_balance_rel`` = (E_in + E_pressure - E_out - losses - dE_mech) / E_in: the part of the
    input the loss terms do not account for (integration error of the energy bookkeeping).
    """
    e_in, e_out, e_pr = (float(_e(res, k)[-1]) for k in ("E_in", "E_out", "E_pressure"))
    losses = sum(float(_e(res, k)[-1]) for k in loss_terms(res))
    d_mech = float(_e(res, "E_kin")[-1] - _e(res, "E_kin")[0] + _e(res, "E_pot")[-1] - _e(res, "E_pot")[0])
    w = window_s(res)
    nan = float("nan")
    return {
        "efficiency": e_out / e_in if e_in > 0 else nan,
        "power_in_W": e_in / w, "power_out_W": e_out / w, "power_pressure_W": e_pr / w,
        "power_loss_total_W": losses / w, "power_d_mech_W": d_mech / w,
        "power_balance_rel": (e_in + e_pr - e_out - losses - d_mech) / e_in if e_in > 0 else nan,
    }


def loss_metrics(res: Result) -> dict[str, float]:
    """Each loss term as a mean power [W] and as a fraction of the input energy (``loss_numerical``:
    the work the integrator's step takes out, where the kernel reports it)."""
    e_in = float(_e(res, "E_in")[-1])
    w = window_s(res)
    out: dict[str, float] = {}
    for acc, stem in loss_terms(res).items():
        e = float(_e(res, acc)[-1])
        out[f"loss_{stem}_W"] = e / w
        out[f"loss_{stem}_frac"] = e / e_in if e_in > 0 else float("nan")
    for acc, stem in PARTS.items():
        if f"energy_{acc}_J" in res.series:
            out[f"{stem}_W"] = float(_e(res, acc)[-1]) / w
    return out


def operating_metrics(res: Result) -> dict[str, float]:
    """Mean speeds, torques, ratios and chain speed over the window."""
    s = res.series
    sp, tq, ap = s["pulley_speed_rad_per_s"], s["chain_torque_Nm"], s["applied_torque_Nm"]
    return {
        "input_speed_measured_rad_per_s": float(sp[:, 0].mean()),
        "output_speed_measured_rad_per_s": float(sp[:, 1].mean()),
        "input_torque_measured_Nm": float(ap[:, 0].mean()), "output_torque_measured_Nm": float(-ap[:, 1].mean()),
        "chain_torque_primary_Nm": float(tq[:, 0].mean()), "chain_torque_secondary_Nm": float(tq[:, 1].mean()),
        "ratio_geometric_mean": float(np.mean(s["ratio_geometric"])),
        "ratio_speed_mean": float(np.mean(s["ratio_speed"])),
        "chain_speed_m_per_s": float(np.mean(s["chain_speed_m_per_s"])),
    }


def slip_metrics(res: Result) -> dict[str, float]:
    """Fraction of the pins in contact that slide (not held by static friction), per pulley and both.

    ``speed_loss`` = 1 - ratio_geometric / ratio_speed: the output speed lost to creep and slip.
    """
    s = res.series
    out: dict[str, float] = {}
    if "stick" in s and "pulley" in s:
        stick, pul = s["stick"], s["pulley"]
        sliding = (stick == STICK_SLIP) | (stick == STICK_TRANSITION)
        for name, sel in (("", pul > 0), ("_primary", pul == 1), ("_secondary", pul == 2)):
            n_contact = sel.sum(axis=1)
            frac = np.where(n_contact > 0, (sliding & sel).sum(axis=1) / np.maximum(n_contact, 1), np.nan)
            out[f"slip_fraction{name}"] = float(np.nanmean(frac)) if np.any(n_contact > 0) else float("nan")
        out["pins_in_contact_mean"] = float((pul > 0).sum(axis=1).mean())
    rg, rs = float(np.mean(s["ratio_geometric"])), float(np.mean(s["ratio_speed"]))
    out["speed_loss"] = 1.0 - rg / rs if rs else float("nan")
    return out


def tension_metrics(res: Result) -> dict[str, float]:
    """Mean tension of the free elements of each span (tight = the larger), and the largest tension."""
    s = res.series
    if "tension_N" not in s:
        return {}
    ten, pul, y = s["tension_N"], s["pulley"], s["poses"][:, :, 1]
    free = pul == 0
    top = float(ten[free & (y > 0)].mean()) if np.any(free & (y > 0)) else float("nan")
    bottom = float(ten[free & (y < 0)].mean()) if np.any(free & (y < 0)) else float("nan")
    tight, slack = (top, bottom) if not (bottom > top) else (bottom, top)
    return {"tension_tight_N": tight, "tension_slack_N": slack, "tension_max_N": float(ten.max()),
            "tension_top_span_N": top, "tension_bottom_span_N": bottom}


def _slope(t: np.ndarray, v: np.ndarray) -> float:
    ok = np.isfinite(v)
    if ok.sum() < 2:
        return float("nan")
    tt = t[ok] - t[ok].mean()
    return float(np.dot(tt, v[ok] - v[ok].mean()) / np.dot(tt, tt))


def creep_metrics(res: Result) -> dict[str, float]:
    """Least-squares rates of the geometric and speed ratios over the window [1/s] (open-loop creep)."""
    s = res.series
    return {"creep_geometric_per_s": _slope(res.t, np.asarray(s["ratio_geometric"], float)),
            "creep_speed_per_s": _slope(res.t, np.asarray(s["ratio_speed"], float))}


def ripple_metrics(res: Result) -> dict[str, float]:
    """Peak-to-peak (``cvt_sim.spectra.torque_ripple``) and RMS chain-torque ripple on each pulley."""
    tq = res.series["chain_torque_Nm"]
    out: dict[str, float] = {}
    for k, name in ((0, "primary"), (1, "secondary")):
        out[f"torque_ripple_pp_{name}_Nm"] = torque_ripple(res, pulley=k, t_start_s=float(res.t[0]))
        out[f"torque_ripple_rms_{name}_Nm"] = float(np.std(tq[:, k]))
    return out


def polygonal_metrics(res: Result, pitch_m: float) -> dict[str, float]:
    """Span y-force amplitude at polygonal orders 1-3 (``cvt_sim.spectra``); NaN where the window
    is too short or the records too sparse to resolve an order."""
    out = {f"polygonal_order{k}_N": float("nan") for k in POLYGONAL_ORDERS}
    out["polygonal_Hz"] = float("nan")
    if "poses" not in res.series:
        return out
    try:
        spec = span_force_spectrum(res, pitch_m, t_start_s=float(res.t[0]))
    except ValueError:
        return out
    out["polygonal_Hz"] = spec.polygonal_Hz
    nyquist = 0.5 / float(res.t[1] - res.t[0])
    for k in POLYGONAL_ORDERS:
        if k * spec.polygonal_Hz * 1.1 >= nyquist:
            continue
        try:
            out[f"polygonal_order{k}_N"] = order_amplitude(spec, k)[0]
        except ValueError:
            pass
    return out


def clamp_metrics(res: Result) -> dict[str, float]:
    cf = res.series["clamp_force_N"]
    return {"clamp_force_primary_N": float(cf[:, 0].mean()), "clamp_force_secondary_N": float(cf[:, 1].mean())}


def steadiness(res: Result) -> float:
    """Largest relative change between the two window halves of the mean output speed and the mean
    secondary chain torque (floored at :data:`TORQUE_FLOOR_NM`): 0 in a steady state."""
    s = res.series
    n = len(res.t) // 2
    worst = 0.0
    for v, floor in ((s["pulley_speed_rad_per_s"][:, 1], 0.0), (s["chain_torque_Nm"][:, 1], TORQUE_FLOOR_NM)):
        a, b = float(np.mean(v[:n])), float(np.mean(v[n:]))
        scale = max(abs(a), abs(b), floor)
        d = abs(b - a) / scale if scale > 0 else 0.0
        worst = max(worst, d if math.isfinite(d) else math.inf)
    return worst


GROUP_FUNCS = {
    "efficiency": efficiency_metrics, "losses": loss_metrics, "slip": slip_metrics, "tensions": tension_metrics,
    "creep": creep_metrics, "ripple": ripple_metrics, "clamp": clamp_metrics,
}


def window_metrics(res: Result, groups: list[str], pitch_m: float) -> dict[str, float]:
    """All requested metric groups (see :data:`cvt_sim.sweep.spec.METRIC_GROUPS`) plus the operating point."""
    out = operating_metrics(res)
    for g in groups:
        out.update(polygonal_metrics(res, pitch_m) if g == "polygonal" else GROUP_FUNCS[g](res))
    return out


METRIC_UNITS = {
    "efficiency": "-", "power_balance_rel": "-", "speed_loss": "-", "pins_in_contact_mean": "-",
    "ratio_geometric_mean": "-", "ratio_speed_mean": "-", "steadiness": "-",
    "creep_geometric_per_s": "1/s", "creep_speed_per_s": "1/s", "polygonal_Hz": "Hz",
}


def unit_of(column: str) -> str:
    """Unit of a result column, from its name suffix (or the table above)."""
    if column in METRIC_UNITS:
        return METRIC_UNITS[column]
    for suffix, unit in (("_N_per_m15", "N/m^1.5"), ("_Ns_per_m", "N*s/m"), ("_N_per_m", "N/m"),
                         ("_Nms_per_rad", "N*m*s/rad"), ("_Nm_per_rad", "N*m/rad"), ("_rad_per_s", "rad/s"), ("_m_per_s", "m/s"), ("_Nm", "N*m"), ("_W", "W"),
                         ("_N", "N"), ("_Pa", "Pa"), ("_s", "s"), ("_m", "m"), ("_m2", "m^2"),
                         ("_kgm2", "kg*m^2"), ("_kg", "kg"), ("_rad", "rad"), ("_frac", "-")):
        if column.endswith(suffix):
            return unit
    return "-"
