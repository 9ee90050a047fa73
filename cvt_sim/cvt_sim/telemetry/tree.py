"""The one place that knows the recording's entity tree, its default blueprint and how to log blocks.

Both writers call these functions: offline runs (``cvt-sim run --rrd``, :mod:`.offline`) and the
ROS companion ``rerun_logger`` (:mod:`cvt_sim.ros.rerun_logger`).  Data arrive in *blocks*: a
column of integer-nanosecond stamps on the ``sim_time`` timeline and, per series, an array with
that many rows; each block goes out as one columnar ``send_columns`` call per entity.

Entity tree (every path absolute)::

    /meta                          static JSON: config, units, decimation, scales (AnyValues "json")
    /sim/step                      step index of each scalar record (exact t = step * dt)
    /pulleys/speed                 [primary, secondary] rad/s, drive-positive
    /pulleys/angle                 rad
    /pulleys/chain_torque          torque of the chain on each pulley, N m
    /pulleys/applied_torque        input / load torque, N m
    /ratio/geometric /ratio/speed /ratio/setpoint
    /clamp/force                   N          /clamp/pressure   Pa (the commanded inputs)
    /sheaves/travel                m          /radii/running /radii/contact   m
    /chain/speed                   m/s
    /power/<term>                  W (in, out, pressure, friction, stick, damp_joint, damp_contact, bearing, sheave)
    /energy/<term>                 J (accumulators)
    /efficiency                    cumulative E_out / E_in
    /slip/pins                     [stick, slip, in contact] pin counts
    /chain/state                   raw element arrays at the element rate (AnyValues, float64 / int8)
    /chain/tension                 bar chart: front-joint tension per element, N
    /chain2d/pulleys/...           static: pulley centres and pitch circles at the start
    /chain2d/pitch_circles         the current contact radii (circles)
    /chain2d/links                 line segments element to element, coloured by span tension
    /chain2d/elements              element positions, coloured free / slip / stick / transition
    /chain2d/contact_forces        in-plane contact force on each pin in contact (arrows, scale in /meta)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from .. import jsonsafe
from .schema import (APP_ID, CODE_FIELDS, ELEMENT_FIELDS, META_ENTITY, PAIR, SCALARS, SETPOINT, STATE_ENTITY,
                     STEP_ENTITY, ENERGY_ENTITY, TIMELINE, WALL_TIMELINE, POWER_TERMS, ScalarSeries)  # noqa: F401

# stick state colours: 0 free, 1 slip, 2 stick, 3 transition (leine)
STICK_COLORS = np.array([[150, 150, 150, 255], [220, 40, 30, 255], [30, 160, 60, 255], [240, 160, 20, 255]],
                        dtype=np.uint8)
CIRCLE_POINTS = 96
BAR_EVERY = 10               # per-element tension bar chart: every 10th element frame (20 Hz at the default 200 Hz)


def blueprint() -> rrb.Blueprint:
    """The default layout saved in every recording: the chain view beside the time series."""
    chain = rrb.Spatial2DView(name="Chain (stick green, slip red; arrows: contact force; links: tension)",
                              origin="/chain2d")
    tension = rrb.BarChartView(name="Tension per element [N]", origin="/chain/tension")
    series = rrb.Grid(
        rrb.TimeSeriesView(name="Pulley speeds [rad/s]", origin="/pulleys/speed"),
        rrb.TimeSeriesView(name="Pulley torques [N m]", origin="/pulleys",
                           contents=["/pulleys/chain_torque", "/pulleys/applied_torque"]),
        rrb.TimeSeriesView(name="Ratio and setpoint", origin="/ratio"),
        rrb.TimeSeriesView(name="Clamp forces [N]", origin="/clamp/force"),
        rrb.TimeSeriesView(name="Clamp pressures [Pa]", origin="/clamp/pressure"),
        rrb.TimeSeriesView(name="Power terms [W]", origin="/power"),
        rrb.TimeSeriesView(name="Efficiency", origin="/efficiency"),
        rrb.TimeSeriesView(name="Pins in stick / slip", origin="/slip"),
        grid_columns=2,
    )
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(chain, tension, row_shares=[3, 1]), series, column_shares=[3, 2]),
        # the simulated-time timeline (recordings from ROS also carry wall time), following the newest data:
        # a live stream shows the current state, a file opens at its end with every series drawn
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"),
        collapse_panels=False,
    )


VIEW_NAMES = ("Chain", "Tension per element", "Pulley speeds", "Pulley torques", "Ratio and setpoint",
              "Clamp forces", "Clamp pressures", "Power terms", "Efficiency", "Pins in stick / slip")


def sim_time(t_ns: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=np.asarray(t_ns, dtype=np.int64).astype("timedelta64[ns]"))


def wall_time(t_ns: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(WALL_TIMELINE, timestamp=np.asarray(t_ns, dtype=np.int64).astype("datetime64[ns]"))


def seconds_to_ns(t: np.ndarray | float) -> np.ndarray:
    """Simulated seconds to integer nanoseconds (rounded: steps of dt are not whole nanoseconds)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def _indexes(t_ns: np.ndarray, wall_ns: np.ndarray | None) -> list[rr.TimeColumn]:
    idx = [sim_time(t_ns)]
    if wall_ns is not None:
        idx.append(wall_time(wall_ns))
    return idx


