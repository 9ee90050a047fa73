"""cvt_sim: discrete-element multibody simulator of a chain-type CVT."""
from .params import Config, ConfigError, load_config, shipped_configs  # noqa: F401

__version__ = "0.1.0"
