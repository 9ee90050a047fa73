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
        self.scales: tree.ViewScales | None = None
        cd = sim.model.config.pulleys.centre_distance_m
        self.centres = np.array([[-0.5 * cd, 0.0], [0.5 * cd, 0.0]])
        self.meta = meta
        self.n_scalar = self.n_frames = 0

    def wants_elements(self, index) -> bool:
        return self.elements and index % self.element_every == 0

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

    def _layout(self, frame) -> None:
        """Preallocated block buffers: records are copied in as they come (few live Python objects, so the
        cyclic garbage collector stays cheap), and each full block is logged column-wise and reused."""
        self.s_names = [s.name for s in tree.SCALARS if s.name in frame]
        self.e_names = [k for k in frame if k.startswith("energy_")]
        self.sbuf = {k: np.empty((BLOCK_RECORDS,) + np.shape(frame[k])) for k in self.s_names + self.e_names}
        self.s_t = np.empty(BLOCK_RECORDS)
        self.s_step = np.empty(BLOCK_RECORDS, dtype=np.int64)
        self.s_n = 0
        if self.elements:
            self.ebuf = {k: np.empty((BLOCK_FRAMES,) + np.shape(frame[k]), dtype=np.asarray(frame[k]).dtype)
                         for k in ELEMENT_SERIES}
            self.e_cr = np.empty((BLOCK_FRAMES, 2))
            self.e_t = np.empty(BLOCK_FRAMES)
            self.e_n = 0

    def add(self, frame, index) -> None:
        if self.n_records == 0:
            self._start(frame)
            self._layout(frame)
        i = self.s_n
        for k, buf in self.sbuf.items():
            buf[i] = frame[k]
        self.s_t[i] = frame["_t"]
        self.s_step[i] = frame["_step"]
        self.s_n += 1
        self.n_records += 1
        if self.wants_elements(index):
            j = self.e_n
            for k, buf in self.ebuf.items():
                buf[j] = frame[k]
            self.e_cr[j] = frame["contact_radius_m"]
            self.e_t[j] = frame["_t"]
            self.e_n += 1
            if self.e_n >= BLOCK_FRAMES:
                self._flush_frames()
        if self.s_n >= BLOCK_RECORDS:
            self._flush_scalars()

    def _flush_scalars(self) -> None:
        if self.n_records == 0 or self.s_n == 0:
            return
        k = self.s_n
        cols = {name: self.sbuf[name][:k] for name in self.s_names}
        energy = {name[len("energy_"):-2]: self.sbuf[name][:k] for name in self.e_names}
        tree.log_scalar_block(self.stream, tree.seconds_to_ns(self.s_t[:k]), cols, steps=self.s_step[:k],
                              energy=energy)
        self.n_scalar += k
        self.s_n = 0

    def _flush_frames(self) -> None:
        if not self.elements or self.n_records == 0 or self.e_n == 0:
            return
        k = self.e_n
        cols = {name: buf[:k] for name, buf in self.ebuf.items()}
        tree.log_element_block(self.stream, tree.seconds_to_ns(self.e_t[:k]), cols, self.scales,
                               contact_radius_m=self.e_cr[:k])
        self.n_frames += k
        self.e_n = 0

    def close(self, meta) -> None:
        self._flush_scalars()
        self._flush_frames()
        # the run's closing facts (interrupted, wall time) go out as static too: the last static value wins
        self.stream.log(tree.META_ENTITY, rr.AnyValues(json=json.dumps(dict(self.meta, **meta), default=float,
                                                                      sort_keys=True)), static=True)
        self.recording.close()