# ---- static ----------------------------------------------------------------------
def log_static(rec: rr.RecordingStream, meta: dict, *, centres: np.ndarray, pitch_radii: np.ndarray,
               with_setpoint: bool = False) -> None:
    """Metadata, series names and the pulley geometry: logged once, as static."""
    rec.log(META_ENTITY, rr.AnyValues(json=jsonsafe.dumps(meta, default=float, sort_keys=True)), static=True)
    for s in SCALARS + ((SETPOINT,) if with_setpoint else ()):
        rec.log(s.entity, rr.SeriesLines(names=[f"{lab} [{s.unit}]" for lab in s.labels]), static=True)
    rec.log("/chain2d/pulleys/centres", rr.Points2D(centres, radii=1.5e-3, colors=[60, 60, 60],
                                                    labels=list(PAIR)), static=True)
    for k, name in enumerate(PAIR):
        rec.log(f"/chain2d/pulleys/{name}", rr.LineStrips2D([circle(centres[k], pitch_radii[k])], radii=2e-4,
                                                            colors=[170, 170, 200]), static=True)


class _ArrowBatch:
    """A ready Arrow array posing as a component batch (the SDK converts line strips point by point)."""

    def __init__(self, descriptor, array: pa.Array):
        self._descriptor, self._array = descriptor, array

    def as_arrow_array(self) -> pa.Array:
        return self._array

    def component_descriptor(self):
        return self._descriptor


STRIP_ARROW_TYPE = pa.list_(pa.field("item", pa.list_(pa.field("item", pa.float32(), nullable=False), 2),
                                      nullable=False))


def strips_column(points: np.ndarray, lengths: np.ndarray) -> rr.ComponentColumn:
    """(M, P, 2) points as a column of M line strips of P points each, partitioned into rows of ``lengths``."""
    m, n_pts = points.shape[:2]
    vals = pa.FixedSizeListArray.from_arrays(pa.array(points.reshape(-1).astype(np.float32)), 2)
    arr = pa.ListArray.from_arrays(pa.array(np.arange(0, m * n_pts + 1, n_pts, dtype=np.int32)), vals)
    # the viewer draws strips only of the SDK's exact Arrow type (non-null fields); it skips others with a warning
    arr = arr.cast(STRIP_ARROW_TYPE)
    desc = rr.LineStrips2D.descriptor_strips()
    return rr.ComponentColumn(desc, _ArrowBatch(desc, arr), lengths=lengths)


def circle(centre, radius: float) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS + 1)
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)])


