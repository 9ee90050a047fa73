"""cvt_sim: discrete-element multibody simulator of a chain-type CVT.

Front door::

    from cvt_sim import load_config, Simulator, simulate
    sim = Simulator.from_config(load_config("physical_involute"), ratio=1.2)
    sim.inputs.load_torque_Nm = 30.0
    result = simulate(sim, duration=0.1, record_every=10)

The names below are imported on first use (PEP 562), so that ``import cvt_sim.<module>`` -- a ROS node's
entry point, say -- does not pay for the compiled core before it needs it.
"""
from __future__ import annotations

import importlib
import sys
import types

__version__ = "0.1.0"

_EXPORTS = {
    "initial": ("WrapError", "wrap_chain", "wrapped_state"),
    "integrators": ("INTEGRATORS", "get_integrator"),
    "model": ("ChainModel", "ChainState", "Inputs"),
    "params": ("Config", "ConfigError", "load_config", "shipped_configs"),
    "simulate": ("Outputs", "Result", "SettleReport", "Settled", "SimulationDiverged", "Simulator", "settle",
                 "simulate", "span_tensions"),
    "steplimit": ("StepLimit", "StepTooLargeError", "step_limit"),
}
_WHERE = {name: mod for mod, names in _EXPORTS.items() for name in names}

__all__ = [
    "Config", "ConfigError", "load_config", "shipped_configs",
    "ChainModel", "ChainState", "Inputs",
    "Simulator", "simulate", "settle", "Settled", "Outputs", "Result", "SimulationDiverged",
    "SettleReport", "span_tensions",
    "StepLimit", "StepTooLargeError", "step_limit", "INTEGRATORS", "get_integrator",
    "WrapError", "wrap_chain", "wrapped_state", "__version__",
]


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'cvt_sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """Keeps ``cvt_sim.simulate`` the function (as the eager imports had it): importing the submodule of the
    same name must not replace the exported function with the module."""

    def __setattr__(self, name, value):
        if name in _WHERE and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
