"""The kernel's own numerics (``cvt_sim.kernel.util``) and its compiled-code cache (``cvt_sim.kernel``).

``rotations`` replaces libm's sin and cos for the elements' rotations (vectorised); it must stay within
round-off of libm, give the same bits as its element-by-element twin (the force evaluation computes the
rotations with that one when no step left them, so a chunked run must see the same values as an
unchunked one), and pass NaN and large angles through libm.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import cvt_sim
from cvt_sim import kernel
from cvt_sim.kernel.util import ROT_REDUCTION_MAX, rotations, rotations_strided

# fdlibm's kernels are accurate to < 1 ulp of the result; the result lies in [-1, 1], where one ulp is at
# most 2^-53 for |v| < 1 and libm's own error is < 1 ulp too: two ulps of 1.0's lower half
ROT_ABS_TOL = 2.0 ** -52
ANGLE_RANGES = [(-1.0, 1.0), (-1e3, 1e3), (-ROT_REDUCTION_MAX, ROT_REDUCTION_MAX), (-1e9, 1e9)]


@pytest.mark.parametrize("lo,hi", ANGLE_RANGES)
def test_rotations_match_libm_within_round_off(lo, hi):
    x = np.random.default_rng(7).uniform(lo, hi, 50_000)
    x[:4] = [0.0, -0.0, math.pi / 4, 3 * math.pi / 2]
    ws = np.zeros((x.size, 3))
    rotations(x, 0, x.size, ws, 2, 0, np.zeros(2 * x.size))
    c = np.array([math.cos(v) for v in x])
    s = np.array([math.sin(v) for v in x])
    assert np.abs(ws[:, 2] - c).max() <= ROT_ABS_TOL, "cos off libm by more than round-off"
    assert np.abs(ws[:, 0] - s).max() <= ROT_ABS_TOL, "sin off libm by more than round-off"
    assert np.all(ws[:, 1] == 0.0), "a column that is not the rotations' was written"


def test_rotations_vectorised_and_strided_give_the_same_bits():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-2e5, 2e5, 3000), [np.nan, np.inf, -np.inf, 1e300]])
    y = np.concatenate([[9.0, 9.0], x])           # an offset into the state, as the kernel's theta block
    a = np.zeros((x.size, 6))
    b = np.zeros((x.size, 6))
    rotations(y, 2, x.size, a, 4, 5, np.zeros(2 * x.size))
    rotations_strided(y, 2, x.size, b, 4, 5)
    assert np.array_equal(a, b, equal_nan=True), "the vectorised loop and the element-by-element one differ"
    big = ~(np.abs(x) <= ROT_REDUCTION_MAX)
    finite_big = big & np.isfinite(x)
    assert np.array_equal(a[finite_big, 4], [math.cos(v) for v in x[finite_big]]), "large angles: not libm's"
    assert np.isnan(a[~np.isfinite(x)][:, 4:]).all(), "NaN or an infinite angle gave a number"


def test_numba_cache_is_named_by_the_compiled_sources(monkeypatch, tmp_path):
    from numba.core import config
    assert config.CACHE_DIR.endswith(kernel.jit_source_digest()), config.CACHE_DIR
    # every module of the package with cached compiled functions is in the digest: a module left out
    # could change and leave the kernels compiled from it stale in the cache
    root = Path(cvt_sim.__file__).resolve().parent
    jit = {p.resolve() for p in root.rglob("*.py") if re.search(r"^@njit\(.*cache=True", p.read_text(), re.M)}
    assert jit <= {p.resolve() for p in kernel.JIT_SOURCES}, sorted(map(str, jit - set(kernel.JIT_SOURCES)))
    # and an edit of any of them names another directory
    f = tmp_path / "stages.py"
    f.write_text("x = 1\n")
    monkeypatch.setattr(kernel, "JIT_SOURCES", (f,))
    before = kernel.jit_source_digest()
    f.write_text("x = 2\n")
    assert kernel.jit_source_digest() != before


def _without_numpy_error_model(dispatchers):
    """Names of the dispatchers compiled with the kernel's FASTMATH flags but numba's default error model."""
    from cvt_sim.kernel.util import FASTMATH
    return sorted(name for name, d in dispatchers
                  if set(d.targetoptions.get("fastmath") or ()) == FASTMATH
                  and d.targetoptions.get("error_model") != "numpy")


def _kernel_dispatchers():
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import cvt_sim.geometry
    modules = [importlib.import_module(f"cvt_sim.kernel.{m.name}") for m in pkgutil.iter_modules(kernel.__path__)]
    return [(f"{mod.__name__}.{name}", obj) for mod in [*modules, cvt_sim.geometry] for name, obj in vars(mod).items()
            if isinstance(obj, CPUDispatcher) and obj.__module__ == mod.__name__]


def test_every_fast_math_kernel_function_takes_the_numpy_error_model():
    """numba's default error model puts a ZeroDivisionError branch on every division (and keeps a loop with a
    division from vectorising); the kernel's functions take ``error_model="numpy"`` (``kernel.util``)."""
    found = _kernel_dispatchers()
    assert len(found) > 50, "the kernel's compiled functions were not found"
    assert _without_numpy_error_model(found) == []
    from numba import njit

    from cvt_sim.kernel.util import FASTMATH

    @njit(fastmath=FASTMATH)
    def reciprocal(x):
        return 1.0 / x
    assert _without_numpy_error_model([("reciprocal", reciprocal)]) == ["reciprocal"], "the check sees nothing"
