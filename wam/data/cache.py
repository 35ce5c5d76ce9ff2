"""Where generated stores live: one cache shared by every trial and every sweep on a machine
(expert demonstrations of a simulated task, the synthetic task's store, the empty MLflow store
new tracking stores are copied from: wam.tracking.store), so a store is created once, under a
file lock (wam.locks), and then only read.

The folder is `$WAM_DEMO_CACHE`, else ~/.cache/wam/demos; a store's file name is a function of
the config keys it depends on, so two configs share a store exactly when it would be the same.
"""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT_CACHE = "~/.cache/wam/demos"


def demo_cache_dir(cache_dir: str | Path | None = None) -> Path:
    """cache_dir, else $WAM_DEMO_CACHE, else ~/.cache/wam/demos."""
    return Path(cache_dir or os.environ.get("WAM_DEMO_CACHE") or DEFAULT_CACHE).expanduser()
