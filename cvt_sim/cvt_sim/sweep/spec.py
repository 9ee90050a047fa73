"""Sweep specifications: a YAML file validated into a list of points before anything runs.

A spec names a base configuration, the axes of a grid (a Cartesian product) and/or a
list of explicit points, the clamping strategy, the run protocol and the metrics::

    name: rb_ratio_study
    config: physical_involute            # shipped set, or a YAML path (relative to the spec)
    set:                                  # base overrides: any `--set` key, SI
      drive.load_torque_Nm: 20
    grid:                                 # every combination of these axes
      ratio: [0.8, 1.0, 1.25]
      chain.base_radius_m: [0, 56.2327e-3, 75e-3]
    points:                               # and/or explicit points, appended after the grid
      - {ratio: 1.0, load_torque_Nm: 40}
    clamp: {strategy: rule, safety_factor: 1.3}
    protocol: {method: linear_implicit, dt: auto, warmup_s: 0.05, window_s: 0.1, record_dt_s: 1.0e-4}
    metrics: [efficiency, losses, slip, tensions, creep, ripple, polygonal, clamp]

An axis is a configuration key (``section.field`` as in ``cvt_sim/params.py``, SI), one of
:data:`POINT_AXES`, or a protocol key per point (``protocol.method``, ``protocol.dt``, ...).  Every point's configuration is built and validated here, so a bad key, a
bad value or an empty grid is one :class:`SpecError` naming the spec file and the key.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .. import __version__
from ..control import DEFAULT_MIN_CLAMP_FORCE_N, DEFAULT_SAFETY_FACTOR
from ..params import INTEGRATORS, Config, ConfigError, load_config, read_yaml_mapping

# Axes that are not configuration keys (units in the names, SI).
POINT_AXES: dict[str, str] = {
    "ratio": "-",                      # geometric ratio R_s / R_p the chain is wrapped at
    "primary_speed_rad_per_s": "rad/s",  # input speed (primary speed-loop set point)
    "load_torque_Nm": "N*m",           # output (load) torque on the secondary
    "input_torque_Nm": "N*m",          # nominal input torque: load = T_in * ratio (lossless), clamp from T_in
    "clamp_strategy": "-",             # config | rule
    "clamp_safety_factor": "-",        # SF of the clamp rule
}
CLAMP_STRATEGIES = ("config", "rule")
PROTOCOL_AXIS_PREFIX = "protocol."   # e.g. protocol.method, protocol.dt: the run protocol per point

METRIC_GROUPS: dict[str, str] = {
    "efficiency": "window efficiency and power balance",
    "losses": "every loss term (friction, joint damping, contact damping, bearing, sheave)",
    "slip": "slip fraction of the pins in contact and speed loss",
    "tensions": "tight- and slack-span tensions, largest tension",
    "creep": "ratio creep rates over the window",
    "ripple": "peak-to-peak and RMS chain-torque ripple on both pulleys",
    "polygonal": "span y-force amplitudes at polygonal orders 1-3 (needs element records)",
    "clamp": "clamp forces and pressures",
}

PROTOCOL_DEFAULTS: dict[str, Any] = {
    "method": None,           # integrator: None = the configuration's
    "dt": "auto",             # step [s], or auto = the computed stability limit
    "settle_time_s": None,    # None = the configuration's initial.settle_time
    "warmup_s": 0.05,         # simulated time after settling before the window [s]
    "window_s": 0.1,          # analysis window [s]
    "record_dt_s": 1.0e-4,    # record interval in the window [s] (10 kHz: polygonal orders up to ~20)
    "steady_tolerance": 0.01,  # relative change of the mean output speed between window halves
}
CLAMP_DEFAULTS: dict[str, Any] = {"strategy": "config", "safety_factor": DEFAULT_SAFETY_FACTOR,
                                  "min_force_N": DEFAULT_MIN_CLAMP_FORCE_N}
TOP_KEYS = ("name", "description", "config", "set", "grid", "points", "clamp", "protocol", "metrics")
MAX_POINTS = 100_000          # a guard against a typo that asks for a combinatorial explosion


class SpecError(ValueError):
    """A sweep specification is malformed: one line naming the file and the key."""


@dataclass(frozen=True)
class SweepSpec:
    name: str
    description: str
    config: str                               # as given (shipped name or path resolved to absolute)
    base_set: dict[str, Any]
    axes: dict[str, list[Any]]
    extra_points: list[dict[str, Any]]
    clamp: dict[str, Any]
    protocol: dict[str, Any]
    metrics: list[str]
    source_file: str = ""
    points: list[dict[str, Any]] = field(default_factory=list)   # resolved, hashed point dicts

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.pop("points")
        d.pop("source_file")
        return d


def config_fingerprint(cfg: Config) -> str:
    """SHA-256 of every value of a configuration (not its file path): part of a point's identity."""
    d = dataclasses.asdict(cfg)
    d.pop("source_file", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=repr).encode()).hexdigest()


