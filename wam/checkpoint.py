"""Checkpoint files: everything torch.load(weights_only=True) can read back.

    {"format": "wam-checkpoint/1",
     "config": resolved config dict,
     "step":   training steps done,
     "policy": state dict of the deployable (EMA) policy, normaliser buffers included (in
               best.pt / final.pt only what inference needs: Policy.inference_state_dict),
     "train":  (last.pt only) {"model", "optimizer", "scheduler", "ema_updates",
                               "best_success", "metrics" (latest values), "rng"}}

`load_policy(path)` needs only "config" and "policy", so best.pt alone can be deployed.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from wam.config import Config
from wam.configure import build_config
from wam.policies import make_policy
from wam.policies.base import Policy

FORMAT = "wam-checkpoint/1"


def save_checkpoint(path: Path, payload: dict[str, Any]) -> Path:
    """Write atomically (temp file + rename) so a crash never leaves half a checkpoint."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": FORMAT, **payload}, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The checkpoint dict; a one-line ValueError for a missing, empty or foreign file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint file")
    with path.open("rb") as f:
        head = f.read(4)
    if not head:
        raise ValueError(f"{path}: the file is empty (0 bytes), not a checkpoint")
    if head != b"PK\x03\x04":  # torch.save writes a zip archive
        raise ValueError(
            f"{path}: not a torch checkpoint (torch.save writes a zip archive; this file starts with {head!r})"
        )
    try:
        checkpoint = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # truncated or foreign files fail with many exception types
        raise ValueError(
            f"{path}: cannot read as a weights-only torch checkpoint ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} checkpoint")
    return checkpoint


def checkpoint_config(checkpoint: dict[str, Any], path: Path) -> Config:
    """The validated config stored in a checkpoint dict; errors name `path`."""
    return build_config(checkpoint["config"], source=f"{path} (config)")


def load_policy(checkpoint: Path, map_location: str | torch.device = "cpu") -> Policy:
    """The deployable policy (EMA weights, normaliser stats) of a checkpoint, in eval mode."""
    ckpt = read_checkpoint(checkpoint, map_location)
    missing = [k for k in ("config", "policy") if k not in ckpt]
    if missing:
        raise ValueError(f"{checkpoint}: checkpoint lacks {missing} (keys: {sorted(ckpt)})")
    config = checkpoint_config(ckpt, Path(checkpoint))
    # The checkpoint carries every weight: do not re-read the pretrained file it started from.
    config = config.model_copy(update={"model": config.model.model_copy(update={"visual_pretrained": None})})
    policy = make_policy(config)
    try:
        policy.load_inference_state_dict(ckpt["policy"])
    except RuntimeError as exc:  # missing / unexpected keys or shape mismatches, listed by torch
        raise ValueError(f"{checkpoint}: 'policy' weights do not fit policy.name={config.policy.name}: {exc}") from exc
    return policy.to(map_location).eval()


def rng_state() -> dict[str, Any]:
    """Python, numpy and torch (CPU and CUDA) RNG states as weights_only-safe values."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    state = {
        "python": random.getstate(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what `rng_state` saved (CUDA states only where CUDA is available)."""
    random.setstate(_as_tuple(state["python"]))
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"]))
    torch.set_rng_state(state["torch"].cpu())
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])


def _as_tuple(value: Any) -> Any:
    """random.setstate needs tuples; the state may come back with lists."""
    return tuple(_as_tuple(v) for v in value) if isinstance(value, (list, tuple)) else value
