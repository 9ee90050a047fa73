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

import numpy as np

from .integrators import INTEGRATORS
from .kernel import layout as L
from .kernel.assembly import deriv
from .model import ChainModel, ChainState, Inputs

FD_STEP_COORD = 1e-9      # m or rad: far below contact approaches (um) yet well above round-off
FD_STEP_RATE = 1e-6       # m/s or rad/s
FD_STEP_PRESSURE = 1.0    # Pa: 1e-6 of a working clamp pressure, far below the orifice law's 5e4 Pa linear zone
OMEGA_FLOOR = 1.0         # rad/s: slower modes never limit the step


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
    for col, a in enumerate(idx):
        h = step[a]
        yp = y0.copy()
        yp[a] += h
        deriv(model.p, model.ip, model.free, model.ext, yp, state.mode.copy(), inputs.u, False, dy_p, el, gl, ws)
        ym = y0.copy()
        ym[a] -= h
        deriv(model.p, model.ip, model.free, model.ext, ym, state.mode.copy(), inputs.u, False, dy_m, el, gl, ws)
        jac[:, col] = (dy_p[idx] - dy_m[idx]) / (2 * h)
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
        h = np.array([integ.stable_h_omega(float(z)) for z in zeta]) / om
        limits[name] = float(safety * h.min()) if h.size else float("inf")
    om, zeta = spectra.get((False, False), next(iter(spectra.values())))
    k = int(np.argmax(om)) if om.size else 0
    return StepLimit(float(om.max()) if om.size else 0.0, float(zeta[k]) if om.size else 0.0, limits, safety)


def _spectrum(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lam = np.linalg.eigvals(jac)
    om = np.abs(lam)
    keep = om > OMEGA_FLOOR
    lam, om = lam[keep], om[keep]
    return om, np.clip(-lam.real / om, 0.0, 1.0)
