"""cvt_sim: discrete-element multibody simulator of a chain-type CVT.

Front door::

    from cvt_sim import load_config, Simulator, simulate
    sim = Simulator.from_config(load_config("physical_involute"), ratio=1.2)
    sim.inputs.load_torque_Nm = 30.0
    result = simulate(sim, duration=0.1, record_every=10)
"""
from .initial import WrapError, wrap_chain, wrapped_state
from .integrators import INTEGRATORS, get_integrator
from .model import ChainModel, ChainState, Inputs
from .params import Config, ConfigError, load_config, shipped_configs
from .simulate import (Outputs, Result, SettleReport, Settled, SimulationDiverged, Simulator, settle, simulate,
                       span_tensions)
from .steplimit import StepLimit, StepTooLargeError, step_limit

__version__ = "0.1.0"

__all__ = [
    "Config", "ConfigError", "load_config", "shipped_configs",
    "ChainModel", "ChainState", "Inputs",
    "Simulator", "simulate", "settle", "Settled", "Outputs", "Result", "SimulationDiverged",
    "SettleReport", "span_tensions",
    "StepLimit", "StepTooLargeError", "step_limit", "INTEGRATORS", "get_integrator",
    "WrapError", "wrap_chain", "wrapped_state", "__version__",
]
