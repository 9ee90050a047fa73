"""Discrete static model: equations, Jacobian, closed forms and consistency with the continuous model."""
import math

import numpy as np
import pytest

from cvt_sim.params import load_config
from cvt_sim.static import continuous as cm
from cvt_sim.static import discrete as dm

CFG = load_config("thesis_involute")
RB_GCI = 56.2327e-3
# Solutions reach ~1e-17 m residuals; geometry compared to 1e-14 m (1e-12 of the radius).
GEOM_TOL_M = 1e-14
ANGLE_TOL_RAD = 1e-12
# Central differences at 1e-7 on O(1e-2) quantities: truncation ~1e-14, round-off ~1e-10.
JAC_FD_TOL = 1e-8


@pytest.fixture(scope="module")
def involute():
    return dm.element_geometry(CFG, RB_GCI)


@pytest.fixture(scope="module")
def pinned():
    return dm.element_geometry(CFG, 0.0)


def test_pinned_static_geometry_is_the_thesis_one(pinned):
    assert pinned.rear_contact_m == pytest.approx((-4.665e-3, 0.0))
    assert pinned.front_contact_m == pytest.approx((4.665e-3, 0.0))
    assert pinned.pulley_contact_m == pytest.approx((-4.665e-3, 0.0))
    assert pinned.pitch_m == pytest.approx(9.33e-3)


def test_analytic_jacobian_matches_finite_differences(involute):
    w = dm.wrap_pose(40e-3, involute)
    u0 = dm.initial_guess(-0.1, w, involute) + 1e-3 * np.random.default_rng(1).standard_normal(16)
    _, J, Fa = dm.entrance_residuals(u0, -0.1, 40e-3, involute, jacobian=True)
    e = 1e-7
    for i in range(16):
        du = np.zeros(16)
        du[i] = e
        col = (dm.entrance_residuals(u0 + du, -0.1, 40e-3, involute)
               - dm.entrance_residuals(u0 - du, -0.1, 40e-3, involute)) / (2 * e)
        assert np.max(np.abs(col - J[:, i])) <= JAC_FD_TOL, i
    fa = (dm.entrance_residuals(u0, -0.1 + e, 40e-3, involute)
          - dm.entrance_residuals(u0, -0.1 - e, 40e-3, involute)) / (2 * e)
    assert np.max(np.abs(fa - Fa)) <= JAC_FD_TOL


@pytest.mark.parametrize("radius_m", [34.9e-3, 60e-3, 78e-3])
def test_pinned_chain_matches_chordal_closed_form(pinned, radius_m):
    """Pinned chain: straight span through the last pin, chordal drop and incidence = pitch angle."""
    p = pinned.pitch_m
    w = dm.wrap_pose(radius_m, pinned)
    gamma = 2.0 * math.asin(p / (2.0 * radius_m))
    assert w.pitch_angle_rad == pytest.approx(gamma, abs=ANGLE_TOL_RAD)
    assert w.angle_offset_rad == pytest.approx(-gamma / 2, abs=ANGLE_TOL_RAD)
    sw = dm.entrance_sweep(radius_m, pinned, 5)
    assert sw.converged, sw.message
    assert sw.dh_m == pytest.approx(radius_m - math.sqrt(radius_m ** 2 - p ** 2 / 4), abs=GEOM_TOL_M)
    assert sw.impact_polar_rad == pytest.approx(gamma / 2, abs=1e-9)
    assert sw.incidence_rad == pytest.approx(gamma, abs=1e-9)
    assert sw.element5_amplitude_m == pytest.approx(sw.dh_m, abs=GEOM_TOL_M)


def test_straight_span_reproduces_the_continuous_model(involute):
    """A straight lead element gives the rigid straight span of the continuous model.

    Continuous model: all element axes parallel to the line of action, joint
    contacts at the start of the involute (offsets zero), elements one pitch apart.
    """
    q2 = np.array([0.01, 0.035])
    sp = dm.solve_free_span(q2, 0.0, involute)
    assert sp.converged and sp.residual_norm_m <= dm.CONVERGED_RESIDUAL_M
    assert np.max(np.abs(sp.theta_rad)) <= ANGLE_TOL_RAD
    step = np.diff(sp.pin_m, axis=0)
    assert np.allclose(step, [-involute.pitch_m, 0.0], atol=GEOM_TOL_M, rtol=0)
    # line of action at the contact-surface start A_b of every element
    y_contact = q2[1] + involute.rear_contact_m[1] - involute.pulley_contact_m[1]
    assert sp.line_of_action_m == pytest.approx(y_contact, abs=GEOM_TOL_M)
    assert np.allclose(sp.joint_m[:, 1], y_contact, atol=GEOM_TOL_M, rtol=0)


