"""Small numeric helpers for the kernel."""
from __future__ import annotations

import math

from numba import njit

# LLVM fast-math flags for the kernel: FMA contraction, reassociation (vectorised sums),
# reciprocal approximation, no signed zeros.  NaN and Inf semantics are kept (no "nnan",
# "ninf"), so the divergence checks still see them; results stay bit-identical run to
# run on one machine (numba compiles for the host CPU, so not across CPUs anyway).
FASTMATH = {"contract", "reassoc", "arcp", "nsz"}


@njit(cache=True, fastmath=FASTMATH, inline="always")
def norm2(x, y):
    """``sqrt(x^2 + y^2)``: the kernel's values are far from over/underflow, so skip hypot's scaling (4x faster)."""
    return math.sqrt(x * x + y * y)
