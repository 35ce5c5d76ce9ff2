"""Velocity net v(z_tau, tau): residual MLP blocks modulated by tau (adaLN), no observation input.

    z (B, D), tau (B,) in [0, 1]  ->  v (B, D)

Layout (VITA / DiT style): Linear D -> width; `blocks` residual blocks, each
    x = x + gate * MLP(LN(x) * (1 + scale) + shift),   (shift, scale, gate) = Linear(emb(tau))
and emb(tau) = SiLU(MLP(sinusoidal(1000 * tau))) (DiT's timestep scale), with the modulation
layers zero-initialised (every block starts as the identity); a final
adaLN-modulated LayerNorm and Linear width -> D. The observation enters only through z0,
the flow's starting point.
"""

from __future__ import annotations

import torch
from torch import nn

from wam.nn.embedding import sinusoidal_embedding
from wam.nn.flow import euler_times


class AdaLNBlock(nn.Module):
    """(B, W), emb (B, W) -> (B, W): gated residual MLP, LayerNorm modulated by the time embedding."""

    def __init__(self, width: int, hidden: int):
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width))
        self.modulation = nn.Linear(width, 3 * width)
        nn.init.zeros_(self.modulation.weight)
        nn.init.zeros_(self.modulation.bias)

    def forward(self, x: torch.Tensor, modulation: torch.Tensor) -> torch.Tensor:
        """modulation: (B or 1, 3W) = self.modulation(emb), see VelocityNet.time_conditioning."""
        shift, scale, gate = modulation.chunk(3, dim=-1)
        return x + gate * self.mlp(self.norm(x) * (1 + scale) + shift)


class VelocityNet(nn.Module):
    """v(z_tau, tau): (B, D), (B,) -> (B, D)."""

    def __init__(self, latent_dim: int, width: int, hidden: int, blocks: int):
        super().__init__()
        self.width = width
        self.inp = nn.Linear(latent_dim, width)
        self.time = nn.Sequential(nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width))
        self.blocks = nn.ModuleList(AdaLNBlock(width, hidden) for _ in range(blocks))
        self.final_norm = nn.LayerNorm(width, elementwise_affine=False)
        self.final_modulation = nn.Linear(width, 2 * width)
        nn.init.zeros_(self.final_modulation.weight)
        nn.init.zeros_(self.final_modulation.bias)
        self.out = nn.Linear(width, latent_dim)

    def time_conditioning(self, tau: torch.Tensor) -> list[torch.Tensor]:
        """(K,) times -> the tau-dependent part: [(K, 3W) per block] + [(K, 2W) final]."""
        emb = nn.functional.silu(self.time(sinusoidal_embedding(1000.0 * tau, self.width)))  # DiT scaling
        return [block.modulation(emb) for block in self.blocks] + [self.final_modulation(emb)]

    def forward(
        self, z: torch.Tensor, tau: torch.Tensor, conditioning: list[torch.Tensor] | None = None
    ) -> torch.Tensor:
        """conditioning: precomputed `time_conditioning(tau)` rows ((B or 1, .) each), or None."""
        assert tau.shape == z.shape[:1], f"tau must be (B,) = {tuple(z.shape[:1])}, got {tuple(tau.shape)}"
        mods = conditioning if conditioning is not None else self.time_conditioning(tau)
        x = self.inp(z)
        for block, modulation in zip(self.blocks, mods):
            x = block(x, modulation)
        shift, scale = mods[-1].chunk(2, dim=-1)
        return self.out(self.final_norm(x) * (1 + scale) + shift)

    def on_grid(self, steps: int, device: torch.device | str = "cpu") -> GridVelocity:
        """v restricted to the Euler grid `euler_times(steps)`, conditioning computed once."""
        return GridVelocity(self, steps, device)


class GridVelocity:
    """A VelocityFn for Euler on a fixed grid: the time embedding and all adaLN modulations
    for the `steps` grid times are computed in one batched pass (K rows) instead of once per
    step and per sample. Same function as VelocityNet.forward, fewer weight reads: at batch 1
    the modulation layers are ~1/3 of the net's weights. Differentiable."""

    def __init__(self, net: VelocityNet, steps: int, device: torch.device | str):
        self.net, self.times = net, torch.tensor(euler_times(steps), device=device)
        self.conditioning = net.time_conditioning(self.times)

    def __call__(self, z: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """The grid row nearest tau[0] is chosen with tensor ops (argmin, index_select), so
        the unroll traces into one static graph (wam.export) as well as it runs eagerly."""
        gap = (self.times - tau[:1]).abs()
        k = gap.argmin().view(1)
        if not torch.compiler.is_compiling():
            assert float(gap[k]) < 1e-6, f"tau={float(tau[0])} is not on the Euler grid {self.times.tolist()}"
        return self.net(z, tau, [m.index_select(0, k) for m in self.conditioning])
