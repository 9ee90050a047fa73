"""The real-time integrator (linearly implicit joints) keeps the polygonal spectrum of the explicit one.

Same settled physical chain, no transmitted torque, primary held at speed: the y-force
spectrum of span elements at the polygonal orders with semi-implicit Euler at its
(explicit) limit and with the linearly implicit joints at its ~10x larger limit.
"""
from __future__ import annotations

import pytest

from cvt_sim.analysis import order_amplitude, span_force_spectrum
from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator, settle, simulate

PEAK_FREQ_REL_TOL = 0.01     # both runs resolve the same lines to the 3.3 Hz bin of a 0.3 s window
ORDER_AMP_REL_TOL = 0.20     # measured -8 % / -9 % at orders 1 / 2: the implicit joints damp the
                             # unresolved joint modes that ride on the span force
POLYGONAL_REL_TOL = 0.02     # validation-targets V8: peak within 2 % of v/p
RECORD_DT_S = 1e-4
WINDOW_S = 0.3


@pytest.fixture(scope="module")
def spectra():
    cfg = load_config("physical_involute", {"drive.load_torque_Nm": "0"})
    st = settle(cfg)
    out = {}
    for method in ("semi_implicit", "linear_implicit"):
        sim = Simulator.from_config(cfg, settled=st, method=method)
        sim.advance_time(0.05)
        res = simulate(sim, WINDOW_S, record_every=max(1, round(RECORD_DT_S / sim.dt)))
        out[method] = span_force_spectrum(res, cfg.chain.pitch_m)
    return out


@pytest.mark.parametrize("order", [1, 2])
def test_orders_match(spectra, order):
    a_ex, f_ex = order_amplitude(spectra["semi_implicit"], order)
    a_li, f_li = order_amplitude(spectra["linear_implicit"], order)
    assert f_li == pytest.approx(f_ex, rel=PEAK_FREQ_REL_TOL)
    assert a_li == pytest.approx(a_ex, rel=ORDER_AMP_REL_TOL)
    assert f_ex == pytest.approx(order * spectra["semi_implicit"].polygonal_Hz, rel=POLYGONAL_REL_TOL)
