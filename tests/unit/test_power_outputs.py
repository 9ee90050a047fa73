"""Every instantaneous power output agrees with the rate of its energy accumulator, for every integrator.

The energy accumulators are integrated in the state with the same force evaluations that
move it; the published power of each term (``power_W``: status, recordings, ``.npz``) is
the rate its accumulator grew at over the last step.  Averaged over a window, the
published power must therefore equal ``(E(t1) - E(t0)) / (t1 - t0)``.  Before this was so,
``linear_implicit_2d`` published a friction power averaging 16.8 W while the friction
energy grew at 23.7 W (the published value was re-evaluated at the half-step-lagged rates,
not at the synchronised ones the step used).
"""
from __future__ import annotations

import numpy as np
import pytest

from cvt_sim.integrators import INTEGRATORS
from cvt_sim.kernel import layout as L
from cvt_sim.kernel.gather import POWER_NAMES
from cvt_sim.simulate import Simulator

# the requirement: every power output within 1 % of its accumulator's rate (by construction
# they agree to round-off when every step is sampled)
POWER_RATE_REL_TOL = 0.01
POWER_FLOOR_W = 1e-3          # terms smaller than this (e.g. sheave damping at a held ratio) compared absolutely
BURN_IN_S = 0.005
WINDOW_S = 0.02               # ~5 pitch passes: friction, stick and damping powers all fluctuate over it


@pytest.mark.parametrize("method", list(INTEGRATORS))
def test_every_power_output_is_its_accumulators_rate(settled_physical, method):
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, settled=st, method=method)
    sim.advance_time(BURN_IN_S)
    o = sim.model.offsets
    e0 = sim.state.y[o["acc"]:o["acc"] + L.NACC].copy()
    n = int(round(WINDOW_S / sim.dt))
    powers = np.empty((n, len(POWER_NAMES)))
    for i in range(n):
        sim.advance(1)
        pw = sim.outputs().power_W
        powers[i] = [pw[k] for k in POWER_NAMES]
    e1 = sim.state.y[o["acc"]:o["acc"] + L.NACC]
    rate = (e1 - e0) / (n * sim.dt)
    mean = powers.mean(axis=0)
    assert dict(zip(POWER_NAMES, L.ACC_NAMES)) == {k: f"E_{k}" for k in POWER_NAMES}, "power / accumulator order"
    bad = {k: (m, r) for k, m, r in zip(POWER_NAMES, mean, rate)
           if abs(m - r) > POWER_RATE_REL_TOL * max(abs(r), POWER_FLOOR_W)}
    assert not bad, f"{method}: mean published power vs accumulator rate [W]: {bad}"
    assert rate[POWER_NAMES.index("friction")] > 1.0       # the window carries friction loss
