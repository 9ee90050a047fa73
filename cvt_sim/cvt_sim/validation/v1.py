"""V1: natural period of one chain element between two fixed neighbours (thesis "Chain model validation", Fig. 20).

Set-up (validation-targets.md V1): a three-element open chain built with
``ChainModel.fixture`` from the thesis set -- elements 0 and 2 held fixed
(``free = [0, 1, 0]``), pin contact off, pinned joints ``Rb = 0``, no joint
damping, contact points ``A_b = (-C, 0)``, ``B_b = (C, 0)``.  The neighbours sit at
``x = -2C`` and ``x = +2C`` so that every joint is at rest length when the middle
element is at the origin.  The middle element starts displaced by
``(x0, y0, theta0)`` at rest and is integrated with classical RK4.

Closed form (recomputed from the parameters).  With zero-free-length joints at
``+-C`` the translational force is exactly ``-2k r`` whatever the angle (the
lever-arm terms of the two joints cancel because ``a = -b``), and the moment is
exactly ``-2 k C^2 sin(theta)`` whatever the position, so x, y and theta decouple
*exactly*:

* x and y: ``tau = 2 pi sqrt(M / 2k)`` (linear);
* theta: a pendulum of small-amplitude period ``2 pi sqrt(I / (2 k C^2))``; its
  exact period at amplitude ``theta0`` is that times ``2 K(sin^2(theta0/2)) / pi``
  (complete elliptic integral of the first kind, parameter ``m``).  With
  ``I = M C^2`` (``inertia_ratio = 1``) and a small ``theta0`` all three periods are
  the thesis's ``tau``.

Periods are measured from the zero crossings of x(t), y(t) and theta(t)
(linear interpolation between steps), as the slope of crossing time against
crossing number.  Energy is ``E_kin + E_pot`` from the kernel's own outputs; the
check is the largest relative excursion over ``n_periods`` periods.

This module also holds the small helpers that the other case modules share
(base model, law switches, crossings, peak refinement, recording).
"""
from __future__ import annotations

import functools
import math
from typing import Callable

import numpy as np
from scipy.special import ellipk

from ..kernel import layout as L
from ..model import ChainModel, ChainState, Inputs
from ..params import load_config
from ..simulate import Simulator
from .base import Case, CaseParamError, Check

# --- tolerances (validation-targets.md V1) -----------------------------------
# Period: the thesis matched 2.56e-7 s to its 3 quoted digits; V1 asks <= 0.1 %.
# (RK4 at 200 steps per period has a phase error ~ (w h)^4 / 120 ~ 1e-8.)
PERIOD_TOL = 1e-3
# Energy: the thesis conserved it to 0.3 % over 10 oscillations; V1 asks <= 0.01 %
# over 10 periods with RK4 (its amplitude decay is ~ (w h)^6 / 144 per step).
ENERGY_TOL = 1e-4

BASE_CONFIG = "thesis_pinned"


# ============================================================================
# helpers shared by the case modules (V1-V6, conservation)
# ============================================================================
@functools.lru_cache(maxsize=None)
def base_model() -> ChainModel:
    """The project's thesis-set model; every fixture is a variant of it (same kernel)."""
    return ChainModel.from_config(load_config(BASE_CONFIG))


def with_laws(model: ChainModel, *, contact_law: int | None = None, friction_law: int | None = None,
              sheave_mode: int | None = None) -> ChainModel:
    """Copy of ``model`` with other contact / friction / sheave law codes (``kernel.layout``)."""
    return model.fixture(contact_law=contact_law, friction_law=friction_law, sheave_mode=sheave_mode)


def crossing_times(t: np.ndarray, f: np.ndarray, level: float = 0.0) -> np.ndarray:
    """Times where ``f`` crosses ``level`` (either direction), by linear interpolation between samples."""
    g = np.asarray(f, dtype=float) - level
    idx = np.nonzero((g[:-1] < 0.0) != (g[1:] < 0.0))[0]
    g0, g1 = g[idx], g[idx + 1]
    return t[idx] + (t[idx + 1] - t[idx]) * g0 / (g0 - g1)


def period_from_crossings(t: np.ndarray, f: np.ndarray) -> tuple[float, int]:
    """Mean period from zero crossings (least-squares slope of crossing time vs index, x 2)."""
    tc = crossing_times(t, f)
    if tc.size < 3:
        return math.nan, int(tc.size)
    k = np.arange(tc.size)
    slope = np.polyfit(k, tc, 1)[0]
    return 2.0 * float(slope), int(tc.size)


