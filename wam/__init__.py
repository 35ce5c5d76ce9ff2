"""Agile-WAM lab: a tactile World Action Model with sweeps, tracking and reports.

`load_config` (wam.configure) and `make_policy` (wam.policies) are imported on first use, so
`import wam` loads only the config sections, and light parts (reports) never load torch, the
policy registry or the simulator.
"""

import importlib
from typing import Any

from wam.config import Config, ConfigError

__all__ = ["Config", "ConfigError", "load_config", "make_policy", "__version__"]
__version__ = "0.1.0"
_LAZY = {"load_config": "wam.configure", "make_policy": "wam.policies"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'wam' has no attribute {name!r}")
