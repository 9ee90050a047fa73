"""Clamping rules of a controlled transmission, shared by the mock TCU (``tcu_node``) and the
efficiency maps (``cvt-sim map``): one implementation, so the two cannot drift.

Pure functions of plain numbers: no ROS, no kernel. Everything drive-positive and SI.

The secondary clamp force is the usual torque-proportional rule of belt/chain CVT controllers:
the chain must transmit ``T_in / R_p`` of tangential force through ``2 μ`` faces of a V-groove
whose normal force per unit of axial clamp is ``1 / cos β``, so the least clamp that transmits
``T_in`` without gross slip is ``T_in cos β / (2 μ R_p)``, and the controller applies a safety
factor ``SF`` above it (typically 1.2–1.5).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .params import Config

DEFAULT_SAFETY_FACTOR = 1.3        # common production value for chain CVTs (1.2-1.5)
DEFAULT_MIN_CLAMP_FORCE_N = 2.0e3  # assumption: keeps the chain clamped at zero torque


def secondary_clamp_force_N(input_torque_Nm: float, primary_radius_m: float, mu: float,
                            half_angle_rad: float, safety_factor: float = DEFAULT_SAFETY_FACTOR,
                            min_force_N: float = DEFAULT_MIN_CLAMP_FORCE_N) -> float:
    """Secondary axial clamp force ``F_s = SF · |T_in| cos β / (2 μ R_p)``, floored at ``min_force_N``.

    Parameters
    ----------
    input_torque_Nm : torque on the primary pulley [N m] (sign ignored: clamping is symmetric)
    primary_radius_m : primary running radius R_p [m], > 0
    mu : friction coefficient used for the rule (the dynamic one: the conservative choice), > 0
    half_angle_rad : sheave half-angle β [rad]
    safety_factor : SF >= 1
    min_force_N : floor [N] >= 0
    """
    if not (primary_radius_m > 0 and mu > 0 and safety_factor >= 1.0 and min_force_N >= 0):
        raise ValueError(f"clamp rule needs R_p > 0, mu > 0, SF >= 1, floor >= 0; got R_p={primary_radius_m}, "
                         f"mu={mu}, SF={safety_factor}, floor={min_force_N}")
    f = safety_factor * abs(float(input_torque_Nm)) * math.cos(half_angle_rad) / (2.0 * mu * primary_radius_m)
    return max(f, float(min_force_N))


def pressure_for_force_Pa(force_N: float, piston_area_m2: float) -> float:
    """Clamp pressure [Pa] that gives an axial force ``force_N`` on a piston of ``piston_area_m2``."""
    if not piston_area_m2 > 0:
        raise ValueError(f"piston area must be > 0, got {piston_area_m2}")
    return float(force_N) / float(piston_area_m2)


@dataclass(frozen=True)
class ClampRule:
    """The secondary clamping rule bound to one configuration's geometry and friction."""

    mu: float
    half_angle_rad: float
    piston_area_secondary_m2: float
    piston_area_primary_m2: float
    safety_factor: float = DEFAULT_SAFETY_FACTOR
    min_force_N: float = DEFAULT_MIN_CLAMP_FORCE_N

    @classmethod
    def from_config(cls, cfg: Config, *, safety_factor: float = DEFAULT_SAFETY_FACTOR,
                    min_force_N: float = DEFAULT_MIN_CLAMP_FORCE_N) -> "ClampRule":
        return cls(mu=cfg.friction.mu_dynamic, half_angle_rad=cfg.pulleys.half_angle_rad,
                   piston_area_secondary_m2=cfg.sheaves.piston_area_secondary_m2,
                   piston_area_primary_m2=cfg.sheaves.piston_area_primary_m2,
                   safety_factor=safety_factor, min_force_N=min_force_N)

    def secondary_force_N(self, input_torque_Nm: float, primary_radius_m: float) -> float:
        return secondary_clamp_force_N(input_torque_Nm, primary_radius_m, self.mu, self.half_angle_rad,
                                       self.safety_factor, self.min_force_N)

    def secondary_pressure_Pa(self, input_torque_Nm: float, primary_radius_m: float) -> float:
        return pressure_for_force_Pa(self.secondary_force_N(input_torque_Nm, primary_radius_m),
                                     self.piston_area_secondary_m2)
