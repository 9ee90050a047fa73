"""Step-size limit from the linearised dynamics at a state (model-spec §7).

The Jacobian ``A = d f / d y`` of the first-order system (elements, pulleys,
sheaves, friction anchors; friction modes frozen) is built by central
differences of the compiled ``deriv`` and its eigenvalues ``lambda_k`` give, for
each mode, ``omega_k = |lambda_k|`` and ``zeta_k = -Re(lambda_k) / omega_k``.  The
limit is ``safety * min_k h_omega(zeta_k) / omega_k`` with the integrator's
linear stability bound -- RK4 ``2.83``, semi-implicit Euler ``2(sqrt(1+zeta^2)-zeta)``.
This covers the joints, the contact tangent stiffness at the actual load, the
friction stiffness or stick gain and the sheaves in one computation.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .integrators import INTEGRATORS, ZETA_RANGE
from .kernel import layout as L
from .kernel.assembly import deriv_jacobian
from .model import ChainModel, ChainState, Inputs

FD_STEP_COORD = 1e-9      # m or rad: far below contact approaches (um) yet well above round-off
FD_STEP_RATE = 1e-6       # m/s or rad/s
FD_STEP_PRESSURE = 1.0    # Pa: 1e-6 of a working clamp pressure, far below the orifice law's 5e4 Pa linear zone
OMEGA_FLOOR = 1.0         # rad/s: slower modes never limit the step
H_FLOOR_GRID = 21         # damping ratios on which each integrator's least stable h omega is taken (0, 0.05, ...)
H_FLOOR_MARGIN = 0.9      # ... times this: the bounds move by < 0.05 between those ratios (RK4 2.62-2.83; the
                          # kick-drift bounds fall monotonically to their value at zeta = 1, a grid point)


@dataclass(frozen=True)
class StepLimit:
    omega_max_rad_per_s: float
    zeta_at_max: float
    dt_limit_s: dict[str, float]          # per integrator, safety factor applied
    safety: float

    def check(self, method: str, dt: float, where: str = "integrator.dt") -> None:
        lim = self.dt_limit_s[method]
        if dt > lim:
            raise StepTooLargeError(
                f"{where}: dt = {dt:.4g} s exceeds the {method} stability limit {lim:.4g} s "
                f"(omega_max = {self.omega_max_rad_per_s:.4g} rad/s, safety {self.safety})")

    def as_dict(self) -> dict:
        return {"omega_max_rad_per_s": self.omega_max_rad_per_s, "zeta_at_max": self.zeta_at_max,
                "dt_limit_s": dict(self.dt_limit_s), "safety": self.safety}


class StepTooLargeError(ValueError):
    """The requested step exceeds the computed stability limit."""


def jacobian(model: ChainModel, state: ChainState, inputs: Inputs) -> np.ndarray:
    """Central-difference Jacobian of the state derivative (energy accumulators excluded; the clamp
    hydraulics' valve and cylinder pressures included after the mechanical states)."""
    n = model.n
    o = L.state_offsets(n)
    idx = np.r_[np.arange(o["acc"]), np.arange(o["hyd"], o["hyd"] + L.NHYD)]
    ny = idx.size
    y0 = state.y.copy()
    dy_p = np.zeros(state.y.size)
    dy_m = np.zeros(state.y.size)
    el = np.zeros((n, L.NEL))
    gl = np.zeros(L.NG)
    ws = np.zeros((n, L.NWS))
    step = np.full(state.y.size, FD_STEP_COORD)
    step[3 * n:6 * n] = FD_STEP_RATE
    step[o["pulley_rate"]:o["pulley_rate"] + 2] = FD_STEP_RATE
    step[o["sheave_rate"]:o["sheave_rate"] + 2] = FD_STEP_RATE
    step[o["hyd"]:o["hyd"] + L.NHYD] = FD_STEP_PRESSURE
    jac = np.zeros((ny, ny))
    deriv_jacobian(model.p, model.ip, model.free, model.ext, y0, state.mode, inputs.u, idx.astype(np.int64), step,
                   jac, dy_p, dy_m, el, gl, ws)
    return jac


def step_limit(model: ChainModel, state: ChainState, inputs: Inputs, safety: float | None = None,
               methods: tuple[str, ...] | None = None) -> StepLimit:
    """Stability limits of every integrator at ``state`` (or only of ``methods``).

    Each family of integrators (explicit, implicit joints, implicit joints and stick springs) needs its
    own Jacobian and eigenvalues (about 0.4 s each for 75 elements); ``methods`` computes only the
    families they need. ``omega_max`` is the fastest mode of the explicit system when that is computed,
    else of the first family computed.
    """
    safety = model.config.integrator.step_safety if safety is None else safety
    names = list(INTEGRATORS) if methods is None else list(methods)
    for m in names:
        if m not in INTEGRATORS:
            raise ValueError(f"unknown integrator {m!r}; known: {', '.join(INTEGRATORS)}")
    spectra = {}
    for name in names:
        integ = INTEGRATORS[name]
        key = (integ.implicit_joints, integ.implicit_stick)
        if key in spectra:
            continue
        # forces taken implicitly do not limit the step: leave them out of the Jacobian
        over = {}
        if integ.implicit_joints:
            over.update(K=0.0, C=0.0)
        if integ.implicit_stick:
            over.update(KT=0.0, CT=0.0)
        spectra[key] = _spectrum(jacobian(model.fixture(**over) if over else model, state, inputs))
    limits = {}
    for name in names:
        integ = INTEGRATORS[name]
        om, zeta = spectra[(integ.implicit_joints, integ.implicit_stick)]
        limits[name] = float(safety * _min_h(integ, om, zeta))
    om, zeta = spectra.get((False, False), next(iter(spectra.values())))
    k = int(np.argmax(om)) if om.size else 0
    return StepLimit(float(om.max()) if om.size else 0.0, float(zeta[k]) if om.size else 0.0, limits, safety)


def _min_h(integ, om: np.ndarray, zeta: np.ndarray) -> float:
    """``min_k h(zeta_k) / omega_k``, fastest modes first: a mode with ``floor / omega_k`` above the least
    so far cannot lower it (``floor`` is below ``h`` at every damping ratio), so only the few fastest
    modes need their bound (a search of ~10 ms each, a few hundred modes otherwise)."""
    floor = h_omega_floor(integ.name)
    best = float("inf")
    for k in np.argsort(-om, kind="stable"):
        if floor / om[k] >= best:
            break
        best = min(best, integ.stable_h_omega(float(zeta[k])) / float(om[k]))
    return best


@lru_cache(maxsize=None)
def h_omega_floor(name: str) -> float:
    """A lower bound of integrator ``name``'s ``stable_h_omega`` over every damping ratio: its least value on
    ``H_FLOOR_GRID`` ratios across ``ZETA_RANGE``, times ``H_FLOOR_MARGIN``."""
    integ = INTEGRATORS[name]
    return H_FLOOR_MARGIN * min(integ.stable_h_omega(float(z)) for z in np.linspace(*ZETA_RANGE, H_FLOOR_GRID))


@lru_cache(maxsize=None)
def _blas_controller():
    """One ``threadpoolctl.ThreadpoolController`` per process: finding the loaded BLAS libraries takes ~8 ms
    (``threadpool_limits`` does it on every call), limiting through the found ones 0.1 ms."""
    from threadpoolctl import ThreadpoolController
    return ThreadpoolController()


def _spectrum(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # One BLAS thread: the eigenvalues' last bits depend on the thread count, so a process with one
    # (OPENBLAS_NUM_THREADS=1, which a Dask LocalCluster leaves in its parent's environment, or one CPU) settled
    # to other bits than one with two; now the same inputs give the same limit, settled state and dt whatever
    # the BLAS threads (tests/unit/test_steplimit.py)
    with _blas_controller().limit(limits=1, user_api="blas"):
        lam = eigvals(jac)
    om = np.abs(lam)
    keep = om > OMEGA_FLOOR
    lam, om = lam[keep], om[keep]
    return om, np.clip(-lam.real / om, 0.0, 1.0)


def eigvals(jac: np.ndarray) -> np.ndarray:
    """The eigenvalues of a real square matrix, by LAPACK ``dgeev`` without holding the GIL.

    The plant runs the solve on a worker thread beside its stepping loop.  numpy's ``eigvals`` releases the
    GIL; scipy's (an f2py wrapper) holds it for the whole solve: measured on the 2-core development VM, the
    stepping loop stood still 40-180 ms at each recheck (once a wall second while the controller moves the
    pressures), and the main job re-anchored its clock 8 times in 18 s.  On one BLAS thread numpy gives the
    same bits as scipy did on the chain's Jacobians (checked on the physical set's)."""
    return np.linalg.eigvals(jac)
