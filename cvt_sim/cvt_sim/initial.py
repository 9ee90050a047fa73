"""Initial state: the chain wrapped at a ratio with every joint at rest length (model-spec §7).

The joint points (the contact points of consecutive elements, on the joint line
1.5371 mm inside the pitch line) are placed on a closed belt path: two arcs
around the pulley centres and the two external tangent spans.  Each element's
chord -- from its rear contact ``a(phi_rear)`` to its front contact
``b(phi_front)`` in its body frame -- must span consecutive joint points, and
the relative angles ``phi`` follow from the element angles, so the placement is
one nonlinear system: a march with uncurved chords closed by the primary radius
(the ratio held, as in the thesis's ``chain_init``) is the starting guess, and a
Levenberg-Marquardt polish of every chord, the radius and the element angles
closes the loop to round-off.  No joint is pre-loaded.  Velocities come from sliding the whole configuration along its path.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import involute_offsets, wrap_angle
from .kernel import layout as L
from .model import ChainModel, ChainState

CLOSURE_XTOL_M = 1e-13             # primary-radius tolerance of the loop-closure root find
CLOSURE_TOL_M = 1e-11              # max chord residual accepted after the Newton polish
DS_VELOCITY_M = 1e-6               # path shift for the central-difference velocities


class WrapError(ValueError):
    """The chain cannot be wrapped at the requested ratio with this geometry."""


@dataclass(frozen=True)
class BeltPath:
    """Closed belt path through the joint points, traversed clockwise (drive direction)."""

    c: float
    r1: float
    r2: float

    def __post_init__(self) -> None:
        nx = (self.r1 - self.r2) / self.c
        if abs(nx) >= 1.0 or self.r1 <= 0 or self.r2 <= 0:
            raise WrapError(f"no belt path for radii {self.r1:.4g}, {self.r2:.4g} m at centre distance {self.c} m")
        object.__setattr__(self, "nx", nx)
        object.__setattr__(self, "ny", math.sqrt(1.0 - nx * nx))
        a = math.atan2(self.ny, nx)                      # angle of the top tangent normal
        object.__setattr__(self, "alpha", a)
        span = math.sqrt(self.c ** 2 - (self.r1 - self.r2) ** 2)
        object.__setattr__(self, "span", span)
        object.__setattr__(self, "arc2", self.r2 * 2.0 * a)
        object.__setattr__(self, "arc1", self.r1 * (2.0 * math.pi - 2.0 * a))
        object.__setattr__(self, "length", 2.0 * span + self.arc1 + self.arc2)

    def pos(self, s: float) -> tuple[float, float]:
        s = s % self.length
        h = 0.5 * self.c
        nx, ny, a = self.nx, self.ny, self.alpha
        t1 = (-h + self.r1 * nx, self.r1 * ny)
        t2 = (h + self.r2 * nx, self.r2 * ny)
        if s < self.span:                                 # top span, primary -> secondary
            f = s / self.span
            return t1[0] + f * (t2[0] - t1[0]), t1[1] + f * (t2[1] - t1[1])
        s -= self.span
        if s < self.arc2:                                 # secondary arc, clockwise
            ang = a - s / self.r2
            return h + self.r2 * math.cos(ang), self.r2 * math.sin(ang)
        s -= self.arc2
        t3 = (h + self.r2 * nx, -self.r2 * ny)
        t4 = (-h + self.r1 * nx, -self.r1 * ny)
        if s < self.span:                                 # bottom span, secondary -> primary
            f = s / self.span
            return t3[0] + f * (t4[0] - t3[0]), t3[1] + f * (t4[1] - t3[1])
        s -= self.span
        ang = -a - s / self.r1                            # primary arc, clockwise
        return -h + self.r1 * math.cos(ang), self.r1 * math.sin(ang)


def _chord_body(phi_rear: float, phi_front: float, a0, b0, rb):
    dax, day, _ = involute_offsets(phi_rear, rb)
    _, _, dby = involute_offsets(phi_front, rb)
    return b0[0] - (a0[0] + dax), (b0[1] + dby) - (a0[1] + day)


def _march(path: BeltPath, s0: float, phis: np.ndarray, a0, b0, rb) -> tuple[np.ndarray, float]:
    """Joint points P_0..P_N along the path for given joint angles; returns (points, s_N)."""
    from scipy.optimize import brentq      # here: scipy.optimize is a second of imports a warm start never needs
    n = phis.size
    pts = np.empty((n + 1, 2))
    s = s0
    pts[0] = path.pos(s)
    for k in range(n):
        cx, cy = _chord_body(phis[k], phis[(k + 1) % n], a0, b0, rb)
        lk = math.hypot(cx, cy)
        px, py = pts[k]

        def gap(t: float) -> float:
            q = path.pos(t)
            return math.hypot(q[0] - px, q[1] - py) - lk

        s = brentq(gap, s + 0.5 * lk, s + 1.05 * lk, xtol=1e-15, rtol=4 * np.finfo(float).eps)
        pts[k + 1] = path.pos(s)
    return pts, s


def _angles(pts: np.ndarray, phis: np.ndarray, a0, b0, rb) -> np.ndarray:
    n = phis.size
    th = np.empty(n)
    for k in range(n):
        cx, cy = _chord_body(phis[k], phis[(k + 1) % n], a0, b0, rb)
        d = pts[k + 1] - pts[k]
        th[k] = math.atan2(d[1], d[0]) - math.atan2(cy, cx)
    return np.unwrap(th)


def _residual(z: np.ndarray, n: int, c: float, ratio: float, off: float, s0: float, a0, b0, rb) -> np.ndarray:
    """Closure residual: for every element the world chord equals ``R(theta_k) (b(phi_front) - a(phi_rear))``.

    Unknowns ``z = (s_1..s_{N-1}, r_1, theta_0..theta_{N-1})``: path positions of the joint
    points, the primary joint-line radius and the element angles; ``phi_k = theta_{k-1} - theta_k``.
    """
    s = np.concatenate(([s0], z[:n - 1]))
    path = BeltPath(c, z[n - 1], ratio * (z[n - 1] + off) - off)
    th = z[n:]
    pts = np.array([path.pos(v) for v in s])
    phis = np.array([wrap_angle(th[k - 1] - th[k]) for k in range(n)])
    res = np.empty(2 * n)
    for k in range(n):
        cx, cy = _chord_body(phis[k], phis[(k + 1) % n], a0, b0, rb)
        ct, st = math.cos(th[k]), math.sin(th[k])
        d = pts[(k + 1) % n] - pts[k]
        res[2 * k] = d[0] - (ct * cx - st * cy)
        res[2 * k + 1] = d[1] - (st * cx + ct * cy)
    return res


@dataclass(frozen=True)
class Wrap:
    poses: np.ndarray           # (n, 3)
    velocities: np.ndarray      # (n, 3)
    joint_radius_m: tuple[float, float]
    phis: np.ndarray
    closure_error_m: float


def wrap_chain(model: ChainModel, ratio: float, chain_speed: float) -> Wrap:
    """Place the chain at geometric ratio ``ratio`` (pin radii R_s / R_p), joints at rest length."""
    from scipy.optimize import brentq, least_squares      # (see _march)
    cfg = model.config
    n = model.n
    p = model.p            # the model's own geometry (a fixture may differ from its config)
    a0 = (float(p[L.P_AX]), float(p[L.P_AY]))
    b0 = (float(p[L.P_BX]), float(p[L.P_BY]))
    rb = float(p[L.P_RB])
    c = float(p[L.P_CD])
    off = float(p[L.P_CY]) - a0[1]                     # pin line above the joint line
    if not (0.3 <= ratio <= 3.0):
        raise WrapError(f"ratio {ratio} outside [0.3, 3]")

    def radii(r1: float) -> tuple[float, float]:
        return r1, ratio * (r1 + off) - off

    length = n * math.hypot(b0[0] - a0[0], b0[1] - a0[1])
    r_guess = max((length - 2.0 * c) / (math.pi * (1.0 + ratio)), 1e-3)
    if r_guess + ratio * (r_guess + off) - off >= 0.98 * c:
        raise WrapError(f"a {n}-element chain at ratio {ratio} needs pulleys that overlap at centre distance {c} m")
    phis = np.zeros(n)

    def closure(r1: float) -> float:
        path = BeltPath(c, *radii(r1))
        s0 = 0.5 * path.span
        _, s_end = _march(path, s0, phis, a0, b0, rb)
        return s_end - (s0 + path.length)

    try:
        # starting guess: the chain marched with uncurved chords (phi = 0), closed by the radius;
        # the Newton polish below then brings in the involute offsets of the curved joints
        r1 = brentq(closure, 0.7 * r_guess, 1.3 * r_guess, xtol=CLOSURE_XTOL_M)
    except (ValueError, WrapError) as exc:
        raise WrapError(f"cannot close a {n}-element chain at ratio {ratio} and centre distance {c} m "
                        f"({exc})") from None
    path = BeltPath(c, *radii(r1))
    s0 = 0.5 * path.span
    pts, _ = _march(path, s0, phis, a0, b0, rb)
    s_pts = [s0]
    for k in range(1, n):              # path parameters of the marched points
        s_pts.append(_param_near(path, pts[k], s_pts[-1]))
    z0 = np.concatenate((np.array(s_pts[1:]), [r1], _angles(pts, phis, a0, b0, rb)))
    sol = least_squares(_residual, z0, args=(n, c, ratio, off, s0, a0, b0, rb), method="lm",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, x_scale=np.full(z0.size, 1e-2))
    err = float(np.max(np.abs(sol.fun)))
    if err > CLOSURE_TOL_M:
        raise WrapError(f"loop closure did not converge at ratio {ratio}: residual {err:.3g} m")
    r1 = float(sol.x[n - 1])
    path = BeltPath(c, *radii(r1))
    s_all = np.concatenate(([s0], sol.x[:n - 1]))
    th = sol.x[n:]
    phis = np.array([wrap_angle(th[k - 1] - th[k]) for k in range(n)])
    pts = np.array([path.pos(v) for v in np.append(s_all, s0 + path.length)])
    poses = _poses(pts, phis, a0, b0, rb)
    # velocities: slide the configuration along its path (same joint angles, rigid circulation)
    fwd = _poses(np.array([path.pos(v + DS_VELOCITY_M) for v in np.append(s_all, s0 + path.length)]), phis, a0, b0, rb)
    bwd = _poses(np.array([path.pos(v - DS_VELOCITY_M) for v in np.append(s_all, s0 + path.length)]), phis, a0, b0, rb)
    vel = (fwd - bwd) / (2 * DS_VELOCITY_M) * chain_speed
    vel[:, 2] = np.array([wrap_angle(f - b) for f, b in zip(fwd[:, 2], bwd[:, 2])]) / (2 * DS_VELOCITY_M) * chain_speed
    return Wrap(poses, vel, radii(r1), phis, err)


def _param_near(path: BeltPath, pt: np.ndarray, s_prev: float) -> float:
    def gap(t: float) -> float:
        q = path.pos(t)
        return (q[0] - pt[0]) ** 2 + (q[1] - pt[1]) ** 2
    from scipy.optimize import minimize_scalar
    res = minimize_scalar(gap, bounds=(s_prev, s_prev + 0.05), method="bounded", options={"xatol": 1e-14})
    return float(res.x)


def _poses(pts: np.ndarray, phis: np.ndarray, a0, b0, rb) -> np.ndarray:
    n = phis.size
    th = _angles(pts, phis, a0, b0, rb)
    out = np.empty((n, 3))
    for k in range(n):
        dax, day, _ = involute_offsets(phis[k], rb)
        ax, ay = a0[0] + dax, a0[1] + day
        cth, sth = math.cos(th[k]), math.sin(th[k])
        out[k, 0] = pts[k, 0] - (cth * ax - sth * ay)
        out[k, 1] = pts[k, 1] - (sth * ax + cth * ay)
        out[k, 2] = th[k]
    return out


SHEAVE_TRAVEL_XTOL_M = 1e-12      # pre-travel root find: 1 pm, ~1e-4 N of clamp force at the working stiffness


def _pin_axial_force(model: ChainModel, y: np.ndarray, k: int, travel: float, ws) -> float:
    """Axial force of pulley ``k``'s pins on its movable sheave (one face: ``F_n cos beta`` each) at ``travel``."""
    from .kernel.assembly import deriv
    el, gl, wsk, dy, u = ws
    y[L.state_offsets(model.n)["sheave"] + k] = travel
    deriv(model.p, model.ip, model.free, model.ext, y, np.zeros(model.n, dtype=np.int64), u, False, dy, el, gl, wsk)
    on = el[:, L.E_PULLEY] == k + 1
    return float(np.sum(el[on, L.E_FN])) * 0.5 * math.cos(model.config.pulleys.half_angle_rad)


