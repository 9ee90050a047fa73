"""Discrete static chain model of the pulley entrance (thesis "Discrete Static Chain Model", Figs. 8-15).

Frame (thesis Fig. 9)
---------------------
The pulley centre is the origin; ``x_e`` points in the direction of travel of
the chain along the top of the pulley (left to right), ``y_e`` up, so the
pulley turns clockwise (``omega_z < 0``, model-spec §1).  The pin-to-pulley
contact points of the elements in contact lie on the contact circle of radius
``R`` (the equilibrium radius); the *tangent line* is ``y_e = R``.  Angles of
points on the circle are polar angles ``alpha`` measured counter-clockwise from
``+y_e``: a pin at ``alpha`` sits at ``R (-sin alpha, cos alpha)``, so
``alpha > 0`` is upstream of the top and the rotation of the pulley decreases
``alpha``.

Elements
--------
Six elements are modelled and numbered as in the thesis, *against* the
direction of travel: element 1 is the furthest downstream; elements 1 and 2
are in contact with the pulley; 3-6 form the free span, 6 the furthest
upstream.  (The dynamic model numbers along the direction of travel; only the
static model uses the thesis numbering.)  Every element has the body frame of
model-spec §1 (``x_b`` in the direction of travel) and the points of
model-spec §2: ``A_b`` (rear inter-element contact), ``B_b`` (front), ``A_bc``
(pin-to-pulley contact).  Element ``k`` is located by its pin-to-pulley contact
point ``Q_k = r_k + T(theta_k) A_bc`` and its angle ``theta_k``; ``r_k`` (body
origin) is reported as well.

Joint ``k`` (``k = 1..5``) couples the rear contact (pin, involute) of element
``k`` to the front contact (strip) of element ``k+1`` behind it; its rotation is
``phi_k = wrap(theta_{k+1} - theta_k)``, positive when the chain bends onto the
pulley.  Its contact points are::

    P_k^pin   = Q_k     + T(theta_k)     (A_b - A_bc + a(phi_k))
    P_k^strip = Q_{k+1} + T(theta_{k+1}) (B_b - A_bc + b(phi_k))

with the involute offsets ``a``, ``b`` of :func:`cvt_sim.geometry.involute_offsets`.

Unknowns and equations
----------------------
At a pulley position (``alpha_2``, the polar angle of element 2's pin) the 16
unknowns are the thesis's ``x_output = [(Q_3..Q_6)^T, theta_1..theta_6, gamma, epsilon]``:
``gamma`` is the angular pitch of the pins on the pulley (``Q_1`` at
``alpha_2 - gamma``) and ``epsilon`` -- written ``h`` here -- the ``y_e`` height of
the line of action.  The 16 equations:

* ``E1-E2`` -- thesis eq. (2) for joint 1 (both elements on the pulley): the contact
  surfaces are contiguous, ``P_1^pin = P_1^strip``.
* ``E3`` -- no creep or slip on the pulley: both elements in contact keep the pose
  they had relative to the pulley when they landed, the same for each element
  (the chain is periodic), so ``theta_2 - theta_1 = gamma`` (thesis listing ``Z(1)``).
* ``E4-E11`` -- eq. (2) for joints 2-5: ``P_k^pin = P_k^strip``.
* ``E12-E15`` -- eq. (1) for joints 2-5: the free-span elements 3-6 carry only the
  two joint forces (two-force members, no exit effects from upstream), so all
  free-span joint contacts lie on one line, the line of action, parallel to the
  upstream span: ``y_e(P_k^pin) = h``.
* ``E16`` -- initialisation condition: the 6th element is tangential to the
  contact circle, ``theta_6 = 0``.  (It replaces eq. (1) for the unmodelled joint
  behind element 6.)

The angle equations E3 and E16 are multiplied by the pitch so that every
residual is a length [m]; the residual norm reported by each solve is the
Euclidean norm of this vector.  The square system is solved by nonlinear least
squares (``scipy.optimize.least_squares``, Levenberg-Marquardt) with its
analytic Jacobian, starting from the previous rotation step.

The system is the thesis's; its listing (Appendix 1) is truncated after the 11th
equation and contains hand-tuned constants (``t(1) = ... - 0.04438``), so it was
formulated from the text and assumptions, not translated.

Entrance events
---------------
Elements 1 and 2 always sit in the periodic wrap pose (:func:`wrap_pose`).  As
the pulley turns, element 3's pin approaches the circle and *impacts* when
``|Q_3| = R`` (found by root finding on ``alpha_2``).  At that moment joint 2 has
turned by exactly ``gamma`` and element 3 has the wrap pose, so the model is
consistent: element 3 becomes the new element 2.  One period of the entrance is
therefore one angular pitch ``gamma`` of pulley rotation, from
``alpha_2 = alpha_2* + gamma`` (element 2 has just landed) to ``alpha_2*`` (element 3
lands), which is the sweep solved by :func:`entrance_sweep`.

Outputs (thesis Fig. 9):

* impact point ``Q_3(alpha_2*)`` and ``dh = R - y_e(impact)`` -- the ``y_e`` distance of
  the pin-to-pulley impact below the tangent line (>= 0 on the circle);
* angle of incidence -- the angle between the pin's path and the contact
  circle's tangent at the impact point (0 = tangential entry, conjugate action),
  from the path derivative ``dQ_3/dpsi`` by implicit differentiation of the system;
* the peak-to-peak ``y_e`` displacement of element 5 over the period (Fig. 15), taken at
  its rear inter-element contact point -- the quantity the listing records per
  element as ``tomout(k)``; for a free element it rides on the line of action, so it
  measures the transverse motion of the span.  The same amplitude of element 5's
  pin-to-pulley point ``Q_5`` (which adds the element's rotation times the lever
  ``A_bc - A_b``) is reported alongside.

Modules
-------
:mod:`.geometry` (element points, wrappable radii), :mod:`.equations` (the 16 equations and the joint
kinematics), :mod:`.solver` (wrap pose, one entrance position, the free span alone) and :mod:`.sweep`
(one period of the entrance, impact, incidence, element-5 amplitude, design sweeps).  Every name is
importable from here as before the split.
"""
from __future__ import annotations

