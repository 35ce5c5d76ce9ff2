"""Agile-WAM lab: a tactile World Action Model with sweeps, tracking and reports."""

from wam.config import Config, ConfigError, load_config
from wam.policies import make_policy

__all__ = ["Config", "ConfigError", "load_config", "make_policy", "__version__"]
__version__ = "0.1.0"
