"""Front door: ``Simulator`` (step a model in place) and ``simulate`` (run and record a result).

Typical use::

    cfg = load_config("physical_involute")
    sim = Simulator.from_config(cfg)          # wraps, settles, computes the step limit
    sim.inputs.load_torque_Nm = 30.0          # inputs may change between any two steps
    sim.advance(1000)
    out = sim.outputs()                        # every model-spec §9 output at sim.state.t
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from . import jsonsafe
from .initial import wrapped_state
from .integrators import Integrator, get_integrator
from .kernel import gather as R
from .kernel import layout as L
from .kernel.assembly import deriv
from .kernel.gather import (ELEMENT_RECORD_FIELDS, NELREC, NREC, RECORD_FIELDS, RECORD_INDEX, gather_elements,
                            gather_scalars)
from .kernel.step import V_CHAIN_DIVERGED
from .kernel.step import advance as _advance
from .model import ChainModel, ChainState, Inputs
from .params import Config
from .steplimit import StepLimit, step_limit

SCALAR_RECORD_FIELDS = RECORD_FIELDS    # names of :meth:`Simulator.scalar_record`'s entries, in order
SCALAR_RECORD_INDEX = RECORD_INDEX
ELEMENT_RECORD_COLUMNS = ELEMENT_RECORD_FIELDS   # columns of :meth:`Simulator.fill_elements`' (N, k) table
SETTLE_DT_FRACTION = 0.8     # settling runs below the limit of the unsettled state: it is still moving
SETTLE_WINDOWS = 4           # stationarity: the mean of the last two windows equals that of the two before
SETTLE_SAMPLES_PER_WINDOW = 20   # samples averaged per window (polygonal action averages out)
SPAN_TENSION_FLOOR_N = 50.0  # tolerance floor of the tension test: an unloaded chain's spans carry ~0 N
CLAMP_FORCE_FLOOR_N = 100.0  # the same for the held sheave's force


class SimulationDiverged(RuntimeError):
    """The state stopped being finite (step too large for the actual dynamics, or bad inputs)."""


@dataclass
class Outputs:
    """Model-spec §9 outputs at one instant; element arrays have shape (N,) unless noted. SI, z-up."""

    t: float
    poses: np.ndarray            # (N, 3) x, y [m], theta [rad]
    velocities: np.ndarray       # (N, 3) vx, vy [m/s], omega [rad/s]
    tension_N: np.ndarray        # front-joint force on the chord
    joint_force_N: np.ndarray    # (N, 2) front-joint force on the element, earth frame
    normal_force_N: np.ndarray   # sum over both faces
    friction_circ_N: np.ndarray  # circumferential friction (along e_t = z x e_r)
    force_radial_N: np.ndarray   # in-plane radial force (wedge + generatrix friction), along +e_r
    slip_m_per_s: np.ndarray
    stick: np.ndarray            # 0 free, 1 slip, 2 stick, 3 transition (leine)
    pulley: np.ndarray           # 0 none, 1 primary, 2 secondary
    pulley_angle_rad: np.ndarray        # (2,) drive-positive
    pulley_speed_rad_per_s: np.ndarray  # (2,) drive-positive
    chain_torque_Nm: np.ndarray         # (2,) torque of the chain on each pulley, drive-positive
    applied_torque_Nm: np.ndarray       # (2,) applied (input / load / speed loop) torque, drive-positive
    sheave_travel_m: np.ndarray         # (2,)
    clamp_force_N: np.ndarray           # (2,) axial force of the pins on each movable sheave
    running_radius_m: np.ndarray        # (2,) v_chain / |omega|
    contact_radius_m: np.ndarray        # (2,) mean radius of the pins in contact (geometric)
    ratio_geometric: float              # contact_radius secondary / primary
    ratio_speed: float                  # omega_p / omega_s
    chain_speed_m_per_s: float
    power_W: dict[str, float]
    # energy_J: the accumulators (E_in, E_out, E_pressure, E_friction incl. E_stick, damping, E_stick:
    # friction work at stuck contacts), E_kin, E_pot, and E_numerical: the work the step itself took
    # out (numerical dissipation; since the simulator started or was reset), so that
    # E_in + E_pressure - E_out - losses - E_numerical = change of E_kin + E_pot for every integrator
    energy_J: dict[str, float]
    efficiency: float                   # cumulative E_out / E_in since t = 0 (nan before any input)
    cylinder_pressure_Pa: np.ndarray    # (2,) pressure acting on each clamp piston (the command with the ideal source)

    def status_record(self) -> dict[str, float]:
        """Flat dict of the scalar outputs (``status`` topic, run summaries)."""
        return {
            "t": self.t, "ratio_speed": self.ratio_speed, "ratio_geometric": self.ratio_geometric,
            "running_radius_primary_m": float(self.running_radius_m[0]),
            "running_radius_secondary_m": float(self.running_radius_m[1]),
            "clamp_force_primary_N": float(self.clamp_force_N[0]),
            "clamp_force_secondary_N": float(self.clamp_force_N[1]),
            "sheave_travel_primary_m": float(self.sheave_travel_m[0]),
            "sheave_travel_secondary_m": float(self.sheave_travel_m[1]),
            "cylinder_pressure_primary_Pa": float(self.cylinder_pressure_Pa[0]),
            "cylinder_pressure_secondary_Pa": float(self.cylinder_pressure_Pa[1]),
            "chain_speed_m_per_s": self.chain_speed_m_per_s,
            "chain_slip_m_per_s": float(np.mean(self.slip_m_per_s[self.pulley > 0])) if np.any(self.pulley > 0) else 0.0,
            **{f"P_{k}_W": v for k, v in self.power_W.items()},
            "efficiency": self.efficiency,
        }


class Simulator:
    """Steps one model in place; holds model, state, inputs, integrator and step size."""

    def __init__(self, model: ChainModel, state: ChainState, inputs: Inputs, integrator: Integrator | str,
                 dt: float, limit: StepLimit | None = None):
        self.model = model
        self.state = state
        self.inputs = inputs
        self.integrator = get_integrator(integrator) if isinstance(integrator, str) else integrator
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive finite number, got {dt!r}")
        self.limit = limit
        if limit is not None:
            limit.check(self.integrator.name, dt)
        self.dt = float(dt)
        self.settle_report: SettleReport | None = None      # set by from_config when it settled
        n = model.n
        self._el = np.zeros((n, L.NEL))
        self._gl = np.zeros(L.NG)
        self._el_s = np.zeros((n, L.NEL))
        self._gl_s = np.zeros(L.NG)
        self._ws = np.zeros((n, L.NWS))
        self._wy = np.zeros((6, model.state_size))
        self._wb = np.zeros((4, n, 3, 3))
        self._wr = np.zeros((n, 3, 4))
        self._wk = np.zeros((5, 3, 3))
        self._offsets = model.offsets       # state-vector blocks (they depend on N only), read at every record
        self._rec = np.zeros(NREC)          # the scalar record of the current state (scalar_record)
        self._rec_buf = np.zeros(n)         # its scratch (the values averaged over the pins in contact)
        self._refresh()
        self._mark_energy()

    # ---- construction ----------------------------------------------------------
    @classmethod
    def from_config(cls, cfg: Config, *, ratio: float | None = None, dt: float | None = None,
                    method: str | None = None, settled: ChainState | None = None, inputs: Inputs | None = None,
                    progress: Callable[[float], None] | None = None, limit: StepLimit | None = None) -> "Simulator":
        """Wrap, settle (unless a settled state is given), compute the step limit (unless given: the one
        of that settled state and inputs, e.g. from :mod:`cvt_sim.cache`), check ``dt``.

        ``inputs`` default to the ones settling balanced (pressure-driven sheaves: the primary
        pressure that holds the ratio), or to the configuration's with a given settled state.
        """
        model = ChainModel.from_config(cfg)
        method = method or cfg.integrator.method
        report = None
        if settled is not None:
            state = settled.copy()
            inputs = inputs.copy() if inputs is not None else Inputs.from_config(cfg)
        else:
            state, balanced, report = settle(cfg, ratio=ratio, progress=progress)
            inputs = inputs.copy() if inputs is not None else balanced
        if limit is None or settled is None:
            limit = step_limit(model, state, inputs)
        req = dt if dt is not None else cfg.integrator.dt_s
        dt_use = limit.dt_limit_s[method] if req is None else req
        limit.check(method, dt_use, where="--dt" if dt is not None else f"{cfg.source_file}: integrator.dt")
        check_stick_band(model, state, dt_use, inputs)
        sim = cls(model, state, inputs, method, dt_use, limit)
        sim.settle_report = report
        return sim

    # ---- stepping --------------------------------------------------------------
    def advance(self, n_steps: int) -> None:
        """Advance ``n_steps`` fixed steps (compiled, no allocation)."""
        if n_steps <= 0:
            return
        st = self.state
        done = _advance(self.model.p, self.model.ip, self.model.free, self.model.ext, st.y, st.mode,
                        self.inputs.u, self.integrator.code, self.dt, int(n_steps), self._el, self._gl,
                        self._ws, self._wy, self._el_s, self._gl_s, self._wb, self._wr, self._wk)
        st.steps += int(done)
        st.t = st.steps * self.dt      # not accumulated: identical however the steps are chunked
        if done < n_steps or not np.isfinite(self._gl[L.G_E_KIN]) or self._gl[L.G_V_CHAIN] > V_CHAIN_DIVERGED:
            raise SimulationDiverged(
                f"state diverged (non-finite, or mean element speed above {V_CHAIN_DIVERGED:g} m/s) at "
                f"t = {st.t:.6g} s (step {st.steps}); dt = {self.dt:.3g} s with {self.integrator.name}: "
                "reduce dt or check the inputs")

    def load_compiled(self) -> None:
        """Load the compiled stepping code now, so that the first :meth:`advance` costs what the others do.

        numba loads a function from its cache at the function's first call in a process: measured 80-90 ms
        for ``advance`` on the 2-core development VM, which made a realtime plant's first period that late (it
        re-anchored its clock at every start).  Zero steps: the state is untouched, and the evaluation kept
        for the records is remade by the very ``deriv`` call of construction and :meth:`reset`."""
        st = self.state
        _advance(self.model.p, self.model.ip, self.model.free, self.model.ext, st.y, st.mode, self.inputs.u,
                 self.integrator.code, self.dt, 0, self._el, self._gl, self._ws, self._wy, self._el_s, self._gl_s,
                 self._wb, self._wr, self._wk)

    def advance_time(self, duration: float) -> int:
        n = int(round(duration / self.dt))
        self.advance(n)
        return n

    def _refresh(self) -> None:
        st = self.state
        deriv(self.model.p, self.model.ip, self.model.free, self.model.ext, st.y, st.mode, self.inputs.u,
              False, self._wy[5], self._el, self._gl, self._ws)

    def _balance_work(self) -> float:
        """Net work into the model from the accumulators: input + pressure - output - every loss."""
        o = self._offsets
        e = dict(zip(L.ACC_NAMES, self.state.y[o["acc"]:o["acc"] + L.NACC]))
        return float(e["E_in"] + e["E_pressure"] - e["E_out"] - e["E_friction"] - e["E_damp_joint"]
                     - e["E_damp_contact"] - e["E_bearing"] - e["E_sheave"])

    def _mark_energy(self) -> None:
        """Reference for ``E_numerical``: the balance closes from here (construction, reset)."""
        self._e_ref = self._balance_work() - float(self._gl[L.G_E_KIN] + self._gl[L.G_E_POT])

    # ---- outputs ---------------------------------------------------------------
    @property
    def element_table(self) -> np.ndarray:
        """(N, NEL) per-element outputs at the current state (columns: ``kernel.layout.E_*``)."""
        return self._el

    @property
    def global_table(self) -> np.ndarray:
        return self._gl

    def outputs(self) -> Outputs:
        el = self._el
        pul = el[:, L.E_PULLEY].astype(np.int64)
        return Outputs(
            poses=self.state.poses, velocities=self.state.velocities,
            tension_N=el[:, L.E_TENSION].copy(), joint_force_N=el[:, [L.E_JFX, L.E_JFY]].copy(),
            normal_force_N=el[:, L.E_FN].copy(), friction_circ_N=el[:, L.E_FCIRC].copy(),
            force_radial_N=el[:, L.E_FRAD].copy(), slip_m_per_s=el[:, L.E_SLIP].copy(),
            stick=el[:, L.E_STICK].astype(np.int64), pulley=pul, **self._scalar_fields(),
        )

    def scalar_outputs(self) -> dict[str, object]:
        """The non-element fields of :meth:`outputs` (named as its attributes, bit-equal), without the
        element arrays, plus the pin counts ``pins_stick``, ``pins_slip``, ``pins_in_contact``.

        For recorders that take the scalar outputs at every record (kHz) and the element
        arrays far less often: this skips building the ten (N,) / (N, 3) arrays each time.
        Faster still, with no dict: :meth:`fill_record`.
        """
        fields = self._scalar_fields()
        r = self._rec
        fields.update(pins_stick=int(r[R.R_PINS_STICK]), pins_slip=int(r[R.R_PINS_SLIP]),
                      pins_in_contact=int(r[R.R_PINS_IN_CONTACT]))
        return fields

    def fill_record(self, out: np.ndarray) -> bool:
        """Write every scalar output at the current state into ``out`` (float64, ``len(SCALAR_RECORD_FIELDS)``;
        e.g. a row of a recorder's block buffer) in one compiled call, no allocation.

        The entries are :meth:`scalar_outputs`'s values bit for bit, flattened (pairs primary,
        secondary adjacent; names in ``SCALAR_RECORD_FIELDS``, positions in ``SCALAR_RECORD_INDEX``),
        plus the mean pin slip speed ``chain_slip_m_per_s`` (0 with no pin in contact) and the clamp
        pressures in use.  Returns False when a pose, velocity, pulley speed or chain torque is not
        finite.
        """
        st = self.state
        return bool(gather_scalars(st.y, self._el, self._gl, self.inputs.u, self.model.n, st.t, self._e_ref, out,
                                   self._rec_buf))

    def scalar_record(self) -> np.ndarray:
        """A new array with :meth:`fill_record`'s entries (names in ``SCALAR_RECORD_FIELDS``)."""
        out = np.empty(NREC)
        self.fill_record(out)
        return out

    def fill_elements(self, out: np.ndarray) -> bool:
        """Write the element arrays of :meth:`outputs` side by side into ``out`` (float64,
        (N, ``len(ELEMENT_RECORD_COLUMNS)``): x, y, theta, vx, vy, omega, tension, joint force x / y, normal
        force, circumferential friction, radial force, slip, stick code, pulley code), the same values
        bit for bit, in one compiled call.  Returns False when a pose or velocity is not finite.
        """
        return bool(gather_elements(self.state.y, self._el, self.model.n, out))

    def element_record(self) -> np.ndarray:
        """A new (N, k) array with :meth:`fill_elements`' columns."""
        out = np.empty((self.model.n, NELREC))
        self.fill_elements(out)
        return out

    def _scalar_fields(self) -> dict[str, object]:
        """Every non-element field of :class:`Outputs`, from the compiled record."""
        r = self._rec
        self.fill_record(r)

        def pair(i: int) -> np.ndarray:
            return r[i:i + 2].copy()

        return dict(
            t=self.state.t,
            pulley_angle_rad=pair(R.R_PULLEY_ANGLE), pulley_speed_rad_per_s=pair(R.R_PULLEY_SPEED),
            chain_torque_Nm=pair(R.R_CHAIN_TORQUE), applied_torque_Nm=pair(R.R_APPLIED_TORQUE),
            sheave_travel_m=pair(R.R_SHEAVE_TRAVEL), clamp_force_N=pair(R.R_CLAMP_FORCE),
            running_radius_m=pair(R.R_RUNNING_RADIUS), contact_radius_m=pair(R.R_CONTACT_RADIUS),
            ratio_geometric=float(r[R.R_RATIO_GEOMETRIC]), ratio_speed=float(r[R.R_RATIO_SPEED]),
            chain_speed_m_per_s=float(r[R.R_CHAIN_SPEED]),
            power_W={k: float(v) for k, v in zip(R.POWER_NAMES, r[R.R_POWER:R.R_POWER + len(R.POWER_NAMES)])},
            energy_J={k: float(v) for k, v in zip(R.ENERGY_NAMES, r[R.R_ENERGY:R.R_ENERGY + len(R.ENERGY_NAMES)])},
            efficiency=float(r[R.R_EFFICIENCY]), cylinder_pressure_Pa=pair(R.R_CYL_PRESSURE),
        )

    def _scalar_fields_reference(self) -> dict[str, object]:
        """The numpy formulation of :meth:`_scalar_fields` (the definition the compiled gather reproduces
        bit for bit; ``tests/unit/test_scalar_record.py`` compares the two)."""
        st, el, gl = self.state, self._el, self._gl
        pul = el[:, L.E_PULLEY].astype(np.int64)
        o = self._offsets
        om = st.y[o["pulley_rate"]:o["pulley_rate"] + 2]
        v_chain = float(gl[L.G_V_CHAIN])
        with np.errstate(divide="ignore", invalid="ignore"):
            run_r = np.where(np.abs(om) > 0, v_chain / np.abs(om), np.nan)
        rho = el[:, L.E_RHO]
        cr = np.full(2, np.nan)
        for i, on in enumerate((pul == 1, pul == 2)):
            if on.any():
                cr[i] = rho[on].mean()
        acc = st.y[o["acc"]:o["acc"] + L.NACC]
        energy = dict(zip(L.ACC_NAMES, map(float, acc)))
        energy["E_kin"] = float(gl[L.G_E_KIN])
        energy["E_pot"] = float(gl[L.G_E_POT])
        energy["E_numerical"] = self._balance_work() - (energy["E_kin"] + energy["E_pot"]) - self._e_ref
        power = {"in": gl[L.G_P_IN], "out": gl[L.G_P_OUT], "pressure": gl[L.G_P_PRESSURE],
                 "friction": gl[L.G_P_FRICTION], "damp_joint": gl[L.G_P_DAMP_JOINT],
                 "damp_contact": gl[L.G_P_DAMP_CONTACT], "bearing": gl[L.G_P_BEARING], "sheave": gl[L.G_P_SHEAVE],
                 "stick": gl[L.G_P_STICK]}
        power = {k: float(v) for k, v in power.items()}
        e_in = energy["E_in"]
        eff = energy["E_out"] / e_in if e_in > 0 else float("nan")
        return dict(
            t=st.t,
            pulley_angle_rad=-st.y[o["pulley_angle"]:o["pulley_angle"] + 2].copy(),
            pulley_speed_rad_per_s=-om.copy(),
            chain_torque_Nm=-gl[[L.G_TQ_CHAIN_P, L.G_TQ_CHAIN_S]].copy(),
            applied_torque_Nm=-gl[[L.G_TQ_APPLIED_P, L.G_TQ_APPLIED_S]].copy(),
            sheave_travel_m=st.y[o["sheave"]:o["sheave"] + 2].copy(),
            clamp_force_N=gl[[L.G_CLAMP_P, L.G_CLAMP_S]].copy(),
            running_radius_m=run_r, contact_radius_m=cr,
            ratio_geometric=float(cr[1] / cr[0]) if np.all(np.isfinite(cr)) else float("nan"),
            ratio_speed=float(om[0] / om[1]) if om[1] != 0 else float("nan"),
            chain_speed_m_per_s=v_chain, power_W=power, energy_J=energy, efficiency=eff,
            cylinder_pressure_Pa=gl[[L.G_PC_P, L.G_PC_S]].copy(),
        )

    def current_step_limit(self, methods: tuple[str, ...] | None = None) -> StepLimit:
        """Stability limit of this simulator's integrator (or of ``methods``) at the current state and
        inputs (the set-up limit is the settled state's).

        Loads far from the settled ones stiffen the Hertz contacts a little (4x the clamp
        pressure lowered the linear-implicit limit by 5 %, still inside the safety margin);
        call this after large input changes to check ``dt`` against it.  One eigenvalue problem of
        the linearised system (about 0.4 s for 75 elements on the development machine).
        """
        return step_limit(self.model, self.state, self.inputs, methods=methods or (self.integrator.name,))

    def reset(self, state: ChainState) -> None:
        """Continue from a copy of ``state`` (e.g. the settled initial state); inputs are kept."""
        if state.n != self.model.n:
            raise ValueError(f"state has {state.n} elements, the model {self.model.n}")
        self.state = state.copy()
        self._wy[:] = 0.0           # drop any step history kept by an integrator (linear_implicit_synced)
        self._refresh()
        self._mark_energy()

    def reset_accumulators(self) -> None:
        o = self.model.offsets
        self.state.y[o["acc"]:o["acc"] + L.NACC] = 0.0
        self._refresh()
        self._mark_energy()


