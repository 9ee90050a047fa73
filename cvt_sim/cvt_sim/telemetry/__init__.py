"""Rerun telemetry: one entity tree and blueprint (:mod:`.tree`) for offline runs and the ROS logger.

The simulator core never imports this package; it sits on top of :mod:`cvt_sim.simulate`.
"""
from .reader import RecordingReadError, RunData, load_run
from .recording import Recording, RecordingError, check_writable
from .tree import VIEW_NAMES, blueprint

__all__ = ["RecordingReadError", "RunData", "load_run", "Recording", "RecordingError", "check_writable",
           "VIEW_NAMES", "blueprint"]