# ---- scalar blocks ---------------------------------------------------------------
def log_scalar_block(rec: rr.RecordingStream, t_ns: np.ndarray, cols: dict[str, np.ndarray], *,
                     steps: np.ndarray | None = None, energy: dict[str, np.ndarray] | None = None,
                     wall_ns: np.ndarray | None = None, series: tuple[ScalarSeries, ...] = SCALARS) -> None:
    """One block of scalar records: ``cols[name]`` has shape (k,) or (k, len(labels))."""
    idx = _indexes(t_ns, wall_ns)
    k = len(t_ns)
    for s in series:
        v = cols.get(s.name)
        if v is None:
            continue
        v = np.asarray(v, dtype=np.float64).reshape(k, len(s.labels))
        rec.send_columns(s.entity, indexes=idx, columns=rr.Scalars.columns(scalars=v))
    for name, v in (energy or {}).items():
        rec.send_columns(f"{ENERGY_ENTITY}/{name}", indexes=idx,
                         columns=rr.Scalars.columns(scalars=np.asarray(v, dtype=np.float64)))
    if steps is not None:
        rec.send_columns(STEP_ENTITY, indexes=idx, columns=rr.AnyValues.columns(step=pa.array(
            np.asarray(steps, dtype=np.int64))))


# ---- element blocks --------------------------------------------------------------
@dataclass(frozen=True)
class ViewScales:
    """Fixed for a recording so that colours and arrow lengths compare across time."""

    tension_max_N: float          # tension colour scale: 0 blue .. tension_max_N red
    arrow_m_per_N: float          # contact-force arrow length per newton
    centres: tuple[tuple[float, float], tuple[float, float]]

    @classmethod
    def from_frame(cls, tension_N: np.ndarray, force_N: np.ndarray, centres, pitch_m: float) -> "ViewScales":
        t_max = float(np.nanmax(np.abs(tension_N))) if np.size(tension_N) else 0.0
        f_max = float(np.nanmax(np.abs(force_N))) if np.size(force_N) else 0.0
        # headroom over the start so that load and clamp changes stay on the scale (the start is often the
        # lightest load); the largest force at the start draws as two pitches (readable beside the elements)
        return cls(tension_max_N=max(1.0, 3.0 * t_max), arrow_m_per_N=2.0 * pitch_m / max(f_max, 1.0),
                   centres=(tuple(map(float, centres[0])), tuple(map(float, centres[1]))))


def tension_colors(tension_N: np.ndarray, t_max: float) -> np.ndarray:
    """Blue (0 N or compression) to red (``t_max``), RGBA uint8, same shape + (4,)."""
    x = np.clip(np.nan_to_num(tension_N) / t_max, 0.0, 1.0)
    out = np.empty(x.shape + (4,), dtype=np.uint8)
    out[..., 0] = (40 + 215 * x).astype(np.uint8)
    out[..., 1] = (60 + 60 * (1 - np.abs(2 * x - 1))).astype(np.uint8)
    out[..., 2] = (230 * (1 - x)).astype(np.uint8)
    out[..., 3] = 255
    return out