def check_stick_band(model: ChainModel, state: ChainState, dt: float, inputs: Inputs | None = None) -> None:
    """Refuse a stick band ``DV`` below the velocity jump one slip step can cause (model-spec §5).

    Uses the model's own friction values and the largest total normal force at ``state``;
    the pin point's effective mass is ``1 / (1/m + |A_bc|^2 / I)``.
    """
    p = model.p
    law = int(model.ip[L.I_FRICTION])
    if law not in (L.FRICTION_KARNOPP, L.FRICTION_LEINE):
        return
    u = (inputs or Inputs.from_config(model.config)).u
    el = np.zeros((model.n, L.NEL))
    deriv(p, model.ip, model.free, model.ext, state.y, state.mode.copy(), u, False, np.zeros(model.state_size),
          el, np.zeros(L.NG), np.zeros((model.n, L.NWS)))
    n_max = float(el[:, L.E_FN].max())
    m, inertia = p[L.P_M], p[L.P_I]
    m_eff = 1.0 / (1.0 / m + (p[L.P_CX] ** 2 + p[L.P_CY] ** 2) / inertia)
    jump = p[L.P_MUD] * n_max * dt / m_eff
    where = model.config.source_file
    if p[L.P_DV] < jump:
        raise ValueError(
            f"{where}: friction.stick_velocity = {p[L.P_DV]:.3g} m/s is below the velocity jump of one slip "
            f"step, mu_d N dt / m_eff = {jump:.3g} m/s (N = {n_max:.4g} N, dt = {dt:.3g} s): raise "
            "stick_velocity or lower dt")
    if law == L.FRICTION_LEINE and p[L.P_TAUS] < 4 * dt:
        raise ValueError(f"{where}: friction.stick_time_constant = {p[L.P_TAUS]:.3g} s must be >= 4 dt = "
                         f"{4 * dt:.3g} s")


