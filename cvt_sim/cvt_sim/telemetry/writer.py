"""The ``.rrd`` sink of :func:`.offline.record`: blocks of records streamed through :mod:`.tree`."""
from __future__ import annotations

import json

import numpy as np
import rerun as rr

from ..simulate import Simulator
from . import tree
from .offline import BLOCK_FRAMES, BLOCK_RECORDS, ELEMENT_SERIES, Sink
from .recording import Recording


class RrdSink(Sink):
    """Streams blocks to a :class:`Recording` (file, viewer or both) as the run goes."""

    def __init__(self, recording: Recording, sim: Simulator, *, element_every: int, elements: bool, meta: dict):
        self.recording = recording
        self.stream = recording.stream
        self.sim = sim
        self.element_every = max(1, int(element_every))
        self.elements = elements
        self.scalars: list[dict] = []
        self.frames: list[dict] = []
        self.scales: tree.ViewScales | None = None
        cd = sim.model.config.pulleys.centre_distance_m
        self.centres = np.array([[-0.5 * cd, 0.0], [0.5 * cd, 0.0]])
        self.meta = meta
        self.n_scalar = self.n_frames = 0

    def _start(self, frame) -> None:
        cfg = self.sim.model.config
        cr = np.asarray(frame["contact_radius_m"], dtype=np.float64)
        pitch_r = np.where(np.isfinite(cr), cr, 0.0)
        if self.elements:
            f = tree.contact_vectors(frame["poses"][None], np.asarray(frame["force_radial_N"])[None],
                                     np.asarray(frame["friction_circ_N"])[None], np.asarray(frame["pulley"])[None],
                                     self.centres)
            self.scales = tree.ViewScales.from_frame(frame["tension_N"], np.hypot(f[..., 0], f[..., 1]),
                                                     self.centres, cfg.chain.pitch_m)
        meta = dict(self.meta, element_every=self.element_every, elements=self.elements,
                    n_elements=self.sim.model.n, dt_s=self.sim.dt,
                    scales={"tension_max_N": self.scales.tension_max_N, "arrow_m_per_N": self.scales.arrow_m_per_N}
                    if self.scales else None)
        self.meta = meta
        tree.log_static(self.stream, meta, centres=self.centres, pitch_radii=pitch_r)

    def add(self, frame, index) -> None:
        if self.n_records == 0:
            self._start(frame)
        self.scalars.append(frame)
        self.n_records += 1
        if self.elements and index % self.element_every == 0:
            self.frames.append(frame)
        if len(self.scalars) >= BLOCK_RECORDS:
            self._flush_scalars()
        if len(self.frames) >= BLOCK_FRAMES:
            self._flush_frames()

    def _flush_scalars(self) -> None:
        if not self.scalars:
            return
        fr = self.scalars
        t_ns = tree.seconds_to_ns([f["_t"] for f in fr])
        cols = {s.name: np.array([f[s.name] for f in fr], dtype=np.float64) for s in tree.SCALARS if s.name in fr[0]}
        energy = {k[len("energy_"):-2]: np.array([f[k] for f in fr]) for k in fr[0] if k.startswith("energy_")}
        tree.log_scalar_block(self.stream, t_ns, cols, steps=np.array([f["_step"] for f in fr]), energy=energy)
        self.n_scalar += len(fr)
        self.scalars = []

    def _flush_frames(self) -> None:
        if not self.frames:
            return
        fr = self.frames
        t_ns = tree.seconds_to_ns([f["_t"] for f in fr])
        cols = {k: np.array([f[k] for f in fr]) for k in ELEMENT_SERIES}
        tree.log_element_block(self.stream, t_ns, cols, self.scales,
                               contact_radius_m=np.array([f["contact_radius_m"] for f in fr]))
        self.n_frames += len(fr)
        self.frames = []

    def close(self, meta) -> None:
        self._flush_scalars()
        self._flush_frames()
        # the run's closing facts (interrupted, wall time) go out as static too: the last static value wins
        self.stream.log(tree.META_ENTITY, rr.AnyValues(json=json.dumps(dict(self.meta, **meta), default=float,
                                                                      sort_keys=True)), static=True)
        self.recording.close()
