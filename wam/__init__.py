"""Agile-WAM lab: a tactile World Action Model with sweeps, tracking and reports.

`make_policy` is imported on first use, so light parts (config, reports) never load torch.
"""

from typing import Any

from wam.config import Config, ConfigError, load_config

__all__ = ["Config", "ConfigError", "load_config", "make_policy", "__version__"]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name == "make_policy":
        from wam.policies import make_policy

        return make_policy
    raise AttributeError(f"module 'wam' has no attribute {name!r}")
