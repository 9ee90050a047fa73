"""V7: discrete static model of the pulley entrance (thesis Figs. 9-15, validation-targets.md V7).

The case sweeps the contact radius over the thesis range for the pinned chain
(static pinned geometry, model-spec §2 last column), the GCI involute chain and
the proposed ``Rb = 75 mm`` chain with :func:`cvt_sim.static.discrete.design_sweep`
-- the same code as ``cvt-sim static`` -- and checks the thesis's statements:

* at the smallest radius the involute chain impacts at the tangent line
  (thesis: y = 34.9 mm, dh ~ 0) and the pinned chain 0.3 mm below it (34.6 mm);
* dh(involute) < dh(pinned) at every radius (Fig. 11);
* the angle of incidence falls with radius and is lower for the involute (Fig. 12);
* the mean dh over the radii is 62 % lower for Rb = 75 mm than for Rb = 56 mm (Fig. 14);
* the element-5 amplitude does not grow with Rb (Fig. 15);
* every solve converged and reports its residual.

Qualitative statements are checks with ``measured`` 1.0 (holds) or 0.0 (fails)
against ``expected`` 1.0; their notes give the worst margin.
"""
from __future__ import annotations

import math

import numpy as np

from ..params import load_config
from ..static.discrete import (CONVERGED_RESIDUAL_M, ElementGeometry, EntranceSweep, entrance_sweep,
                               pinned_static_geometry, radius_range, wrap_pose)
from .base import Case, CaseParamError, Check

# --- tolerances (validation-targets.md V7) -----------------------------------
# Involute chain at the smallest radius: the thesis reads dh ~ 0 off a plot whose
# resolution is ~0.03 mm (0.1 of the pinned chain's 0.3 mm); V7 allows |dh| <= 0.03 mm.
INVOLUTE_DH_TOL_M = 0.03e-3
# Pinned chain at the smallest radius: thesis 34.9 - 34.6 = 0.3 mm, quoted to 0.1 mm;
# V7 allows +-0.05 mm (half the last quoted digit).
PINNED_DH_EXPECTED_M = 0.30e-3
PINNED_DH_TOL_M = 0.05e-3
# Reduction of the mean dh, Rb = 75 mm against Rb = 56 mm: the thesis quotes 62 %;
# V7 allows +-10 percentage points (the mean depends on the radius sampling and the
# thesis's solver tolerances are not stated).
MEAN_DH_REDUCTION_EXPECTED_PCT = 62.0
MEAN_DH_REDUCTION_TOL_PCT = 10.0
# "Does not grow with Rb": the element-5 peak-to-peak amplitude is sampled at
# n_rotation_steps points per pitch; at 21 steps it is within 0.12 um of the
# 401-step value, so a growth below twice that is sampling, not growth.
AMPLITUDE_GROWTH_TOL_M = 0.25e-6
# Qualitative statements are pass/fail indicators: exact.
INDICATOR_TOL = 0.0
# "Falls with radius" needs a trend: at least three radii (two differences).
MIN_RADII = 3

_THESIS = load_config("thesis_involute")
_ch = _THESIS.chain


def _geometry(params: dict[str, float], rb_m: float) -> ElementGeometry:
    if rb_m == 0.0:
        return pinned_static_geometry(params["pitch_m"])
    return ElementGeometry((params["rear_contact_x_m"], params["rear_contact_y_m"]),
                           (params["front_contact_x_m"], params["front_contact_y_m"]),
                           (params["pulley_contact_x_m"], params["pulley_contact_y_m"]), rb_m,
                           label=f"involute Rb = {rb_m * 1e3:.4g} mm")


def _sweeps(params: dict[str, float], rb_m: float, radii: np.ndarray) -> list[EntranceSweep]:
    geom = _geometry(params, rb_m)
    n = int(round(params["n_rotation_steps"]))
    return [entrance_sweep(float(r), geom, n, wrap=wrap_pose(float(r), geom)) for r in radii]


def _indicator(quantity: str, holds: bool, note: str) -> Check:
    return Check(quantity, 1.0 if holds else 0.0, 1.0, INDICATOR_TOL, relative=False, note=note)


