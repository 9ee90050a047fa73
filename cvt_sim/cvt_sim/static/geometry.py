"""Element geometry of the discrete static model: the points of each element and the radii it can wrap.

Part of :mod:`cvt_sim.static.discrete` (the model's description is there).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.optimize import brentq

# the largest radius the chain can wrap, to 1e-12 m: round-off on a 0.1 m radius, far below any radius studied
WRAP_RADIUS_XTOL_M = 1e-12


class StaticArgumentError(ValueError):
    """A static-model argument that cannot be used (radius, base radius, step count, ...).

    The message names the argument, so that the CLI can print it as it is.
    """


@dataclass(frozen=True)
class ElementGeometry:
    """Element points used by the static model (body frame, model-spec §2) [m].

    Attributes
    ----------
    rear_contact_m : tuple of float
        ``A_b``, rear inter-element contact (start of the involute on the pin).
    front_contact_m : tuple of float
        ``B_b``, front inter-element contact (strip).
    pulley_contact_m : tuple of float
        ``A_bc``, pin-to-pulley contact point.
    base_radius_m : float
        Involute base radius ``Rb`` (0 = pinned chain).
    label : str
        Human-readable name for reports and legends.
    """

    rear_contact_m: tuple[float, float]
    front_contact_m: tuple[float, float]
    pulley_contact_m: tuple[float, float]
    base_radius_m: float
    label: str = ""

    @property
    def pitch_m(self) -> float:
        """Distance ``|B_b - A_b|`` of the straight chain [m]."""
        return float(math.hypot(self.front_contact_m[0] - self.rear_contact_m[0],
                                self.front_contact_m[1] - self.rear_contact_m[1]))

    @property
    def is_pinned(self) -> bool:
        return self.base_radius_m == 0.0


def pinned_static_geometry(pitch_m: float) -> ElementGeometry:
    """The thesis's static pinned chain: ``A_b = A_bc = (-p/2, 0)``, ``B_b = (p/2, 0)``, ``Rb = 0``.

    Model-spec §2 (last column) and the ``if Rb == 0`` branch of the Appendix 1
    listing; 9.33 mm pitch gives (+-4.665, 0) mm.
    """
    if not (math.isfinite(pitch_m) and pitch_m > 0.0):
        raise StaticArgumentError(f"pitch: must be a positive length in metres, got {pitch_m!r}")
    half = 0.5 * pitch_m
    return ElementGeometry((-half, 0.0), (half, 0.0), (-half, 0.0), 0.0, label="pinned")


def element_geometry(cfg, rb_m: float, pinned: str = "static") -> ElementGeometry:
    """Element geometry of a chain with base radius ``rb_m`` built from a :class:`~cvt_sim.params.Config`.

    Parameters
    ----------
    cfg : cvt_sim.params.Config
        Parameter set; its ``chain`` section supplies ``A_b``, ``B_b``, ``A_bc`` and the pitch.
    rb_m : float
        Involute base radius [m]; 0 is the pinned chain.
    pinned : {"static", "config"}
        Geometry of the pinned chain: ``"static"`` (default) is the thesis's static
        pinned geometry (:func:`pinned_static_geometry`, used for V7); ``"config"``
        keeps the configuration's points with ``Rb = 0`` (the dynamic model's
        pinned chain, thesis footnote 2).
    """
    rb = check_base_radius(rb_m)
    if rb == 0.0 and pinned == "static":
        return pinned_static_geometry(cfg.chain.pitch_m)
    if pinned not in ("static", "config"):
        raise StaticArgumentError(f"pinned: expected 'static' or 'config', got {pinned!r}")
    ch = cfg.chain
    label = "pinned" if rb == 0.0 else f"involute Rb = {rb * 1e3:.4g} mm"
    return ElementGeometry(tuple(map(float, ch.rear_contact_m)), tuple(map(float, ch.front_contact_m)),
                           tuple(map(float, ch.pulley_contact_m)), rb, label=label)


def check_base_radius(rb_m: float) -> float:
    """Return ``rb_m`` as a float or raise :class:`StaticArgumentError` (negative, non-finite)."""
    try:
        rb = float(rb_m)
    except (TypeError, ValueError):
        raise StaticArgumentError(f"--rb: {rb_m!r} is not a number (base radius in metres)") from None
    if not math.isfinite(rb) or rb < 0.0:
        raise StaticArgumentError(f"--rb: base radius must be a finite length >= 0 m (0 = pinned), got {rb_m!r}")
    return rb


def max_wrap_radius_m(n_elements: int, pitch_m: float, centre_distance_m: float) -> float:
    """Largest contact radius the chain can wrap on one pulley of the variator [m].

    The chain of ``n_elements * pitch_m`` must reach around this pulley and the
    other one at ``centre_distance_m``; even with the other pulley shrunk to a
    point the open-belt length ``2 sqrt(c^2 - R^2) + pi R + 2 R asin(R / c)``,
    which grows with ``R``, may not exceed the chain length, and ``R < c``.  (Pitch
    line approximation; the static model itself looks at one pulley only.)
    """
    length = n_elements * pitch_m
    c = centre_distance_m

    def excess(r: float) -> float:
        return 2.0 * math.sqrt(max(c * c - r * r, 0.0)) + math.pi * r + 2.0 * r * math.asin(min(r / c, 1.0)) - length

    if excess(c) <= 0.0:
        return c
    if excess(0.0) > 0.0:
        return 0.0
    return float(brentq(excess, 0.0, c, xtol=WRAP_RADIUS_XTOL_M))
