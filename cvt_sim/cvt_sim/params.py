"""Parameter sets: frozen, unit-suffixed dataclasses and the only YAML reader of the project.

A configuration file has one section per dataclass below.  Every physical value
is written as ``{value: ..., unit: ..., source: ...}`` and converted to SI here;
``source`` cites the thesis (table, equation, listing) or states why a value is
an assumption.  Anything wrong -- unknown key, missing key, wrong type, wrong
unit, unphysical value -- raises :class:`ConfigError` naming the file and the
key, before any compiled code runs.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping

import yaml

CONFIG_DIR = Path(__file__).resolve().parent / "configs"

CONTACT_LAWS = ("linear", "hertz", "hertz_series")
FRICTION_LAWS = ("coulomb", "karnopp", "leine", "elastoplastic")
SHEAVE_MODES = ("fixed", "pressure")
HYDRAULIC_MODES = ("ideal", "valve")
DRIVE_MODES = ("torque", "speed")
INTEGRATORS = ("rk4", "semi_implicit", "linear_implicit", "linear_implicit_stick", "linear_implicit_synced",
               "linear_implicit_2", "linear_implicit_2d")


# The listing's contact points are rounded to 0.1 um: |B_b - A_b| = 9.3301 mm for the 9.33 mm pitch.
PITCH_REL_TOLERANCE = 1e-4


class ConfigError(ValueError):
    """A configuration value is missing, mistyped, in the wrong unit or unphysical."""


UNITS: dict[str, tuple[str, float]] = {
    "-": ("1", 1.0),
    "m": ("L", 1.0), "mm": ("L", 1e-3), "um": ("L", 1e-6),
    "kg": ("M", 1.0), "g": ("M", 1e-3),
    "kg*m^2": ("ML2", 1.0), "g*mm^2": ("ML2", 1e-9),
    "N/m": ("F/L", 1.0), "N/mm": ("F/L", 1e3),
    "N/m^1.5": ("F/L1.5", 1.0),
    "N*s/m": ("F*T/L", 1.0),
    "N": ("F", 1.0), "kN": ("F", 1e3),
    "deg": ("ANG", math.pi / 180.0), "rad": ("ANG", 1.0),
    "Pa": ("P", 1.0), "kPa": ("P", 1e3), "MPa": ("P", 1e6), "bar": ("P", 1e5),
    "psi": ("P", 6894.757293168361), "GPa": ("P", 1e9),
    "m^2": ("L2", 1.0), "cm^2": ("L2", 1e-4), "mm^2": ("L2", 1e-6),
    "s": ("T", 1.0), "ms": ("T", 1e-3), "us": ("T", 1e-6),
    "m/s": ("V", 1.0),
    "rad/s": ("W", 1.0), "rpm": ("W", 2.0 * math.pi / 60.0),
    "N*m": ("TQ", 1.0),
    "N*m*s/rad": ("TQ*T", 1.0),
    "N*m/rad": ("TQ/ANG", 1.0),
    "1/s": ("1/T", 1.0), "Hz": ("1/T", 1.0),
    "kg/m^3": ("M/L3", 1.0),
    "m^3": ("L3", 1.0), "cm^3": ("L3", 1e-6), "L": ("L3", 1e-3),
    "m^3/s": ("L3/T", 1.0), "L/min": ("L3/T", 1e-3 / 60.0),
}
"""Units accepted in configuration and scenario files: unit -> (dimension, factor to SI).

