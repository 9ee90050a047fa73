"""Scenarios: time tables of setpoints for a controlled run (``configs/scenarios/*.yaml``).

A scenario is separate from the model (PyBaMM ``Experiment``): it says what the
transmission controller is asked to do over simulated time, not what the chain
is.  ``tcu_node`` plays one (parameter ``scenario``); so can any other driver.

File format::

    name: ratio_step
    description: ...
    channels:                     # every channel: unit, interpolation (linear | step)
      ratio: {unit: "-", interpolation: step}
      input_torque: {unit: "N*m", interpolation: linear}
      load_torque: {unit: "N*m", interpolation: linear}
      load_damping: {unit: "N*m*s/rad", interpolation: step}
    table:                        # t, then one value per channel in the order above
      - [0.0, 1.0, 20, 0, 0.5]
      - [2.0, 1.3, 20, 0, 0.5]
    time_unit: s                  # optional (s | ms), default s

Channels: ``ratio`` (ratio setpoint R_s / R_p), ``input_torque`` (input-torque
demand, drive-positive), ``load_torque`` (constant part of the load on the
secondary), ``load_damping`` (speed-proportional part: the load is
``load_torque + load_damping * (omega_secondary - load_speed)``: with ``load_speed``
absent or 0 a road load that gives a torque-driven drive line a steady operating
point; with a ``load_speed`` a dynamometer in speed mode that holds the secondary
near that speed with stiffness ``load_damping``, as a test bench holds vehicle speed
through a kickdown).  Values hold after the last row.  Every error names the file and the key or row.
"""
from __future__ import annotations

from bisect import bisect_right

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .params import UNITS, ConfigError, read_yaml_mapping, resolve_shipped_yaml

SCENARIO_DIR = Path(__file__).resolve().parent / "configs" / "scenarios"

# channel -> (dimension of its unit, allowed range in SI, meaning)
CHANNELS: dict[str, tuple[str, tuple[float, float], str]] = {
    "ratio": ("1", (0.3, 3.0), "ratio setpoint R_secondary / R_primary"),
    "input_torque": ("TQ", (-1e4, 1e4), "input-torque demand on the primary [N m], drive-positive"),
    "load_torque": ("TQ", (-1e4, 1e4), "constant load torque on the secondary [N m], positive resisting"),
    "load_damping": ("TQ*T", (0.0, 1e3), "speed-proportional load [N m s/rad]: load += value * (omega_s - load_speed)"),
    "load_speed": ("W", (0.0, 1e4), "dynamometer speed setpoint [rad/s] of the load's speed term (default 0: a road load)"),
}
INTERPOLATIONS = ("linear", "step")
_TIME_UNITS = {"s": 1.0, "ms": 1e-3}


@dataclass(frozen=True)
class Scenario:
    """A validated time table; ``at(t)`` gives every channel's value (SI) at scenario time ``t``."""

    name: str
    description: str
    source_file: str
    channels: tuple[str, ...]
    interpolation: tuple[str, ...]
    times_s: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]      # values[row][channel], SI

    @property
    def duration_s(self) -> float:
        return self.times_s[-1]

    def at(self, t: float) -> dict[str, float]:
        ts = self.times_s
        if t <= ts[0]:
            return dict(zip(self.channels, self.values[0]))
        if t >= ts[-1]:
            return dict(zip(self.channels, self.values[-1]))
        i = _row_before(ts, t)
        w = (t - ts[i]) / (ts[i + 1] - ts[i])
        out = {}
        for j, (ch, mode) in enumerate(zip(self.channels, self.interpolation)):
            a, b = self.values[i][j], self.values[i + 1][j]
            out[ch] = a if mode == "step" else a + w * (b - a)
        return out

    def get(self, t: float, channel: str, default: float | None = None) -> float | None:
        return self.at(t).get(channel, default)


