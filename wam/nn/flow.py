"""Flow matching from the observation latent to the target latent: interpolant, integrator, loss.

Time convention (the only place it is written down): flow time tau runs from 0 to 1;
tau = 0 is the observation latent z0 (the source), tau = 1 is the target latent
z1 = [z_a, z_vis, z_tac]. The path is linear, z_tau = (1 - tau) z0 + tau z1, so the target
velocity is the constant z1 - z0, and explicit Euler integrates dz/dtau = v(z, tau) from
tau = 0 to tau = 1 in `steps` equal steps, calling the velocity net exactly `steps` times.
All tensors are (B, D) latents; tau is (B,).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

VelocityFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def sample_tau(
    batch: int, device: torch.device | str = "cpu", generator: torch.Generator | None = None
) -> torch.Tensor:
    """(B,) flow times drawn from U(0, 1)."""
    return torch.rand(batch, device=device, generator=generator)


def interpolate(z0: torch.Tensor, z1: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
    """z_tau = (1 - tau) z0 + tau z1: (B, D), (B, D), (B,) -> (B, D)."""
    assert z0.shape == z1.shape, f"z0 {tuple(z0.shape)} and z1 {tuple(z1.shape)} must have the same shape"
    t = tau.view(-1, *([1] * (z0.dim() - 1)))
    return (1 - t) * z0 + t * z1


def target_velocity(z0: torch.Tensor, z1: torch.Tensor) -> torch.Tensor:
    """dz_tau / dtau of the linear path: (B, D)."""
    return z1 - z0


def fm_loss(velocity: VelocityFn, z0: torch.Tensor, z1: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
    """L_FM = mean ||v(z_tau, tau) - (z1 - z0)||^2 over batch and latent dims (scalar)."""
    v = velocity(interpolate(z0, z1, tau), tau)
    return torch.mean((v - target_velocity(z0, z1)) ** 2)


def euler_step(velocity: VelocityFn, z: torch.Tensor, tau: float, dt: float) -> torch.Tensor:
    """One explicit Euler step z + dt * v(z, tau): (B, D) -> (B, D)."""
    t = torch.full(z.shape[:1], tau, device=z.device, dtype=z.dtype)
    return z + dt * velocity(z, t)


def euler_times(steps: int) -> list[float]:
    """The flow times tau_k = k * (1 / steps), k = 0 .. steps-1, at which Euler evaluates v."""
    if steps < 1:
        raise ValueError(f"flow steps must be >= 1, got {steps}")
    dt = 1.0 / steps
    return [k * dt for k in range(steps)]


def euler_integrate(velocity: VelocityFn, z0: torch.Tensor, steps: int) -> torch.Tensor:
    """z_hat_1 from z0 in `steps` Euler steps at `euler_times(steps)`; differentiable."""
    z = z0
    for tau in euler_times(steps):
        z = euler_step(velocity, z, tau, 1.0 / steps)
    return z


def minibatch_ot_permutation(z0: torch.Tensor, z1: torch.Tensor) -> torch.Tensor:
    """(B,) index perm minimising sum_i ||z0_i - z1_perm(i)||^2 (exact assignment, scipy)."""
    from scipy.optimize import linear_sum_assignment

    cost = torch.cdist(z0.detach().float(), z1.detach().float()).pow(2).cpu().numpy()
    _, cols = linear_sum_assignment(cost)
    return torch.as_tensor(cols, device=z1.device, dtype=torch.long)