def parabolic_peak(t: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """Maximum of sampled ``f`` refined by the parabola through the largest sample and its neighbours."""
    i = int(np.argmax(f))
    if i == 0 or i == f.size - 1:
        return float(t[i]), float(f[i])
    f0, f1, f2 = float(f[i - 1]), float(f[i]), float(f[i + 1])
    den = f0 - 2.0 * f1 + f2
    if den >= 0.0:
        return float(t[i]), f1
    s = 0.5 * (f0 - f2) / den
    h = float(t[i + 1] - t[i])
    return float(t[i]) + s * h, f1 - 0.25 * (f0 - f2) * s


def record(sim: Simulator, n_steps: int, grab: Callable[[Simulator], tuple], every: int = 1
           ) -> tuple[np.ndarray, np.ndarray]:
    """Advance ``n_steps`` in chunks of ``every``; ``grab(sim)`` at the start and after each chunk.

    Returns ``(t, rows)`` with ``rows[k]`` the tuple grabbed at ``t[k]``.
    """
    ts = [sim.state.t]
    rows = [grab(sim)]
    done = 0
    while done < n_steps:
        k = min(every, n_steps - done)
        sim.advance(k)
        done += k
        ts.append(sim.state.t)
        rows.append(grab(sim))
    return np.asarray(ts), np.asarray(rows, dtype=float)


def energy(sim: Simulator) -> float:
    """Mechanical energy ``E_kin + E_pot`` at the simulator's state (kernel outputs)."""
    gl = sim.global_table
    return float(gl[L.G_E_KIN] + gl[L.G_E_POT])


# ============================================================================
# V1
# ============================================================================
def expected_periods(params: dict[str, float]) -> tuple[float, float]:
    """(translational, rotational) periods of the V1 fixture from ``params``."""
    m, k, c = params["mass_kg"], params["joint_stiffness_N_per_m"], params["half_pitch_m"]
    inertia = params["inertia_ratio"] * m * c * c
    tau_lin = 2.0 * math.pi * math.sqrt(m / (2.0 * k))
    tau_rot0 = 2.0 * math.pi * math.sqrt(inertia / (2.0 * k * c * c))
    th0 = abs(params["theta0_rad"])
    tau_rot = tau_rot0 * 2.0 * float(ellipk(math.sin(0.5 * th0) ** 2)) / math.pi
    return tau_lin, tau_rot


def fixture(params: dict[str, float]) -> tuple[ChainModel, ChainState]:
    """Model and initial state of V1 (also used by the convergence tests)."""
    m, k, c = params["mass_kg"], params["joint_stiffness_N_per_m"], params["half_pitch_m"]
    if min(m, k, c, params["inertia_ratio"]) <= 0.0:
        raise CaseParamError("V1: mass, stiffness, half pitch and inertia ratio must be positive")
    model = base_model().fixture(n=3, open_chain=True, contact=False, kinematic_pulleys=True,
                                 free=np.array([0, 1, 0]), M=m, I=params["inertia_ratio"] * m * c * c,
                                 K=k, C=0.0, RB=0.0, AX=-c, AY=0.0, BX=c, BY=0.0)
    st = ChainState(3)
    st.set_poses(np.array([[-2.0 * c, 0.0, 0.0],
                           [params["x0_m"], params["y0_m"], params["theta0_rad"]],
                           [2.0 * c, 0.0, 0.0]]))
    return model, st


def run(params: dict[str, float]) -> list[Check]:
    """Run V1 with ``params`` (SI) and return its checks."""
    tau_lin, tau_rot = expected_periods(params)
    spp = int(round(params["steps_per_period"]))
    if spp < 20:
        raise CaseParamError("V1: steps_per_period must be >= 20")
    dt = min(tau_lin, tau_rot) / spp
    model, st = fixture(params)
    sim = Simulator(model, st, Inputs(), "rk4", dt)
    n_steps = int(math.ceil(params["n_periods"] * max(tau_lin, tau_rot) / dt))
    oth = 2 * 3

    def grab(s: Simulator) -> tuple:
        y = s.state.y
        return y[1], y[3 + 1], y[oth + 1], energy(s)

    t, rows = record(sim, n_steps, grab)
    x, yy, th, e = rows.T
    checks = []
    for name, sig, exp in (("period_x", x, tau_lin), ("period_y", yy, tau_lin), ("period_theta", th, tau_rot)):
        per, ncross = period_from_crossings(t, sig)
        checks.append(Check(f"{name}_s", per, exp, PERIOD_TOL,
                            note=f"{ncross} zero crossings, linear interpolation; dt = {dt:.4g} s"))
    e0 = e[0]
    dev = float(np.max(np.abs(e - e0)) / e0)
    checks.append(Check("energy_rel_excursion", dev, 0.0, ENERGY_TOL, relative=False,
                        note=f"max |E - E0| / E0 over {params['n_periods']:g} periods (RK4), E0 = {e0:.4g} J"))
    return checks


CASE = Case(
    id="V1",
    title="Element natural period between two fixed neighbours (thesis Fig. 20)",
    defaults={
        "mass_kg": 0.01,                   # the thesis's 2.56e-7 s at 3e12 N/m implies M ~ 10 g
        "joint_stiffness_N_per_m": 3e12,   # thesis "linear inter-link compliance of 3e12 N/m"
        "half_pitch_m": 4.665e-3,          # C = p/2, static pinned geometry (model-spec §2)
        "inertia_ratio": 1.0,              # I = ratio * M C^2; 1 makes all three periods equal (thesis)
        "x0_m": 1.0e-6,                    # initial displacement of the middle element
        "y0_m": 2.0e-6,
        "theta0_rad": 1.0e-3,
        "steps_per_period": 200.0,         # RK4 steps per shortest period
        "n_periods": 10.0,                 # thesis: 10 oscillations
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run", "fixture", "expected_periods", "base_model", "with_laws", "crossing_times",
           "period_from_crossings", "parabolic_peak", "record", "energy"]