KEY_EXCLUDE = ("config", "point_id")   # the file path is not an input: the configuration's values are


def point_key(point: Mapping[str, Any]) -> str:
    """Hash of a point's full inputs (canonical JSON, configuration values included): the resume key."""
    d = {k: v for k, v in point.items() if k not in KEY_EXCLUDE}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=repr).encode()).hexdigest()[:20]


def _number(where: str, v: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            raise SpecError(f"{where}: expected a number, got {v!r}") from None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(f"{where}: expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise SpecError(f"{where}: must be > 0, got {v}")
    if nonneg and not v >= 0:
        raise SpecError(f"{where}: must be >= 0, got {v}")
    return float(v)


def _check_axis_value(where: str, axis: str, v: Any) -> Any:
    if axis == "clamp_strategy":
        if v not in CLAMP_STRATEGIES:
            raise SpecError(f"{where}: {v!r} is not one of {', '.join(CLAMP_STRATEGIES)}")
        return v
    if axis.startswith(PROTOCOL_AXIS_PREFIX):
        key = axis[len(PROTOCOL_AXIS_PREFIX):]
        if key not in PROTOCOL_DEFAULTS:
            raise SpecError(f"{where}: unknown protocol key {key!r}; allowed: {', '.join(PROTOCOL_DEFAULTS)}")
        try:
            return _check_protocol("protocol", {key: v})[key]
        except SpecError as exc:
            raise SpecError(f"{where}: {exc}") from None
    if axis in POINT_AXES:
        x = _number(where, v, positive=axis in ("ratio", "clamp_safety_factor"))
        if axis == "ratio" and not 0.3 <= x <= 3.0:
            raise SpecError(f"{where}: ratio {x} outside [0.3, 3]")
        if axis == "clamp_safety_factor" and x < 1:
            raise SpecError(f"{where}: the safety factor must be >= 1, got {x}")
        return x
    return v            # a config key: checked by building the configuration


def _check_protocol(where: str, raw: Any) -> dict[str, Any]:
    raw = {} if raw is None else raw
    if not isinstance(raw, Mapping):
        raise SpecError(f"{where}: expected a mapping")
    unknown = set(raw) - set(PROTOCOL_DEFAULTS)
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {', '.join(PROTOCOL_DEFAULTS)}")
    p = dict(PROTOCOL_DEFAULTS, **raw)
    if p["method"] is not None and p["method"] not in INTEGRATORS:
        raise SpecError(f"{where}.method: {p['method']!r} is not one of {', '.join(INTEGRATORS)}")
    if p["dt"] != "auto":
        p["dt"] = _number(f"{where}.dt", p["dt"], positive=True)
    if p["settle_time_s"] is not None:
        p["settle_time_s"] = _number(f"{where}.settle_time_s", p["settle_time_s"], nonneg=True)
    p["warmup_s"] = _number(f"{where}.warmup_s", p["warmup_s"], nonneg=True)
    p["window_s"] = _number(f"{where}.window_s", p["window_s"], positive=True)
    p["record_dt_s"] = _number(f"{where}.record_dt_s", p["record_dt_s"], positive=True)
    p["steady_tolerance"] = _number(f"{where}.steady_tolerance", p["steady_tolerance"], positive=True)
    if p["record_dt_s"] * 8 > p["window_s"]:
        raise SpecError(f"{where}.window_s: {p['window_s']} s holds fewer than 8 records of "
                        f"record_dt_s = {p['record_dt_s']} s")
    return p


def _check_clamp(where: str, raw: Any) -> dict[str, Any]:
    raw = {} if raw is None else raw
    if not isinstance(raw, Mapping):
        raise SpecError(f"{where}: expected a mapping")
    unknown = set(raw) - set(CLAMP_DEFAULTS)
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {', '.join(CLAMP_DEFAULTS)}")
    c = dict(CLAMP_DEFAULTS, **raw)
    if c["strategy"] not in CLAMP_STRATEGIES:
        raise SpecError(f"{where}.strategy: {c['strategy']!r} is not one of {', '.join(CLAMP_STRATEGIES)}")
    c["safety_factor"] = _number(f"{where}.safety_factor", c["safety_factor"])
    if c["safety_factor"] < 1:
        raise SpecError(f"{where}.safety_factor: must be >= 1, got {c['safety_factor']}")
    c["min_force_N"] = _number(f"{where}.min_force_N", c["min_force_N"], nonneg=True)
    return c


def _check_metrics(where: str, raw: Any) -> list[str]:
    if raw is None or raw == "all" or raw == ["all"]:
        return list(METRIC_GROUPS)
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{where}: expected a non-empty list of {', '.join(METRIC_GROUPS)} (or 'all')")
    bad = [m for m in raw if m not in METRIC_GROUPS]
    if bad:
        raise SpecError(f"{where}: unknown metric(s) {bad}; known: {', '.join(METRIC_GROUPS)}")
    return [m for m in METRIC_GROUPS if m in raw]


def _is_axis(key: str) -> bool:
    return key in POINT_AXES or key.startswith(PROTOCOL_AXIS_PREFIX)


def _split(values: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(point axes, config overrides) of one point's values."""
    axes = {k: v for k, v in values.items() if _is_axis(k)}
    cfg = {k: v for k, v in values.items() if not _is_axis(k)}
    return axes, cfg


def build_spec(raw: Any, source: str = "<spec>", base_dir: Path | None = None) -> SweepSpec:
    """Validate a parsed spec mapping and resolve every point (configuration built and checked)."""
    if not isinstance(raw, Mapping):
        raise SpecError(f"{source}: expected a mapping at top level")
    unknown = set(raw) - set(TOP_KEYS)
    if unknown:
        raise SpecError(f"{source}: unknown top-level key(s) {sorted(unknown)}; allowed: {', '.join(TOP_KEYS)}")
    if "config" not in raw:
        raise SpecError(f"{source}: missing key 'config' (a shipped set name or a YAML path)")
    config = str(raw["config"])
    if config.endswith((".yaml", ".yml")) and base_dir is not None and not Path(config).is_absolute():
        config = str((base_dir / config).resolve())
    base_set = raw.get("set") or {}
    if not isinstance(base_set, Mapping):
        raise SpecError(f"{source}: set: expected a mapping of section.field: value")
    grid = raw.get("grid") or {}
    if not isinstance(grid, Mapping):
        raise SpecError(f"{source}: grid: expected a mapping of axis: [values]")
    axes: dict[str, list[Any]] = {}
    for axis, vals in grid.items():
        if not isinstance(vals, list):
            vals = [vals]
        if not vals:
            raise SpecError(f"{source}: grid.{axis}: empty list of values")
        axes[str(axis)] = [_check_axis_value(f"{source}: grid.{axis}[{i}]", axis, v) for i, v in enumerate(vals)]
    extra = raw.get("points") or []
    if not isinstance(extra, list) or not all(isinstance(p, Mapping) for p in extra):
        raise SpecError(f"{source}: points: expected a list of mappings axis: value")
    extra_pts = [{str(k): _check_axis_value(f"{source}: points[{i}].{k}", k, v) for k, v in p.items()}
                 for i, p in enumerate(extra)]
    n_grid = math.prod(len(v) for v in axes.values()) if axes else 0
    if n_grid + len(extra_pts) == 0:
        raise SpecError(f"{source}: the sweep has no points (empty grid and no points)")
    if n_grid + len(extra_pts) > MAX_POINTS:
        raise SpecError(f"{source}: {n_grid + len(extra_pts)} points exceed the limit of {MAX_POINTS}")
    spec = SweepSpec(
        name=str(raw.get("name", Path(source).stem)), description=str(raw.get("description", "")),
        config=config, base_set={str(k): v for k, v in base_set.items()}, axes=axes, extra_points=extra_pts,
        clamp=_check_clamp(f"{source}: clamp", raw.get("clamp")),
        protocol=_check_protocol(f"{source}: protocol", raw.get("protocol")),
        metrics=_check_metrics(f"{source}: metrics", raw.get("metrics")), source_file=source)
    base_axes, base_cfg = _split(spec.base_set)
    if base_axes:
        raise SpecError(f"{source}: set: {sorted(base_axes)} are point axes: put them in grid or points")
    try:
        base = load_config(config)
    except ConfigError as exc:
        raise SpecError(f"{source}: config: {exc}") from None
    combos = [dict(zip(axes, vals)) for vals in itertools.product(*axes.values())] if axes else []
    points = []
    for i, values in enumerate(combos + extra_pts):
        where = f"grid point {i}" if i < len(combos) else f"points[{i - len(combos)}]"
        points.append(resolve_point(spec, base, base_cfg, values, f"{source}: {where}"))
    object.__setattr__(spec, "points", points)
    return spec


def resolve_point(spec: SweepSpec, base: Config, base_cfg: Mapping[str, Any], values: Mapping[str, Any],
                  where: str) -> dict[str, Any]:
    """One point as a plain, JSON-serialisable dict: everything the point function needs."""
    ax, cfg_over = _split(values)
    overrides = dict(base_cfg, **cfg_over)
    if "load_torque_Nm" in ax and "input_torque_Nm" in ax:
        raise SpecError(f"{where}: give load_torque_Nm or input_torque_Nm, not both")
    if "drive.load_torque_Nm" in overrides and ("load_torque_Nm" in ax or "input_torque_Nm" in ax):
        raise SpecError(f"{where}: drive.load_torque_Nm and a torque axis both set the load")
    try:
        cfg = base.with_overrides(overrides)
    except ConfigError as exc:
        raise SpecError(f"{where}: {exc}") from None
    proto = dict(spec.protocol)
    proto.update({k[len(PROTOCOL_AXIS_PREFIX):]: ax.pop(k) for k in list(ax) if k.startswith(PROTOCOL_AXIS_PREFIX)})
    proto = _check_protocol(where, proto)
    clamp = dict(spec.clamp)
    if "clamp_strategy" in ax:
        clamp["strategy"] = ax.pop("clamp_strategy")
    if "clamp_safety_factor" in ax:
        clamp["safety_factor"] = ax.pop("clamp_safety_factor")
    point = {
        "config": spec.config, "config_name": cfg.name, "config_digest": config_fingerprint(cfg),
        "set": {k: _value_of(cfg, k) for k in sorted(overrides)},     # as validated: typed, SI
        "ratio": float(ax.get("ratio", cfg.initial.ratio)),
        "primary_speed_rad_per_s": float(ax.get("primary_speed_rad_per_s", cfg.drive.primary_speed_rad_per_s)),
        "load_torque_Nm": ax.get("load_torque_Nm"), "input_torque_Nm": ax.get("input_torque_Nm"),
        "clamp": clamp, "protocol": proto, "metrics": list(spec.metrics),
        "cvt_sim_version": __version__,
    }
    point["point_id"] = point_key(point)
    return point


def _value_of(cfg: Config, key: str) -> Any:
    section, _, name = key.partition(".")
    v = getattr(getattr(cfg, section), name)
    return list(v) if isinstance(v, tuple) else v


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec YAML file (every point's configuration is built and checked)."""
    p = Path(path)
    if not p.is_file():
        raise SpecError(f"{path}: no such sweep spec file")
    try:
        raw = read_yaml_mapping(p)
    except ConfigError as exc:
        raise SpecError(str(exc)) from None
    return build_spec(raw, str(path), p.resolve().parent)
