"""Agile-WAM / VITA / VITA-VT: loss bookkeeping, skipped terms, gradients through the unroll,
deterministic inference with a counted number of velocity calls, tactile (in)sensitivity,
overfitting a tiny batch."""

import pytest
import torch

from tests.policies.conftest import CallCounter, built_policy, observation, tiny_config
from wam.config import ConfigError
from wam.policies import make_policy

NAMES = ("fm", "ae", "act", "vis", "tac")


def _policy(name="agile_wam", *overrides):
    return built_policy(name, *overrides)


def _obs(batch):
    return observation(batch)


@pytest.mark.parametrize("zeroed", NAMES)
def test_total_is_the_weighted_sum_and_a_zero_weight_zeroes_its_term(zeroed):
    policy, batch = _policy("agile_wam", "loss.fm=1.5", "loss.vis=0.7", f"loss.{zeroed}=0")
    total, terms = policy.compute_loss(batch)
    assert terms[zeroed].item() == 0.0 and not terms[zeroed].requires_grad
    assert all(terms[n].item() > 0 for n in NAMES if n != zeroed)
    assert torch.allclose(total, sum(policy.weights[n] * terms[n] for n in NAMES))


def test_zero_vis_weight_with_zero_targets_never_runs_the_vis_target_encoder():
    policy, batch = _policy("agile_wam", "loss.vis=0", "model.unsupervised_future=zeros")
    vis, tac = CallCounter(policy.targets["vis"]), CallCounter(policy.targets["tac"])
    total, _ = policy.compute_loss(batch)
    total.backward()
    assert vis.calls == 0 and tac.calls == 1
    assert all(p.grad is None for p in policy.targets.parameters())
    assert "vis" in policy.segments  # the segment stays in z1: enlarged latent


def test_unsupervised_future_mode_still_encodes_the_future_for_fm():
    policy, batch = _policy("agile_wam", "loss.vis=0", "model.unsupervised_future=future")
    vis = CallCounter(policy.targets["vis"])
    policy.compute_loss(batch)
    assert vis.calls == 1


def test_without_act_vis_tac_the_unroll_is_skipped():
    policy, batch = _policy("agile_wam", "loss.act=0", "loss.vis=0", "loss.tac=0")
    velocity = CallCounter(policy.velocity)
    decoder = CallCounter(policy.action_ae.decoder)
    policy.compute_loss(batch)
    assert velocity.calls == 1 and decoder.calls == 1  # FM once, AE reconstruction once


def test_act_gradient_reaches_the_velocity_net_through_every_euler_step():
    policy, batch = _policy("agile_wam", "loss.fm=0", "loss.ae=0", "loss.vis=0", "loss.tac=0")
    grads = []

    def watch_output(module, args, out):
        out.register_hook(lambda g: grads.append(g.abs().sum()))

    hook = policy.velocity.register_forward_hook(watch_output)
    total, terms = policy.compute_loss(batch)
    total.backward()
    hook.remove()
    assert len(grads) == policy.config.model.flow_steps == 6
    assert all(g > 0 for g in grads)
    assert policy.velocity.inp.weight.grad.abs().sum() > 0
    assert policy.obs_encoder.fusion.weight.grad.abs().sum() > 0  # and on into z0


def test_fm_target_action_latent_is_detached_by_default():
    policy, batch = _policy("agile_wam", "loss.ae=0", "loss.act=0", "loss.vis=0", "loss.tac=0")
    policy.compute_loss(batch)[0].backward()
    assert all(p.grad is None for p in policy.action_ae.encoder.parameters())
    policy, batch = _policy(
        "agile_wam", "loss.ae=0", "loss.act=0", "loss.vis=0", "loss.tac=0", "model.detach_action_target=false"
    )
    policy.compute_loss(batch)[0].backward()
    assert policy.action_ae.encoder.out.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("steps", [6, 3])