@dataclass(frozen=True)
class SettleReport:
    """How settling ended: per phase its simulated time, whether it became stationary, the last windows."""

    stationary: bool
    time_s: float
    phases: tuple[dict, ...]
    balanced_primary_pressure_Pa: float | None
    criterion: str

    def as_dict(self) -> dict:
        return {"stationary": self.stationary, "time_s": self.time_s, "phases": list(self.phases),
                "balanced_primary_pressure_Pa": self.balanced_primary_pressure_Pa, "criterion": self.criterion}

    def summary(self) -> str:
        ph = "; ".join(f"{p['phase']} {p['time_s']:.3f} s{'' if p['stationary'] else ' (NOT stationary)'}"
                       for p in self.phases)
        pp = (f", primary pressure {self.balanced_primary_pressure_Pa:.4g} Pa"
              if self.balanced_primary_pressure_Pa is not None else "")
        return f"settled {self.time_s:.3f} s ({ph}){pp}"


def span_tensions(model: ChainModel, state: ChainState, el: np.ndarray) -> tuple[float, float]:
    """Mean tension [N] of the joints of the upper (y > 0) and lower free spans (no pin in contact).

    The lower span runs into the clockwise-driven primary: under load it is the tight one.
    """
    n = model.n
    inc = el[:, L.E_INC] > 0
    span = ~inc & ~np.roll(inc, -1)
    yj = 0.5 * (state.y[n:2 * n] + np.roll(state.y[n:2 * n], -1))
    t = el[:, L.E_TENSION]
    up = span & (yj > 0)
    lo = span & (yj < 0)
    return (float(t[up].mean()) if up.any() else float("nan"),
            float(t[lo].mean()) if lo.any() else float("nan"))


