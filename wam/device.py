"""Device choice and the device-dependent decisions shared by training, evaluation and the
latency benchmark, each a function of a torch.device so a CPU-only machine can test what a
CUDA device would get."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


def resolve_device(name: str, source: str) -> torch.device:
    """'auto' | 'cpu' | 'cuda' -> a torch.device; `source` names the option in the error."""
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"{source}=cuda, but no CUDA device is available")
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)


def pins_memory(device: torch.device) -> bool:
    """Whether batches bound for `device` are staged in pinned host memory (CUDA only)."""
    return device.type == "cuda"


def rng_devices(device: torch.device) -> list[int]:
    """The CUDA devices whose generator is forked beside the CPU's for work on `device`:
    its index (0 for a bare "cuda"), none for any other device."""
    return [device.index or 0] if device.type == "cuda" else []


@contextlib.contextmanager
def seeded_rng(device: torch.device, seed: int) -> Iterator[None]:
    """torch's generators (the CPU's and `device`'s) forked and seeded with `seed` inside;
    the caller's streams continue untouched after it."""
    with torch.random.fork_rng(devices=rng_devices(device)):
        torch.manual_seed(seed)
        yield
