"""Tactile-WAM (TAAM): the asymmetric mask keeps touch out of the visual positions and in the
action ones; the touch-aware bias follows its formula; inference feeds each denoising step's
touch prediction to the next one."""

import pytest
import torch

from tests.policies.conftest import CallCounter, built_policy, tiny_config
from wam.config import ConfigError
from wam.nn.taam import TokenLayout, attention_mask, touch_bias


def _policy(*overrides):
    policy, batch = built_policy("tactile_wam", *overrides)
    return policy.eval(), batch


def test_perturbing_touch_changes_actions_but_not_the_visual_positions():
    policy, batch = _policy()
    noisy = torch.randn(4, policy.config.horizon.action, policy.config.action.dim)
    steps, bias = torch.full((4,), 3), torch.zeros(4)
    pressed = dict(batch, tactile=batch["tactile"] + 5.0 * torch.randn_like(batch["tactile"]))
    with torch.no_grad():
        plain = policy.run(policy.context(batch), noisy, steps, bias)
        touched = policy.run(policy.context(pressed), noisy, steps, bias)
    vis = policy.layout.vis_slice
    assert torch.equal(plain["tokens"][:, vis], touched["tokens"][:, vis])
    assert torch.equal(plain["z_vis"], touched["z_vis"])
    assert not torch.allclose(plain["eps"], touched["eps"])


@pytest.mark.parametrize("frames", [2, 3])
def test_the_visual_prediction_pools_the_query_tokens_and_the_touch_prediction_reads_the_touch_query(frames):
    """Sequence: T visual frame tokens, the visual queries, T tactile frame tokens, the touch
    query, the action tokens; z_vis comes from the queries' mean output, touch from the touch
    query's output (with 3 frames and 2 queries no other slice of the same length lines up)."""
    policy, batch = _policy(f"horizon.obs={frames}")
    q, layout = policy.config.model.vis_queries, policy.layout
    noisy = torch.randn(4, policy.config.horizon.action, policy.config.action.dim)
    with torch.no_grad():
        out = policy.run(policy.context(batch), noisy, torch.full((4,), 3), torch.zeros(4))
        tokens = out["tokens"]
        torch.testing.assert_close(out["z_vis"], policy.vis_out(tokens[:, frames : frames + q].mean(1)))
        torch.testing.assert_close(out["touch"], policy.touch_out(tokens[:, layout.tac_slice.stop - 1]).squeeze(-1))
    assert layout.tac_slice.stop - layout.tac_slice.start == frames + 1


def test_the_learned_queries_and_positions_start_at_berts_scale():
    """The query tokens and the position embeddings are learned, initialised N(0, 0.02^2)."""
    policy, _ = _policy()
    for name in ("queries", "position"):
        values = getattr(policy, name).detach()
        assert abs(values.mean().item()) < 0.005 and 0.015 < values.std().item() < 0.025, name


def test_the_mask_and_the_bias_follow_the_published_shape():
    layout = TokenLayout(vis=3, tac=2, act=4)
    mask = attention_mask(layout, torch.tensor([0.0, 1.5]))
    assert mask.shape == (2, 1, 9, 9)
    assert torch.isinf(mask[:, :, :3, 3:]).all() and (mask[:, :, :3, :3] == 0).all()  # vis reads vis only
    assert (mask[1, :, 5:, 3:5] == 1.5).all() and (mask[1, :, 5:, :3] == 0).all()  # bias on act -> tac only
    assert (mask[:, :, 3:5, :] == 0).all()  # tactile queries read everything
    delta = torch.tensor([0.0, 0.1, 0.3, 5.0])
    b = touch_bias(delta, alpha=2.0, theta=0.1, temperature=0.5, b_max=1.5)
    expected = (2.0 * torch.tanh(torch.relu(delta - 0.1) / 0.5)).clamp(0, 1.5)
    assert torch.allclose(b, expected) and b[0] == 0 and b[1] == 0 and b[3] == 1.5
    vectors = torch.tensor([[0.3, 0.4], [0.0, 0.05]])  # per-sample change vectors: their norms 0.5, 0.05
    b2 = touch_bias(vectors, alpha=2.0, theta=0.1, temperature=0.5, b_max=1.5)
    assert torch.allclose(b2, (2.0 * torch.tanh(torch.relu(torch.tensor([0.5, 0.05]) - 0.1) / 0.5)).clamp(0, 1.5))


