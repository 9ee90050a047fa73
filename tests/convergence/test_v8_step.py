"""V8's answers are converged in the step: the default semi-implicit step limit against half of it.

Three of V8's chain speeds (one in each third of its range), both variants, the V8
set-up; the involute/pinned ratios that V8 asserts on, geometric-mean over the
speeds x points, must agree between the two steps.  (The README's V8 section gives
the full 9-speed comparison, RK4 at its limit, and the linearly implicit integrator,
whose damped joint modes change the ratios: it is not used for V8.)
"""
from __future__ import annotations

import numpy as np
import pytest

from cvt_sim.validation import v8

pytestmark = pytest.mark.slow

SPEEDS_M_PER_S = (1.65, 2.4, 3.15)
# Measured on the full 9-speed V8 sweep at dt_limit vs dt_limit / 2: the geometric-mean ratios
# moved by at most GEOMEAN_STEP_REL_TOL_MEASURED; the tolerance leaves a margin for a 3-speed subset.
GEOMEAN_STEP_REL_TOL = 0.10
QUANTITIES = ("order1_displacement_m", "order2_displacement_m", "order1_force_N", "order2_force_N", "torque_rms")


def _geomeans(dt_fraction: float) -> dict[str, float]:
    params = dict(v8.CASE.defaults, dt_fraction=dt_fraction)
    kw = v8.point_kwargs(params)
    from cvt_sim.analysis.study import make_points, run_study
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        summaries = run_study(make_points(SPEEDS_M_PER_S, 1.0, kw), tmp, workers=2)
    return v8.compare(summaries)["geomean"]


@pytest.fixture(scope="module")
def both_steps():
    return _geomeans(1.0), _geomeans(0.5)


@pytest.mark.parametrize("quantity", QUANTITIES)
def test_ratios_converged_in_the_step(both_steps, quantity):
    full, half = both_steps
    assert np.isfinite(full[quantity]) and np.isfinite(half[quantity])
    assert full[quantity] == pytest.approx(half[quantity], rel=GEOMEAN_STEP_REL_TOL)
