"""Involute joint kinematics (model-spec §2) and angle wrapping."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.geometry import (conjugate_action_residuals, involute_offset_derivatives, involute_offsets,
                              involute_profile, rot, wrap_angle)

RB = 56.2327e-3
FD_REL_TOL = 1e-7          # central differences with h = 1e-6 rad: truncation ~h^2, round-off ~eps/h
IDENTITY_ABS_TOL = 1e-15   # closed-form identity: round-off only (Rb phi ~ 1e-2 m)


@pytest.mark.parametrize("phi", [1e-3, 0.05, 0.16, 0.3, 0.45, 0.6])
def test_involute_identity(phi):
    """R(-phi) a'(phi) = b'(phi) = (0, Rb phi): the joint separation does not depend on phi at fixed poses."""
    dax, day, dby = involute_offset_derivatives(phi, RB)
    ra = rot(-phi) @ np.array([dax, day])
    assert np.allclose(ra, [0.0, RB * phi], rtol=0, atol=IDENTITY_ABS_TOL)
    assert dby == pytest.approx(RB * phi, abs=IDENTITY_ABS_TOL)
    # and the derivative matches the offsets themselves (catches a sign error in a or b)
    h = 1e-6
    p = np.array(involute_offsets(phi + h, RB))
    m = np.array(involute_offsets(phi - h, RB))
    assert np.allclose((p - m) / (2 * h), [dax, day, dby], rtol=FD_REL_TOL, atol=1e-12)


def test_separation_stationary_in_phi_at_fixed_poses():
    th_i, th_j = 0.3, 0.3 - 0.2
    phi = th_i - th_j

    def sep(ph):
        dax, day, dby = involute_offsets(ph, RB)
        return rot(th_j) @ np.array([dax, day]) - rot(th_i) @ np.array([0.0, dby])

    h = 1e-6
    assert np.max(np.abs((sep(phi + h) - sep(phi - h)) / (2 * h))) < 1e-9


def test_offsets_vanish_for_negative_phi_and_pinned():
    assert involute_offsets(-0.1, RB) == (0.0, 0.0, 0.0)
    assert involute_offsets(0.2, 0.0) == (0.0, 0.0, 0.0)


def test_series_branch_matches_trig_form():
    for phi in np.linspace(0.05, 0.49, 23):
        s, c = math.sin(phi), math.cos(phi)
        ax, ay, by = involute_offsets(phi, RB)
        assert ax == pytest.approx(-RB * (s - phi * c), rel=1e-13)
        assert ay == pytest.approx(RB * (c + phi * s - 1), rel=1e-13)
    # continuity across the switch to the trig form
    lo = np.array(involute_offsets(0.5 - 1e-12, RB))
    hi = np.array(involute_offsets(0.5 + 1e-12, RB))
    assert np.allclose(lo, hi, rtol=1e-10)


def test_continuous_model_conditions_hold():
    t = np.linspace(0, 0.6, 61)
    r1, r2 = conjugate_action_residuals(t, RB)
    assert np.max(np.abs(r1)) < 1e-16 and np.max(np.abs(r2)) < 1e-16
    x, y = involute_profile(np.array([0.0]), RB)
    assert x[0] == 0.0 and y[0] == 0.0


@pytest.mark.parametrize("a", [0.0, 1.0, -1.0, math.pi, -math.pi, 3 * math.pi, -7.5, 1e3, 2 * math.pi])
def test_wrap_angle(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)
