"""Integrators as small objects declaring their order and stability limit (model-spec §7).

The compiled steppers live in ``kernel.step``; these objects are the front door
that names them, gives their linear stability bound and is what ``simulate`` takes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .kernel.step import METHOD_LINEAR_IMPLICIT, METHOD_RK4, METHOD_SEMI_IMPLICIT

RK4_IMAGINARY_AXIS_BOUND = 2.8284271247461903   # RK4 stability interval on the imaginary axis: 2 sqrt(2)


@dataclass(frozen=True)
class Integrator:
    name: str
    code: int
    order: int
    stages: int
    implicit_joints: bool = False       # joint forces solved implicitly: they do not limit the step

    def stable_h_omega(self, zeta: float) -> float:
        """Largest ``h * omega`` that is linearly stable for a mode of damping ratio ``zeta``."""
        raise NotImplementedError


@dataclass(frozen=True)
class RK4(Integrator):
    name: str = "rk4"
    code: int = METHOD_RK4
    order: int = 4
    stages: int = 4

    def stable_h_omega(self, zeta: float) -> float:
        # spec: dt <= 0.9 * 2.83 / omega_max (imaginary-axis bound, conservative for damped modes)
        return RK4_IMAGINARY_AXIS_BOUND


@dataclass(frozen=True)
class SemiImplicitEuler(Integrator):
    name: str = "semi_implicit"
    code: int = METHOD_SEMI_IMPLICIT
    order: int = 1
    stages: int = 1

    def stable_h_omega(self, zeta: float) -> float:
        # kick-drift with explicit velocity damping: h omega <= 2 (sqrt(1 + zeta^2) - zeta)
        z = min(max(zeta, 0.0), 1.0)
        return 2.0 * (math.sqrt(1.0 + z * z) - z)


@dataclass(frozen=True)
class LinearImplicitEuler(SemiImplicitEuler):
    """Semi-implicit Euler with the joint spring-dampers linearly implicit (``kernel.step``).

    The joint modes are unconditionally stable, so the step limit comes from the
    explicit part only (contact, friction, sheaves, pulleys): ``implicit_joints`` tells
    ``steplimit`` to leave the joint forces out of the Jacobian.
    """

    name: str = "linear_implicit"
    code: int = METHOD_LINEAR_IMPLICIT
    implicit_joints: bool = True


INTEGRATORS = {"rk4": RK4(), "semi_implicit": SemiImplicitEuler(), "linear_implicit": LinearImplicitEuler()}


def get_integrator(name: str) -> Integrator:
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; choose one of {', '.join(INTEGRATORS)}") from None
