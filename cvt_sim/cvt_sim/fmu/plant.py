"""The plant as an FMI 3.0 co-simulation slave (pythonfmu3): ``Simulator`` behind the FMI calls.

Life cycle (FMI 3.0 co-simulation):

* instantiate: reads the export's data (configuration file, overrides, settled state) from the FMU's
  resources and declares the variables (:mod:`cvt_sim.fmu.variables`);
* parameters may be set until ``exitInitializationMode``;
* ``exitInitializationMode`` starts the plant settled: with the parameters as exported (or changed only in
  ``integrator.method`` / ``integrator.dt_s``) from the settled state and step limit stored in the FMU at export
  (milliseconds); with other parameters from the settled-state cache the ROS node shares
  (:mod:`cvt_sim.cache`), else it wraps and settles anew (tens of seconds of CPU) and stores the result there;
* ``doStep(t, h)``: the first communication step fixes the plant's step, the largest ``h / n`` within the
  step the core chose (the configuration's ``integrator.dt`` or the settled state's stability limit); every
  later step must be a whole multiple of it (``h`` constant, as the FMU declares), else it is refused with
  ``fmi3Error`` and a message.  Inputs are applied at the start of each step and held over it; the outputs
  are the core's scalar record (``Simulator.fill_record``) at its end;
* a non-finite input, a negative pressure, a diverged state: ``fmi3Error`` with a message naming it, the plant
  state left as it was.  An out-of-range parameter fails ``exitInitializationMode`` with the configuration
  check's message naming the parameter (pythonfmu3 reports a Python exception there as ``fmi3Fatal``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pythonfmu3 import Fmi3Slave
from pythonfmu3.default_experiment import DefaultExperiment
from pythonfmu3.enums import Fmi3Causality, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.unit import Unit
from pythonfmu3.variables import Dimension, Float64, Int64, String

from .. import __version__, cache
from ..model import ChainModel, ChainState, Inputs
from ..params import ConfigError, load_config, read_yaml_mapping
from ..simulate import SCALAR_RECORD_FIELDS, SimulationDiverged, Simulator
from ..period import steps_per_period
from ..steplimit import StepLimit
from . import variables as V

DATA_DIR = "cvt_plant_data"        # folder of the FMU's resources with the export's data
CONFIG_FILE = "config.yaml"        # the configuration file, as exported
META_FILE = "export.json"          # overrides, settled inputs, versions, default experiment
STATE_FILE = "settled.npz"         # the settled state (ChainState.save)
STEP_MATCH_REL = 1e-9              # a communication step within this fraction of k plant steps is k steps
                                   # (masters add up times in floating point; 1e-9 of 1 ms is 1 ps)
PLANT_STEP_OUTPUT = "plant_step_s"


def settled_simulator(cfg, progress=None) -> tuple[Simulator, str]:
    """The settled plant of ``cfg`` from the settled-state cache the ROS node uses (:mod:`cvt_sim.cache`), else
    wrapped and settled and stored there as the node stores it (pulley angles from 0); and how it was got."""
    sim, from_cache = cache.settled_simulator(cfg, progress=progress)
    if from_cache:
        return sim, f"settled state from the cache ({cache.settled_key(cfg)})"
    return sim, sim.settle_report.summary() if sim.settle_report else "settled"


class _F64(Float64):
    """Float64 whose start values are written with Python's shortest round-trip repr (pythonfmu3 writes 16
    significant digits, which can change the last bit: a master that sets every parameter from its start
    value would then see a changed configuration and settle anew)."""

    def to_xml(self):
        el = super().to_xml()
        if self.start is not None:
            vals = self.start if isinstance(self.start, (list, tuple)) else [self.start]
            el.set("start", " ".join(repr(float(v)) for v in vals))
        return el


class CvtPlantSlave(Fmi3Slave):
    """The chain-CVT plant behind the FMI 3.0 co-simulation interface (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        data = Path(self.resources) / DATA_DIR
        self._data = data
        self._meta = json.loads((data / META_FILE).read_text(encoding="utf-8"))
        self._cfg0 = load_config(data / CONFIG_FILE, self._meta["overrides"])
        cfg = self._cfg0
        self.description = (f"cvt_sim chain CVT plant '{cfg.name}' ({self._meta['cvt_sim_version']}): "
                            f"{cfg.description}")
        self.author = "cvt_sim"
        self.version = self._meta["cvt_sim_version"]
        self.license = "Apache-2.0"
        de = self._meta["default_experiment"]
        self.default_experiment = DefaultExperiment(start_time=de["start_time"], stop_time=de["stop_time"],
                                                    step_size=de["step_size"])
        self.sim: Simulator | None = None
        self._initializing = False
        self._failed: str | None = None
        self._dt: float | None = None          # the plant step, fixed by the first communication step
        self._dt_max = float("nan")
        self._time = 0.0
        self._rec = np.full(len(SCALAR_RECORD_FIELDS), np.nan)
        self._rec_list = self._rec.tolist() + [math.nan]
        self._settled_u = np.array(self._meta["settled_inputs"], dtype=float)
        self._outputs = V.output_specs()
        self._params = V.parameter_specs(cfg, read_yaml_mapping(data / CONFIG_FILE))
        self._inputs = V.input_specs(cfg, self._settled_u)
        self._par = {p.name: p.start for p in self._params}
        self._par_start = dict(self._par)
        self._in = {i.name: i.start for i in self._inputs}
        self._declare()

    # ---- interface -----------------------------------------------------------------------------------
    def _declare(self) -> None:
        units = V.used_units([*self._outputs, *self._params, *self._inputs]) + ["s"]
        self.register_units([Unit(u, **(V.FMI_UNITS[u] or {})) for u in dict.fromkeys(units)])
        self.register_variable(_F64("time", causality=Fmi3Causality.independent,
                                    variability=Fmi3Variability.continuous, unit="s",
                                    description="the master's time (communication points)",
                                    getter=lambda: self._time), nested=False)
        self._out_vr: dict[int, int] = {}
        for o in self._outputs:
            v = _F64(o.name, causality=Fmi3Causality.output, variability=Fmi3Variability.continuous,
                     description=o.description, unit=o.unit, getter=(lambda j=o.index: self._get_out(j)))
            self.register_variable(v, nested=False)
            self._out_vr[v.value_reference] = o.index
        # the plant step rides at the end of the output list (one lookup path for every output)
        j_step = len(SCALAR_RECORD_FIELDS)
        v = _F64(PLANT_STEP_OUTPUT, causality=Fmi3Causality.output, variability=Fmi3Variability.discrete,
                 unit="s", description="the plant's own step inside a communication step (before the first step: "
                 "its upper bound, the configuration's integrator.dt or the stability limit)",
                 getter=lambda: self._get_out(j_step))
        self.register_variable(v, nested=False)
        self._out_vr[v.value_reference] = j_step
        for i in self._inputs:
            self.register_variable(_F64(i.name, causality=Fmi3Causality.input, variability=Fmi3Variability.continuous,
                                        start=i.start, unit=i.unit, description=i.description,
                                        getter=(lambda n=i.name: self._in[n]),
                                        setter=(lambda x, n=i.name: self._set_input(n, x))), nested=False)
        for p in self._params:
            kw = dict(causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed, description=p.description,
                      getter=(lambda n=p.name: self._get_par(n)), setter=(lambda x, n=p.name: self._set_par(n, x)))
            if p.kind == "real":
                var = _F64(p.name, unit=p.unit, **kw)
            elif p.kind == "real2":
                var = _F64(p.name, unit=p.unit, dimensions=[Dimension(start="2")], **kw)
            elif p.kind == "int":
                var = Int64(p.name, **kw)
            else:
                var = String(p.name, **kw)
            self.register_variable(var, nested=False)

    def _get_out(self, j: int) -> float:
        if self.sim is None and self._initializing:
            self._build_plant()
        return self._rec_list[j]

    def get_float64(self, vrs):
        # the outputs are read every communication step: one list lookup each, no per-variable dispatch
        if self.sim is None and self._initializing:
            self._build_plant()
        idx, r = self._out_vr, self._rec_list
        try:
            return [r[idx[vr]] for vr in vrs]
        except KeyError:                       # an input or a parameter among them: the generic path
            return super().get_float64(vrs)

    def _get_par(self, name: str):
        v = self._par[name]
        return list(v) if isinstance(v, tuple) else v

    def _set_par(self, name: str, value) -> None:
        if self.sim is not None and not self._initializing:
            raise ValueError(f"parameter {name} is fixed: it can be set only before exitInitializationMode")
        self._par[name] = tuple(float(x) for x in value) if isinstance(value, (list, tuple)) else value
        self.sim = None                        # set in initialization mode after a get: build again

    def _set_input(self, name: str, value) -> None:
        self._in[name] = float(value)          # checked at the next doStep (a setter cannot return fmi3Error)

    # ---- life cycle ----------------------------------------------------------------------------------
    def enter_initialization_mode(self):
        self._initializing = True

    def exit_initialization_mode(self):
        if self.sim is None:
            self._build_plant()
        self._initializing = False

    def _config(self):
        changed = {k: v for k, v in self._par.items() if v != self._par_start[k]}
        over = {k: (None if k == "integrator.dt_s" and v == V.DT_AUTO else v) for k, v in changed.items()}
        try:
            cfg = self._cfg0.with_overrides(over) if over else self._cfg0
        except ConfigError as exc:
            raise ConfigError("FMU parameter " + str(exc).replace("--set: ", "").replace("--set ", "")) from None
        return cfg, changed

    def _build_plant(self) -> None:
        cfg, changed = self._config()
        state = None
        if set(changed) <= set(V.NO_RESETTLE_FIELDS):
            try:
                state = ChainState.load(self._data / STATE_FILE, ChainModel.from_config(cfg))
            except ConfigError as exc:
                self.log(f"the FMU's settled state does not fit this cvt_sim ({__version__}; exported with "
                         f"{self._meta['cvt_sim_version']}): {exc}; settling anew", Fmi3Status.warning)
        inputs = Inputs(self._settled_u)
        for name, x in self._in.items():
            if math.isfinite(x):
                setattr(inputs, name, x)
        if state is not None:
            # the step limit stored at export belongs to this state (every integrator's): no eigenvalue solve
            limit = StepLimit(**self._meta["step_limit"]) if self._meta.get("step_limit") else None
            sim = Simulator.from_config(cfg, settled=state, inputs=inputs, limit=limit)
        else:
            self.log(f"parameters changed from the export ({', '.join(sorted(changed)) or 'none'}): the exported "
                     "settled state does not apply; from the settled-state cache, else settling the plant",
                     Fmi3Status.ok)
            base, how = settled_simulator(cfg)
            self.log(how, Fmi3Status.ok if base.settle_report is None or base.settle_report.stationary
                     else Fmi3Status.warning)
            sim = Simulator.from_config(cfg, settled=base.state, inputs=inputs, limit=base.limit)
        self.sim = sim
        self._dt_max = sim.dt
        self._dt = None
        self._failed = None
        self._record()

    def _record(self) -> bool:
        ok = self.sim.fill_record(self._rec)
        self._rec_list = self._rec.tolist()
        self._rec_list.append(self._dt if self._dt is not None else self._dt_max)
        return ok

    def _refuse(self, msg: str) -> Fmi3StepResult:
        self.log(f"{self.instance_name}: {msg}", Fmi3Status.error)
        return Fmi3StepResult(status=Fmi3Status.error)

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        sim = self.sim
        if sim is None:
            return self._refuse("doStep before exitInitializationMode")
        if self._failed:
            return self._refuse(f"the plant stopped earlier: {self._failed}")
        h = float(step_size)
        if not (h > 0 and math.isfinite(h)):
            return self._refuse(f"communication step {step_size!r} s: must be a positive finite number")
        bad = [f"{n} = {x!r} (not finite)" for n, x in self._in.items() if not math.isfinite(x)]
        bad += [f"{n} = {x!r} Pa (negative)" for n, x in self._in.items() if n.endswith("_Pa") and x < 0]
        if bad:
            return self._refuse(f"input {'; '.join(bad)} at t = {current_time:.9g} s: step refused, plant state "
                                "unchanged")
        if self._dt is None:
            n = steps_per_period(h, self._dt_max)        # sim_node's rule: the same plant step at the same period
            sim = Simulator(sim.model, sim.state, sim.inputs, sim.integrator, h / n, sim.limit)
            self.sim, self._dt, self._h0 = sim, h / n, h
            k = n
        else:
            k = round(h / self._dt)
            if k < 1 or abs(k * self._dt - h) > STEP_MATCH_REL * h:
                return self._refuse(
                    f"communication step {h:.9g} s is not a whole multiple of the plant step {self._dt:.9g} s "
                    f"fixed by the first communication step ({self._h0:.9g} s = {round(self._h0 / self._dt)} "
                    "plant steps): use a constant communication step (or a multiple of the first)")
        for name, x in self._in.items():
            setattr(sim.inputs, name, x)
        try:
            sim.advance(k)
        except SimulationDiverged as exc:
            self._failed = str(exc)
            return self._refuse(str(exc))
        self._time = current_time + h
        if not self._record():
            self._failed = f"non-finite state at t = {sim.state.t:.9g} s"
            return self._refuse(self._failed)
        return Fmi3StepResult(status=Fmi3Status.ok)

    def terminate(self):
        self._initializing = False
