"""Sweeps: YAML spec -> trials (pure) -> Ray Tune execution -> MLflow records -> Optuna search.

load_sweep(path) -> Sweep        validated file (wam.sweep.spec)
expand(sweep) -> list[Trial]     resolved configs, override order in wam.sweep.expand
run_sweep(sweep, address=None, tracking_uri=None)   (wam.sweep.runner)
"""

from wam.sweep.expand import Trial, expand
from wam.sweep.spec import Sweep, load_sweep
from wam.sweep.yamlfile import SweepError

__all__ = ["Sweep", "SweepError", "Trial", "expand", "load_sweep"]
