"""Efficiency as the ROS recordings show it: NaN over (near) no input, the value itself otherwise."""
from __future__ import annotations

import numpy as np

from cvt_sim.telemetry import tree
from cvt_sim.telemetry.schema import MIN_INPUT_ENERGY_J, MIN_INPUT_POWER_W


def test_cumulative_efficiency_is_nan_until_the_input_energy_counts():
    t = np.arange(0, 50) * 10**6                       # 1 kHz
    p = np.where(np.arange(50) < 20, 0.5, 1000.0)      # a start-up: 0.5 W, then 1 kW
    e1, state = tree.input_energy(t[:30], p[:30], None)
    e2, _ = tree.input_energy(t[30:], p[30:], state)   # continues across blocks
    e = np.concatenate([e1, e2])
    want = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * 1e-3)])
    assert np.allclose(e, want, rtol=1e-12, atol=0)
    eff = np.full(50, 200.0)                           # what E_out / E_in read at start-up
    shown = tree.shown_efficiency(eff, e)
    assert np.isnan(shown[e < MIN_INPUT_ENERGY_J]).all() and (shown[e >= MIN_INPUT_ENERGY_J] == 200.0).all()
    assert np.isnan(shown[:20]).all() and not np.isnan(shown[-1])


def test_instant_efficiency_is_nan_below_the_minimum_input_power():
    p = np.array([0.0, 1.0, MIN_INPUT_POWER_W - 1e-9, MIN_INPUT_POWER_W, 900.0, np.nan])
    shown = tree.shown_instant_efficiency(np.full(6, 0.9), p)
    assert np.array_equal(shown, [np.nan, np.nan, np.nan, 0.9, 0.9, np.nan], equal_nan=True)
