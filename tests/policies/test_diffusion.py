"""Diffusion Policy / DP-VT: the denoiser runs exactly diffusion.inference_steps times per chunk,
training noise levels span the schedule, touch is used only by DP-VT, rules at build time."""

import pytest
import torch

from tests.policies.conftest import CallCounter, built_policy, observation, tiny_config
from wam.config import ConfigError
from wam.policies import make_policy


def _policy(name="dp", *overrides):
    policy, batch = built_policy(name, *overrides)
    return policy.eval(), batch


def _obs(batch):
    return observation(batch)


@pytest.mark.parametrize("steps", [100, 7])
def test_denoiser_runs_exactly_the_configured_inference_steps(steps):
    policy, batch = _policy("dp", "diffusion.train_steps=100", f"diffusion.inference_steps={steps}")
    counter = CallCounter(policy.unet)
    policy.predict_action_chunk(_obs(batch))
    assert counter.calls == steps


def test_the_paper_schedule_is_ddpm_with_100_steps():
    config = tiny_config("dp", "meta.preset=paper")
    policy = make_policy(config)
    assert type(policy.scheduler).__name__ == "DDPMScheduler"
    assert policy.scheduler.config.num_train_timesteps == 100 and config.diffusion.inference_steps == 100
    assert policy.scheduler.config.beta_schedule == "squaredcos_cap_v2"
    assert policy.scheduler.config.prediction_type == "epsilon" and policy.scheduler.config.clip_sample
    assert config.model.down_dims == (512, 1024, 2048) and config.model.kernel_size == 5 and config.horizon.obs == 2
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in policy.modules())  # GroupNorm everywhere


def test_a_fixed_generator_gives_a_fixed_chunk_and_another_seed_another():
    policy, batch = _policy("dp")
    chunks = [policy.predict_action_chunk(_obs(batch), generator=torch.Generator().manual_seed(s)) for s in (1, 1, 2)]
    assert torch.equal(chunks[0], chunks[1]) and not torch.allclose(chunks[0], chunks[2])


@pytest.mark.parametrize("name, sensitive", [("dp", False), ("dp_vt", True)])
def test_only_dp_vt_reads_the_force_field(name, sensitive):
    policy, batch = _policy(name)
    obs = _obs(batch)
    pressed = dict(obs, tactile=obs["tactile"] + 5.0 * torch.randn_like(obs["tactile"]))
    same_noise = lambda o: policy.predict_action_chunk(o, generator=torch.Generator().manual_seed(0))  # noqa: E731
    assert (not torch.allclose(same_noise(obs), same_noise(pressed))) == sensitive


@pytest.mark.parametrize(
    "overrides, match",
    [
        (("diffusion.inference_steps=200",), "diffusion.inference_steps"),
        (("horizon.action=14", "model.down_dims=[16,32,64]"), "horizon.action"),
        (("model.visual_pretrained=weights.pth",), "model.visual_pretrained"),
        (("action.normalization=mean_std",), "key 'action.normalization': mean_std with diffusion.clip_sample=true"),
    ],
)
def test_impossible_configs_are_rejected_when_built(overrides, match):
    with pytest.raises(ConfigError, match=match):
        tiny_config("dp", *overrides)


def test_standardised_actions_are_accepted_without_clipping():
    assert (
        tiny_config("dp", "action.normalization=mean_std", "diffusion.clip_sample=false").action.normalization
        == "mean_std"
    )


def test_a_chunk_the_u_net_halves_exactly_is_accepted():
    """Three levels of down_dims halve the chunk twice: a 4-step chunk fits, a 6-step one not."""
    assert tiny_config("dp", "horizon.action=4", "horizon.execute=4", "model.down_dims=[16,32,64]").horizon.action == 4
    with pytest.raises(ConfigError, match=r"6 is not divisible by 2 \*\* 2"):
        tiny_config("dp", "horizon.action=6", "horizon.execute=4", "model.down_dims=[16,32,64]")


def test_training_visits_every_noise_level_including_the_last_denoising_step():
    policy, batch = _policy("dp")  # tiny: 10 noise levels
    torch.manual_seed(0)
    seen = torch.cat([policy.noised(batch)[1] for _ in range(30)])
    assert set(seen.tolist()) == set(range(policy.scheduler.config.num_train_timesteps))


@pytest.mark.parametrize("prediction", ["epsilon", "sample"])
def test_the_denoiser_is_taught_the_noise_or_the_clean_chunk(prediction):
    """epsilon: the target is the noise that made the noisy chunk; sample: the clean chunk."""
    policy, batch = _policy("dp", f"diffusion.prediction_type={prediction}")
    torch.manual_seed(0)
    noisy, steps, target = policy.noised(batch)
    clean = policy.normalizer.normalize_action(batch["action"])
    torch.manual_seed(0)
    noise = torch.randn_like(clean)
    torch.testing.assert_close(noisy, policy.scheduler.add_noise(clean, noise, steps))
    torch.testing.assert_close(target, noise if prediction == "epsilon" else clean)