def _steady(windows: list[np.ndarray], tol: float, floors: np.ndarray) -> bool:
    """Mean of the last half of the windows equals the mean of the half before, to ``tol`` of its size.

    Comparing block means (not single windows) separates a drift from the window-to-window scatter
    of the polygonal action (about 1 % rms per 50 ms window in the pinned physical set).
    """
    w = np.array(windows)
    if not np.all(np.isfinite(w)):
        return False
    h = w.shape[0] // 2
    a = w[:h].mean(axis=0)
    b = w[h:].mean(axis=0)
    scale = np.maximum(np.abs(b), floors)
    return bool(np.all(np.abs(b - a) <= tol * scale))


def _settle_phase(sim: "Simulator", name: str, t_min: float, t_max: float, held_primary: bool,
                  progress: Callable[[float], None] | None, t_before: float, t_total: float) -> dict:
    """Run until the window means of the span tensions (and the held sheave's force) are steady."""
    ini = sim.model.config.initial
    n_win = max(SETTLE_SAMPLES_PER_WINDOW, int(round(ini.settle_window_s / sim.dt)))
    chunk = n_win // SETTLE_SAMPLES_PER_WINDOW
    floors = np.array([SPAN_TENSION_FLOOR_N, SPAN_TENSION_FLOOR_N, CLAMP_FORCE_FLOOR_N])
    windows: list[np.ndarray] = []
    t = 0.0
    stationary = False
    while True:
        acc = np.zeros(3)
        for _ in range(SETTLE_SAMPLES_PER_WINDOW):
            sim.advance(chunk)
            up, lo = span_tensions(sim.model, sim.state, sim.element_table)
            acc += (up, lo, sim.global_table[L.G_CLAMP_P] if held_primary else 0.0)
        windows.append(acc / SETTLE_SAMPLES_PER_WINDOW)
        t += SETTLE_SAMPLES_PER_WINDOW * chunk * sim.dt
        if progress:
            progress(min(1.0, (t_before + t) / t_total))
        if t >= t_min - 1e-12 and len(windows) >= SETTLE_WINDOWS and \
                _steady(windows[-SETTLE_WINDOWS:], ini.settle_tolerance, floors):
            stationary = True
            break
        if t >= t_max:
            break
    last = np.array(windows[-SETTLE_WINDOWS:]).mean(axis=0)
    out = {"phase": name, "time_s": t, "stationary": stationary, "windows": len(windows),
           "window_means": [[round(float(v), 1) for v in w] for w in windows],
           "span_tension_upper_N": float(last[0]), "span_tension_lower_N": float(last[1])}
    if held_primary:
        out["held_primary_force_N"] = float(last[2])
    return out


