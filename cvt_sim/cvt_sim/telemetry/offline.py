"""Record a run as it goes: ``.rrd`` streamed to disk in blocks (bounded memory), ``.npz`` kept in memory.

:func:`record` steps a :class:`~cvt_sim.simulate.Simulator` and hands every record to its sinks:

* :class:`~.writer.RrdSink` buffers at most ``BLOCK_RECORDS`` scalar records and ``BLOCK_FRAMES``
  element frames, then logs each block column-wise through :mod:`.tree` and forgets it, so
  memory stays bounded whatever the duration; element frames are kept every
  ``element_every``-th record (a decimation of the heavy per-element data).
* :class:`NpzSink` keeps everything and writes the :class:`~cvt_sim.simulate.Result` ``.npz``
  of earlier versions at the end (short runs; :func:`npz_bytes_estimate` lets the CLI refuse
  runs that would not fit).

SIGINT and SIGTERM only set a flag (:class:`StopFlag`) that the loop checks between chunks of
steps, so an interrupt never lands inside compiled or library code: the loop ends, the sinks
close and the recording holds every record up to the signal.
"""
from __future__ import annotations

import gc
import signal
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..simulate import SERIES_UNITS, Result, Simulator, record_plan
from . import schema

BLOCK_RECORDS = 2000        # scalar records per send_columns block (2 s at 1 kHz: ~1 MB)
BLOCK_FRAMES = 100         # element frames per block (0.5 s at 200 Hz: ~1 MB of raw arrays)
ELEMENT_SERIES = ("poses", "velocities", "tension_N", "joint_force_N", "normal_force_N", "friction_circ_N",
                  "force_radial_N", "slip_m_per_s", "stick", "pulley")
GLOBAL_SERIES = tuple(k for k in SERIES_UNITS if k not in ELEMENT_SERIES)


