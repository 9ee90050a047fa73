"""Shared fixtures: settled simulators are expensive-ish (wrap + settle + step limit), so cache them per session."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from cvt_sim.params import load_config
from cvt_sim.simulate import settle


@functools.lru_cache(maxsize=None)
def _settled(name: str):
    cfg = load_config(name)
    return cfg, settle(cfg).state


@pytest.fixture(scope="session")
def settled_physical():
    return _settled("physical_involute")


@pytest.fixture(scope="session")
def settled_thesis():
    return _settled("thesis_involute")


def _rk4_stability_bound(zeta: float) -> float:
    """Largest ``h omega`` on RK4's stability boundary along the ray of a mode with damping ratio zeta.

    Written from RK4's amplification polynomial ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` with a
    root finder, independently of the kernel's scan-and-bisect (``cvt_sim.integrators``).
    """
    import math

    from scipy.optimize import brentq
    d = complex(-zeta, math.sqrt(max(0.0, 1.0 - zeta * zeta)))

    def excess(x: float) -> float:
        z = x * d
        return abs(1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24) - 1.0
    return brentq(excess, 2.0, 3.5, xtol=1e-14)


@pytest.fixture(scope="session")
def rk4_bound():
    """``h omega`` at RK4's stability boundary for a damping ratio (2 sqrt 2 at zeta = 0)."""
    return _rk4_stability_bound


def _bit_equal(a, b) -> bool:
    """Bit for bit: same type, same values (NaN where NaN), same dtype and shape for arrays; dicts key by key."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and a.tobytes() == b.tobytes())
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_bit_equal(a[k], b[k]) for k in a)
    return type(a) is type(b) and (a == b or (a != a and b != b))


@pytest.fixture(scope="session")
def bit_equal():
    """The comparison the bit-identity tests use (outputs, records)."""
    return _bit_equal
