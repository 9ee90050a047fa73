"""V2: first transverse mode of a pre-tensioned chain span (thesis Table 1, Fig. 21).

Set-up (validation-targets.md V2): ``N`` free pinned elements (``Rb = 0``) between
two fixed ones, an open chain of ``N + 2`` elements from ``ChainModel.fixture``,
pin contact off, no joint damping.  The contact points are the static pinned
geometry ``A_b = (-p/2, 0)``, ``B_b = (p/2, 0)`` so the pins lie on the line of
the CGs.  Pre-tension ``T``: the CGs are spaced ``p + T/k``, i.e. every joint is
stretched by ``T/k``.  Element mass ``M = rho p`` (thesis: rho = 1.081 kg/m at
275 N), physical inertia ``I = M (p^2 + h^2) / 12`` (``h`` the link height, as in
the physical parameter set) so rotations are not spuriously stiff (the listing's
1.195e-3 kg m^2 would freeze them).  Initial condition: a half-sine transverse
displacement of amplitude ``A`` of the pin line, each element on its chord
(CG on the sine, angle = slope), at rest; RK4 at ``dt_fraction`` of the kernel's
own RK4 step limit (``steplimit.step_limit`` at the pre-tensioned state).

Span length.  The free elements are rigid links pinned end to end; the two end
pins are the front pin of the first fixed element and the rear pin of the
last one, so the vibrating span is ``N`` links long: ``l = N p`` (not
``(N+1) p``, which would be the span between the fixed CGs).  The chain of rigid
links with ``I = M p^2/12`` is exactly a linear finite-element string with
consistent mass, whose first mode converges to the string's from above as
``(pi/N)^2``; the extra rotary inertia of ``h`` lowers it by about
``(h/p)^2 (pi/N)^2 / 24``.  Both are ~0.1-0.3 % at ``N = 18``.

Expected values (from ``params``):
* string: ``T1 = 2 l sqrt(rho / T)``, ``l = N p``, ``rho = M / p``;
* discrete: ``2 pi / omega_1`` with ``omega_1^2`` the lowest eigenvalue of
  ``K x = omega^2 M x``, where ``K`` is the Hessian of the joints' potential
  ``V = k/2 sum |s_j|^2`` (model-spec §3) about the pre-tensioned state, assembled
  here in closed form from the poses and the contact points -- not from the kernel,
  so a wrong force law moves the measured period and leaves this one where it is:
  ``K = k sum_j (J_j^T J_j + sum_c s_jc d2 s_jc / dq2)``, the second term being the
  tension (geometric) stiffness; for constant offsets ``d2 (R b) / d theta2 = -R b``.

Measured: period of the modal coordinate ``phi_1^T M u(t)`` (projection of the
free displacement on the first eigenvector) from its zero crossings.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import eigh

from ..kernel import layout as L
from ..model import ChainModel, ChainState, Inputs
from ..simulate import Simulator
from ..steplimit import step_limit
from .base import Case, CaseParamError, Check
from .v1 import base_model, period_from_crossings, record

# --- tolerances (validation-targets.md V2) -----------------------------------
# Against the continuous string: the thesis got 7.8-9.1 %; V2 asks <= 1 %.  The
# discrete-link (finite-element) and rotary-inertia corrections are ~0.3 % at N = 18.
STRING_TOL = 1e-2
# Against the discrete chain's linearised eigenvalue: the same system, so only
# integration and amplitude effects remain; V2 asks <= 0.5 %.
EIGEN_TOL = 5e-3
# The lowest mode must be transverse: share of its mass-weighted norm in the y DOF.
TRANSVERSE_SHARE_MIN = 0.9
SAMPLES_PER_PERIOD = 400        # recorded samples per period for the zero crossings


def _layout(params: dict[str, float]):
    n_free = int(round(params["n_free"]))
    if n_free < 2:
        raise CaseParamError("V2: n_free must be >= 2")
    p, rho, h = params["pitch_m"], params["linear_density_kg_per_m"], params["link_height_m"]
    tension, k = params["tension_N"], params["joint_stiffness_N_per_m"]
    if min(p, rho, tension, k) <= 0.0 or h < 0.0:
        raise CaseParamError("V2: pitch, density, tension and stiffness must be positive")
    m = rho * p
    inertia = m * (p * p + h * h) / 12.0
    return n_free, p, m, inertia, tension, k


def fixture(params: dict[str, float], amplitude: float) -> tuple[ChainModel, ChainState]:
    """Model and state: pre-tensioned span, pin line displaced by ``amplitude * sin``."""
    n_free, p, m, inertia, tension, k = _layout(params)
    n = n_free + 2
    free = np.ones(n, dtype=np.int64)
    free[0] = free[-1] = 0
    model = base_model().fixture(n=n, open_chain=True, contact=False, kinematic_pulleys=True, free=free,
                                 M=m, I=inertia, K=k, C=0.0, RB=0.0, AX=-0.5 * p, AY=0.0, BX=0.5 * p, BY=0.0)
    d = p + tension / k                       # CG spacing: every joint stretched by T/k
    span = (n - 1) * d - p                    # pin to pin, front pin of 0 .. rear pin of n-1
    i = np.arange(n)
    s = i * d - 0.5 * p                       # CG position along the span from the first pin
    xs = (i - 0.5 * (n - 1)) * d
    ys = amplitude * np.sin(math.pi * s / span)
    th = np.arctan(amplitude * math.pi / span * np.cos(math.pi * s / span))
    ys[[0, -1]] = 0.0
    th[[0, -1]] = 0.0
    st = ChainState(n)
    st.set_poses(np.column_stack([xs, ys, th]))
    return model, st


def joint_hessian(model: ChainModel, st: ChainState) -> np.ndarray:
    """Stiffness ``d2 V / dq2`` of the open chain's pinned joints (``Rb = 0``) at ``st``, over all (x, y, theta).

    Order of the coordinates: x of every element, then y, then theta (the state's order).
    """
    n = model.n
    p = model.p
    if p[L.P_RB] != 0.0:
        raise CaseParamError("V2: the closed-form span stiffness is for the pinned chain (Rb = 0)")
    k = p[L.P_K]
    a0 = np.array([p[L.P_AX], p[L.P_AY]])
    b0 = np.array([p[L.P_BX], p[L.P_BY]])
    pose = st.poses
    h = np.zeros((3 * n, 3 * n))
    for i in range(n - 1):
        l = i + 1

        def rot(t):
            return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])

        bw = rot(pose[i, 2]) @ b0
        aw = rot(pose[l, 2]) @ a0
        s = pose[l, :2] + aw - pose[i, :2] - bw
        idx = [i, n + i, 2 * n + i, l, n + l, 2 * n + l]
        jac = np.array([[-1.0, 0.0, bw[1], 1.0, 0.0, -aw[1]],
                        [0.0, -1.0, -bw[0], 0.0, 1.0, aw[0]]])
        blk = k * jac.T @ jac
        blk[2, 2] += k * float(s @ bw)
        blk[5, 5] -= k * float(s @ aw)
        h[np.ix_(idx, idx)] += blk
    return h


def first_mode(model: ChainModel, st: ChainState) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Lowest eigenpair of the closed-form joint stiffness (:func:`joint_hessian`) about ``st``.

    Returns ``(omega_1, M phi_1, qidx, transverse_share)``: ``phi_1`` over the free
    coordinates ``qidx`` (state indices of x, y, theta of the free elements), premultiplied
    by the mass so that ``(M phi_1) . u`` is the modal coordinate of a displacement ``u``.
    """
    n = model.n
    fr = np.nonzero(model.free)[0]
    qidx = np.concatenate([fr, n + fr, 2 * n + fr])
    mass = np.concatenate([np.full(fr.size, model.p[L.P_M]), np.full(fr.size, model.p[L.P_M]),
                           np.full(fr.size, model.p[L.P_I])])
    kmat = joint_hessian(model, st)[np.ix_(qidx, qidx)]
    w2, vec = eigh(kmat, np.diag(mass))
    j = int(np.argmax(w2 > 0.0))
    phi = vec[:, j]
    wy = np.sum(mass[fr.size:2 * fr.size] * phi[fr.size:2 * fr.size] ** 2) / np.sum(mass * phi ** 2)
    return math.sqrt(w2[j]), phi * mass, qidx, float(wy)


INTEGRATOR_CODES = {0: "rk4", 1: "semi_implicit", 2: "linear_implicit", 6: "linear_implicit_2d"}


def run(params: dict[str, float]) -> list[Check]:
    """Run V2 with ``params`` (SI) and return its checks."""
    n_free, p, m, _, tension, _ = _layout(params)
    rho = m / p
    length = n_free * p
    t_string = 2.0 * length * math.sqrt(rho / tension)

    model, st0 = fixture(params, 0.0)
    omega1, mphi, qidx, share = first_mode(model, st0)
    t_eig = 2.0 * math.pi / omega1
    lim = step_limit(model, st0, Inputs())
    frac = params["dt_fraction"]
    if not 0.0 < frac <= 1.0:
        raise CaseParamError("V2: dt_fraction must be in (0, 1]")
    code = int(params["integrator"])
    if code not in INTEGRATOR_CODES or code != params["integrator"]:
        raise CaseParamError(f"V2: integrator must be one of {INTEGRATOR_CODES}")
    method = INTEGRATOR_CODES[code]
    if params["dt_s"] > 0.0:
        dt = params["dt_s"]
        if dt > lim.dt_limit_s[method]:
            raise CaseParamError(f"V2: dt_s = {dt:.4g} s exceeds the {method} limit {lim.dt_limit_s[method]:.4g} s")
    else:
        dt = frac * lim.dt_limit_s["rk4"]

    _, st = fixture(params, params["amplitude_m"])
    q0 = st0.y[qidx].copy()
    sim = Simulator(model, st, Inputs(), method, dt, lim)
    n_steps = int(math.ceil(params["n_periods"] * t_eig / dt))
    every = max(1, int(t_eig / (SAMPLES_PER_PERIOD * dt)))

    def grab(s: Simulator) -> tuple:
        return (float(mphi @ (s.state.y[qidx] - q0)),)

    t, rows = record(sim, n_steps, grab, every)
    per, ncross = period_from_crossings(t, rows[:, 0])
    note = (f"{ncross} zero crossings of the first modal coordinate; {method}, dt = {dt:.4g} s "
            f"({frac:g} x RK4 limit unless dt_s is set, omega_max = {lim.omega_max_rad_per_s:.4g} rad/s); l = N p = {length:.5g} m, "
            f"rho = {rho:.5g} kg/m")
    return [
        Check("period_vs_string_s", per, t_string, STRING_TOL, note=note),
        Check("period_vs_eigenvalue_s", per, t_eig, EIGEN_TOL, note=note),
        Check("first_mode_transverse_share", share, 1.0, 1.0 - TRANSVERSE_SHARE_MIN,
              note="mass-weighted share of the y DOF in the lowest eigenvector"),
    ]


CASE = Case(
    id="V2",
    title="Span first mode: pre-tensioned pinned chain vs string and discrete eigenvalue (thesis Table 1)",
    defaults={
        "n_free": 18.0,                     # thesis: eighteen discrete elements between two fixed ones
        "pitch_m": 9.33e-3,                 # Table 5
        "linear_density_kg_per_m": 1.081,   # Table 1, 275 N row (M = rho p ~ 10 g)
        "link_height_m": 10e-3,             # I = M (p^2 + h^2) / 12 (physical set, Appendix 3 A = 10 mm)
        "tension_N": 275.0,                 # Table 1 (second row: 2748 N, 0.992 kg/m)
        "joint_stiffness_N_per_m": 2.0761e9,  # thesis k (model-spec §3)
        "amplitude_m": 1.0e-6,              # small: the stretch T/k is only ~0.1 um per joint
        "dt_fraction": 1.0,                 # of the kernel's RK4 step limit (which includes the 0.9 safety)
        "integrator": 0.0,                  # 0 rk4, 1 semi_implicit, 2 linear_implicit, 6 linear_implicit_2d
        "dt_s": 0.0,                        # > 0: a fixed step instead of dt_fraction x RK4 limit
        "n_periods": 3.0,
    },
    run=run,
    description=__doc__.split("\n\n")[0],
)

__all__ = ["CASE", "run", "fixture", "first_mode", "joint_hessian"]