from .equations import (N_ELEMENTS, N_UNKNOWNS, _apply, _apply_d, _circle_point, _circle_tangent, _joint,  # noqa: F401
                        _unpack, entrance_residuals)
from .geometry import (WRAP_RADIUS_XTOL_M, ElementGeometry, StaticArgumentError, check_base_radius,  # noqa: F401
                       element_geometry, max_wrap_radius_m, pinned_static_geometry)
from .solver import (CONVERGED_RESIDUAL_M, ENTRANCE_MAX_NFEV, LSQ_TOL, MAX_WRAP_JOINT_ROTATION_RAD,  # noqa: F401
                     N_SPAN_UNKNOWNS, SPAN_MAX_NFEV, WRAP_GUESS_PITCHES, WRAP_MAX_NFEV, EntranceSolve, SpanSolve,
                     WrapPose, initial_guess, solve_entrance, solve_free_span, wrap_pose)
from .sweep import (CLEARANCE_TOL_M, DEFAULT_ROTATION_STEPS, IMPACT_ANGLE_XTOL_RAD, IMPACT_SCAN_PITCHES,  # noqa: F401
                    IMPACT_SCAN_STEPS_PER_PITCH, RADIUS_RANGE_REL_TOL, EntranceSweep, check_radii, design_sweep,
                    entrance_sweep, incidence_angle, pin_path, radius_range)

__all__ = [
    "N_ELEMENTS", "N_UNKNOWNS", "CONVERGED_RESIDUAL_M", "IMPACT_ANGLE_XTOL_RAD", "IMPACT_SCAN_PITCHES",
    "IMPACT_SCAN_STEPS_PER_PITCH", "CLEARANCE_TOL_M", "MAX_WRAP_JOINT_ROTATION_RAD", "DEFAULT_ROTATION_STEPS",
    "StaticArgumentError", "ElementGeometry", "pinned_static_geometry", "element_geometry", "check_base_radius",
    "max_wrap_radius_m", "entrance_residuals", "WrapPose", "EntranceSolve", "SpanSolve", "wrap_pose",
    "initial_guess", "solve_entrance", "solve_free_span", "EntranceSweep", "incidence_angle", "entrance_sweep",
    "radius_range", "check_radii", "design_sweep", "pin_path",
]