def test_inference_biases_every_step_but_the_first_by_the_previous_touch_prediction():
    policy, batch = _policy()
    seen, states = [], []
    original_run, original_denoise = policy.run, policy.denoise

    def recording_run(context, noisy, step, bias):
        seen.append(bias.clone())
        return original_run(context, noisy, step, bias)

    def recording_denoise(noisy, step, context, state):
        prediction, after = original_denoise(noisy, step, context, state)
        states.append(after["touch_hat"].clone())
        return prediction, after

    policy.run, policy.denoise = recording_run, recording_denoise
    counter = CallCounter(policy.transformer)
    policy.predict_action_chunk({k: batch[k] for k in ("image", "tactile", "proprio")})
    assert counter.calls == policy.config.diffusion.inference_steps == len(seen)
    assert (seen[0] == 0).all()
    for bias, previous in zip(seen[1:], states):
        now = policy.touch_summary(batch["tactile"][:, -1])
        assert torch.allclose(bias, policy.bias(previous - now))


@pytest.mark.parametrize("frames", [2, 3])
def test_offline_metrics_score_the_zero_noise_pass_against_the_future(frames):
    """latent_vis_mse: the visual-query latent of a pass at step 0 on a zero chunk against the
    future frame's target; its persistence reference encodes the current (last) frame;
    touch_mse: the predicted touch state against the future one."""
    policy, batch = _policy(f"horizon.obs={frames}")
    metrics = policy.offline_metrics(batch)
    with torch.no_grad():
        zeros = torch.zeros(4, policy.config.horizon.action, policy.config.action.dim)
        out = policy.run(policy.context(batch), zeros, torch.zeros(4), torch.zeros(4))
        future = policy.target(batch["future_image"], policy.visual)
        now = policy.target(batch["image"][:, -1], policy.visual)  # (B, T, 3, S, S): the last frame is now
        touch_next = policy.touch_summary(batch["future_tactile"])
    assert metrics["latent_vis_mse"] == pytest.approx(float(torch.mean((out["z_vis"] - future) ** 2)))
    assert metrics["latent_vis_mse_persist"] == pytest.approx(float(torch.mean((now - future) ** 2)))
    assert metrics["touch_mse"] == pytest.approx(float(torch.mean((out["touch"] - touch_next) ** 2)))
    still = {**batch, "future_image": batch["image"][:, -1]}
    assert policy.offline_metrics(still)["latent_vis_mse_persist"] == 0.0


def test_losses_compare_the_touch_and_visual_predictions_with_the_future():
    """With the same noise draw: L_touch = (predicted touch - touch at t + h_tac)^2, L_vis =
    (visual-query latent - target latent of the future frame)^2, and the pass is biased by the
    true touch change (teacher forcing)."""
    policy, batch = _policy()
    torch.manual_seed(0)
    terms = policy.compute_loss(batch)[1]
    torch.manual_seed(0)
    with torch.no_grad():
        context = policy.context(batch)
        touch_next = policy.touch_summary(batch["future_tactile"])
        noisy, steps, _ = policy.noised(batch)
        out = policy.run(context, noisy, steps, policy.bias(touch_next - context["touch_now"]))
        future = policy.target(batch["future_image"], policy.visual)
    torch.testing.assert_close(terms["touch"], torch.mean((out["touch"] - touch_next) ** 2))
    torch.testing.assert_close(terms["vis"], torch.mean((out["z_vis"] - future) ** 2))


def test_the_touch_state_is_the_mean_standardised_normal_force_of_the_last_frame():
    policy, batch = _policy("horizon.obs=3")
    field = torch.zeros(4, 3, 3, 10, 14)
    field[:, -1, 0] = 2.0  # normal force of the current frame
    field[:, :, 1:] = 7.0  # shear, and earlier frames, must not count
    n = policy.normalizer
    expected = (2.0 - n.tactile_mean[0]) / n.tactile_std[0]
    torch.testing.assert_close(policy.touch_summary(field[:, -1]), expected.expand(4))
    torch.testing.assert_close(policy.context({**batch, "tactile": field})["touch_now"], expected.expand(4))


def test_the_visual_target_encoder_tracks_the_online_visual_encoder():
    policy, batch = built_policy("tactile_wam", "model.target_ema_decay=0.5")
    before = [p.clone() for p in policy.target.ema.parameters()]
    optimiser = torch.optim.SGD(policy.parameters(), lr=0.5)
    policy.compute_loss(batch)[0].backward()
    optimiser.step()
    policy.on_train_step_end()
    for old, new, live in zip(before, policy.target.ema.parameters(), policy.visual.parameters()):
        torch.testing.assert_close(new, 0.5 * old + 0.5 * live)


def test_a_tactile_wam_sampling_more_steps_than_its_schedule_has_is_rejected():
    """Tactile-WAM shares the diffusion families' schedule rules (wam.policies.diffusion.config)."""
    with pytest.raises(ConfigError, match="diffusion.inference_steps"):
        tiny_config("tactile_wam", "diffusion.train_steps=10", "diffusion.inference_steps=20")
