"""The ``.rrd`` of a software-in-the-loop run (``cvt-sim run --scenario NAME --rrd FILE``).

The plant's series and element frames go through the offline writer (:class:`.writer.RrdSink`: the same
entity tree as ``cvt-sim run --rrd`` and the ROS logger), and the controller's record of every period under
``/tcu/<field>`` with the setpoint on the ratio plot, as the ROS logger writes ``tcu/status``: a SIL run and a
ROS session open in the same viewer layout and compare field by field.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from . import tree
from .offline import BLOCK_RECORDS
from .recording import Recording
from .schema import SETPOINT, TCU_PREFIX
from .writer import RrdSink


class SilRrdSink(RrdSink):
    """:class:`.writer.RrdSink` plus the controller's record per period (``add_controller``), in blocks."""

    def __init__(self, recording: Recording, sim, *, element_every: int, meta: dict):
        super().__init__(recording, sim, element_every=element_every, elements=True, meta=meta)
        self._t: list[float] = []
        self._rows: list[dict[str, float]] = []

    def add_controller(self, t: float, status: dict[str, float]) -> None:
        self._t.append(t)
        self._rows.append(status)
        if len(self._t) >= BLOCK_RECORDS:
            self._flush_controller()

    def _flush_controller(self) -> None:
        if not self._t:
            return
        t_ns = tree.seconds_to_ns(np.asarray(self._t))
        fields = list(self._rows[0])
        tree.log_scalar_block(self.stream, t_ns, {"ratio_setpoint": np.array([r["ratio_setpoint"] for r in self._rows])},
                              series=(SETPOINT,))
        idx = [tree.sim_time(t_ns)]
        for f in fields:
            self.stream.send_columns(f"{TCU_PREFIX}/{f}", indexes=idx,
                                     columns=rr.Scalars.columns(scalars=np.array([r[f] for r in self._rows], float)))
        self._t, self._rows = [], []

    def close(self, meta) -> None:
        self._flush_controller()
        super().close(meta)


def sil_sink(path: str | Path, sim, *, element_every: int, meta: dict) -> SilRrdSink:
    return SilRrdSink(Recording(save=path), sim, element_every=element_every, meta=meta)
