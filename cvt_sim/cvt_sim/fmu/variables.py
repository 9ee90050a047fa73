"""The FMU's interface, derived from the core: outputs from the scalar record, parameters from the configuration.

Nothing here is a hand-typed list of plant quantities:

* **outputs** are ``simulate.SCALAR_RECORD_FIELDS`` in order (``Simulator.fill_record``), each with the unit its
  name's suffix states (the record's naming convention: ``clamp_force_primary_N``, ``P_in_W``, ...); a field
  added to the record becomes an output at the next export, and one whose unit cannot be read from its name
  stops the export with a message naming it;
* **parameters** are every field of the configuration's sections (``params.Config``) with the dimension the
  configuration reader checks it against (``params._KEYS``), as an FMI unit, and a description from the
  configuration file (its ``source`` / ``assumption`` note);
* **inputs** are the commands of :class:`cvt_sim.model.Inputs` the configuration's drive modes use.

Units follow the FMI unit definitions (``UnitDefinitions/Unit`` with ``BaseUnit`` exponents of kg, m, s, rad).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from .. import params as P
from ..params import Config
from ..simulate import SCALAR_RECORD_FIELDS

# FMI unit name -> BaseUnit exponents (None: no integer exponents exist, e.g. the Hertz law's N/m^1.5)
FMI_UNITS: dict[str, dict[str, int] | None] = {
    "1": {}, "m": {"m": 1}, "kg": {"kg": 1}, "s": {"s": 1}, "rad": {"rad": 1},
    "kg.m2": {"kg": 1, "m": 2}, "m2": {"m": 2}, "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N/m1.5": None, "N.s/m": {"kg": 1, "s": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2}, "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "1/s": {"s": -1},
    "W": {"kg": 1, "m": 2, "s": -3}, "J": {"kg": 1, "m": 2, "s": -2},
    "kg/m3": {"kg": 1, "m": -3}, "m3": {"m": 3}, "m3/s": {"m": 3, "s": -1},
}

# the configuration reader's dimensions (params._UNITS / params._KEYS) -> FMI unit
DIMENSION_UNITS: dict[str, str] = {
    "1": "1", "L": "m", "L2vec": "m", "M": "kg", "ML2": "kg.m2", "F/L": "N/m", "F/L1.5": "N/m1.5",
    "F*T/L": "N.s/m", "F": "N", "ANG": "rad", "P": "Pa", "L2": "m2", "T": "s", "T|auto": "s", "V": "m/s",
    "W": "rad/s", "TQ": "N.m", "TQ*T": "N.m.s/rad", "TQ/ANG": "N.m/rad", "1/T": "1/s",
    "M/L3": "kg/m3", "L3": "m3", "L3/T": "m3/s",
}

# the record's unit suffixes (longest first wins) -> FMI unit
RECORD_SUFFIX_UNITS: tuple[tuple[str, str], ...] = (
    ("_rad_per_s", "rad/s"), ("_m_per_s", "m/s"), ("_Nm", "N.m"), ("_rad", "rad"), ("_Pa", "Pa"),
    ("_W", "W"), ("_J", "J"), ("_N", "N"), ("_m", "m"), ("_s", "s"),
)
# record fields without a unit suffix: time, the dimensionless ratios, the pin counts
RECORD_PLAIN_UNITS = {"t": "s", "ratio_geometric": "1", "ratio_speed": "1", "efficiency": "1"}
RECORD_COUNT_PREFIX = "pins_"

# configuration fields that decide the FMU's structure (which inputs exist): fixed at export (--set)
STRUCTURAL_FIELDS = ("drive.primary_mode", "drive.secondary_mode", "sheaves.mode")
# drive fields that are FMU inputs (their configuration values are the operating point the plant settles at)
INPUT_FIELDS = ("drive.primary_torque_Nm", "drive.load_torque_Nm", "drive.primary_speed_rad_per_s",
                "drive.secondary_speed_rad_per_s", "drive.primary_pressure_Pa", "drive.secondary_pressure_Pa")
# parameters whose change does not touch the settled state (settling uses neither): no re-settling
NO_RESETTLE_FIELDS = ("integrator.method", "integrator.dt_s")
DT_AUTO = 0.0          # integrator.dt_s = 0 stands for 'auto' (the stability limit): FMI reals cannot be empty


class InterfaceError(ValueError):
    """A record field or configuration field that cannot be expressed as an FMI variable."""


@dataclass(frozen=True)
class OutputSpec:
    name: str
    index: int          # position in the scalar record
    unit: str
    description: str


@dataclass(frozen=True)
class ParameterSpec:
    name: str           # 'section.field', the key of Config.with_overrides
    kind: str           # 'real', 'real2' (an [x, y] pair), 'int', 'string'
    unit: str | None
    start: Any
    description: str


@dataclass(frozen=True)
class InputSpec:
    name: str           # an Inputs property
    unit: str
    start: float
    description: str


def record_unit(name: str) -> str:
    """FMI unit of a scalar-record field, from its name."""
    if name in RECORD_PLAIN_UNITS:
        return RECORD_PLAIN_UNITS[name]
    if name.startswith(RECORD_COUNT_PREFIX):
        return "1"
    for suffix, unit in RECORD_SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    raise InterfaceError(f"scalar record field {name!r}: no unit suffix ({', '.join(s for s, _ in RECORD_SUFFIX_UNITS)})"
                         " and not a known dimensionless field; name it with its unit so the FMU can export it")


def _describe_record(name: str, unit: str) -> str:
    if name == "t":
        return "simulated time of the plant"
    if name.startswith(RECORD_COUNT_PREFIX):
        return f"number of pins: {name[len(RECORD_COUNT_PREFIX):].replace('_', ' ')}"
    stem = name
    for suffix, u in RECORD_SUFFIX_UNITS:
        if u == unit and name.endswith(suffix):
            stem = name[: -len(suffix)]
            break
    words = stem.replace("_", " ")
    if stem.startswith("P_"):
        words = f"power {stem[2:].replace('_', ' ')}"
    elif stem.startswith("E_"):
        words = f"energy {stem[2:].replace('_', ' ')}"
    signed = "; drive-positive" if stem.startswith(("pulley_", "chain_torque", "applied_torque")) else ""
    return f"{words} (scalar record field {name}{signed})"


def output_specs() -> list[OutputSpec]:
    return [OutputSpec(name, i, u, _describe_record(name, u))
            for i, name in enumerate(SCALAR_RECORD_FIELDS) for u in (record_unit(name),)]


def _yaml_notes(raw: Any) -> dict[str, dict[str, str]]:
    """section -> dataclass field -> the configuration file's note ('source: ...' / 'assumption: ...')."""
    out: dict[str, dict[str, str]] = {}
    for section, keys in P._KEYS.items():
        sec = raw.get(section, {}) if isinstance(raw, dict) else {}
        for key, (attr, _) in keys.items():
            q = sec.get(key) if isinstance(sec, dict) else None
            note = ""
            if isinstance(q, dict):
                note = "; ".join(f"{k}: {q[k]}" for k in ("source", "assumption") if k in q)
            out.setdefault(section, {})[attr] = f"{section}.{key}" + (f" ({note})" if note else "")
    return out