class Settled(NamedTuple):
    """What :func:`settle` gives: the settled state, the inputs it was balanced with, and how it ended."""

    state: ChainState
    inputs: Inputs
    report: SettleReport


def settle(cfg: Config, *, ratio: float | None = None,
           progress: Callable[[float], None] | None = None, release_primary: bool = True) -> Settled:
    """Wrap and settle until stationary; ``t`` and energies reset.  Returns state, inputs and a report.

    The one settling procedure (``Simulator.from_config``, the benchmarks, the validation cases and the
    tests all use it): ``state, inputs, report = settle(cfg)``, or ``settle(cfg).state``.

    Criterion: over windows of ``initial.settle_window``, the mean of the upper and lower span
    tensions (and, while the primary sheave is held, of the axial force the pins put on it) over
    the last two windows equals the mean over the two windows before to ``initial.settle_tolerance``
    of its size (tension floor 50 N for unloaded chains), after at least ``initial.settle_time``; a phase that is not
    stationary after ``initial.settle_max_time`` stops there and the report says so.

    Pressure-driven sheaves: the clamp pressures decide the ratio.  Phase 1 holds the primary
    sheave at its wrapped position while the secondary one clamps under the configured pressure,
    which sets the chain tension; at stationarity the mean axial force on the held sheave gives the
    primary pressure that holds the ratio, ``p_p = F_p / A_p``.  Phase 2 lets both sheaves move
    under that pressure pair until stationary again.  The returned inputs carry that pressure.
    Settling steps with semi-implicit Euler at 0.8 of the unsettled state's explicit limit.
    ``release_primary=False`` stops after phase 1: the state is at the wrapped ratio exactly, the primary
    sheave at rest there, and the inputs carry the balanced pressure (the shift-speed map steps from it).
    """
    ini = cfg.initial
    model = ChainModel.from_config(cfg, extra_joint_damping=ini.settle_damping_Ns_per_m)
    inputs = Inputs.from_config(cfg)
    state = wrapped_state(model, ratio=ratio)
    phases: list[dict] = []
    balanced = None
    pressure = cfg.sheaves.mode == "pressure"
    if ini.settle_time_s > 0:
        lim = step_limit(model, state, inputs)
        dt = SETTLE_DT_FRACTION * min(lim.dt_limit_s["semi_implicit"], lim.dt_limit_s["rk4"])
        t_total = ini.settle_max_time_s * (2 if pressure else 1)
        if pressure:
            sim = Simulator(model.fixture(sheave_hold=1), state, inputs, "semi_implicit", dt)
            ph = _settle_phase(sim, "primary sheave held", ini.settle_time_s, ini.settle_max_time_s, True,
                               progress, 0.0, t_total)
            phases.append(ph)
            if ph["held_primary_force_N"] > 0:
                balanced = ph["held_primary_force_N"] / cfg.sheaves.piston_area_primary_m2
                inputs.primary_pressure_Pa = balanced
            state = sim.state
            if release_primary:
                sim = Simulator(model, state, inputs, "semi_implicit", dt)
                phases.append(_settle_phase(sim, "both sheaves free", 0.0, ini.settle_max_time_s, False,
                                            progress, ph["time_s"], t_total))
        else:
            sim = Simulator(model, state, inputs, "semi_implicit", dt)
            phases.append(_settle_phase(sim, "settling", ini.settle_time_s, ini.settle_max_time_s, False,
                                        progress, 0.0, t_total))
        state = sim.state
    state.t = 0.0
    state.steps = 0
    o = L.state_offsets(model.n)
    state.y[o["acc"]:o["acc"] + L.NACC] = 0.0
    report = SettleReport(all(p["stationary"] for p in phases), float(sum(p["time_s"] for p in phases)),
                          tuple(phases), balanced,
                          f"window means of span tensions{' and held-sheave force' if pressure else ''} "
                          f": mean of the last two {ini.settle_window_s:g} s windows within "
                          f"{ini.settle_tolerance:g} of the two before")
    return Settled(state, inputs, report)


