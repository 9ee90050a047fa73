"""One reader for recorded runs: ``load_run(path)`` -> :class:`Run` (series, time, metadata, config).

``.npz`` is the format ``cvt-sim run`` writes (``Result.save_npz``): ``series/<name>``
arrays, ``t`` and a JSON ``meta`` that names the configuration file and the
``--set`` overrides, from which the run's geometry is rebuilt.  ``.rrd`` (Rerun
recordings) is read through the telemetry package when it is installed.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..params import Config, ConfigError, load_config


class RunReadError(ValueError):
    """A file that is not a readable run (wrong suffix, missing series, unknown configuration)."""


@dataclass
class Run:
    """A recorded run: ``series[name]`` with a leading time axis, time ``t`` [s], metadata, configuration."""

    path: str
    t: np.ndarray
    series: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    config: Config | None = None

    @property
    def label(self) -> str:
        return str(self.meta.get("label") or (self.config.name if self.config else Path(self.path).stem))

    def require(self, *names: str) -> None:
        missing = [n for n in names if n not in self.series]
        if missing:
            raise RunReadError(f"{self.path}: the run lacks the series {missing} (record it with element series, "
                               "i.e. without --no-elements)")

    @classmethod
    def from_result(cls, res, config: Config, path: str = "<memory>") -> "Run":
        """Wrap an in-memory :class:`cvt_sim.simulate.Result` (no file round trip)."""
        meta = dict(res.meta, config=res.config, integrator=res.integrator, dt_s=res.dt, units=res.units)
        return cls(path, np.asarray(res.t), dict(res.series), meta, config)


def config_of(meta: dict[str, Any], where: str) -> Config:
    """Rebuild the run's configuration from its metadata (config file or shipped name, plus overrides)."""
    overrides = meta.get("overrides") or {}
    tried = []
    for key in ("config_file", "config"):
        name = meta.get(key)
        if not name:
            continue
        try:
            return load_config(name, overrides)
        except (ConfigError, FileNotFoundError, OSError) as exc:
            tried.append(f"{key}={name!r}: {exc}")
    raise RunReadError(f"{where}: cannot rebuild the run's configuration from its metadata"
                       + (f" ({'; '.join(tried)})" if tried else " (no 'config' entry)"))


def _load_npz(path: Path) -> Run:
    try:
        with np.load(path, allow_pickle=False) as z:
            if "t" not in z.files or "meta" not in z.files:
                raise RunReadError(f"{path}: not a cvt-sim run (.npz without 't' and 'meta')")
            t = np.asarray(z["t"])
            meta = json.loads(str(z["meta"]))
            series = {k[len("series/"):]: np.asarray(z[k]) for k in z.files if k.startswith("series/")}
    except (OSError, ValueError) as exc:
        if isinstance(exc, RunReadError):
            raise
        raise RunReadError(f"{path}: cannot read as .npz: {exc}") from None
    return Run(str(path), t, series, meta, config_of(meta, str(path)))


def _load_rrd(path: Path) -> Run:
    """A Rerun recording through ``cvt_sim.telemetry.load_run`` (``t``, ``series``, ``meta``, and the
    element series with their own time base ``element_t`` when they were recorded decimated)."""
    try:
        from ..telemetry import load_run as telemetry_load_run      # the telemetry package's one reader
    except ImportError:
        raise RunReadError(f"{path}: reading .rrd recordings needs cvt_sim.telemetry (not in this build); "
                           "record with 'cvt-sim run --out FILE.npz' instead") from None
    try:
        rec = telemetry_load_run(path)
    except ValueError as exc:                    # the reader's RecordingReadError is a ValueError
        raise RunReadError(str(exc)) from None
    meta = dict(getattr(rec, "meta", {}) or {})
    t = np.asarray(rec.t)
    series = dict(rec.series)
    el_t = getattr(rec, "element_t", None)
    el = dict(getattr(rec, "element_series", {}) or {})
    if el and el_t is not None and not (len(el_t) == len(t) and np.array_equal(el_t, t)):
        # element series decimated: analyse on their time base, scalar series taken at those instants
        el_t = np.asarray(el_t)
        idx = np.searchsorted(t, el_t)
        idx = np.clip(idx, 0, t.size - 1)
        if not np.allclose(t[idx], el_t, rtol=0, atol=1e-9):
            raise RunReadError(f"{path}: element records do not fall on the scalar records' times")
        series = {k: np.asarray(v)[idx] for k, v in series.items() if len(v) == t.size and k not in el}
        series.update(el)
        t = el_t
    elif el:
        series.update({k: v for k, v in el.items() if k not in series})
    return Run(str(path), t, series, meta, config_of(meta, str(path)))


def load_run(path) -> Run:
    """Read a recorded run, dispatching on the suffix (``.npz``; ``.rrd`` through the telemetry package)."""
    p = Path(path)
    if not p.exists():
        raise RunReadError(f"{p}: no such file")
    if p.suffix == ".npz":
        return _load_npz(p)
    if p.suffix == ".rrd":
        return _load_rrd(p)
    raise RunReadError(f"{p}: unknown run format {p.suffix!r} (expected .npz or .rrd)")
