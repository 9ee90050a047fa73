"""Plant steps per control period: the one rule of ``sim_node``, the SIL run (``cvt_sim.sil``) and the FMU.

A module of its own with no imports of the compiled core, so that a node can read it before it loads the kernel.
"""
from __future__ import annotations

import math

STEP_HEADROOM = 0.05           # auto dt: at most 0.95 x the settled state's limit, room for the stiffer contacts of
                               # higher clamp pressures (the mock TCU's 10x lowers the limit by 3 %, measured)


def steps_per_period(period: float, dt_limit: float, dt_requested: float = 0.0) -> int:
    """Plant steps per period ``period`` [s]; the plant step is then ``period / n``.

    ``dt_requested`` [s] if > 0, else within ``(1 - STEP_HEADROOM)`` of ``dt_limit`` [s] (the simulator's own
    step: the stability limit, or the configuration's dt).
    """
    dt = dt_requested if dt_requested > 0 else dt_limit * (1.0 - STEP_HEADROOM)
    return max(1, math.ceil(period / dt * (1 - 1e-12)))