A quantity is written ``{value: 5.0, unit: mm}``; its unit must have the dimension of the key it sets.
"""


@dataclass(frozen=True)
class ChainParams:
    """Chain element geometry and the inter-element joint (model-spec §2-3, Table 5)."""

    n_elements: int
    pitch_m: float
    mass_kg: float
    inertia_kgm2: float
    rear_contact_m: tuple[float, float]      # A_b, body frame
    front_contact_m: tuple[float, float]     # B_b, body frame
    pulley_contact_m: tuple[float, float]    # A_bc, body frame
    base_radius_m: float                     # Rb; 0 = pinned chain
    joint_stiffness_N_per_m: float
    joint_damping_Ns_per_m: float


@dataclass(frozen=True)
class PulleyParams:
    """Pulley geometry and rotational dynamics (model-spec §4, §6)."""

    centre_distance_m: float
    half_angle_rad: float                    # sheave half-angle beta
    pin_half_length_m: float                 # w
    z0_ref_m: float                          # axial half-gap offset at zero sheave travel
    inertia_kgm2: float
    bearing_damping_Nms_per_rad: float


@dataclass(frozen=True)
class ContactParams:
    """Pin-to-sheave normal force law (model-spec §4)."""

    law: str
    linear_stiffness_N_per_m: float
    hertz_stiffness_N_per_m15: float
    pin_modulus_Pa: float
    pin_area_m2: float
    pin_length_m: float
    damping_Ns_per_m: float

    @property
    def pin_stiffness_N_per_m(self) -> float:
        """Axial compression stiffness of the pin, E A / L (thesis Fig. 23)."""
        return self.pin_modulus_Pa * self.pin_area_m2 / self.pin_length_m


@dataclass(frozen=True)
class FrictionParams:
    """Friction law and its coefficients (model-spec §5)."""

    law: str
    mu_static: float
    mu_dynamic: float
    stick_velocity_m_per_s: float            # DV (karnopp, leine)
    stick_time_constant_s: float             # tau_s (leine)
    tangential_stiffness_N_per_m: float      # k_t (elastoplastic), both faces together
    tangential_damping_Ns_per_m: float       # c_t (elastoplastic), both faces together


@dataclass(frozen=True)
class SheaveParams:
    """Movable-sheave dynamics under clamp pressure (model-spec §6)."""

    mode: str
    mass_kg: float
    damping_Ns_per_m: float
    travel_min_m: float
    travel_max_m: float
    stop_stiffness_N_per_m: float
    piston_area_primary_m2: float
    piston_area_secondary_m2: float


@dataclass(frozen=True)
class HydraulicsParams:
    """Clamp actuation of each movable sheave (model-spec §11): ``ideal`` applies the commanded
    pressure on the piston at once (model-spec §6, the validation cases); ``valve`` puts a
    proportional valve (first-order lag of bandwidth ``f_v``) and an orifice-fed, flow-limited,
    compressible cylinder between the command and the piston.  Both pulleys alike."""

    mode: str = "ideal"
    valve_bandwidth_Hz: float = 20.0              # f_v: tau_v = 1 / (2 pi f_v)
    discharge_coefficient: float = 0.65           # C_d
    valve_area_m2: float = 5.0e-6                 # A_v, fully open metering edge
    oil_density_kg_per_m3: float = 850.0          # rho
    bulk_modulus_Pa: float = 1.0e9                # beta_e, effective
    dead_volume_m3: float = 75.0e-6               # V_0: chamber volume with the sheave at travel_max (open)
    supply_pressure_Pa: float = 6.5e6             # p_s
    max_flow_m3_per_s: float = 10.0e-3 / 60.0     # Q_max per pulley
    laminar_pressure_Pa: float = 5.0e4            # below this drop the orifice law is linearised


@dataclass(frozen=True)
class DriveParams:
    """Default operating point: the inputs the run starts with (they can change every step)."""

    primary_mode: str                        # torque | speed
    secondary_mode: str                      # torque | speed
    primary_torque_Nm: float                 # drive-positive
    load_torque_Nm: float                    # positive resists the drive
    primary_speed_rad_per_s: float           # drive-positive set point (speed mode)
    secondary_speed_rad_per_s: float
    speed_gain_Nms_per_rad: float            # proportional gain of the speed-holding loop
    speed_integral_gain_Nm_per_rad: float    # integral gain of the speed-holding loop
    primary_pressure_Pa: float
    secondary_pressure_Pa: float


@dataclass(frozen=True)
class InitialParams:
    """How the initial state is built (model-spec §7)."""

    ratio: float                             # geometric ratio R_s / R_p to wrap at
    chain_speed_m_per_s: float               # initial circulation speed
    settle_time_s: float                     # settle at least this long, then until stationary
    settle_damping_Ns_per_m: float = 0.0     # optional: extra joint (relative) damping while settling
    settle_window_s: float = 0.05            # stationarity window (twelve pitch passes at 2.3 m/s)
    settle_tolerance: float = 0.01           # window means steady to this fraction (span tensions, held force)
    settle_max_time_s: float = 1.0           # give up (and say so) after this long


@dataclass(frozen=True)
class IntegratorParams:
    method: str
    dt_s: float | None                       # None = use the computed step limit
    step_safety: float                       # fraction of the stability limit allowed (spec: 0.9)


@dataclass(frozen=True)
class Config:
    """A complete, validated parameter set."""

    name: str
    description: str
    chain: ChainParams
    pulleys: PulleyParams
    contact: ContactParams
    friction: FrictionParams
    sheaves: SheaveParams
    drive: DriveParams
    initial: InitialParams
    integrator: IntegratorParams
    source_file: str = ""
    hydraulics: HydraulicsParams = HydraulicsParams()

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Config":
        """Return a copy with ``section.field`` overrides (SI values) applied and re-validated."""
        cfg = self
        for key, value in overrides.items():
            section, _, name = key.partition(".")
            if not name or not hasattr(cfg, section) or not dataclasses.is_dataclass(getattr(cfg, section)):
                raise ConfigError(f"--set {key}: expected 'section.field', sections: {', '.join(_SECTIONS)}")
            sec = getattr(cfg, section)
            names = {f.name: f for f in fields(sec)}
            if name not in names:
                raise ConfigError(f"--set {key}: unknown field; {section} has {', '.join(names)}")
            value = _coerce_override(key, names[name].type, value)
            cfg = replace(cfg, **{section: replace(sec, **{name: value})})
        validate(cfg, where="--set")
        return cfg


_SECTIONS: dict[str, type] = {
    "chain": ChainParams, "pulleys": PulleyParams, "contact": ContactParams,
    "friction": FrictionParams, "sheaves": SheaveParams, "drive": DriveParams,
    "initial": InitialParams, "integrator": IntegratorParams, "hydraulics": HydraulicsParams,
}
# sections that may be left out of a file (their dataclass defaults apply): hydraulics came later,
# and a set without it keeps the ideal pressure source of model-spec §6
_OPTIONAL_SECTIONS = {"hydraulics"}

# YAML key -> (dataclass field, expected dimension or a python type for plain values)
_KEYS: dict[str, dict[str, tuple[str, Any]]] = {
    "chain": {
        "n_elements": ("n_elements", int), "pitch": ("pitch_m", "L"), "mass": ("mass_kg", "M"),
        "inertia": ("inertia_kgm2", "ML2"), "rear_contact": ("rear_contact_m", "L2vec"),
        "front_contact": ("front_contact_m", "L2vec"), "pulley_contact": ("pulley_contact_m", "L2vec"),
        "base_radius": ("base_radius_m", "L"), "joint_stiffness": ("joint_stiffness_N_per_m", "F/L"),
        "joint_damping": ("joint_damping_Ns_per_m", "F*T/L"),
    },
    "pulleys": {
        "centre_distance": ("centre_distance_m", "L"), "half_angle": ("half_angle_rad", "ANG"),
        "pin_half_length": ("pin_half_length_m", "L"), "z0_ref": ("z0_ref_m", "L"),
        "inertia": ("inertia_kgm2", "ML2"), "bearing_damping": ("bearing_damping_Nms_per_rad", "TQ*T"),
    },
    "contact": {
        "law": ("law", CONTACT_LAWS), "linear_stiffness": ("linear_stiffness_N_per_m", "F/L"),
        "hertz_stiffness": ("hertz_stiffness_N_per_m15", "F/L1.5"), "pin_modulus": ("pin_modulus_Pa", "P"),
        "pin_area": ("pin_area_m2", "L2"), "pin_length": ("pin_length_m", "L"),
        "damping": ("damping_Ns_per_m", "F*T/L"),
    },
    "friction": {
        "law": ("law", FRICTION_LAWS), "mu_static": ("mu_static", "1"), "mu_dynamic": ("mu_dynamic", "1"),
        "stick_velocity": ("stick_velocity_m_per_s", "V"), "stick_time_constant": ("stick_time_constant_s", "T"),
        "tangential_stiffness": ("tangential_stiffness_N_per_m", "F/L"),
        "tangential_damping": ("tangential_damping_Ns_per_m", "F*T/L"),
    },
    "sheaves": {
        "mode": ("mode", SHEAVE_MODES), "mass": ("mass_kg", "M"), "damping": ("damping_Ns_per_m", "F*T/L"),
        "travel_min": ("travel_min_m", "L"), "travel_max": ("travel_max_m", "L"),
        "stop_stiffness": ("stop_stiffness_N_per_m", "F/L"),
        "piston_area_primary": ("piston_area_primary_m2", "L2"),
        "piston_area_secondary": ("piston_area_secondary_m2", "L2"),
    },
    "drive": {
        "primary_mode": ("primary_mode", DRIVE_MODES), "secondary_mode": ("secondary_mode", DRIVE_MODES),
        "primary_torque": ("primary_torque_Nm", "TQ"), "load_torque": ("load_torque_Nm", "TQ"),
        "primary_speed": ("primary_speed_rad_per_s", "W"), "secondary_speed": ("secondary_speed_rad_per_s", "W"),
        "speed_gain": ("speed_gain_Nms_per_rad", "TQ*T"), "speed_integral_gain": ("speed_integral_gain_Nm_per_rad", "TQ/ANG"),
        "primary_pressure": ("primary_pressure_Pa", "P"), "secondary_pressure": ("secondary_pressure_Pa", "P"),
    },
    "initial": {
        "ratio": ("ratio", "1"), "chain_speed": ("chain_speed_m_per_s", "V"),
        "settle_time": ("settle_time_s", "T"), "settle_damping": ("settle_damping_Ns_per_m", "F*T/L"),
        "settle_window": ("settle_window_s", "T"), "settle_tolerance": ("settle_tolerance", "1"),
        "settle_max_time": ("settle_max_time_s", "T"),
    },
    "integrator": {
        "method": ("method", INTEGRATORS), "dt": ("dt_s", "T|auto"), "step_safety": ("step_safety", "1"),
    },
    "hydraulics": {
        "mode": ("mode", HYDRAULIC_MODES), "valve_bandwidth": ("valve_bandwidth_Hz", "1/T"),
        "discharge_coefficient": ("discharge_coefficient", "1"), "valve_area": ("valve_area_m2", "L2"),
        "oil_density": ("oil_density_kg_per_m3", "M/L3"), "bulk_modulus": ("bulk_modulus_Pa", "P"),
        "dead_volume": ("dead_volume_m3", "L3"), "supply_pressure": ("supply_pressure_Pa", "P"),
        "max_flow": ("max_flow_m3_per_s", "L3/T"), "laminar_pressure": ("laminar_pressure_Pa", "P"),
    },
}

# keys that may be left out (the dataclass default applies); the settling keys came later
_OPTIONAL_KEYS: dict[str, set[str]] = {"initial": {"settle_damping", "settle_window", "settle_tolerance",
                                                   "settle_max_time"}}


def _coerce_override(key: str, typ: Any, value: Any) -> Any:
    if isinstance(value, str):
        try:
            value = _as_num(yaml.safe_load(value))
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}: cannot parse {value!r}: {exc}") from None
    t = str(typ)
    if "int" in t and "float" not in t:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"--set {key}: expected an integer, got {value!r}")
        return value
    if "tuple" in t:
        if not (isinstance(value, (list, tuple)) and len(value) == 2):
            raise ConfigError(f"--set {key}: expected [x, y] in metres, got {value!r}")
        return (float(value[0]), float(value[1]))
    if "str" in t and "float" not in t:
        return str(value)
    if value is None or value == "auto":
        if "None" in t:
            return None
        raise ConfigError(f"--set {key}: a number is required")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"--set {key}: expected a number in SI units, got {value!r}")
    return float(value)


def _quantity(where: str, raw: Any, dim: str) -> Any:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping {{value: ..., unit: ..., source: ...}}, got {raw!r}")
    extra = set(raw) - {"value", "unit", "source", "assumption"}
    if extra:
        raise ConfigError(f"{where}: unknown key(s) {sorted(extra)} (allowed: value, unit, source, assumption)")
    if "value" not in raw or "unit" not in raw:
        raise ConfigError(f"{where}: needs both 'value' and 'unit'")
    if "source" not in raw and "assumption" not in raw:
        raise ConfigError(f"{where}: cite a 'source' or state an 'assumption'")
    value, unit = raw["value"], raw["unit"]
    if dim == "T|auto" and value == "auto":
        return None
    value = [_as_num(v) for v in value] if isinstance(value, list) else _as_num(value)
    if unit not in UNITS:
        raise ConfigError(f"{where}: unknown unit {unit!r}")
    udim, factor = UNITS[unit]
    want = "L" if dim == "L2vec" else dim.split("|")[0]
    if udim != want:
        raise ConfigError(f"{where}: unit {unit!r} has the wrong dimension (expected {want})")
    if dim == "L2vec":
        if not (isinstance(value, list) and len(value) == 2 and all(_is_num(v) for v in value)):
            raise ConfigError(f"{where}: expected a 2-vector [x, y], got {value!r}")
        return (float(value[0]) * factor, float(value[1]) * factor)
    if not _is_num(value):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    return float(value) * factor


def _as_num(v: Any) -> Any:
    """PyYAML (YAML 1.1) reads ``2.0761e9`` as a string: accept numeric strings."""
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _section(path: str, name: str, raw: Any) -> Any:
    where = f"{path}: {name}"
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping")
    spec = _KEYS[name]
    unknown = set(raw) - set(spec)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {', '.join(spec)}")
    optional = _OPTIONAL_KEYS.get(name, set())
    if name == "hydraulics" and raw.get("mode") != "valve":   # the ideal source needs no valve data
        optional = set(spec) - {"mode"}
    missing = set(spec) - set(raw) - optional
    if missing:
        raise ConfigError(f"{where}: missing key(s) {sorted(missing)}")
    kw: dict[str, Any] = {}
    for key, (attr, kind) in spec.items():
        here = f"{where}.{key}"
        if key not in raw:          # optional key: the dataclass default
            continue
        val = raw[key]
        if kind is int:
            if isinstance(val, Mapping):
                val = val.get("value")
            if not isinstance(val, int) or isinstance(val, bool):
                raise ConfigError(f"{here}: expected an integer, got {val!r}")
            kw[attr] = val
        elif isinstance(kind, tuple):
            if val not in kind:
                raise ConfigError(f"{here}: {val!r} is not one of {', '.join(kind)}")
            kw[attr] = val
        else:
            kw[attr] = _quantity(here, val, kind)
    return _SECTIONS[name](**kw)


def _check(cond: bool, where: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{where}: {msg}")


def validate(cfg: Config, where: str | None = None) -> None:
    """Physical sanity checks; raises :class:`ConfigError` naming the offending key."""
    w = where or cfg.source_file or cfg.name
    c, p, k, f, s, d, i, g = (cfg.chain, cfg.pulleys, cfg.contact, cfg.friction, cfg.sheaves,
                              cfg.drive, cfg.initial, cfg.integrator)
    for where_key, val, allowed in (("contact.law", k.law, CONTACT_LAWS), ("friction.law", f.law, FRICTION_LAWS),
                                    ("sheaves.mode", s.mode, SHEAVE_MODES), ("drive.primary_mode", d.primary_mode, DRIVE_MODES),
                                    ("drive.secondary_mode", d.secondary_mode, DRIVE_MODES),
                                    ("integrator.method", g.method, INTEGRATORS)):
        _check(val in allowed, f"{w}: {where_key}", f"{val!r} is not one of {', '.join(allowed)}")
    _check(c.n_elements >= 12, f"{w}: chain.n_elements", f"{c.n_elements} is too few to wrap two pulleys (>= 12)")
    for name in ("pitch_m", "mass_kg", "inertia_kgm2", "joint_stiffness_N_per_m"):
        _check(getattr(c, name) > 0, f"{w}: chain.{name}", f"must be > 0, got {getattr(c, name)}")
    _check(c.joint_damping_Ns_per_m >= 0, f"{w}: chain.joint_damping", "must be >= 0")
    _check(c.base_radius_m >= 0, f"{w}: chain.base_radius", f"must be >= 0 (0 = pinned), got {c.base_radius_m}")
    chord = math.dist(c.rear_contact_m, c.front_contact_m)
    _check(abs(chord - c.pitch_m) <= PITCH_REL_TOLERANCE * c.pitch_m, f"{w}: chain.front_contact",
           f"|front - rear| = {chord * 1e3:.6f} mm must equal the pitch {c.pitch_m * 1e3:.6f} mm")
    _check(0 < p.half_angle_rad < math.radians(45), f"{w}: pulleys.half_angle",
           f"beta must lie in (0, 45) deg, got {math.degrees(p.half_angle_rad):.4g} deg")
    for name in ("centre_distance_m", "pin_half_length_m", "inertia_kgm2"):
        _check(getattr(p, name) > 0, f"{w}: pulleys.{name}", "must be > 0")
    # z0_ref is the half-gap extrapolated to radius 0: negative on large pulleys, but the pins must fit somewhere
    _check(p.z0_ref_m < p.pin_half_length_m, f"{w}: pulleys.z0_ref", "must be below pin_half_length")
    _check(p.bearing_damping_Nms_per_rad >= 0, f"{w}: pulleys.bearing_damping", "must be >= 0")
    _check(c.n_elements * c.pitch_m > 2.2 * p.centre_distance_m, f"{w}: chain.n_elements",
           f"chain length {c.n_elements * c.pitch_m:.4f} m cannot wrap two pulleys {p.centre_distance_m} m apart "
           "(scale pulleys.centre_distance with N/75)")
    _check(k.linear_stiffness_N_per_m > 0, f"{w}: contact.linear_stiffness", "must be > 0")
    _check(k.hertz_stiffness_N_per_m15 > 0, f"{w}: contact.hertz_stiffness", "must be > 0")
    for name in ("pin_modulus_Pa", "pin_area_m2", "pin_length_m"):
        _check(getattr(k, name) > 0, f"{w}: contact.{name}", "must be > 0")
    _check(k.damping_Ns_per_m >= 0, f"{w}: contact.damping", "must be >= 0")
    _check(0 <= f.mu_dynamic <= f.mu_static < 2, f"{w}: friction.mu_dynamic",
           f"need 0 <= mu_dynamic <= mu_static < 2, got {f.mu_dynamic}, {f.mu_static}")
    _check(f.stick_velocity_m_per_s > 0, f"{w}: friction.stick_velocity", "must be > 0")
    _check(f.stick_time_constant_s > 0, f"{w}: friction.stick_time_constant", "must be > 0")
    _check(f.tangential_stiffness_N_per_m > 0, f"{w}: friction.tangential_stiffness", "must be > 0")
    _check(f.tangential_damping_Ns_per_m >= 0, f"{w}: friction.tangential_damping", "must be >= 0")
    _check(s.mass_kg > 0, f"{w}: sheaves.mass", "must be > 0")
    _check(s.damping_Ns_per_m >= 0, f"{w}: sheaves.damping", "must be >= 0")
    _check(s.travel_min_m < s.travel_max_m, f"{w}: sheaves.travel_max", "must exceed travel_min")
    _check(s.stop_stiffness_N_per_m > 0, f"{w}: sheaves.stop_stiffness", "must be > 0")
    _check(s.piston_area_primary_m2 > 0 and s.piston_area_secondary_m2 > 0,
           f"{w}: sheaves.piston_area_primary", "piston areas must be > 0")
    _check(d.primary_pressure_Pa >= 0 and d.secondary_pressure_Pa >= 0, f"{w}: drive.primary_pressure",
           "pressures must be >= 0")
    _check(d.speed_gain_Nms_per_rad >= 0 and d.speed_integral_gain_Nm_per_rad >= 0, f"{w}: drive.speed_gain",
           "gains must be >= 0")
    _check(0.3 <= i.ratio <= 3.0, f"{w}: initial.ratio", f"ratio {i.ratio} outside [0.3, 3]")
    _check(i.settle_time_s >= 0, f"{w}: initial.settle_time", "must be >= 0")
    _check(i.settle_damping_Ns_per_m >= 0, f"{w}: initial.settle_damping", "must be >= 0")
    _check(i.settle_window_s > 0, f"{w}: initial.settle_window", "must be > 0")
    _check(0 < i.settle_tolerance < 1, f"{w}: initial.settle_tolerance", "must lie in (0, 1)")
    _check(i.settle_max_time_s >= i.settle_time_s, f"{w}: initial.settle_max_time", "must be >= settle_time")
    _check(g.dt_s is None or g.dt_s > 0, f"{w}: integrator.dt", "must be > 0 or 'auto'")
    h = cfg.hydraulics
    _check(h.mode in HYDRAULIC_MODES, f"{w}: hydraulics.mode", f"{h.mode!r} is not one of {', '.join(HYDRAULIC_MODES)}")
    for key, name, unit, scale in (("valve_bandwidth", "valve_bandwidth_Hz", "Hz", 1.0),
                                   ("valve_area", "valve_area_m2", "mm^2", 1e6),
                                   ("oil_density", "oil_density_kg_per_m3", "kg/m^3", 1.0),
                                   ("bulk_modulus", "bulk_modulus_Pa", "GPa", 1e-9),
                                   ("dead_volume", "dead_volume_m3", "cm^3", 1e6),
                                   ("supply_pressure", "supply_pressure_Pa", "MPa", 1e-6),
                                   ("max_flow", "max_flow_m3_per_s", "L/min", 6e4),
                                   ("laminar_pressure", "laminar_pressure_Pa", "MPa", 1e-6)):
        v = getattr(h, name)
        _check(v > 0, f"{w}: hydraulics.{key}", f"must be > 0, got {v * scale:.6g} {unit}")
    _check(0 < h.discharge_coefficient <= 1, f"{w}: hydraulics.discharge_coefficient",
           f"must lie in (0, 1], got {h.discharge_coefficient:g}")
    if h.mode == "valve" and s.mode == "pressure":
        for key, val in (("drive.primary_pressure", d.primary_pressure_Pa),
                         ("drive.secondary_pressure", d.secondary_pressure_Pa)):
            _check(val <= h.supply_pressure_Pa, f"{w}: hydraulics.supply_pressure",
                   f"{h.supply_pressure_Pa / 1e6:.4g} MPa is below the commanded {key} "
                   f"{val / 1e6:.4g} MPa: the valve cannot reach it")
    _check(0 < g.step_safety <= 1, f"{w}: integrator.step_safety", "must lie in (0, 1]")


def resolve_shipped_yaml(name_or_path: str | Path, directory: Path, what: str) -> Path:
    """A shipped YAML file of ``directory`` by name, or a path to a YAML file; else one clear error."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    cand = directory / f"{name_or_path}.yaml"
    if cand.exists():
        return cand
    shipped = ", ".join(sorted(x.stem for x in directory.glob("*.yaml")))
    raise ConfigError(f"{name_or_path}: no such {what} file or shipped {what} (shipped: {shipped})")


