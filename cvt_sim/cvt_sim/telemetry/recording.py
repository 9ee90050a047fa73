"""An ``.rrd`` recording (or a live viewer stream) with the default blueprint, opened and closed safely."""
from __future__ import annotations

import os
import uuid
from pathlib import Path

import rerun as rr

from ..paths import ensure_writable
from . import tree


class RecordingError(ValueError):
    """The output cannot be written (reported as one line at start-up)."""


def check_writable(path: str | os.PathLike, what: str = "--rrd") -> Path:
    """Fail at start-up, not after a long run: the directory must exist or be creatable, the file writable."""
    p = Path(path)
    if p.suffix != ".rrd":
        raise RecordingError(f"{what} {p}: a Rerun recording must end in .rrd")
    return ensure_writable(p, what, RecordingError)


class Recording:
    """One Rerun recording stream; ``save`` writes a file as the run goes, ``connect`` streams to a viewer.

    The default blueprint (:func:`tree.blueprint`) goes with either.  ``close`` flushes every
    chunk and ends the file with its footer, so it verifies.  Use as a context manager.
    """

    def __init__(self, *, save: str | os.PathLike | None = None, connect: str | None = None,
                 spawn: bool = False, recording_id: str | None = None, application_id: str = tree.APP_ID):
        self.path = Path(save) if save is not None else None
        self.stream = rr.RecordingStream(application_id, recording_id=recording_id or uuid.uuid4().hex)
        bp = tree.blueprint()
        sinks = []
        if self.path is not None:
            sinks.append(rr.FileSink(str(self.path)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        if spawn:
            rr.spawn(connect=False, recording=self.stream)
            sinks.append(rr.GrpcSink())
        if not sinks:
            raise RecordingError("a recording needs --save FILE.rrd, --connect ADDR or --spawn")
        self.stream.set_sinks(*sinks, default_blueprint=bp)
        self._closed = False

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.stream.flush()
        self.stream.disconnect()

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