def contact_vectors(poses: np.ndarray, force_radial_N: np.ndarray, friction_circ_N: np.ndarray,
                    pulley: np.ndarray, centres) -> np.ndarray:
    """In-plane contact force on each element (k, N, 2) [N]: radial along e_r plus friction along z x e_r."""
    c = np.asarray(centres, dtype=np.float64)
    on = pulley > 0
    ctr = c[np.clip(pulley - 1, 0, 1)]                      # (k, N, 2)
    d = poses[..., :2] - ctr
    r = np.hypot(d[..., 0], d[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        er = d / np.where(r > 0, r, 1.0)[..., None]
    et = np.stack([-er[..., 1], er[..., 0]], axis=-1)
    f = force_radial_N[..., None] * er + friction_circ_N[..., None] * et
    return np.where(on[..., None], f, 0.0)


def log_element_block(rec: rr.RecordingStream, t_ns: np.ndarray, cols: dict[str, np.ndarray], scales: ViewScales,
                      *, wall_ns: np.ndarray | None = None, contact_radius_m: np.ndarray | None = None) -> None:
    """One block of element frames: ``cols[name]`` has shape (k, N) or (k, N, width) (see ELEMENT_FIELDS)."""
    idx = _indexes(t_ns, wall_ns)
    k = len(t_ns)
    poses = np.asarray(cols["poses"], dtype=np.float64)
    n = poses.shape[1]
    raw = {}
    for name, width in ELEMENT_FIELDS.items():
        v = cols.get(name)
        if v is None:
            continue
        if name in CODE_FIELDS:
            flat = pa.array(np.asarray(v, dtype=np.int8).reshape(-1))
        else:
            flat = pa.array(np.asarray(v, dtype=np.float64).reshape(-1))
        raw[name] = pa.FixedSizeListArray.from_arrays(flat, n * width)
    rec.send_columns(STATE_ENTITY, indexes=idx, columns=rr.AnyValues.columns(**raw))

    lengths = np.full(k, n)
    xy = poses[..., :2]
    stick = np.asarray(cols.get("stick", np.zeros((k, n))), dtype=np.int64)
    pulley = np.asarray(cols.get("pulley", np.zeros((k, n))), dtype=np.int64)
    colors = STICK_COLORS[np.clip(stick, 0, 3)]
    rec.send_columns("/chain2d/elements", indexes=idx, columns=rr.Points2D.columns(
        positions=xy.reshape(-1, 2), colors=colors.reshape(-1, 4)).partition(lengths))
    if "tension_N" in cols:
        tension = np.asarray(cols["tension_N"], dtype=np.float64)
        segs = np.stack([xy, np.roll(xy, -1, axis=1)], axis=2)           # element i -> i+1 (closed loop)
        rec.send_columns("/chain2d/links", indexes=idx, columns=[strips_column(segs.reshape(-1, 2, 2), lengths), *(
            rr.LineStrips2D.columns(colors=tension_colors(tension, scales.tension_max_N).reshape(-1, 4),
                                    radii=np.full(k * n, 6e-4, dtype=np.float32)).partition(lengths))])
        # the SDK takes a bar chart's 1-D tensor one row at a time (no columnar form for tensors of rows), at
        # about a millisecond a row on a loaded machine: the view gets every BAR_EVERY-th frame, /chain/state keeps them all
        for i in range(0, k, BAR_EVERY):
            rec.set_time(TIMELINE, duration=np.timedelta64(int(t_ns[i]), "ns"))
            if wall_ns is not None:
                rec.set_time(WALL_TIMELINE, timestamp=np.datetime64(int(wall_ns[i]), "ns"))
            rec.log("/chain/tension", rr.BarChart(tension[i]))
    if "force_radial_N" in cols and "friction_circ_N" in cols:
        f = contact_vectors(poses, np.asarray(cols["force_radial_N"]), np.asarray(cols["friction_circ_N"]),
                            pulley, scales.centres)
        rec.send_columns("/chain2d/contact_forces", indexes=idx, columns=rr.Arrows2D.columns(
            origins=xy.reshape(-1, 2), vectors=(f * scales.arrow_m_per_N).reshape(-1, 2),
            colors=colors.reshape(-1, 4), radii=np.full(k * n, 3e-4, dtype=np.float32)).partition(lengths))
    if contact_radius_m is not None:
        cr = np.asarray(contact_radius_m, dtype=np.float64).reshape(k, 2)
        cr = np.where(np.isfinite(cr), cr, 0.0)
        a = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS + 1)
        c = np.asarray(scales.centres)
        pts = np.stack([c[None, :, None, 0] + cr[..., None] * np.cos(a),
                        c[None, :, None, 1] + cr[..., None] * np.sin(a)], axis=-1)       # (k, 2, P, 2)
        two = np.full(k, 2)
        rec.send_columns("/chain2d/pitch_circles", indexes=idx, columns=[
            strips_column(pts.reshape(2 * k, -1, 2), two),
            *rr.LineStrips2D.columns(colors=np.tile(np.array([[120, 120, 160, 255]], dtype=np.uint8), (2 * k, 1)),
                                     radii=np.full(2 * k, 2e-4, dtype=np.float32)).partition(two)])
