"""Contact laws and friction laws as stand-alone kernel stages."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cvt_sim.kernel import layout as L
from cvt_sim.kernel.contact import elastic_face_force, face_normal_force, groove_approach, hertz_series_force
from cvt_sim.kernel.friction import elastoplastic_project, friction_force

KAPPA = 8e10
K_PIN = 2.068427e11 * 30e-6 / 15e-3
HERTZ_SERIES_REL_TOL = 1e-14     # Halley's 3 iterations reach round-off over the working range
ENERGY_FD_REL_TOL = 1e-6         # dU/d(delta) = F by central differences


@pytest.mark.parametrize("delta", np.geomspace(1e-9, 1e-4, 26))
def test_hertz_series_solves_the_series_compliance(delta):
    f, _ = hertz_series_force(delta, KAPPA, K_PIN)
    want = brentq(lambda F: (F / KAPPA) ** (2 / 3) + F / K_PIN - delta, 0.0, KAPPA * delta ** 1.5, xtol=1e-300,
                  rtol=8.9e-16)
    assert f == pytest.approx(want, rel=HERTZ_SERIES_REL_TOL)


@pytest.mark.parametrize("law", [L.CONTACT_LINEAR, L.CONTACT_HERTZ, L.CONTACT_HERTZ_SERIES])
def test_stored_energy_is_the_integral_of_force(law):
    d, h = 3e-6, 1e-10
    up, um = elastic_face_force(law, d + h, 5e5, KAPPA, K_PIN)[1], elastic_face_force(law, d - h, 5e5, KAPPA, K_PIN)[1]
    f = elastic_face_force(law, d, 5e5, KAPPA, K_PIN)[0]
    assert (up - um) / (2 * h) == pytest.approx(f, rel=ENERGY_FD_REL_TOL)


def test_normal_force_is_unilateral_and_groove_geometry():
    # separating fast: damping would pull, the law clips at zero
    fn, fel, _ = face_normal_force(L.CONTACT_HERTZ, 1e-6, -10.0, 5e5, KAPPA, K_PIN, 1e4)
    assert fn == 0.0 and fel > 0.0
    assert face_normal_force(L.CONTACT_LINEAR, -1e-6, 1.0, 5e5, KAPPA, K_PIN, 10.0)[0] == 0.0
    b = math.radians(11)
    w, z0 = 15e-3, 3e-3
    rho0 = (w - z0) / math.tan(b)                       # first touch
    d, rate = groove_approach(rho0 - 1e-4, -0.1, z0, 0.0, w, math.tan(b), math.sin(b), math.cos(b))
    assert d == pytest.approx(1e-4 * math.sin(b), rel=1e-9)   # radial approach x sin(beta)
    assert rate == pytest.approx(0.1 * math.sin(b))


def _fr(law, mode, uc, ug, n, zc=0.0, zg=0.0, ac=0.0, ag=0.0, decide=True):
    return friction_force(law, mode, decide, uc, ug, n, ac, ag, 30.0, 0.0, 30.0, zc, zg,
                          0.21, 0.20, 0.01, 1e-4, 2e7, 0.0)


def test_coulomb_and_slip_oppose_the_slip_velocity():
    fc, fg, m = _fr(L.FRICTION_COULOMB, 0, 3.0, 4.0, 100.0)
    assert (fc, fg) == pytest.approx((-0.2 * 100 * 0.6, -0.2 * 100 * 0.8))
    fc, fg, m = _fr(L.FRICTION_LEINE, 0, 3.0, 4.0, 100.0)
    assert m == L.MODE_SLIP and math.hypot(fc, fg) == pytest.approx(20.0)


def test_leine_stick_cancels_the_applied_acceleration_and_transition_caps():
    # inside the band, small applied acceleration: stick, force = -G^-1 a_free (G = 30 I here)
    fc, fg, m = _fr(L.FRICTION_LEINE, 0, 0.0, 0.0, 100.0, ac=300.0, ag=-150.0)
    assert m == L.MODE_STICK and (fc, fg) == pytest.approx((-10.0, 5.0))
    # large applied acceleration: transition at mu_s N along F_app
    fc, fg, m = _fr(L.FRICTION_LEINE, 0, 0.0, 0.0, 100.0, ac=3e4, ag=0.0)
    assert m == L.MODE_TRANSITION and (fc, fg) == pytest.approx((-21.0, 0.0))
    # frozen mode: not re-decided inside a step
    fc, fg, m = _fr(L.FRICTION_LEINE, L.MODE_STICK, 1.0, 0.0, 100.0, decide=False)
    assert m == L.MODE_STICK


def test_karnopp_stays_at_the_band_velocity():
    fc, fg, m = _fr(L.FRICTION_KARNOPP, 0, 0.005, 0.0, 100.0, ac=0.0)
    assert m == L.MODE_STICK and fc == 0.0      # no force drives the residual slip to zero


def test_elastoplastic_sticks_then_slides():
    n = 100.0
    z = 0.5 * 0.21 * n / 2e7                      # spring at half the static cap
    fc, _, m = _fr(L.FRICTION_ELASTOPLASTIC, L.MODE_STICK, 0.0, 0.0, n, zc=z)
    assert fc == pytest.approx(-0.5 * 0.21 * n)
    zc, zg, mode = elastoplastic_project(z, 0.0, n, L.MODE_STICK, 0.21, 0.20, 2e7)
    assert mode == L.MODE_STICK and zc == z
    zc, zg, mode = elastoplastic_project(3 * z, 0.0, n, L.MODE_STICK, 0.21, 0.20, 2e7)
    assert mode == L.MODE_SLIP and 2e7 * zc == pytest.approx(0.20 * n)   # anchor slid: spring carries mu_d N
