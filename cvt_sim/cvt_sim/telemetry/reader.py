"""Read a run back: ``load_run(path)`` gives the same ``t`` / ``series`` / ``meta`` for ``.rrd`` and ``.npz``.

This is the project's one reader of run files; :func:`cvt_sim.analysis.load_run` builds on it (it adds
the rebuilt configuration and one time base for the analysis).

``.rrd`` recordings are read chunk by chunk through :class:`rerun.chunk.RrdReader`; every series
the writers logged comes back under its ``Result.series`` name, with float64 values bit-equal
to what was logged.  Scalar series share ``t``; element series (poses, tension, ...) are
recorded at their own decimation and come with ``element_t``; when that decimation is 1 they
are also in ``series``, exactly as in an ``.npz``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import jsonsafe
from . import schema as tree


class RecordingReadError(ValueError):
    """Not a readable cvt_sim run."""


@dataclass
class RunData:
    """A recorded run. ``series[name]`` has leading axis ``len(t)``; ``element_series[name]`` ``len(element_t)``."""

    path: str
    t: np.ndarray
    series: dict[str, np.ndarray]
    meta: dict[str, Any]
    units: dict[str, str] = field(default_factory=dict)
    element_t: np.ndarray | None = None
    element_series: dict[str, np.ndarray] = field(default_factory=dict)
    blueprint_views: list[str] = field(default_factory=list)


def load_run(path: str | Path) -> RunData:
    """Read a ``cvt-sim run`` output or a ``rerun_logger`` recording (``.rrd``) or an ``.npz``."""
    p = Path(path)
    if not p.exists():
        raise RecordingReadError(f"{p}: no such file")
    if p.suffix == ".npz":
        return _load_npz(p)
    if p.suffix == ".rrd":
        return _load_rrd(p)
    raise RecordingReadError(f"{p}: unknown run format {p.suffix!r} (expected .rrd or .npz)")


def _load_npz(p: Path) -> RunData:
    try:
        with np.load(p, allow_pickle=False) as z:
            if "t" not in z.files or "meta" not in z.files:
                raise RecordingReadError(f"{p}: not a cvt-sim run (.npz without 't' and 'meta')")
            meta = jsonsafe.loads(str(z["meta"]))
            series = {k[len("series/"):]: np.asarray(z[k]) for k in z.files if k.startswith("series/")}
            t = np.asarray(z["t"])
    except RecordingReadError:
        raise
    except (OSError, ValueError) as exc:          # a truncated or foreign file: one line naming it
        raise RecordingReadError(f"{p}: cannot read as .npz: {exc}") from None
    elements = {k: v for k, v in series.items() if k in tree.ELEMENT_FIELDS}
    return RunData(str(p), t, series, meta, dict(meta.get("units", {})), t if elements else None, elements)


def _rows(col) -> np.ndarray:
    """A list<...> column of a chunk (one entry per row) as a numpy array with one leading row axis."""
    import pyarrow as pa
    flat = col.flatten()
    while isinstance(flat.type, (pa.FixedSizeListType, pa.ListType, pa.LargeListType)):
        flat = flat.flatten()
    return flat.to_numpy(zero_copy_only=False).reshape(len(col), -1)


def read_chunks(p: Path) -> tuple[dict[str, dict[str, list]], dict[str, dict[str, object]], list[str]]:
    """Temporal columns ``{entity: {component: [(t_ns, rows), ...]}}``, last static values, blueprint views."""
    from rerun.chunk import RrdReader
    try:
        reader = RrdReader(str(p))
        chunks = reader.stream().to_chunks()
    except Exception as exc:                       # the reader raises plain exceptions for broken files
        raise RecordingReadError(f"{p}: not a readable Rerun recording ({exc})") from None
    temporal: dict[str, dict[str, list]] = {}
    static: dict[str, dict[str, object]] = {}
    for ch in chunks:
        b = ch.to_record_batch()
        names = b.schema.names
        ent = ch.entity_path
        if ch.is_static:
            for name in names:
                if name.startswith("rerun."):
                    continue
                static.setdefault(ent, {})[name] = b.column(name)
            continue
        if tree.TIMELINE not in names:
            continue
        t_ns = b.column(tree.TIMELINE).cast("int64").to_numpy()
        for name in names:
            if name.startswith("rerun.") or name in (tree.TIMELINE, tree.WALL_TIMELINE):
                continue
            temporal.setdefault(ent, {}).setdefault(name, []).append((t_ns, b.column(name)))
    views = []
    for bp in reader.blueprints():
        for ch in reader.stream(store=bp).to_chunks():
            b = ch.to_record_batch()
            for name in b.schema.names:
                if name.endswith(":name") and "View" in ch.entity_path or name == "ViewBlueprint:display_name":
                    views.extend(str(v) for row in b.column(name).to_pylist() if row for v in
                                 (row if isinstance(row, list) else [row]))
    return temporal, static, views


def _series(parts: list, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    t = np.concatenate([tp for tp, _ in parts])
    v = np.concatenate([_rows(c).astype(dtype, copy=False) for _, c in parts])
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _load_rrd(p: Path) -> RunData:
    temporal, static, views = read_chunks(p)
    meta_col = static.get(tree.META_ENTITY, {}).get("json")
    meta = jsonsafe.loads(meta_col.to_pylist()[-1][0]) if meta_col is not None else {}
    dt = meta.get("dt_s")
    # the scalar time base: the step index when logged (exact t = step * dt), else the stamps
    base_ent = tree.STEP_ENTITY if tree.STEP_ENTITY in temporal else next(
        (s.entity for s in tree.SCALARS if s.entity in temporal), None)
    series: dict[str, np.ndarray] = {}
    units: dict[str, str] = {"t": "s"}
    t_ns_base = np.zeros(0, dtype=np.int64)
    t = np.zeros(0)
    if base_ent is not None:
        comp = next(iter(temporal[base_ent]))
        t_ns_base, v = _series(temporal[base_ent][comp], np.int64 if base_ent == tree.STEP_ENTITY else np.float64)
        if base_ent == tree.STEP_ENTITY and dt:
            t = v[:, 0] * float(dt)
        else:
            t = t_ns_base * 1e-9
    by_ns = dict(zip(t_ns_base.tolist(), t.tolist()))
    for s in tree.SCALARS + (tree.SETPOINT, tree.RATIO_TOPIC, *tree.STATUS_EXTRA.values(), *tree.JOINT_STATE_SERIES):
        if s.entity not in temporal or s.name in series:
            continue
        t_ns, v = _series(temporal[s.entity]["Scalars:scalars"])
        v = v[:, 0] if len(s.labels) == 1 else v
        if s.entity != base_ent and not np.array_equal(t_ns, t_ns_base):
            # its own stamps (ROS topics at their own rates): the stamps are its time
            series[s.name + "_t"] = t_ns * 1e-9
        series[s.name] = v
        units[s.name] = s.unit
    for ent, comps in temporal.items():
        if ent.startswith(tree.ENERGY_ENTITY + "/"):
            _, v = _series(comps["Scalars:scalars"])
            name = f"energy_{ent.rsplit('/', 1)[1]}_J"
            series[name] = v[:, 0]
            units[name] = "J"
    for ent, comps in temporal.items():          # the plant's /diagnostics (ROS recordings): diag_<key>, _t
        if ent.startswith(tree.DIAGNOSTICS_PREFIX + "/") and "Scalars:scalars" in comps:
            t_ns, v = _series(comps["Scalars:scalars"])
            name = f"diag_{ent.rsplit('/', 1)[1]}"
            series[name], series[name + "_t"] = v[:, 0], t_ns * 1e-9
    el_t = None
    el: dict[str, np.ndarray] = {}
    if tree.STATE_ENTITY in temporal:
        n = int(meta.get("n_elements", 0)) or None
        for name, parts in temporal[tree.STATE_ENTITY].items():
            width = tree.ELEMENT_FIELDS.get(name, 1)
            t_ns, v = _series(parts, np.int64 if name in tree.CODE_FIELDS else np.float64)
            n_el = n or v.shape[1] // width
            el[name] = v.reshape(len(t_ns), n_el, width) if width > 1 else v.reshape(len(t_ns), n_el)
            if el_t is None:
                el_t = np.array([by_ns.get(x, x * 1e-9) for x in t_ns.tolist()])
    if el and el_t is not None and len(el_t) == len(t) and np.array_equal(el_t, t):
        series.update(el)
    return RunData(str(p), t, series, meta, units, el_t, el, views)
