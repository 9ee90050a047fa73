"""The step-limit search: the pruned minimum over modes is the full minimum, the batched kick-drift scan
is the one-x-at-a-time scan, and the Jury test the bound is searched with decides as the eigenvalues."""
import os

import numpy as np
import pytest

from cvt_sim.integrators import (INTEGRATORS, RK4_SCAN_STEP, SYNCED_BISECTION_TOL, SYNCED_RADIUS_TOL, ZETA_RANGE,
                                 _synced_leapfrog_radii, _synced_leapfrog_radius, _synced_leapfrog_within,
                                 synced_stable_h_omega)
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


# the Jury test and the eigenvalues' round-off may disagree only this close to the radius tested
JURY_BOUNDARY_BAND = 1e-9


def test_the_jury_test_decides_as_the_eigenvalues():
    xs = np.linspace(1e-3, 2.3, 3000)
    r = 1.0 + SYNCED_RADIUS_TOL
    for zeta in np.linspace(1e-4, 1.0, 60):
        rad = _synced_leapfrog_radii(xs, float(zeta))
        inside = _synced_leapfrog_within(xs, float(zeta), r)
        clear = np.abs(rad - r) > JURY_BOUNDARY_BAND
        wrong = xs[(inside != (rad < r)) & clear]
        assert wrong.size == 0, f"zeta = {zeta}: Jury and eigenvalues disagree at h omega = {wrong[:3]}"
        assert _synced_leapfrog_within(float(xs[7]), float(zeta), r) == inside[7], "a float is not an array entry"


def _bound_by_eigenvalues(zeta: float) -> float:
    """The bound searched as before the Jury test: first exit of the scan, bisection on the radii."""
    xs = np.add.accumulate(np.full(2002, RK4_SCAN_STEP))
    x = float(xs[np.flatnonzero(_synced_leapfrog_radii(xs, zeta) > 1.0 + SYNCED_RADIUS_TOL)[0]])
    lo, hi = x - RK4_SCAN_STEP, x
    while hi - lo > SYNCED_BISECTION_TOL:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _synced_leapfrog_radius(mid, zeta) <= 1.0 + SYNCED_RADIUS_TOL else (lo, mid)
    return lo


@pytest.mark.parametrize("zeta", [1e-4, 0.01, 0.137, 0.5, 0.7071, 1.0])
def test_the_synced_bound_is_the_eigenvalue_search_s(zeta):
    assert synced_stable_h_omega.__wrapped__(zeta) == pytest.approx(_bound_by_eigenvalues(zeta),
                                                                     abs=SYNCED_BISECTION_TOL)


def test_the_limit_is_the_same_bits_whatever_the_blas_threads(settled_physical):
    """LAPACK's eigenvalues depend in their last bits on its thread count: a process allowed one CPU settled
    to other bits than one allowed two, until the eigenvalue solve was run on one thread itself."""
    from threadpoolctl import threadpool_limits
    from cvt_sim.model import ChainModel, Inputs
    from cvt_sim.steplimit import step_limit
    cfg, state = settled_physical
    model, inputs = ChainModel.from_config(cfg), Inputs.from_config(cfg)
    got = []
    for threads in (1, max(2, len(os.sched_getaffinity(0)))):
        with threadpool_limits(limits=threads, user_api="blas"):
            lim = step_limit(model, state, inputs, methods=("linear_implicit_2d",))
        got.append((lim.omega_max_rad_per_s, lim.zeta_at_max, lim.dt_limit_s["linear_implicit_2d"]))
    assert got[0] == got[1], f"step limit (omega_max, zeta, dt) with 1 and more BLAS threads: {got}"


EIG_SIZE = 600          # a random matrix of the chain Jacobian's size (614 rows): a solve of ~0.2 s
GIL_GAP_MAX = 0.5       # this thread may stand still at most this share of the solve (GIL held: ~1.0; measured
                        # 0.002-0.006 with numpy's solve, 0.94-0.95 with scipy's)


def test_the_eigenvalue_solve_leaves_the_gil():
    """The plant's step-limit recheck runs beside its stepping loop on a thread: the solve must not hold the
    GIL (scipy.linalg.eigvals, an f2py wrapper, held it: the stepping loop stood still 40-180 ms once a
    second, and the main job re-anchored up to 9 times in 18 s).  This thread runs a Python loop while another
    solves; its longest pause is about the whole solve when the solve holds the GIL."""
    import threading
    import time
    from cvt_sim.steplimit import _blas_controller, eigvals
    jac = np.random.default_rng(1).standard_normal((EIG_SIZE, EIG_SIZE))
    took = {}

    def solve():
        with _blas_controller().limit(limits=1, user_api="blas"):     # as _spectrum calls it
            t0 = time.perf_counter()
            eigvals(jac)
            took["s"] = time.perf_counter() - t0

    th = threading.Thread(target=solve)
    th.start()
    last = time.perf_counter()
    gap = 0.0
    while th.is_alive():
        now = time.perf_counter()
        gap, last = max(gap, now - last), now
    th.join()
    assert gap < GIL_GAP_MAX * took["s"], (f"this thread stood still {1e3 * gap:.0f} ms of a {1e3 * took['s']:.0f} ms "
                                           "eigenvalue solve: the solve held the GIL")
