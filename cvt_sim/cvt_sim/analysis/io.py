"""Recorded runs for the analysis: ``load_run(path)`` -> :class:`Run` (series, time, metadata, config).

The file is read by the project's one run reader, :func:`cvt_sim.telemetry.load_run` (``.npz`` as
``cvt-sim run --out`` writes it, ``.rrd`` Rerun recordings); this module adds what the analysis needs on
top: the configuration rebuilt from the metadata (configuration file or shipped name, plus the ``--set``
overrides) and one time base (element series recorded decimated are analysed at their own instants).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..params import Config, ConfigError, load_config
from ..telemetry.reader import RecordingReadError, RunData
from ..telemetry.reader import load_run as read_run_file


class RunReadError(RecordingReadError):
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


def from_data(rec: RunData) -> Run:
    """The :class:`Run` of a run file read by :func:`cvt_sim.telemetry.load_run`."""
    path = rec.path
    meta = dict(rec.meta or {})
    t = np.asarray(rec.t)
    series = dict(rec.series)
    el_t = rec.element_t
    el = dict(rec.element_series or {})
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
    """Read a recorded run (``.npz`` or ``.rrd``) for the analysis: series, time, metadata and configuration.

    Raises
    ------
    RunReadError
        One line naming the file: missing, not a run, an unknown format, or a configuration that cannot
        be rebuilt from its metadata.
    """
    try:
        rec = read_run_file(path)
    except RunReadError:
        raise
    except RecordingReadError as exc:
        raise RunReadError(str(exc)) from None
    return from_data(rec)
