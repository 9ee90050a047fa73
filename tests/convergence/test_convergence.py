"""Order of accuracy of the integrators and the semi-implicit modified energy, on the V1 fixture.

The V1 element's x motion is exactly linear, ``x(t) = x0 cos(w t)``, ``w = sqrt(2k/M)``
(validation/v1.py), so the global error of the kernel's own steppers can be
measured against the closed form.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.kernel import layout as L
from cvt_sim.model import Inputs
from cvt_sim.simulate import Simulator
from cvt_sim.validation import v1

# Observed order = log-log slope of the max error over one period against dt; RK4
# is 4th and semi-implicit Euler 1st order.  Over a factor 8 in dt the slope is
# within +-0.3 of the nominal order (the asymptotic regime: RK4 from 16 to 128
# steps per period, semi-implicit from 32 to 256).
ORDER_TOL = 0.3
RK4_STEPS_PER_PERIOD = (16, 32, 64, 128)
SI_STEPS_PER_PERIOD = (32, 64, 128, 256)
# Modified energy E~ = E - h/2 v.grad V: the exact invariant of kick-drift Euler for a
# linear oscillator, so on V1 only round-off and the pendulum's tiny nonlinearity remain.
MODIFIED_ENERGY_REL_PTP = 1e-6

PARAMS = dict(v1.CASE.defaults, x0_m=1e-6, y0_m=0.0, theta0_rad=0.0)


def _max_error(method: str, spp: int) -> float:
    tau, _ = v1.expected_periods(PARAMS)
    omega = 2 * math.pi / tau
    model, st = v1.fixture(PARAMS)
    sim = Simulator(model, st, Inputs(), method, tau / spp)
    t, rows = v1.record(sim, spp, lambda s: (s.state.y[1],))
    return float(np.max(np.abs(rows[:, 0] - PARAMS["x0_m"] * np.cos(omega * t))) / PARAMS["x0_m"])


@pytest.mark.parametrize("method, spps, order", [("rk4", RK4_STEPS_PER_PERIOD, 4),
                                                 ("semi_implicit", SI_STEPS_PER_PERIOD, 1)])
def test_order_of_accuracy(method, spps, order):
    tau, _ = v1.expected_periods(PARAMS)
    dts = np.array([tau / s for s in spps])
    errs = np.array([_max_error(method, s) for s in spps])
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - order) <= ORDER_TOL, f"{method}: observed order {slope:.3f}, errors {errs}"


def test_modified_energy_pairing():
    """Kick (forces at q_n) then drift (v_{n+1}): E - h/2 v.grad V is conserved, E + h/2 v.grad V is not."""
    p = dict(v1.CASE.defaults)
    tau, _ = v1.expected_periods(p)
    dt = tau / 20
    model, st = v1.fixture(p)
    sim = Simulator(model, st, Inputs(), "semi_implicit", dt)

    def grab(s):
        gl = s.global_table
        e = gl[L.G_E_KIN] + gl[L.G_E_POT]
        return e, e - 0.5 * dt * gl[L.G_VGRADV], e + 0.5 * dt * gl[L.G_VGRADV]

    _, rows = v1.record(sim, 200, grab)
    plain, good, wrong = (np.ptp(rows[:, k]) / rows[0, k] for k in range(3))
    assert plain > 0.1                                  # O(w h) oscillation of the plain energy at w h = 0.31
    assert good <= MODIFIED_ENERGY_REL_PTP
    assert wrong > plain                                # the other sign doubles the oscillation
