"""Small numeric helpers for the kernel."""
from __future__ import annotations

import math

from numba import njit

# LLVM fast-math flags for the kernel: FMA contraction, reassociation (vectorised sums),
# reciprocal approximation, no signed zeros.  NaN and Inf semantics are kept (no "nnan",
# "ninf"), so the divergence checks still see them; results stay bit-identical run to
# run on one machine (numba compiles for the host CPU, so not across CPUs anyway).
# Every function compiled with these flags also takes ``error_model="numpy"``: numba's default ("python")
# checks every float division's divisor for a ZeroDivisionError, a branch that also keeps a loop with a
# division from vectorising; with "numpy" a zero divisor gives inf or NaN, which the divergence check reports
# (tests/unit/test_kernel_util.py checks every kernel function for it).
FASTMATH = {"contract", "reassoc", "arcp", "nsz"}


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def norm2(x, y):
    """``sqrt(x^2 + y^2)``: the kernel's values are far from over/underflow, so skip hypot's scaling (4x faster)."""
    return math.sqrt(x * x + y * y)


# ---- rotations of every element: sin and cos in one vectorisable loop ---------------------------------
# libm's sin and cos are one call each per element (75 of each a step, ~1.3 us: a tenth of the step), and
# numba cannot vectorise them (its SIMD math library, SVML, needs an llvmlite build that PyPI does not ship).
# Below: the textbook scheme of fdlibm / Cephes -- quadrant k = round(x 2/pi), Cody-Waite reduction with a
# three-part pi/2 (each part 33 bits: k * part is exact for |k| < 2^20), fdlibm's minimax kernels on
# [-pi/4, pi/4] -- as one branch-free loop.  Plain IEEE arithmetic: no FMA contraction and no
# reassociation (which would fold the three-part reduction back into one inexact product), so the
# vectorised loop and the element-by-element one give the same bits (tests/unit/test_kernel_util.py, which
# also bounds the error against libm: 1 ulp of the result's magnitude class).  |x| > ROT_REDUCTION_MAX (and
# NaN) goes to libm.
ROT_REDUCTION_MAX = 1.0e5        # |theta| [rad] below which k < 2^17: the reduction stays exact
ROT_FASTMATH = {"nsz"}
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00     # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11     # next 33 bits
_PIO2_3 = 2.02226624871116645580e-21     # next 33 bits
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@njit(cache=True, fastmath=ROT_FASTMATH, inline="always")
def _cos_sin(x):
    """``(cos x, sin x)`` for ``|x| <= ROT_REDUCTION_MAX`` (inlined only into the loops below, which keep
    ``ROT_FASTMATH``: a kernel stage's flags would reassociate it)."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = x - k * _PIO2_1
    r = r - k * _PIO2_2
    r = r - k * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    # the quadrant k mod 4 in floating point (an integer conversion keeps LLVM from vectorising):
    # odd k swaps sin and cos; k mod 4 in {2, 3} negates sin, in {1, 2} negates cos
    h = 0.5 * k
    odd = h != math.floor(h)
    q4 = 0.25 * k
    f4 = q4 - math.floor(q4)                 # 0, 1/4, 1/2, 3/4 (exact)
    sv = c if odd else s
    cv = s if odd else c
    return (-cv if (f4 == 0.25 or f4 == 0.5) else cv), (-sv if f4 >= 0.5 else sv)


@njit(cache=True, fastmath=ROT_FASTMATH)
def _libm_rotations_of_large(y, offset, n, ws, col_cos, col_sin):
    for i in range(n):
        x = y[offset + i]
        if not (abs(x) <= ROT_REDUCTION_MAX):
            ws[i, col_cos] = math.cos(x)
            ws[i, col_sin] = math.sin(x)


@njit(cache=True, fastmath=ROT_FASTMATH)
def rotations(y, offset, n, ws, col_cos, col_sin, scratch):
    """``ws[i, col_cos], ws[i, col_sin] = cos, sin(y[offset + i])`` for ``i < n``.

    Vectorised: computed into ``scratch[:2 n]`` (contiguous; a strided store would keep the loop
    scalar), then copied into the workspace columns.  Same bits as :func:`rotations_strided`.
    """
    big = False
    for i in range(n):
        x = y[offset + i]
        big |= not (abs(x) <= ROT_REDUCTION_MAX)
        scratch[i], scratch[n + i] = _cos_sin(x)
    for i in range(n):
        ws[i, col_cos] = scratch[i]
        ws[i, col_sin] = scratch[n + i]
    if big:
        _libm_rotations_of_large(y, offset, n, ws, col_cos, col_sin)


@njit(cache=True, fastmath=ROT_FASTMATH)
def rotations_strided(y, offset, n, ws, col_cos, col_sin):
    """:func:`rotations` without a scratch array (element by element; the same bits)."""
    big = False
    for i in range(n):
        x = y[offset + i]
        big |= not (abs(x) <= ROT_REDUCTION_MAX)
        ws[i, col_cos], ws[i, col_sin] = _cos_sin(x)
    if big:
        _libm_rotations_of_large(y, offset, n, ws, col_cos, col_sin)
