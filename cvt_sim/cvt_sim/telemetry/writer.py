"""The ``.rrd`` sink of :func:`.offline.record`: blocks of records streamed through :mod:`.tree`."""
from __future__ import annotations

import numpy as np
import rerun as rr

from .. import jsonsafe
from ..simulate import ELEMENT_RECORD_COLUMNS, SCALAR_RECORD_FIELDS, SCALAR_RECORD_INDEX, Simulator
from . import tree
from .offline import BLOCK_FRAMES, BLOCK_RECORDS, Sink
from .recording import Recording
from .schema import POWER_TERMS, SCALARS

RI = SCALAR_RECORD_INDEX
R_T = RI["t"]
R_CR = RI["contact_radius_primary_m"]
_PAIRS = {"pulley_speed_rad_per_s": "pulley_speed_{}_rad_per_s", "pulley_angle_rad": "pulley_angle_{}_rad",
          "chain_torque_Nm": "chain_torque_{}_Nm", "applied_torque_Nm": "applied_torque_{}_Nm",
          "clamp_force_N": "clamp_force_{}_N", "clamp_pressure_Pa": "pressure_{}_Pa",
          "sheave_travel_m": "sheave_travel_{}_m", "running_radius_m": "running_radius_{}_m",
          "contact_radius_m": "contact_radius_{}_m"}
# every scalar series of the tree -> its entries of the record (a list: a (k, m) column block)
SCALAR_COLUMNS: dict[str, list[int]] = {
    **{name: [RI[f.format(p)] for p in ("primary", "secondary")] for name, f in _PAIRS.items()},
    "ratio_geometric": [RI["ratio_geometric"]], "ratio_speed": [RI["ratio_speed"]],
    "chain_speed_m_per_s": [RI["chain_speed_m_per_s"]], "efficiency": [RI["efficiency"]],
    **{f"power_{k}_W": [RI[f"P_{k}_W"]] for k in POWER_TERMS},
    "pin_counts": [RI["pins_stick"], RI["pins_slip"], RI["pins_in_contact"]],
}
assert set(SCALAR_COLUMNS) == {s.name for s in SCALARS}, "every scalar series of the tree has its record entries"
ENERGY_COLUMNS = {f[:-2]: RI[f] for f in SCALAR_RECORD_FIELDS if f.startswith("E_")}     # /energy/<E_name>
EL = {name: i for i, name in enumerate(ELEMENT_RECORD_COLUMNS)}
# the element series of a frame (ELEMENT_SERIES names) -> columns of the element table
ELEMENT_COLUMNS: dict[str, object] = {
    "poses": slice(0, 3), "velocities": slice(3, 6), "tension_N": EL["tension_N"],
    "joint_force_N": slice(EL["joint_force_x_N"], EL["joint_force_y_N"] + 1), "normal_force_N": EL["normal_force_N"],
    "friction_circ_N": EL["friction_circ_N"], "force_radial_N": EL["force_radial_N"],
    "slip_m_per_s": EL["slip_m_per_s"], "stick": EL["stick"], "pulley": EL["pulley"],
}


