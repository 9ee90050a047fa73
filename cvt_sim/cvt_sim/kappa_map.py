"""The steady-state thrust-ratio map kappa*(ratio, input torque): the ratio controller's feed-forward.

``cvt-sim shiftmap --write-kappa-map FILE`` identifies it from the discrete-chain model
(:mod:`cvt_sim.sweep.shiftmap`); one generated for ``physical_involute`` ships in
``configs/tcu/``.  ``tcu_node`` (parameter ``thrust_ratio.map``) and ``cvt-sim run --scenario``
load it through :func:`load_kappa_map`; :meth:`KappaMap.at` interpolates bilinearly and holds
the edge values beyond the axes.

File format (YAML)::

    format: cvt_sim kappa-star map, version 1
    axes:
      ratio: {unit: "-", values: [...]}            # geometric ratio R_s / R_p, increasing
      input_torque: {unit: "N*m", values: [...]}   # |input torque| (the TCU's torque demand), increasing
    kappa_star: [[...], ...]                        # F_p / F_s holding each ratio: rows ratio, columns torque
    gain: {...}                                     # the fitted k(r) of dr/dt = -k omega_p g(kappa, kappa*)
    config: {name, digest, overrides}; integrator: ...; command: ...; date: ...

Core-level: plain numbers and the project's YAML reader; no ROS.
"""
from __future__ import annotations

from bisect import bisect_right

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .params import CONFIG_DIR, ConfigError, read_yaml_mapping

FORMAT = "cvt_sim kappa-star map, version 1"
MAP_DIR = CONFIG_DIR / "tcu"
AUTO = "auto"                        # thrust_ratio.map: the shipped map of the TCU's configuration, if one ships


class KappaMapError(ConfigError):
    """A kappa* map file that is missing or malformed: one line naming the file and what is wrong."""


@dataclass(frozen=True)
class KappaMap:
    """kappa*(ratio, torque) on a grid; :meth:`at` interpolates bilinearly, clamped at the edges."""

    ratios: tuple[float, ...]
    torques_Nm: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]       # values[i][j] at ratios[i], torques_Nm[j]
    source: str = ""

    def __post_init__(self) -> None:
        _check_axis(self.ratios, "axes.ratio.values", self.source)
        _check_axis(self.torques_Nm, "axes.input_torque.values", self.source)
        if len(self.values) != len(self.ratios) or any(len(r) != len(self.torques_Nm) for r in self.values):
            raise KappaMapError(f"{self.source}: kappa_star has {_shape(self.values)}, expected "
                                f"{len(self.ratios)} rows (ratios) of {len(self.torques_Nm)} values (input torques)")
        for i, row in enumerate(self.values):
            for j, v in enumerate(row):
                if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                    raise KappaMapError(f"{self.source}: kappa_star[{i}][{j}] (ratio {self.ratios[i]:g}, torque "
                                        f"{self.torques_Nm[j]:g} N m) must be a finite number > 0, got {v!r}")

    def at(self, ratio: float, torque_Nm: float) -> float:
        """kappa* at (ratio, |torque|): bilinear inside the grid, the edge values beyond it."""
        i, wr = _bracket(self.ratios, ratio)
        j, wt = _bracket(self.torques_Nm, abs(torque_Nm))
        v = self.values
        i1, j1 = min(i + 1, len(self.ratios) - 1), min(j + 1, len(self.torques_Nm) - 1)
        lo = v[i][j] + wt * (v[i][j1] - v[i][j])
        hi = v[i1][j] + wt * (v[i1][j1] - v[i1][j])
        return float(lo + wr * (hi - lo))


def _shape(values) -> str:
    try:
        return f"{len(values)} rows of {'/'.join(str(len(r)) for r in values)} values" if values else "no rows"
    except TypeError:
        return "not a list of lists"


def _check_axis(xs, key: str, source: str) -> None:
    if len(xs) < 1:
        raise KappaMapError(f"{source}: {key} is empty")
    for x in xs:
        if not (isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)):
            raise KappaMapError(f"{source}: {key} must be finite numbers, got {x!r}")
    if any(b <= a for a, b in zip(xs, xs[1:])):
        raise KappaMapError(f"{source}: {key} must increase strictly, got {list(xs)}")


def _bracket(xs: tuple[float, ...], x: float) -> tuple[int, float]:
    """Index of the cell holding ``x`` and the weight of its upper node (0 or 1 beyond the ends)."""
    if len(xs) == 1 or x <= xs[0]:
        return 0, 0.0
    if x >= xs[-1]:
        return len(xs) - 2, 1.0
    lo = bisect_right(xs, x) - 1
    return lo, (x - xs[lo]) / (xs[lo + 1] - xs[lo])


def resolve_map_path(name_or_path: str, config_name: str = "") -> Path | None:
    """``''`` -> None (the 1-D table); ``auto`` -> the shipped map of ``config_name`` or None; a shipped
    map's name (``kappa_star_physical_involute``) or a path -> that file (which must exist)."""
    s = str(name_or_path).strip()
    if not s:
        return None
    if s == AUTO:
        cand = MAP_DIR / f"kappa_star_{config_name}.yaml"
        return cand if cand.is_file() else None
    p = Path(s)
    if p.suffix not in (".yaml", ".yml"):
        cand = MAP_DIR / f"{s}.yaml"
        if cand.is_file():
            return cand
        shipped = ", ".join(sorted(x.stem for x in MAP_DIR.glob("*.yaml"))) or "none"
        raise KappaMapError(f"{s}: no such kappa* map file or shipped map (shipped: {shipped})")
    if not p.is_file():
        raise KappaMapError(f"{p}: kappa* map file not found")
    return p