def test_inference_is_deterministic_and_calls_the_velocity_net_flow_steps_times(steps):
    policy, batch = _policy("agile_wam", f"model.flow_steps={steps}")
    policy.eval()
    counter = CallCounter(policy.velocity)
    first = policy.predict_action_chunk(_obs(batch))
    assert counter.calls == steps
    assert first.shape == (4, 16, 7)
    assert torch.equal(first, policy.predict_action_chunk(_obs(batch)))


@pytest.mark.parametrize("name, sensitive", [("vita", False), ("vita_vt", True), ("agile_wam", True)])
def test_tactile_input_matters_only_with_obs_tactile(name, sensitive):
    policy, batch = _policy(name, "model.tactile_encoder=resnet18")
    policy.eval()
    assert (policy.obs_encoder.tactile is not None) == sensitive
    obs = _obs(batch)
    pressed = dict(obs, tactile=obs["tactile"] + 5.0 * torch.randn_like(obs["tactile"]))
    changed = not torch.allclose(policy.predict_action_chunk(obs), policy.predict_action_chunk(pressed))
    assert changed == sensitive
    if not sensitive:
        del obs["tactile"]
        policy.predict_action_chunk(obs)  # no tactile key needed


def test_minibatch_ot_pairing_runs():
    policy, batch = _policy("agile_wam", "model.pairing=minibatch_ot")
    total, terms = policy.compute_loss(batch)
    assert torch.isfinite(total) and terms["fm"] > 0


@pytest.mark.parametrize(
    "overrides, match",
    [
        (("predict.vis=false",), "loss.vis"),
        (("horizon.obs=2",), "horizon.obs"),
        (("obs.tactile=false", "predict.tac=true"), "predict.tac"),
        (tuple(f"loss.{n}=0" for n in NAMES), "every loss weight is 0"),
    ],
)
def test_inconsistent_configs_are_rejected(overrides, match):
    with pytest.raises(ConfigError, match=match):
        make_policy(tiny_config("agile_wam", *overrides))


def test_overfits_a_tiny_fixed_batch():
    torch.set_num_threads(1)
    policy, batch = _policy(
        "agile_wam", "obs.image_size=16", "model.target_ema_decay=0.9", "model.visual_encoder=resnet18"
    )
    optimiser = torch.optim.Adam(policy.parameters(), lr=1e-3, fused=True)
    physical_error = lambda: (policy.predict_action_chunk(_obs(batch)) - batch["action"]).abs().mean().item()
    first_loss, first_error = policy.compute_loss(batch)[0].item(), physical_error()
    for _ in range(100):
        total, _ = policy.compute_loss(batch)
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
        policy.on_train_step_end()
    assert total.item() < first_loss / 10
    assert physical_error() < first_error / 3
    future_vis = policy.future_target("vis", batch)
    assert future_vis.std(dim=0).mean() > 0.05  # targets still tell the samples apart


@pytest.mark.parametrize("alone", ["vis", "tac", "consistency"])
def test_any_one_term_on_the_unrolled_latent_alone_is_computed(alone):
    """One of L_vis, L_tac, L_consistency without the others (and without L_act) still unrolls."""
    weights = {n: 0.5 if n == alone else 0 for n in ("act", "vis", "tac", "consistency")}
    policy, batch = _policy("agile_wam", *(f"loss.{n}={w}" for n, w in weights.items()))
    assert policy.compute_loss(batch)[1][alone] > 0


def test_without_fm_and_world_model_terms_no_future_is_encoded():
    policy, batch = _policy("agile_wam", "loss.fm=0", "loss.vis=0", "model.unsupervised_future=future")
    vis = CallCounter(policy.targets["vis"])
    policy.compute_loss(batch)
    assert vis.calls == 0


def test_latent_terms_are_squared_gaps_between_the_unrolled_latent_and_its_targets():
    """L_vis, L_tac: the unrolled segment against the future frame's target latent;
    L_consistency: the unrolled action segment against the encoded action chunk."""
    policy, batch = _policy("agile_wam", "loss.consistency=0.5")
    policy.eval()  # batch norm from running statistics: the same latents in both computations
    terms = policy.compute_loss(batch)[1]
    with torch.no_grad():
        z_hat = policy.split(policy._unroll(policy.encode(batch)))
        z_a = policy.action_ae.encode(policy.normalizer.normalize_action(batch["action"]))
        for seg in ("vis", "tac"):
            torch.testing.assert_close(terms[seg], torch.mean((z_hat[seg] - policy.future_target(seg, batch)) ** 2))
    torch.testing.assert_close(terms["consistency"], torch.mean((z_hat["a"] - z_a) ** 2))


