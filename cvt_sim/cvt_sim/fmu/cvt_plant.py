"""Entry point of the cvt_sim plant FMU: ``cvt-sim fmu export`` copies this file into the FMU's resources.

The FMU runs inside the host's Python (pythonfmu3), which must import ``cvt_sim`` and its dependencies:
run the FMI master from the cvt_sim environment, or put that environment on ``PYTHONPATH`` (docs/fmu.md).
"""
from pythonfmu3 import Fmi3Slave

try:
    from cvt_sim.fmu.plant import CvtPlantSlave
except ImportError as exc:          # the FMU's own message, instead of a bare import error deep in the host
    raise ImportError(f"cvt_plant FMU: the host's Python cannot import cvt_sim ({exc}); run the FMI master "
                      "with the cvt_sim environment's python or put it on PYTHONPATH (see docs/fmu.md)") from exc


class cvt_plant(CvtPlantSlave, Fmi3Slave):
    """The cvt_sim chain CVT plant, FMI 3.0 co-simulation."""