def load_kappa_map(path: str | Path) -> KappaMap:
    """Read and check a kappa* map file; a :class:`KappaMapError` (one line naming the file) if it is bad."""
    path = Path(path)
    if not path.is_file():
        raise KappaMapError(f"{path}: kappa* map file not found")
    try:
        raw = read_yaml_mapping(path)
    except ConfigError as exc:
        raise KappaMapError(f"kappa* map: {exc}") from None
    src = str(path)
    if raw.get("format") != FORMAT:
        raise KappaMapError(f"{src}: format must be {FORMAT!r}, got {raw.get('format')!r}")
    axes = raw.get("axes")
    if not isinstance(axes, Mapping):
        raise KappaMapError(f"{src}: missing 'axes' (ratio and input_torque)")
    vals = {}
    for name, unit in (("ratio", "-"), ("input_torque", "N*m")):
        ax = axes.get(name)
        if not isinstance(ax, Mapping) or not isinstance(ax.get("values"), list):
            raise KappaMapError(f"{src}: missing axes.{name}.values (a list)")
        if ax.get("unit") != unit:
            raise KappaMapError(f"{src}: axes.{name}.unit must be {unit!r}, got {ax.get('unit')!r}")
        vals[name] = tuple(ax["values"])
    ks = raw.get("kappa_star")
    if not isinstance(ks, list) or not all(isinstance(r, list) for r in ks):
        raise KappaMapError(f"{src}: kappa_star must be a list of rows (one per ratio), got {type(ks).__name__}")
    return KappaMap(vals["ratio"], vals["input_torque"], tuple(tuple(r) for r in ks), source=src)


def write_kappa_map(path: str | Path, fit, *, form: str, quality: Mapping[str, Any], config_name: str,
                    config_digest: str, overrides: Mapping[str, Any], integrator: Mapping[str, Any], command: str,
                    protocol: Mapping[str, Any], speed_scaling: Mapping[str, Any], excluded: list, date: str) -> Path:
    """Write the map from a fit table (columns ratio, ratio_geometric, input_torque_Nm, kappa_star, k).

    The ratio axis is the measured geometric ratio of each wrapped ratio (mean over torques): the TCU compares
    its setpoint with the plant's geometric ratio.  A (ratio, torque) without a fit is filled from the nearest
    torque of the same ratio and listed under ``filled``.
    """
    import yaml
    import numpy as np
    f = fit[np.isfinite(fit["kappa_star"]) & (fit["kappa_star"] > 0)]
    ratios = sorted(f["ratio"].unique())
    torques = sorted(f["input_torque_Nm"].unique())
    if not ratios or not torques:
        raise ValueError("--write-kappa-map: no (ratio, torque) with a fitted kappa*: nothing to write")
    r_geo = [float(f[f["ratio"] == r]["ratio_geometric"].mean()) for r in ratios]
    table, gains, filled = [], [], []
    for r in ratios:
        g = f[f["ratio"] == r].set_index("input_torque_Nm")
        row = []
        for t in torques:
            if t in g.index:
                row.append(round(float(g.loc[t, "kappa_star"]), 5))
            else:
                near = min(g.index, key=lambda x: abs(x - t))
                row.append(round(float(g.loc[near, "kappa_star"]), 5))
                filled.append({"ratio": float(r), "input_torque_Nm": float(t), "from_torque_Nm": float(near)})
        table.append(row)
        gains.append(round(float(g["k"].median()), 6))
    doc = {
        "format": FORMAT,
        "description": "steady-state thrust ratio kappa* = F_p / F_s that holds the ratio, identified from the "
                       "discrete-chain model by cvt-sim shiftmap (zero of the fitted shift rate)",
        "axes": {"ratio": {"unit": "-", "values": [round(x, 5) for x in r_geo],
                           "note": "geometric ratio R_s / R_p of the plant's status, measured at each wrapped ratio",
                           "wrapped_ratio": [float(x) for x in ratios]},
                 "input_torque": {"unit": "N*m", "values": [float(x) for x in torques],
                                  "note": "|input torque| (the TCU's torque demand)"}},
        "kappa_star": table,
        "gain": {"model": {"force": "dr/dt = -k(r) omega_p (F_p - kappa* F_s) / F_rule",
                           "log": "dr/dt = -k(r) omega_p ln(kappa / kappa*)",
                           "linear": "dr/dt = -k(r) omega_p (kappa - kappa*)"}[form],
                 "form": form, "unit": "1/rad", "k": gains,
                 "note": "median over the input torques per ratio; F_rule: the clamping rule's force"},
        "fit_quality": {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in quality.items()},
        "speed_scaling": jsonable(speed_scaling),
        "filled": filled, "excluded_points": jsonable(excluded),
        "config": {"name": config_name, "digest": config_digest, "overrides": dict(overrides)},
        "integrator": jsonable(integrator), "protocol": jsonable(protocol),
        "command": command, "date": date,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# generated by cvt-sim shiftmap: do not edit by hand (regenerate with the command below)\n"
                    + yaml.safe_dump(doc, sort_keys=False, width=120))
    load_kappa_map(path)              # what was written reads back
    return path


def jsonable(x):
    """Plain YAML-safe values (numpy scalars, tuples and NaN made plain)."""
    import numpy as np
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