def read_yaml_mapping(path: Path) -> Mapping:
    """The top-level mapping of a YAML file: the project's one YAML file reader.

    Configurations, scenarios and sweep specs all come through here.

    Raises
    ------
    ConfigError
        One line naming the file when it cannot be read, is not valid YAML or is not a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{path}: expected a mapping at top level")
    return raw


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A shipped set by name (``thesis_involute``) or a path to a YAML file."""
    return resolve_shipped_yaml(name_or_path, CONFIG_DIR, "configuration")


def load_config(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Config:
    """Read, convert to SI and validate a configuration file (the project's only YAML reader)."""
    path = resolve_config_path(name_or_path)
    where = str(path)
    raw = read_yaml_mapping(path)
    allowed = set(_SECTIONS) | {"name", "description"}
    unknown = set(raw) - allowed
    if unknown:
        raise ConfigError(f"{where}: unknown top-level key(s) {sorted(unknown)}; allowed: {', '.join(sorted(allowed))}")
    missing = set(_SECTIONS) - set(raw) - _OPTIONAL_SECTIONS
    if missing:
        raise ConfigError(f"{where}: missing section(s) {sorted(missing)}")
    sections = {name: _section(where, name, raw[name]) for name in _SECTIONS if name in raw}
    cfg = Config(name=str(raw.get("name", path.stem)), description=str(raw.get("description", "")),
                 source_file=where, **sections)
    validate(cfg, where)
    if overrides:
        cfg = cfg.with_overrides(overrides)
    return cfg


def shipped_configs() -> list[str]:
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def parse_set_args(items: list[str] | None) -> dict[str, str]:
    """``["a.b=1", ...]`` -> ``{"a.b": "1"}`` with a clear error for malformed items."""
    out: dict[str, str] = {}
    for item in items or []:
        key, eq, val = item.partition("=")
        if not eq or not key:
            raise ConfigError(f"--set {item!r}: expected key=value")
        out[key.strip()] = val.strip()
    return out


__all__ = [
    "ChainParams", "PulleyParams", "ContactParams", "FrictionParams", "SheaveParams", "DriveParams",
    "InitialParams", "IntegratorParams", "HydraulicsParams", "Config", "ConfigError", "load_config", "validate",
    "shipped_configs", "resolve_config_path", "parse_set_args", "CONFIG_DIR",
]

