"""Device choice shared by training and the latency benchmark."""

from __future__ import annotations

import torch


def resolve_device(name: str, source: str) -> torch.device:
    """'auto' | 'cpu' | 'cuda' -> a torch.device; `source` names the option in the error."""
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"{source}=cuda, but no CUDA device is available")
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)