@dataclass
class Result:
    """Recorded series of a run: ``series[name]`` arrays with leading time axis, ``units[name]``."""

    config: str
    integrator: str
    dt: float
    t: np.ndarray
    series: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    meta: dict[str, object] = field(default_factory=dict)

    def save_npz(self, path) -> None:
        """Write atomically (temporary file, then rename): an interrupted write never leaves a broken file."""
        path = Path(path)
        arrays = {f"series/{k}": v for k, v in self.series.items()}
        meta = dict(self.meta, config=self.config, integrator=self.integrator, dt_s=self.dt, units=self.units)
        tmp = path.with_name(path.name + ".partial.npz")
        np.savez_compressed(tmp, t=self.t, meta=np.array(jsonsafe.dumps(meta, default=float)), **arrays)
        os.replace(tmp, path)


SERIES_UNITS = {
    "poses": "m, m, rad (N, 3)", "velocities": "m/s, m/s, rad/s (N, 3)", "tension_N": "N", "joint_force_N": "N",
    "normal_force_N": "N", "friction_circ_N": "N", "force_radial_N": "N", "slip_m_per_s": "m/s",
    "stick": "0 free, 1 slip, 2 stick, 3 transition", "pulley": "0 none, 1 primary, 2 secondary",
    "pulley_angle_rad": "rad (drive-positive)", "pulley_speed_rad_per_s": "rad/s (drive-positive)",
    "chain_torque_Nm": "N*m (drive-positive)", "applied_torque_Nm": "N*m (drive-positive)",
    "sheave_travel_m": "m", "clamp_force_N": "N", "running_radius_m": "m", "contact_radius_m": "m",
    "ratio_geometric": "-", "ratio_speed": "-", "chain_speed_m_per_s": "m/s", "efficiency": "-",
}


