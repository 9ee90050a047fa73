"""``ChainModel`` (frozen, built once from a Config), ``ChainState`` (mutable) and ``Inputs``.

MuJoCo-style split: the model holds parameters and precomputed arrays, the state
holds what changes every step; the kernel works on their arrays directly.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .kernel import layout as L
from .params import Config, ConfigError


@dataclass(frozen=True, eq=False)
class ChainModel:
    """Packed, read-only model arrays for the compiled kernel.

    Attributes
    ----------
    config : the validated parameter set it was built from.
    n : number of elements.
    p : float64[NP] parameters (``kernel.layout.P_*``), SI.
    ip : int64[NI] law codes and switches (``kernel.layout.I_*``).
    free : int64[n] 1 = element moves, 0 = held (validation fixtures).
    ext : float64[n, 3] constant external force x, y [N] and moment z [N m] per element.
    """

    config: Config
    n: int
    p: np.ndarray
    ip: np.ndarray
    free: np.ndarray
    ext: np.ndarray

    @classmethod
    def from_config(cls, cfg: Config, *, extra_joint_damping: float = 0.0) -> "ChainModel":
        c, pu, k, f, s, d = cfg.chain, cfg.pulleys, cfg.contact, cfg.friction, cfg.sheaves, cfg.drive
        p = np.zeros(L.NP)
        p[L.P_M] = c.mass_kg
        p[L.P_I] = c.inertia_kgm2
        p[L.P_AX], p[L.P_AY] = c.rear_contact_m
        p[L.P_BX], p[L.P_BY] = c.front_contact_m
        p[L.P_CX], p[L.P_CY] = c.pulley_contact_m
        p[L.P_RB] = c.base_radius_m
        p[L.P_K] = c.joint_stiffness_N_per_m
        p[L.P_C] = c.joint_damping_Ns_per_m + extra_joint_damping
        p[L.P_CD] = pu.centre_distance_m
        p[L.P_BETA] = pu.half_angle_rad
        p[L.P_W] = pu.pin_half_length_m
        p[L.P_Z0REF] = pu.z0_ref_m
        p[L.P_JP] = pu.inertia_kgm2
        p[L.P_BP] = pu.bearing_damping_Nms_per_rad
        p[L.P_KLIN] = k.linear_stiffness_N_per_m
        p[L.P_KH] = k.hertz_stiffness_N_per_m15
        p[L.P_KPIN] = k.pin_stiffness_N_per_m
        p[L.P_CN] = k.damping_Ns_per_m
        p[L.P_MUS] = f.mu_static
        p[L.P_MUD] = f.mu_dynamic
        p[L.P_DV] = f.stick_velocity_m_per_s
        p[L.P_TAUS] = f.stick_time_constant_s
        p[L.P_KT] = f.tangential_stiffness_N_per_m
        p[L.P_CT] = f.tangential_damping_Ns_per_m
        p[L.P_MS] = s.mass_kg
        p[L.P_CS] = s.damping_Ns_per_m
        p[L.P_ZMIN] = s.travel_min_m
        p[L.P_ZMAX] = s.travel_max_m
        p[L.P_KSTOP] = s.stop_stiffness_N_per_m
        p[L.P_AP] = s.piston_area_primary_m2
        p[L.P_AS] = s.piston_area_secondary_m2
        p[L.P_KW] = d.speed_gain_Nms_per_rad
        p[L.P_KI] = d.speed_integral_gain_Nm_per_rad
        h = cfg.hydraulics
        p[L.P_FV] = h.valve_bandwidth_Hz
        p[L.P_CDV] = h.discharge_coefficient
        p[L.P_AV] = h.valve_area_m2
        p[L.P_RHO] = h.oil_density_kg_per_m3
        p[L.P_BULK] = h.bulk_modulus_Pa
        p[L.P_V0] = h.dead_volume_m3
        p[L.P_PS] = h.supply_pressure_Pa
        p[L.P_QMAX] = h.max_flow_m3_per_s
        p[L.P_DPLAM] = h.laminar_pressure_Pa
        ip = np.zeros(L.NI, dtype=np.int64)
        ip[L.I_CONTACT] = L.CONTACT_CODES[k.law]
        ip[L.I_FRICTION] = L.FRICTION_CODES[f.law]
        ip[L.I_SHEAVE] = L.SHEAVE_CODES[s.mode]
        ip[L.I_OPEN] = 0
        ip[L.I_CONTACT_ON] = 1
        ip[L.I_PULLEY_KINEMATIC] = 0
        ip[L.I_SHEAVE_HOLD] = 0
        ip[L.I_HYD] = L.HYD_CODES[h.mode]
        n = c.n_elements
        return cls(cfg, n, _ro(p), _ro(ip), _ro(np.ones(n, dtype=np.int64)), _ro(np.zeros((n, 3))))

    def fixture(self, *, n: int | None = None, open_chain: bool | None = None, contact: bool | None = None,
                kinematic_pulleys: bool | None = None, free: np.ndarray | None = None,
                ext: np.ndarray | None = None, contact_law: int | None = None, friction_law: int | None = None,
                sheave_mode: int | None = None, sheave_hold: int | None = None, hydraulics: int | None = None,
                **param_overrides: float) -> "ChainModel":
        """A variant of this model for validation fixtures and tests (same kernel, other switches).

        ``param_overrides`` take ``kernel.layout`` names without the ``P_`` prefix, e.g. ``K=3e12``;
        law codes are ``kernel.layout`` constants.  What is not given is kept from this model
        (``free``/``ext`` too, unless ``n`` changes the element count).
        """
        p = self.p.copy()
        for name, val in param_overrides.items():
            idx = getattr(L, f"P_{name.upper()}", None)
            if idx is None or not isinstance(idx, int):
                raise KeyError(f"unknown kernel parameter {name!r}")
            p[idx] = float(val)
        ip = self.ip.copy()
        if open_chain is not None:
            ip[L.I_OPEN] = int(open_chain)
        if contact is not None:
            ip[L.I_CONTACT_ON] = int(contact)
        if kinematic_pulleys is not None:
            ip[L.I_PULLEY_KINEMATIC] = int(kinematic_pulleys)
        for idx, code in ((L.I_CONTACT, contact_law), (L.I_FRICTION, friction_law), (L.I_SHEAVE, sheave_mode),
                          (L.I_SHEAVE_HOLD, sheave_hold), (L.I_HYD, hydraulics)):
            if code is not None:
                ip[idx] = int(code)
        nn = self.n if n is None else n
        same_n = nn == self.n
        if free is None:
            fr = self.free.copy() if same_n else np.ones(nn, dtype=np.int64)
        else:
            fr = np.asarray(free, dtype=np.int64).copy()
        if ext is None:
            ex = self.ext.copy() if same_n else np.zeros((nn, 3))
        else:
            ex = np.asarray(ext, dtype=float).copy()
        if fr.shape != (nn,) or ex.shape != (nn, 3):
            raise ValueError("free must have shape (n,) and ext (n, 3)")
        return replace(self, n=nn, p=_ro(p), ip=_ro(ip), free=_ro(fr), ext=_ro(ex))

    @property
    def state_size(self) -> int:
        return L.state_size(self.n)

    @property
    def offsets(self) -> dict[str, int]:
        return L.state_offsets(self.n)

    def digest(self) -> str:
        """Hash of the model arrays (used to check that a saved state belongs to this model)."""
        h = hashlib.sha256()
        for a in (self.p, self.ip, self.free, self.ext):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


class Inputs:
    """Commands to the plant, drive-positive (model-spec §1); may change between any two steps.

    Setting a non-finite value raises ``ValueError``: the ROS adapter filters commands
    before they get here, and the core never integrates a NaN command.
    """

    __slots__ = ("u",)

    def __init__(self, u: np.ndarray | None = None):
        self.u = np.zeros(L.NU) if u is None else np.array(u, dtype=float)

    @classmethod
    def from_config(cls, cfg: Config) -> "Inputs":
        d = cfg.drive
        x = cls()
        x.primary_torque_Nm = d.primary_torque_Nm
        x.load_torque_Nm = d.load_torque_Nm
        x.primary_pressure_Pa = d.primary_pressure_Pa
        x.secondary_pressure_Pa = d.secondary_pressure_Pa
        x.primary_speed_rad_per_s = d.primary_speed_rad_per_s
        x.secondary_speed_rad_per_s = d.secondary_speed_rad_per_s
        x.primary_mode = d.primary_mode
        x.secondary_mode = d.secondary_mode
        return x

    def copy(self) -> "Inputs":
        return Inputs(self.u)

    def _set(self, idx: int, value: float, name: str) -> None:
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"input {name} must be finite, got {value!r}")
        self.u[idx] = v

    def _mode(self, idx: int, value: str) -> None:
        if value not in ("torque", "speed"):
            raise ValueError(f"drive mode must be 'torque' or 'speed', got {value!r}")
        self.u[idx] = L.DRIVE_SPEED if value == "speed" else L.DRIVE_TORQUE

    primary_torque_Nm = property(lambda s: float(s.u[L.U_T_IN]),
                                 lambda s, v: s._set(L.U_T_IN, v, "primary_torque_Nm"))
    load_torque_Nm = property(lambda s: float(s.u[L.U_T_LOAD]),
                              lambda s, v: s._set(L.U_T_LOAD, v, "load_torque_Nm"))
    primary_pressure_Pa = property(lambda s: float(s.u[L.U_P_PRIMARY]),
                                   lambda s, v: s._set(L.U_P_PRIMARY, v, "primary_pressure_Pa"))
    secondary_pressure_Pa = property(lambda s: float(s.u[L.U_P_SECONDARY]),
                                     lambda s, v: s._set(L.U_P_SECONDARY, v, "secondary_pressure_Pa"))
    primary_speed_rad_per_s = property(lambda s: float(s.u[L.U_W_PRIMARY]),
                                       lambda s, v: s._set(L.U_W_PRIMARY, v, "primary_speed_rad_per_s"))
    secondary_speed_rad_per_s = property(lambda s: float(s.u[L.U_W_SECONDARY]),
                                         lambda s, v: s._set(L.U_W_SECONDARY, v, "secondary_speed_rad_per_s"))
    primary_mode = property(lambda s: "speed" if s.u[L.U_MODE_PRIMARY] == L.DRIVE_SPEED else "torque",
                            lambda s, v: s._mode(L.U_MODE_PRIMARY, v))
    secondary_mode = property(lambda s: "speed" if s.u[L.U_MODE_SECONDARY] == L.DRIVE_SPEED else "torque",
                              lambda s, v: s._mode(L.U_MODE_SECONDARY, v))


class ChainState:
    """Everything that changes during a run: the state vector, friction modes, time.

    ``y`` layout: see ``kernel.layout.state_offsets``.  Views below are into ``y``.
    """

    __slots__ = ("n", "y", "mode", "t", "steps")

    def __init__(self, n: int, y: np.ndarray | None = None, mode: np.ndarray | None = None,
                 t: float = 0.0, steps: int = 0):
        self.n = n
        self.y = np.zeros(L.state_size(n)) if y is None else np.array(y, dtype=float)
        self.mode = np.zeros(n, dtype=np.int64) if mode is None else np.array(mode, dtype=np.int64)
        self.t = float(t)
        self.steps = int(steps)
        if self.y.shape != (L.state_size(n),) or self.mode.shape != (n,):
            raise ValueError(f"state arrays do not match {n} elements")

    def copy(self) -> "ChainState":
        return ChainState(self.n, self.y, self.mode, self.t, self.steps)

    def _blk(self, name: str, size: int) -> np.ndarray:
        o = L.state_offsets(self.n)[name]
        return self.y[o:o + size]

    @property
    def poses(self) -> np.ndarray:
        """(n, 3) view-copy: x [m], y [m], theta [rad] (z-up)."""
        n = self.n
        return self.y[:3 * n].reshape(3, n).T.copy()

    @property
    def velocities(self) -> np.ndarray:
        """(n, 3): vx, vy [m/s], omega_z [rad/s]."""
        n = self.n
        return self.y[3 * n:6 * n].reshape(3, n).T.copy()

    pulley_angle_rad = property(lambda s: s._blk("pulley_angle", 2))
    pulley_rate_rad_per_s = property(lambda s: s._blk("pulley_rate", 2))
    sheave_travel_m = property(lambda s: s._blk("sheave", 2))
    sheave_rate_m_per_s = property(lambda s: s._blk("sheave_rate", 2))
    anchors_m = property(lambda s: s._blk("anchor", 2 * s.n).reshape(s.n, 2))
    energy_accumulators_J = property(lambda s: s._blk("acc", L.NACC))
    valve_pressure_Pa = property(lambda s: s._blk("hyd", L.NHYD)[L.H_VALVE:L.H_VALVE + 2])
    cylinder_pressure_Pa = property(lambda s: s._blk("hyd", L.NHYD)[L.H_CYL:L.H_CYL + 2])

    def set_poses(self, poses: np.ndarray, velocities: np.ndarray | None = None) -> None:
        n = self.n
        self.y[:3 * n] = np.asarray(poses, dtype=float).T.reshape(-1)
        if velocities is not None:
            self.y[3 * n:6 * n] = np.asarray(velocities, dtype=float).T.reshape(-1)

    def save(self, path: str | Path, model: ChainModel, inputs: "Inputs | None" = None) -> None:
        """Save a (settled) state with the digest of the model it belongs to (and the inputs it was run with)."""
        u = inputs.u if inputs is not None else np.full(L.NU, np.nan)
        np.savez(path, y=self.y, mode=self.mode, t=self.t, steps=self.steps, n=self.n,
                 model_digest=model.digest(), config=model.config.name, inputs=u)

    @staticmethod
    def load_inputs(path: str | Path) -> "Inputs | None":
        """The inputs saved with a state (None if it was saved without)."""
        with np.load(path, allow_pickle=False) as z:
            u = z["inputs"] if "inputs" in z.files else None
        return Inputs(u) if u is not None and np.all(np.isfinite(u)) else None

    @classmethod
    def load(cls, path: str | Path, model: ChainModel) -> "ChainState":
        try:
            with np.load(path, allow_pickle=False) as z:
                if int(z["n"]) != model.n:
                    raise ConfigError(f"{path}: state has {int(z['n'])} elements, model has {model.n}")
                if str(z["model_digest"]) != model.digest():
                    raise ConfigError(f"{path}: state was saved for another model ({z['config']}); "
                                      "re-settle with this configuration")
                return cls(model.n, z["y"], z["mode"], float(z["t"]), int(z["steps"]))
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{path}: not a saved cvt_sim state ({exc})") from None