@pytest.mark.parametrize("rb_m", [RB_GCI, 75e-3])
@pytest.mark.parametrize("radius_m", [34.9e-3, 78e-3])
def test_chain_on_the_circle_reproduces_the_continuous_model(rb_m, radius_m):
    """On the contact circle every joint contact lies on the continuous model's involute.

    With the joint turned by the pitch angle ``gamma``: the pin contact is at the
    involute point ``(-x(gamma), y(gamma))`` from ``A_b``, the strip contact has
    moved by the involute arc length, and in the frame of the element behind the
    contact is on the line of action (height ``Rb`` above the base circle, at ``Rb gamma``).
    """
    geom = dm.element_geometry(CFG, rb_m)
    w = dm.wrap_pose(radius_m, geom)
    gam = w.pitch_angle_rad
    assert w.converged and w.residual_norm_m <= dm.CONVERGED_RESIDUAL_M
    q1, t1 = w.pose(-gam, geom)
    q2, t2 = w.pose(0.0, geom)
    assert np.hypot(*q1) == pytest.approx(radius_m, abs=GEOM_TOL_M)
    assert t2 - t1 == pytest.approx(gam, abs=ANGLE_TOL_RAD)
    A = np.array(geom.rear_contact_m)
    B = np.array(geom.front_contact_m)
    C = np.array(geom.pulley_contact_m)
    x, y = cm.involute_profile(gam, rb_m)
    pin = q1 + dm._apply(t1, *(A - C + [-x, y]))          # pin contact of element 1 (ahead)
    strip = q2 + dm._apply(t2, *(B - C + [0.0, cm.involute_arc_length(gam, rb_m)]))
    assert np.allclose(pin, strip, atol=GEOM_TOL_M, rtol=0)
    # the discrete joint finds the same point
    j = dm._joint(q1, t1, q2, t2, geom)
    assert np.allclose(j.pin, pin, atol=GEOM_TOL_M, rtol=0)
    # conjugate action in the frame of the element behind, origin at the base-circle centre
    centre = q1 + np.array(dm._apply(t1, *(A - C + [0.0, -rb_m])))
    rel = np.array(dm._apply(-t2, *(np.asarray(pin) - centre)))
    assert rel[1] == pytest.approx(rb_m, abs=GEOM_TOL_M)
    assert rel[0] == pytest.approx(rb_m * gam, abs=GEOM_TOL_M)


def test_impact_lands_element_3_in_the_wrap_pose(involute):
    """At the impact joint 2 has turned by gamma: element 3 becomes the next element 2."""
    sw = dm.entrance_sweep(34.9e-3, involute, 5)
    assert sw.converged, sw.message
    s = sw.solves[-1]
    w = sw.wrap
    alpha3 = math.atan2(-s.pin_m[2, 0], s.pin_m[2, 1])
    assert alpha3 - s.pulley_angle_rad == pytest.approx(w.pitch_angle_rad, abs=1e-10)
    assert s.theta_rad[2] - alpha3 == pytest.approx(w.angle_offset_rad, abs=1e-10)
    assert sw.rotation_rad[-1] == pytest.approx(w.pitch_angle_rad, abs=ANGLE_TOL_RAD)
    assert sw.min_clearance_m > 0.0
    for sv in sw.solves:
        assert sv.converged and sv.residual_norm_m <= dm.CONVERGED_RESIDUAL_M
        assert sv.theta_rad[5] == 0.0 or abs(sv.theta_rad[5]) <= ANGLE_TOL_RAD
        assert np.allclose(sv.joint_m[1:, 1], sv.line_of_action_m, atol=GEOM_TOL_M, rtol=0)


def test_bad_arguments_are_clear_errors(involute):
    with pytest.raises(dm.StaticArgumentError, match="--rb"):
        dm.check_base_radius(-1e-3)
    with pytest.raises(dm.StaticArgumentError, match="--radius.*half the"):
        dm.wrap_pose(4e-3, involute)
    with pytest.raises(dm.StaticArgumentError, match="--radius.*reach around"):
        dm.check_radii([0.5], CFG)
    with pytest.raises(dm.StaticArgumentError, match="empty range"):
        dm.radius_range(40e-3, 30e-3, 1e-3)
    with pytest.raises(dm.StaticArgumentError, match="step must be positive"):
        dm.radius_range(30e-3, 40e-3, 0.0)
    with pytest.raises(dm.StaticArgumentError, match="--steps"):
        dm.entrance_sweep(40e-3, involute, 1)


def test_max_wrap_radius_is_consistent_with_the_thesis_range():
    rmax = dm.max_wrap_radius_m(CFG.chain.n_elements, CFG.chain.pitch_m, CFG.pulleys.centre_distance_m)
    assert 78e-3 < rmax < CFG.pulleys.centre_distance_m


def test_non_converged_sweep_is_not_plotted(involute):
    """A sweep flagged as not converged is drawn as a cross, never as data."""
    import dataclasses

    from cvt_sim.static import figures

    good = dm.entrance_sweep(40e-3, involute, 3)
    bad = dataclasses.replace(dm.entrance_sweep(44e-3, involute, 3), converged=False, message="forced")
    fig = figures.fig_dh_vs_radius([good, bad], [RB_GCI], "t")
    ax = fig.axes[0]
    data = ax.lines[0].get_ydata()
    assert np.isfinite(data[0]) and np.isnan(data[1])
    assert any(line.get_label() == "not converged" for line in ax.lines)