def record_plan(dt: float, duration: float, record_every: int) -> tuple[int, int]:
    """Steps of a run of ``duration`` seconds and its records, one every ``record_every`` steps (the first at
    the start); refuses a non-positive duration or decimation."""
    if duration <= 0 or not math.isfinite(duration):
        raise ValueError(f"duration must be positive, got {duration!r}")
    if record_every < 1:
        raise ValueError("record_every must be >= 1")
    n_steps = int(round(duration / dt))
    return n_steps, n_steps // record_every + 1


def simulate(sim: Simulator, duration: float, record_every: int = 1,
             progress: Callable[[float], None] | None = None, elements: bool = True) -> Result:
    """Run ``duration`` seconds, recording every ``record_every`` steps (outputs at the recorded state)."""
    n_steps, n_rec = record_plan(sim.dt, duration, record_every)
    rec: dict[str, list] = {}

    def grab() -> None:
        out = sim.outputs()
        for k in SERIES_UNITS:
            if not elements and k in ("poses", "velocities", "tension_N", "joint_force_N", "normal_force_N",
                                      "friction_circ_N", "force_radial_N", "slip_m_per_s", "stick", "pulley"):
                continue
            rec.setdefault(k, []).append(getattr(out, k))
        for k, v in out.power_W.items():
            rec.setdefault(f"power_{k}_W", []).append(v)
        for k, v in out.energy_J.items():
            rec.setdefault(f"energy_{k}_J", []).append(v)

    times = [sim.state.t]
    grab()
    done = 0
    interrupted = False
    try:
        for r in range(1, n_rec):
            sim.advance(record_every)
            done += record_every
            times.append(sim.state.t)
            grab()
            if progress:
                progress(done / n_steps)
        if done < n_steps:
            sim.advance(n_steps - done)
    except KeyboardInterrupt:         # keep what was recorded: the caller saves it and reports the stop
        interrupted = True
    units = dict(SERIES_UNITS)
    units.update({k: "W" for k in rec if k.startswith("power_")})
    units.update({k: "J" for k in rec if k.startswith("energy_")})
    units["t"] = "s"
    series = {k: np.asarray(v) for k, v in rec.items()}
    n_ok = min(len(times), *(len(v) for v in rec.values()))   # an interrupt may land between the two appends
    series = {k: v[:n_ok] for k, v in series.items()}
    return Result(sim.model.config.name, sim.integrator.name, sim.dt, np.asarray(times[:n_ok]), series,
                  {k: units[k] for k in list(series) + ["t"]},
                  {"step_limit": sim.limit.as_dict() if sim.limit else None, "n_elements": sim.model.n,
                   "interrupted": interrupted})