@pytest.mark.parametrize("pairing, calls", [("minibatch_ot", 1), ("linear", 0)])
def test_the_configured_pairing_is_the_one_used(pairing, calls, monkeypatch):
    import wam.policies.flow.model as flow_model

    seen = []
    original = flow_model.minibatch_ot_permutation

    def counting(z0, z1):
        seen.append(len(z0))
        return original(z0, z1)

    monkeypatch.setattr(flow_model, "minibatch_ot_permutation", counting)
    policy, batch = _policy("agile_wam", f"model.pairing={pairing}")
    policy.compute_loss(batch)
    assert len(seen) == calls


def test_each_target_encoder_tracks_its_own_online_encoder():
    """After an optimiser step, the vision target's EMA moves towards the online visual
    encoder and the touch target's towards the online tactile encoder (decay d)."""
    policy, batch = _policy("agile_wam", "model.target_ema_decay=0.5")
    before = {seg: [p.clone() for p in t.ema.parameters()] for seg, t in policy.targets.items()}
    optimiser = torch.optim.SGD(policy.parameters(), lr=0.5)
    policy.compute_loss(batch)[0].backward()
    optimiser.step()
    policy.on_train_step_end()
    online = {"vis": policy.obs_encoder.visual, "tac": policy.obs_encoder.tactile}
    for seg, target in policy.targets.items():
        moved = False
        for old, new, live in zip(before[seg], target.ema.parameters(), online[seg].parameters()):
            torch.testing.assert_close(new, 0.5 * old + 0.5 * live)
            moved |= not torch.equal(new, old)
        assert moved, seg


@pytest.mark.parametrize("seg, key", [("vis", "future_image"), ("tac", "future_tactile")])
def test_targets_encode_images_as_they_are_and_force_fields_standardised(seg, key):
    policy, batch = _policy("agile_wam")
    policy.eval()
    frame = batch[key]
    seen = policy.normalizer.normalize_tactile(frame) if seg == "tac" else frame
    online = policy.obs_encoder.visual if seg == "vis" else policy.obs_encoder.tactile
    torch.testing.assert_close(policy.future_target(seg, batch), policy.targets[seg](seen, online))


def test_a_length_one_time_axis_is_the_same_observation():
    policy, batch = _policy("agile_wam")
    policy.eval()
    obs = _obs(batch)
    framed = {k: v.unsqueeze(1) for k, v in obs.items()}
    torch.testing.assert_close(policy.predict_action_chunk(framed), policy.predict_action_chunk(obs))
    with pytest.raises(AssertionError, match="expected a 2-d observation tensor"):
        policy.predict_action_chunk({**obs, "proprio": obs["proprio"][:, None, None]})


def test_offline_metrics_compare_the_prediction_and_the_persistence_guess_with_the_future():
    policy, batch = _policy("agile_wam")
    policy.eval()
    metrics = policy.offline_metrics(batch)
    with torch.no_grad():
        z_hat = policy.split(policy._unroll(policy.encode(batch)))
    for seg, key, current in (("vis", "future_image", "image"), ("tac", "future_tactile", "tactile")):
        future = policy.future_target(seg, batch)
        now = policy.future_target(seg, {**batch, key: batch[current]})
        assert metrics[f"latent_{seg}_mse"] == pytest.approx(float(torch.mean((z_hat[seg] - future) ** 2)))
        assert metrics[f"latent_{seg}_mse_persist"] == pytest.approx(float(torch.mean((now - future) ** 2)))
    still = policy.offline_metrics({**batch, "future_image": batch["image"], "future_tactile": batch["tactile"]})
    assert still["latent_vis_mse_persist"] == 0.0 and still["latent_tac_mse_persist"] == 0.0
