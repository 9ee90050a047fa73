"""The linearly implicit integrators keep the polygonal spectrum: ``linear_implicit`` that of the explicit
one at its ~10x larger step, and the default ``linear_implicit_2d`` converges to RK4's (at half its step).

Same settled physical chain, no transmitted torque, primary held at speed: the y-force
spectrum of span elements at three points of the top span (mid-span and +-0.04 m, as V8)
with semi-implicit Euler at its (explicit) limit and with the linearly implicit joints at
its ~10x larger limit.  The polygonal frequency is counted: elements passing mid-span per
second (validation-targets.md V8: the mean element speed is biased by 1-2 %; measured 1.2 %).
"""
from __future__ import annotations

import numpy as np
import pytest

from cvt_sim.analysis import span_force_spectrum
from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator, settle, simulate

POLYGONAL_REL_TOL = 0.02     # validation-targets V8: a line within 2 % of f_p ...
POLYGONAL_SEARCH_BAND = 0.03  # ... searched in a +-3 % band (measured offsets <= 0.5 %)
PEAK_FREQ_REL_TOL = 0.005    # both runs resolve the same lines to the 1.7 Hz bin of a 0.6 s window
# Geometric mean over the three points of the order amplitude, implicit vs explicit joints.
# Two reasons for a band: (1) the estimate itself -- consecutive 0.3 s windows of the same
# explicit run differ by 3 % (order 1) and 16 % (order 2), measured; over 0.6 s and three
# points about half that; (2) backward Euler's numerical damping omega^2 h / 2 (33 1/s at order 1,
# 130 1/s at order 2 at h = 2.7e-5 s) lowers the resonant span response, four times more at
# order 2.  Measured from the 0.01 s settle: -0.4 % / -10 %; from the stationary settle (span
# tension ~2.2 kN, closer to a span mode at order 2): order 2 -17 %.  The bands are the
# estimate's scatter plus the damping's share at each order.
ORDER_AMP_REL_TOL = {1: 0.15, 2: 0.25}
# The physical sets' default, linear_implicit_2d, against converged RK4 (at its limit: half of it moves
# the geometric means by 1 %): at its full step its zero-load order amplitudes here are 29 % / 35 % low,
# at 0.8 x 27 / 37 %, 0.7 x 8 / 20 %, 0.6 x 7 / 16 %, 0.5 x 1 / 4 %, 0.25 x +2 / +1 % (measured, README
# "Accuracy at speed"): it converges, and at half its step it is within the estimate's scatter
# (above: about 1.5 % / 8 % over 0.6 s and three points) plus a margin of 5 points.
DEFAULT_HALF_STEP_FRACTION = 0.5
DEFAULT_VS_RK4_REL_TOL = {1: 0.07, 2: 0.13}
RECORD_DT_S = 1e-4
WINDOW_S = 0.6
OBSERVATION_POINTS_M = (-0.04, 0.0, 0.04)


def counted_polygonal_Hz(res, x_obs_m: float = 0.0) -> float:
    """Elements crossing ``x_obs`` on the top span per second (crossing times interpolated)."""
    x, y, t = res.series["poses"][:, :, 0], res.series["poses"][:, :, 1], res.t
    times = []
    for e in range(x.shape[1]):
        g = x[:, e] - x_obs_m
        k = np.nonzero((g[:-1] < 0) & (g[1:] >= 0) & (y[:-1, e] > 0))[0]
        times.extend(t[k] + (t[k + 1] - t[k]) * (-g[k]) / (g[k + 1] - g[k]))
    times = np.sort(times)
    return (times.size - 1) / (times[-1] - times[0])


def line(spec, f0: float) -> tuple[float, float]:
    """Largest amplitude and its frequency within +-POLYGONAL_SEARCH_BAND of ``f0``."""
    m = np.abs(spec.freq_Hz / f0 - 1.0) < POLYGONAL_SEARCH_BAND
    k = int(np.argmax(spec.amplitude_N[m]))
    return float(spec.amplitude_N[m][k]), float(spec.freq_Hz[m][k])


@pytest.fixture(scope="module")
def runs():
    # V8's plant (validation-targets: Table 5 friction, the ideal clamp source), on which the bands below were
    # measured; the lubricated, valve-actuated default puts linear_implicit's order 1 25 % under semi-implicit
    # Euler's (1.59 against 2.13 N, 2026-12-18), outside the band: a finding for the integrator page, not this test
    cfg = load_config("physical_involute", {"drive.load_torque_Nm": "0", "friction.mu_static": "0.21",
                                            "friction.mu_dynamic": "0.20", "hydraulics.mode": "ideal"})
    st = settle(cfg).state
    out = {}
    default = cfg.integrator.method
    for method, fraction in (("semi_implicit", 1.0), ("linear_implicit", 1.0), ("rk4", 1.0),
                             (default, DEFAULT_HALF_STEP_FRACTION)):
        sim = Simulator.from_config(cfg, settled=st, method=method)
        if fraction != 1.0:
            sim = Simulator(sim.model, sim.state, sim.inputs, sim.integrator, fraction * sim.dt, sim.limit)
        sim.advance_time(0.05)
        res = simulate(sim, WINDOW_S, record_every=max(1, round(RECORD_DT_S / sim.dt)))
        fp = counted_polygonal_Hz(res)
        specs = [span_force_spectrum(res, cfg.chain.pitch_m, x_obs_m=xo) for xo in OBSERVATION_POINTS_M]
        out[method if fraction == 1.0 else "default_half_step"] = (fp, specs)
    return out


@pytest.mark.parametrize("order", [1, 2])
def test_orders_match(runs, order):
    fp_ex, sp_ex = runs["semi_implicit"]
    fp_li, sp_li = runs["linear_implicit"]
    assert fp_li == pytest.approx(fp_ex, rel=PEAK_FREQ_REL_TOL)
    ex = [line(s, order * fp_ex) for s in sp_ex]
    li = [line(s, order * fp_li) for s in sp_li]
    for (_, f_e), (_, f_l) in zip(ex, li):
        assert f_e == pytest.approx(order * fp_ex, rel=POLYGONAL_REL_TOL)
        assert f_l == pytest.approx(f_e, rel=PEAK_FREQ_REL_TOL)
    a_ex = float(np.exp(np.mean(np.log([a for a, _ in ex]))))
    a_li = float(np.exp(np.mean(np.log([a for a, _ in li]))))
    assert a_li == pytest.approx(a_ex, rel=ORDER_AMP_REL_TOL[order]), f"order {order}: {a_li:.4g} vs {a_ex:.4g} N"


@pytest.mark.parametrize("order", [1, 2])
def test_default_integrator_at_half_its_step_matches_rk4_orders(runs, order):
    """The default integrator converges to RK4's polygonal order amplitudes (zero load, three span points)."""
    fp_rk, sp_rk = runs["rk4"]
    fp_d, sp_d = runs["default_half_step"]
    assert fp_d == pytest.approx(fp_rk, rel=PEAK_FREQ_REL_TOL)
    a_rk = float(np.exp(np.mean(np.log([line(s, order * fp_rk)[0] for s in sp_rk]))))
    a_d = float(np.exp(np.mean(np.log([line(s, order * fp_d)[0] for s in sp_d]))))
    assert a_d == pytest.approx(a_rk, rel=DEFAULT_VS_RK4_REL_TOL[order]), f"order {order}: {a_d:.4g} vs {a_rk:.4g} N"