def _row_before(ts: tuple[float, ...], t: float) -> int:
    """The last row at or before ``t`` that has a row after it (0 before the first)."""
    return max(0, min(bisect_right(ts, t) - 1, len(ts) - 2))


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    return resolve_shipped_yaml(name_or_path, SCENARIO_DIR, "scenario")


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def _num(v: Any) -> float | None:
    if isinstance(v, str):            # PyYAML reads 2.0e3 as a string (YAML 1.1)
        try:
            v = float(v)
        except ValueError:
            return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario; raises :class:`ConfigError` naming the file and the key or row."""
    path = resolve_scenario_path(name_or_path)
    w = str(path)
    raw = read_yaml_mapping(path)
    allowed = {"name", "description", "channels", "table", "time_unit"}
    unknown = set(raw) - allowed
    if unknown:
        raise ConfigError(f"{w}: unknown key(s) {sorted(unknown)}; allowed: {', '.join(sorted(allowed))}")
    for key in ("channels", "table"):
        if key not in raw:
            raise ConfigError(f"{w}: missing key {key!r}")
    tu = raw.get("time_unit", "s")
    if tu not in _TIME_UNITS:
        raise ConfigError(f"{w}: time_unit: {tu!r} is not one of {', '.join(_TIME_UNITS)}")
    chans = raw["channels"]
    if not isinstance(chans, Mapping) or not chans:
        raise ConfigError(f"{w}: channels: expected a mapping of channel: {{unit, interpolation}}")
    names, interp, factors = [], [], []
    for ch, spec in chans.items():
        here = f"{w}: channels.{ch}"
        if ch not in CHANNELS:
            raise ConfigError(f"{here}: unknown channel; known: {', '.join(CHANNELS)}")
        if not isinstance(spec, Mapping) or "unit" not in spec:
            raise ConfigError(f"{here}: expected {{unit: ..., interpolation: linear|step}}")
        extra = set(spec) - {"unit", "interpolation", "description"}
        if extra:
            raise ConfigError(f"{here}: unknown key(s) {sorted(extra)} (allowed: unit, interpolation, description)")
        unit = spec["unit"]
        dim = CHANNELS[ch][0]
        if unit not in UNITS:
            raise ConfigError(f"{here}.unit: unknown unit {unit!r}")
        if UNITS[unit][0] != dim:
            raise ConfigError(f"{here}.unit: {unit!r} has the wrong dimension for {ch} ({CHANNELS[ch][2]})")
        mode = spec.get("interpolation", "linear")
        if mode not in INTERPOLATIONS:
            raise ConfigError(f"{here}.interpolation: {mode!r} is not one of {', '.join(INTERPOLATIONS)}")
        names.append(ch)
        interp.append(mode)
        factors.append(UNITS[unit][1])
    table = raw["table"]
    if not isinstance(table, list) or not table:
        raise ConfigError(f"{w}: table: expected a list of rows [t, {', '.join(names)}]")
    times: list[float] = []
    rows: list[tuple[float, ...]] = []
    for i, row in enumerate(table):
        here = f"{w}: table[{i}]"
        if not isinstance(row, list) or len(row) != len(names) + 1:
            raise ConfigError(f"{here}: expected [t, {', '.join(names)}] ({len(names) + 1} numbers), got {row!r}")
        vals = [_num(v) for v in row]
        bad = [j for j, v in enumerate(vals) if v is None]
        if bad:
            col = "t" if bad[0] == 0 else names[bad[0] - 1]
            raise ConfigError(f"{here}: {col} = {row[bad[0]]!r} is not a finite number")
        t = vals[0] * _TIME_UNITS[tu]
        if t < 0:
            raise ConfigError(f"{here}: t = {row[0]} must be >= 0")
        if times and t <= times[-1]:
            raise ConfigError(f"{here}: t = {row[0]} must be after the previous row's {times[-1] / _TIME_UNITS[tu]:g}")
        si = []
        for ch, f, v in zip(names, factors, vals[1:]):
            x = v * f
            lo, hi = CHANNELS[ch][1]
            if not lo <= x <= hi:
                raise ConfigError(f"{here}: {ch} = {v:g} outside [{lo:g}, {hi:g}] (SI)")
            si.append(x)
        times.append(t)
        rows.append(tuple(si))
    return Scenario(name=str(raw.get("name", path.stem)), description=str(raw.get("description", "")),
                    source_file=w, channels=tuple(names), interpolation=tuple(interp), times_s=tuple(times),
                    values=tuple(rows))


__all__ = ["Scenario", "load_scenario", "shipped_scenarios", "resolve_scenario_path", "CHANNELS", "SCENARIO_DIR"]
