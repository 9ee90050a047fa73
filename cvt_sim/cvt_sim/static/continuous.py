"""Continuous static chain model: the involute contact surface from the law of conjugate action.

Thesis section "Continuous Static Chain Model" / "Involute Contact Surface
Derivation" (Fig. 6).  The chain span is one rigid body whose element axes are
parallel to the line of action; the element engaged with the pulley has turned
by ``theta`` relative to the span.  The contact point on its pin, written
``(x, y)`` in the body frame of that element relative to the start of the
contact surface (the point that touches in the straight chain), must satisfy
the two conditions of conjugate action:

1. colinearity along the line of action -- the ``y_e`` position of the contact
   point does not change as the element turns::

       Rb = (Rb + y) cos(theta) + x sin(theta)

2. constant chain speed -- the span advances by the arc ``Rb theta`` rolled by
   the engaged element::

       Rb theta = (Rb + y) sin(theta) - x cos(theta)

Both are linear in ``(x, y)``; their solution is the involute of the circle of
radius ``Rb`` (Khiralla 1976)::

    x = Rb (sin(theta) - theta cos(theta)),   y = Rb (cos(theta) + theta sin(theta) - 1)

The thesis prints ``y = Rb (cos + theta sin)``: that is measured from the centre
of the base circle; the conditions as written hold with ``y`` measured from the
start of the involute, which is the convention here (and in
:mod:`cvt_sim.geometry`).  The strip of the element behind is flat; the
contact point moves along it by the involute's arc length ``Rb theta^2 / 2``.

In the discrete model the pin offset is ``a(phi) = (-x(phi), y(phi))`` in the
body frame of the element ahead (its ``x_b`` points in the direction of travel,
while the thesis's ``x`` of Fig. 6 points upstream) and the strip offset is
``b(phi) = (0, Rb phi^2 / 2)`` (model-spec §2).
"""
from __future__ import annotations

import numpy as np

from ..geometry import conjugate_action_residuals, involute_profile

__all__ = [
    "involute_profile",
    "conjugate_action_residuals",
    "profile_from_conjugate_action",
    "involute_arc_length",
    "line_of_action_point",
]


def profile_from_conjugate_action(theta: np.ndarray, rb_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Solve the two conditions of conjugate action for the contact point ``(x, y)``.

    The conditions are written as the linear system (one 2x2 system per angle)::

        [ sin t   cos t ] [x]   [ Rb - Rb cos t    ]
        [-cos t   sin t ] [y] = [ Rb t - Rb sin t  ]

    and solved numerically, so that the closed form :func:`involute_profile` can
    be checked against the conditions themselves rather than against itself.

    Parameters
    ----------
    theta : array_like
        Rotation of the engaged element relative to the span [rad], any shape.
    rb_m : float
        Involute base radius ``Rb`` [m].

    Returns
    -------
    x, y : ndarray
        Contact point [m], same shape as ``theta``; ``y`` from the start of the involute.
    """
    t = np.atleast_1d(np.asarray(theta, dtype=float))
    s, c = np.sin(t), np.cos(t)
    m = np.empty(t.shape + (2, 2))
    m[..., 0, 0], m[..., 0, 1] = s, c
    m[..., 1, 0], m[..., 1, 1] = -c, s
    rhs = np.stack([rb_m - rb_m * c, rb_m * t - rb_m * s], axis=-1)[..., None]
    xy = np.linalg.solve(m, rhs)[..., 0]
    shape = np.shape(theta)
    return xy[..., 0].reshape(shape), xy[..., 1].reshape(shape)


def involute_arc_length(theta: np.ndarray, rb_m: float) -> np.ndarray:
    """Arc length of the involute from its start to angle ``theta``: ``Rb theta^2 / 2`` [m].

    This is the distance the contact point travels along the flat strip of the
    element behind (thesis eq. 2, the ``1/2 Rb (dtheta_r)`` term, model-spec §2).
    """
    t = np.asarray(theta, dtype=float)
    return 0.5 * rb_m * t * t


def line_of_action_point(theta: np.ndarray, rb_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact point in the frame of the span, relative to the base-circle centre.

    Returns ``(s, h)``: the position along the line of action and the height of
    the contact point above the base-circle centre [m].  Conjugate action means
    ``h = Rb`` for every ``theta`` (condition 1) and ``s = Rb theta`` (condition 2).
    The contact point ``(x, y)`` is rotated from the engaged element's frame into
    the span's frame, the frames differing by ``theta``.
    """
    t = np.asarray(theta, dtype=float)
    x, y = involute_profile(t, rb_m)
    return (rb_m + y) * np.sin(t) - x * np.cos(t), (rb_m + y) * np.cos(t) + x * np.sin(t)
