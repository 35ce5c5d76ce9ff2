"""Observation -> flow source z0: encoders, then ONE linear projection of the concatenation.

    z0 = W [f_vis(image); f_tac(tactile); q] + b        (B, D),  D = dim(z1)

With `parallel=True` the tactile encoder runs in a worker thread while the visual encoder
runs in the caller's thread (PyTorch releases the GIL inside its kernels), so on a
multi-core CPU the tactile cost hides behind the visual one. The result is identical to
the sequential path; autograd works across the thread boundary.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import torch
from torch import nn

_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    """One process-wide worker thread, created on first use (not stored on the module)."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="wam-tactile")
    return _POOL


class ObservationEncoder(nn.Module):
    """(image (B,3,S,S) in [0,1], tactile (B,3,10,14) standardised | None, proprio (B,P) normalised) -> z0 (B, D)."""

    def __init__(
        self,
        visual: nn.Module,
        tactile: nn.Module | None,
        proprio_dim: int,
        latent_dim: int,
        parallel: bool = False,
    ):
        super().__init__()
        self.visual = visual
        self.tactile = tactile
        self.parallel = parallel
        in_dim = visual.out_dim + (tactile.out_dim if tactile is not None else 0) + proprio_dim
        self.fusion = nn.Linear(in_dim, latent_dim)

    def features(self, image: torch.Tensor, tactile: torch.Tensor | None) -> list[torch.Tensor]:
        """[f_vis (B, 512)] or [f_vis, f_tac (B, F)]; tactile is ignored when no tactile encoder."""
        if self.tactile is None:
            return [self.visual(image)]
        if tactile is None:
            raise ValueError("this policy uses tactile input (obs.tactile=true) but the batch has no 'tactile'")
        if self.parallel:
            future = _pool().submit(self._tactile_in_thread, tactile, torch.is_grad_enabled())
            f_vis = self.visual(image)
            return [f_vis, future.result()]
        return [self.visual(image), self.tactile(tactile)]

    def _tactile_in_thread(self, tactile: torch.Tensor, grad: bool) -> torch.Tensor:
        assert self.tactile is not None  # run only for a policy with touch
        with torch.set_grad_enabled(grad):  # grad mode is thread-local
            return self.tactile(tactile)

    def forward(self, image: torch.Tensor, tactile: torch.Tensor | None, proprio: torch.Tensor) -> torch.Tensor:
        return self.fusion(torch.cat([*self.features(image, tactile), proprio], dim=-1))