def initial_sheave_travel(model: ChainModel, wrap: Wrap) -> tuple[float, float]:
    """Sheave travel that makes the wrapped chain's pins carry the clamp force ``p A`` (pressure mode).

    For each pulley the travel is the root of ``sum over its pins of F_n cos(beta) = p A`` with the
    kernel's own contact law at the wrapped poses and velocities (the pins on an arc sit at
    different radii, the involute offsets and ``A_bc`` move them off the joint radius, so a
    per-pin share at one radius is off by tens of per cent at the ratio extremes).  The pin
    forces fall monotonically as the sheave opens; outside the travel stops it is clipped.
    Fixed sheaves: 0.
    """
    from scipy.optimize import brentq      # (see _march)
    cfg = model.config
    if cfg.sheaves.mode != "pressure":
        return 0.0, 0.0
    n = model.n
    y = np.zeros(model.state_size)
    y[:3 * n] = np.asarray(wrap.poses, dtype=float).T.reshape(-1)
    y[3 * n:6 * n] = np.asarray(wrap.velocities, dtype=float).T.reshape(-1)
    ws = (np.zeros((n, L.NEL)), np.zeros(L.NG), np.zeros((n, L.NWS)), np.zeros(model.state_size), np.zeros(L.NU))
    lo, hi = cfg.sheaves.travel_min_m, cfg.sheaves.travel_max_m
    out = []
    for k, (area, pressure) in enumerate(((cfg.sheaves.piston_area_primary_m2, cfg.drive.primary_pressure_Pa),
                                          (cfg.sheaves.piston_area_secondary_m2, cfg.drive.secondary_pressure_Pa))):
        want = area * pressure

        def excess(z: float) -> float:
            return _pin_axial_force(model, y, k, z, ws) - want
        e_lo, e_hi = excess(lo), excess(hi)
        if e_lo <= 0.0:          # even the most closed sheave cannot load the pins to p A
            out.append(float(lo))
        elif e_hi >= 0.0:
            out.append(float(hi))
        else:
            out.append(float(brentq(excess, lo, hi, xtol=SHEAVE_TRAVEL_XTOL_M)))
        y[L.state_offsets(n)["sheave"] + k] = out[-1]
    return out[0], out[1]