class RrdSink(Sink):
    """Streams blocks to a :class:`Recording` (file, viewer or both) as the run goes.

    It reads the simulator itself (``takes_simulator``): every record is one row of a preallocated
    block, written by the core's compiled gather, bit-equal to :func:`.offline.frame_of`'s values.
    """

    takes_simulator = True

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
        # block buffers, filled in place by the core's compiled gathers (Simulator.fill_record / fill_elements)
        self.rblk = np.empty((BLOCK_RECORDS, len(SCALAR_RECORD_FIELDS)))
        self.s_step = np.empty(BLOCK_RECORDS, dtype=np.int64)
        self.s_n = 0
        nf = BLOCK_FRAMES if elements else 1
        self.eblk = np.empty((nf, sim.model.n, len(ELEMENT_RECORD_COLUMNS)))
        self.e_t = np.empty(nf)
        self.e_cr = np.empty((nf, 2))
        self.e_n = 0

    def wants_elements(self, index) -> bool:
        return self.elements and index % self.element_every == 0

    def _start(self) -> None:
        cfg = self.sim.model.config
        cr = self.rblk[0, R_CR:R_CR + 2]
        pitch_r = np.where(np.isfinite(cr), cr, 0.0)
        if self.elements:
            tab = self.eblk[0]
            f = tree.contact_vectors(tab[None, :, 0:3], tab[None, :, EL["force_radial_N"]],
                                     tab[None, :, EL["friction_circ_N"]], tab[None, :, EL["pulley"]].astype(np.int64),
                                     self.centres)
            self.scales = tree.ViewScales.from_frame(tab[:, EL["tension_N"]], np.hypot(f[..., 0], f[..., 1]),
                                                     self.centres, cfg.chain.pitch_m)
        meta = dict(self.meta, element_every=self.element_every, elements=self.elements,
                    n_elements=self.sim.model.n, dt_s=self.sim.dt,
                    scales={"tension_max_N": self.scales.tension_max_N, "arrow_m_per_N": self.scales.arrow_m_per_N}
                    if self.scales else None)
        self.meta = meta
        tree.log_static(self.stream, meta, centres=self.centres, pitch_radii=pitch_r)

    def add_state(self, index: int) -> None:
        """Copy the simulator's current record (and element table when this record keeps one) into the
        block buffers: one compiled gather each, no per-field Python; full blocks are logged and replaced."""
        sim = self.sim
        i = self.s_n
        sim.fill_record(self.rblk[i])
        self.s_step[i] = sim.state.steps
        self.s_n += 1
        frame = self.wants_elements(index)
        if frame:
            j = self.e_n
            sim.fill_elements(self.eblk[j])
            self.e_t[j] = self.rblk[i, R_T]
            self.e_cr[j] = self.rblk[i, R_CR:R_CR + 2]
            self.e_n += 1
        if self.n_records == 0:
            self._start()
        self.n_records += 1
        if frame and self.e_n >= BLOCK_FRAMES:
            self._flush_frames()
        if self.s_n >= BLOCK_RECORDS:
            self._flush_scalars()

    def _flush_scalars(self) -> None:
        if self.n_records == 0 or self.s_n == 0:
            return
        k = self.s_n
        blk = self.rblk[:k]
        cols = {name: blk[:, idx] for name, idx in SCALAR_COLUMNS.items()}
        energy = {name: blk[:, idx] for name, idx in ENERGY_COLUMNS.items()}
        tree.log_scalar_block(self.stream, tree.seconds_to_ns(blk[:, R_T]), cols, steps=self.s_step[:k],
                              energy=energy)
        self.n_scalar += k
        self.s_n = 0
        # fresh buffers for the next block: the SDK may hold the logged arrays without copying them until its
        # batcher writes them (a reused block overwrote rows already logged: seen under load)
        self.rblk = np.empty_like(self.rblk)
        self.s_step = np.empty_like(self.s_step)

    def _flush_frames(self) -> None:
        if not self.elements or self.n_records == 0 or self.e_n == 0:
            return
        k = self.e_n
        blk = self.eblk[:k]
        cols = {name: blk[:, :, idx] for name, idx in ELEMENT_COLUMNS.items()}
        tree.log_element_block(self.stream, tree.seconds_to_ns(self.e_t[:k]), cols, self.scales,
                               contact_radius_m=self.e_cr[:k])
        self.n_frames += k
        self.e_n = 0
        self.eblk = np.empty_like(self.eblk)          # as for the scalar block
        self.e_t = np.empty_like(self.e_t)
        self.e_cr = np.empty_like(self.e_cr)

    def close(self, meta) -> None:
        self._flush_scalars()
        self._flush_frames()
        # the run's closing facts (interrupted, wall time) go out as static too: the last static value wins
        self.stream.log(tree.META_ENTITY, rr.AnyValues(json=jsonsafe.dumps(dict(self.meta, **meta), default=float,
                                                                      sort_keys=True)), static=True)
        self.recording.close()

