"""Continuous static model: the involute satisfies both conditions of conjugate action (thesis Fig. 6)."""
import numpy as np
import pytest

from cvt_sim.geometry import involute_offsets
from cvt_sim.static import continuous as cm

# Both conditions are identities of the closed form; evaluated in double precision on
# terms of size ~Rb they hold to a few ulp of Rb (theta up to 1 rad keeps |x|, |y| <= Rb).
IDENTITY_TOL = 8 * np.finfo(float).eps
THETA = np.linspace(0.0, 1.0, 2001)


@pytest.mark.parametrize("rb_m", [56.2327e-3, 75e-3, 1e-3, 1.0])
def test_closed_form_satisfies_both_conditions(rb_m):
    colinear, speed = cm.conjugate_action_residuals(THETA, rb_m)
    assert np.max(np.abs(colinear)) <= IDENTITY_TOL * rb_m
    assert np.max(np.abs(speed)) <= IDENTITY_TOL * rb_m


@pytest.mark.parametrize("rb_m", [56.2327e-3, 75e-3])
def test_conditions_solved_give_the_involute(rb_m):
    x, y = cm.profile_from_conjugate_action(THETA, rb_m)
    xc, yc = cm.involute_profile(THETA, rb_m)
    assert np.max(np.abs(x - xc)) <= IDENTITY_TOL * rb_m
    assert np.max(np.abs(y - yc)) <= IDENTITY_TOL * rb_m
    # y measured from the start of the involute (the thesis prints it from the base-circle centre)
    assert abs(yc[0]) == 0.0 and abs(xc[0]) == 0.0


def test_line_of_action_point_is_constant_height_and_rolled_arc():
    rb = 56.2327e-3
    s, h = cm.line_of_action_point(THETA, rb)
    assert np.max(np.abs(h - rb)) <= IDENTITY_TOL * rb
    assert np.max(np.abs(s - rb * THETA)) <= IDENTITY_TOL * rb


def test_arc_length_is_the_integral_of_the_profile_speed():
    rb = 56.2327e-3
    t = np.linspace(0.0, 0.4, 40001)
    x, y = cm.involute_profile(t, rb)
    ds = np.hypot(np.diff(x), np.diff(y))
    # trapezoid of a smooth curve at 1e-5 rad steps: O(h^2) ~ 1e-10 relative
    assert np.sum(ds) == pytest.approx(float(cm.involute_arc_length(0.4, rb)), rel=1e-8)


def test_discrete_offsets_are_the_continuous_profile():
    """model-spec §2 offsets used by the discrete model: a = (-x, y), b = (0, arc length)."""
    rb = 56.2327e-3
    for phi in (1e-3, 0.1, 0.28):
        ax, ay, by = involute_offsets(phi, rb)
        x, y = cm.involute_profile(phi, rb)
        assert (ax, ay) == pytest.approx((-float(x), float(y)), abs=8 * np.finfo(float).eps * rb)
        assert by == pytest.approx(float(cm.involute_arc_length(phi, rb)), abs=8 * np.finfo(float).eps * rb)