def wrapped_state(model: ChainModel, ratio: float | None = None, chain_speed: float | None = None) -> ChainState:
    """Unsettled initial state: wrapped chain, rigid circulation, pulleys at the chain speed."""
    cfg = model.config
    ratio = cfg.initial.ratio if ratio is None else ratio
    v0 = cfg.initial.chain_speed_m_per_s if chain_speed is None else chain_speed
    wr = wrap_chain(model, ratio, v0)
    st = ChainState(model.n)
    st.set_poses(wr.poses, wr.velocities)
    o = L.state_offsets(model.n)
    st.y[o["pulley_rate"]] = -v0 / wr.joint_radius_m[0]
    st.y[o["pulley_rate"] + 1] = -v0 / wr.joint_radius_m[1]
    st.y[o["sheave"]:o["sheave"] + 2] = initial_sheave_travel(model, wr)
    # clamp hydraulics at rest at the configured pressures (valve and cylinder; unused by the ideal source)
    pp, ps = cfg.drive.primary_pressure_Pa, cfg.drive.secondary_pressure_Pa
    st.y[o["hyd"] + L.H_VALVE:o["hyd"] + L.H_VALVE + 2] = (pp, ps)
    st.y[o["hyd"] + L.H_CYL:o["hyd"] + L.H_CYL + 2] = (pp, ps)
    return st