def parameter_specs(cfg: Config, raw_yaml: Any) -> list[ParameterSpec]:
    """Every configuration field but the structural and input ones, with its unit and description."""
    notes = _yaml_notes(raw_yaml)
    dims = {section: {attr: dim for attr, dim in keys.values()} for section, keys in P._KEYS.items()}
    specs = []
    for section in P._SECTIONS:
        sec = getattr(cfg, section)
        for f in dataclasses.fields(sec):
            name = f"{section}.{f.name}"
            if name in STRUCTURAL_FIELDS or name in INPUT_FIELDS:
                continue
            dim = dims[section].get(f.name)
            value = getattr(sec, f.name)
            desc = notes[section].get(f.name, name)
            if dim is int:
                specs.append(ParameterSpec(name, "int", None, int(value), desc))
            elif isinstance(dim, tuple):
                specs.append(ParameterSpec(name, "string", None, str(value), f"{desc}; one of {', '.join(dim)}"))
            elif isinstance(dim, str):
                unit = DIMENSION_UNITS.get(dim)
                if unit is None:
                    raise InterfaceError(f"configuration field {name}: dimension {dim!r} has no FMI unit")
                if dim == "L2vec":
                    specs.append(ParameterSpec(name, "real2", unit, tuple(float(v) for v in value), desc + "; [x, y]"))
                elif dim == "T|auto":
                    specs.append(ParameterSpec(name, "real", unit, DT_AUTO if value is None else float(value),
                                               desc + f"; {DT_AUTO:g} = auto (the stability limit)"))
                else:
                    specs.append(ParameterSpec(name, "real", unit, float(value), desc))
            else:
                raise InterfaceError(f"configuration field {name}: the configuration reader has no dimension for it")
    return specs


def input_specs(cfg: Config, start_u) -> list[InputSpec]:
    """The commands the configuration's drive modes use; start values from the settled inputs ``start_u``."""
    from ..model import Inputs
    x = Inputs(start_u)
    d, s = cfg.drive, cfg.sheaves
    out = []
    if d.primary_mode == "speed":
        out.append(InputSpec("primary_speed_rad_per_s", "rad/s", x.primary_speed_rad_per_s,
                             "primary speed set point (drive-positive), held by the configuration's PI loop"))
    else:
        out.append(InputSpec("primary_torque_Nm", "N.m", x.primary_torque_Nm, "input torque on the primary pulley "
                             "(drive-positive)"))
    if d.secondary_mode == "speed":
        out.append(InputSpec("secondary_speed_rad_per_s", "rad/s", x.secondary_speed_rad_per_s,
                             "secondary speed set point (drive-positive), held by the configuration's PI loop"))
    else:
        out.append(InputSpec("load_torque_Nm", "N.m", x.load_torque_Nm, "load torque on the secondary pulley "
                             "(positive resists the drive)"))
    if s.mode == "pressure":
        out.append(InputSpec("primary_pressure_Pa", "Pa", x.primary_pressure_Pa,
                             "primary clamp (cylinder) pressure command, >= 0"))
        out.append(InputSpec("secondary_pressure_Pa", "Pa", x.secondary_pressure_Pa,
                             "secondary clamp (cylinder) pressure command, >= 0"))
    for spec in out:
        if not math.isfinite(spec.start):
            raise InterfaceError(f"input {spec.name}: start value {spec.start!r} is not finite")
    return out


def used_units(specs) -> list[str]:
    seen: list[str] = []
    for s in specs:
        u = getattr(s, "unit", None)
        if u and u not in seen:
            seen.append(u)
    return seen
