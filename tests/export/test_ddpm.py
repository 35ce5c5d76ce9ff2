"""The host's DDPM loop (wam.runtime.ddpm) takes the same steps as diffusers' scheduler, given
the same model outputs and the same noise, for each prediction type and with or without clipping."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.policies.conftest import built_policy
from wam.runtime.ddpm import Schedule


@pytest.mark.parametrize(
    "overrides",
    [(), ("diffusion.prediction_type=sample",), ("diffusion.clip_sample=false",), ("diffusion.inference_steps=7",)],
)
def test_the_host_loop_equals_diffusers_step_by_step(overrides):
    policy, _ = built_policy("dp", *overrides)
    schedule = Schedule(policy.sampling_schedule(), "<test>")
    shape = (3, policy.config.horizon.action, policy.config.action.dim)
    weight = torch.linspace(-0.5, 0.5, shape[-1])

    def model(sample, timestep):  # any deterministic function of the sample and the step
        return torch.tanh(sample * weight + timestep[:, None, None].float() / 100)

    g = torch.Generator().manual_seed(4)
    sched = policy.scheduler
    sched.set_timesteps(policy.config.diffusion.inference_steps)
    chunk = torch.randn(shape, generator=g)
    for t in sched.timesteps:
        chunk = sched.step(model(chunk, t.expand(3)), t, chunk, generator=g).prev_sample
    expected = policy.normalizer.unnormalize_action(chunk).numpy()

    replay = torch.Generator().manual_seed(4)
    got = schedule.sample(
        lambda s, t: model(torch.from_numpy(s), torch.from_numpy(t)).numpy(),
        shape,
        lambda shape: torch.randn(shape, generator=replay).numpy(),
    )
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    assert len(schedule.steps) == policy.config.diffusion.inference_steps