def run(params: dict[str, float]) -> list[Check]:
    """Run V7 with ``params`` (SI) and return its checks."""
    radii = radius_range(params["radius_min_m"], params["radius_max_m"], params["radius_step_m"])
    if radii.size < MIN_RADII:
        raise CaseParamError(f"V7: the radius range gives {radii.size} radii; the statements about trends with "
                             f"radius need at least {MIN_RADII}")
    rb_inv, rb_big = params["rb_involute_m"], params["rb_large_m"]
    pinned = _sweeps(params, 0.0, radii)
    inv = _sweeps(params, rb_inv, radii)
    big = _sweeps(params, rb_big, radii)
    everything = pinned + inv + big

    def arr(sweeps, attr):
        return np.array([getattr(s, attr) for s in sweeps])

    dh_p, dh_i, dh_b = arr(pinned, "dh_m"), arr(inv, "dh_m"), arr(big, "dh_m")
    inc_p, inc_i = arr(pinned, "incidence_rad"), arr(inv, "incidence_rad")
    amp_p, amp_i, amp_b = (arr(s, "element5_amplitude_m") for s in (pinned, inv, big))
    r_mm = radii * 1e3
    checks = []

    checks.append(Check("involute_dh_at_min_radius_m", float(dh_i[0]), 0.0, INVOLUTE_DH_TOL_M,
                        relative=False, note=f"R = {r_mm[0]:.4g} mm: impact at y_e = {inv[0].impact_m[1] * 1e3:.4f} mm "
                                             f"(thesis 34.9 mm), Rb = {rb_inv * 1e3:.5g} mm"))
    checks.append(Check("pinned_dh_at_min_radius_m", float(dh_p[0]), PINNED_DH_EXPECTED_M,
                        PINNED_DH_TOL_M, relative=False,
                        note=f"R = {r_mm[0]:.4g} mm: impact at y_e = {pinned[0].impact_m[1] * 1e3:.4f} mm (thesis 34.6 mm); "
                             f"chordal closed form R - sqrt(R^2 - p^2/4) = "
                             f"{(radii[0] - math.sqrt(radii[0] ** 2 - params['pitch_m'] ** 2 / 4)) * 1e3:.4f} mm"))
    reduction = 100.0 * (1.0 - float(np.mean(dh_b)) / float(np.mean(dh_i)))
    checks.append(Check("mean_dh_reduction_large_vs_involute_rb_pct", reduction,
                        MEAN_DH_REDUCTION_EXPECTED_PCT, MEAN_DH_REDUCTION_TOL_PCT, relative=False,
                        note=f"Rb = {rb_big * 1e3:.4g} vs {rb_inv * 1e3:.4g} mm: mean dh {np.mean(dh_b) * 1e3:.5f} vs {np.mean(dh_i) * 1e3:.5f} mm over "
                             f"{len(radii)} radii {r_mm[0]:.4g}-{r_mm[-1]:.4g} mm"))

    margin = dh_p - dh_i
    checks.append(_indicator("dh_involute_below_pinned_all_radii", bool(np.all(margin > 0.0)),
                             f"smallest margin {margin.min() * 1e3:.4f} mm at R = {r_mm[np.argmin(margin)]:.4g} mm"))
    for name, inc in (("pinned", inc_p), ("involute", inc_i)):
        d = np.diff(inc)
        checks.append(_indicator(f"incidence_falls_with_radius_{name}", bool(np.all(d < 0.0)),
                                 f"{math.degrees(inc[0]):.3f} -> {math.degrees(inc[-1]):.3f} deg; largest step "
                                 f"{math.degrees(d.max()):.4f} deg over {len(inc)} radii"))
    margin = inc_p - inc_i
    checks.append(_indicator("incidence_involute_below_pinned_all_radii", bool(np.all(margin > 0.0)),
                             f"smallest margin {math.degrees(margin.min()):.3f} deg"))
    growth = np.maximum(amp_i - amp_p, amp_b - amp_i)
    checks.append(_indicator("element5_amplitude_does_not_grow_with_rb", bool(np.all(growth <= AMPLITUDE_GROWTH_TOL_M)),
                             f"largest growth {growth.max() * 1e6:.3f} um (tolerance {AMPLITUDE_GROWTH_TOL_M * 1e6:.2f} um) "
                             f"over Rb = 0, {rb_inv * 1e3:.4g}, {rb_big * 1e3:.4g} mm; at R = {r_mm[0]:.4g} mm: "
                             + ", ".join(f"{a * 1e3:.4f}" for a in (amp_p[0], amp_i[0], amp_b[0])) + " mm"))

    n_solves = sum(s.n_solves for s in everything)
    bad = [s for s in everything if not s.converged]
    checks.append(_indicator("every_sweep_converged", not bad,
                             f"{len(everything)} sweeps, {n_solves} solves"
                             + (f"; first failure Rb = {bad[0].base_radius_m}, R = {bad[0].radius_m}: {bad[0].message}"
                                if bad else "")))
    max_res = max(s.max_residual_m for s in everything)
    checks.append(Check("max_residual_norm_m", float(max_res), 0.0, CONVERGED_RESIDUAL_M,
                        relative=False, note=f"{n_solves} solves, each reports its residual"))
    return checks


CASE = Case(
    id="V7",
    title="Discrete static model: dh, incidence and span amplitude vs radius and Rb (thesis Figs. 9-15)",
    defaults={
        "rb_involute_m": float(_ch.base_radius_m),         # GCI involute, 56.2327 mm
        "rb_large_m": 75e-3,                               # proposed design (thesis Figs. 13-15)
        "radius_min_m": 34.9e-3,                           # thesis radius range
        "radius_max_m": 78e-3,
        "radius_step_m": 2e-3,                             # Appendix 1: radius = 0.0349:0.002:0.078
        "n_rotation_steps": 21.0,                          # solves per pitch of rotation
        "pitch_m": float(_ch.pitch_m),                     # static pinned geometry (+-p/2, 0)
        "rear_contact_x_m": float(_ch.rear_contact_m[0]),  # involute A_b, B_b, A_bc (model-spec §2)
        "rear_contact_y_m": float(_ch.rear_contact_m[1]),
        "front_contact_x_m": float(_ch.front_contact_m[0]),
        "front_contact_y_m": float(_ch.front_contact_m[1]),
        "pulley_contact_x_m": float(_ch.pulley_contact_m[0]),
        "pulley_contact_y_m": float(_ch.pulley_contact_m[1]),
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run"]