class StopFlag:
    """SIGINT / SIGTERM set a flag instead of raising; previous handlers come back on exit."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    def __bool__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum, frame) -> None:
        self.signum = signum

    def __enter__(self) -> "StopFlag":
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()


def frame_of(sim: Simulator, elements: bool = True) -> dict[str, object]:
    """One record, named as ``Result.series`` (plus clamp pressures and pin counts for the recording).

    ``elements=False`` leaves the element arrays out and takes the rest from the cheaper
    :meth:`~cvt_sim.simulate.Simulator.scalar_outputs` (the same values, bit for bit).
    """
    if elements:
        out = sim.outputs()
        rec: dict[str, object] = {k: getattr(out, k) for k in SERIES_UNITS}
        power, energy = out.power_W, out.energy_J
        pins = (np.count_nonzero(out.stick == 2), np.count_nonzero(out.stick == 1), np.count_nonzero(out.pulley))
    else:
        sc = sim.scalar_outputs()
        rec = {k: sc[k] for k in GLOBAL_SERIES}
        power, energy = sc["power_W"], sc["energy_J"]
        pins = (sc["pins_stick"], sc["pins_slip"], sc["pins_in_contact"])
    for k, v in power.items():
        rec[f"power_{k}_W"] = v
    for k, v in energy.items():
        rec[f"energy_{k}_J"] = v
    rec["clamp_pressure_Pa"] = np.array([sim.inputs.primary_pressure_Pa, sim.inputs.secondary_pressure_Pa])
    rec["pin_counts"] = np.array(pins, dtype=np.float64)
    rec["_step"] = sim.state.steps
    rec["_t"] = sim.state.t
    return rec


NPZ_MAX_BYTES = 4_000_000_000   # an .npz run that would need more memory is refused: it should stream (--rrd)


def run_units() -> dict[str, str]:
    """Unit of every series a run records (``Result.units`` plus the recording's extra series)."""
    units = dict(SERIES_UNITS, t="s", clamp_pressure_Pa="Pa", pin_counts="pins (stick, slip, in contact)")
    units.update({f"power_{k}_W": "W" for k in schema.POWER_TERMS})
    return units


class Sink:
    """Receives every record of :func:`record`; ``close`` ends the output with the final metadata."""

    n_records = 0
    takes_simulator = False      # True: ``add_state(index)`` reads the simulator itself (no frame dict)

    def wants_elements(self, index: int) -> bool:
        """Whether record ``index`` must carry the element arrays (they cost most of a record)."""
        return True

    def add(self, frame: dict[str, object], index: int) -> None:
        raise NotImplementedError

    def add_state(self, index: int) -> None:
        raise NotImplementedError

    def close(self, meta: dict) -> None:
        raise NotImplementedError


class NpzSink(Sink):
    """Everything in memory, written as ``Result.save_npz`` at the end (the format of ``cvt-sim run --out``)."""

    def __init__(self, path: str | Path, sim: Simulator, elements: bool):
        self.path = Path(path)
        self.sim = sim
        self.elements = elements
        self.rec: dict[str, list] = {}
        self.times: list[float] = []

    def wants_elements(self, index) -> bool:
        return self.elements

    def add(self, frame, index) -> None:
        for k, v in frame.items():
            if k.startswith("_") or k in ("clamp_pressure_Pa", "pin_counts"):
                continue
            if not self.elements and k in ELEMENT_SERIES:
                continue
            self.rec.setdefault(k, []).append(v)
        self.times.append(frame["_t"])
        self.n_records += 1

    def result(self, meta: dict) -> Result:
        units = dict(SERIES_UNITS)
        units.update({k: "W" for k in self.rec if k.startswith("power_")})
        units.update({k: "J" for k in self.rec if k.startswith("energy_")})
        units["t"] = "s"
        series = {k: np.asarray(v) for k, v in self.rec.items()}
        return Result(self.sim.model.config.name, self.sim.integrator.name, self.sim.dt, np.asarray(self.times),
                      series, {k: units[k] for k in list(series) + ["t"]}, dict(meta))

    def close(self, meta) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.result(meta).save_npz(self.path)


def npz_bytes_estimate(n_records: int, n_elements: int, elements: bool) -> int:
    """Resident bytes an in-memory ``.npz`` run needs: arrays, their Python objects, the final copy."""
    per = 60 * 8 + 30 * 100                                  # ~60 scalars, per-record Python objects
    if elements:
        per += sum(ELEMENT_SERIES_WIDTH.values()) * n_elements * 8 + len(ELEMENT_SERIES) * 112
    return int(2.2 * per * n_records)                         # lists, then np.asarray copies, compression


ELEMENT_SERIES_WIDTH = dict(schema.ELEMENT_FIELDS)


def record(sim: Simulator, duration: float, sinks: list[Sink], *, record_every: int = 1,
           progress: Callable[[float], None] | None = None, stop: StopFlag | None = None,
           elements: bool = True) -> dict:
    """Run ``duration`` seconds, one record every ``record_every`` steps (the first at the start).

    Stops early, between two chunks of steps, when ``stop`` is set; returns what happened
    (``interrupted``, the signal, records written).  The sinks are closed by the caller
    (with the final metadata) so that an exception still leaves a closed recording.
    """
    n_steps, n_rec = record_plan(sim.dt, duration, record_every)
    stop = stop if stop is not None else StopFlag()
    # between stop checks: a record, or ~2 ms of stepping when records are far apart
    chunk = max(1, min(record_every, 200))
    # everything alive now (model, compiled code, libraries) is left out of the cyclic garbage collector's
    # scans, which the many small arrays of each record would otherwise trigger over and over
    gc.collect()
    gc.freeze()
    try:
        return _loop(sim, sinks, n_steps, n_rec, record_every, chunk, progress, stop, elements)
    finally:
        gc.unfreeze()


def _take(sim, sinks, elements, k) -> None:
    """Record ``k`` of the current state into every sink: dict frames only for the sinks that need them."""
    slow = [s for s in sinks if not s.takes_simulator]
    if slow:
        fr = frame_of(sim, elements and any(s.wants_elements(k) for s in slow))
        for s in slow:
            s.add(fr, k)
    for s in sinks:
        if s.takes_simulator:
            s.add_state(k)


def _loop(sim, sinks, n_steps, n_rec, record_every, chunk, progress, stop, elements) -> dict:
    clock = time.perf_counter
    t_rec = 0.0                    # wall time spent recording (outputs, buffering, logging), not stepping
    t0 = clock()
    _take(sim, sinks, elements, 0)
    t_rec += clock() - t0
    done = 0
    for k in range(1, n_rec):
        left = record_every
        while left > 0 and not stop:
            m = min(chunk, left)
            sim.advance(m)
            left -= m
            done += m
        if stop:
            break
        t0 = clock()
        _take(sim, sinks, elements, k)
        t_rec += clock() - t0
        if progress:
            progress(done / n_steps)
    else:
        while done < n_steps and not stop:
            m = min(chunk, n_steps - done)
            sim.advance(m)
            done += m
    return {"interrupted": bool(stop), "signal": stop.signum, "steps_done": done, "t_end_s": sim.state.t,
            "record_s": t_rec}
