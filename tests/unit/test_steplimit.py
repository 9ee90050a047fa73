"""The step-limit search: the pruned minimum over modes is the full minimum, and the batched kick-drift scan
is the one-x-at-a-time scan."""
import numpy as np
import pytest

from cvt_sim.integrators import INTEGRATORS, _synced_leapfrog_radii, _synced_leapfrog_radius, ZETA_RANGE
from cvt_sim.steplimit import _min_h, h_omega_floor

FINE_ZETAS = np.linspace(*ZETA_RANGE, 401)      # 4x finer than the floor's grid, plus its own points
N_MODES = 300                                   # a spectrum the size of the 75-element chain's (328 modes kept)


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_the_floor_is_below_every_damping_ratios_bound(name):
    integ = INTEGRATORS[name]
    least = min(integ.stable_h_omega(float(z)) for z in FINE_ZETAS)
    assert h_omega_floor(name) <= least, f"{name}: floor {h_omega_floor(name)} above the least bound {least}"


@pytest.mark.parametrize("name", ["rk4", "semi_implicit", "linear_implicit_2d"])
def test_the_pruned_minimum_is_the_full_minimum(name):
    integ = INTEGRATORS[name]
    rng = np.random.default_rng(7)
    for _ in range(3):
        om = 10 ** rng.uniform(1, 6, N_MODES)
        zeta = np.round(rng.uniform(0, 1, N_MODES), 2)     # a few hundred distinct bounds: cached after one draw
        full = float(np.min([integ.stable_h_omega(float(z)) for z in zeta] / om))
        assert _min_h(integ, om, zeta) == full


def test_the_batched_scan_gives_the_scalar_radii():
    xs = np.add.accumulate(np.full(500, 1e-3))
    for zeta in (1e-4, 0.3, 1.0):
        one = np.array([_synced_leapfrog_radius(float(x), zeta) for x in xs])
        assert np.array_equal(_synced_leapfrog_radii(xs, zeta), one), f"zeta = {zeta}"
