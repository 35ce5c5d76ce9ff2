"""Each family's `paper` preset holds the sizes docs/design.md documents (the paper's, or the
published baseline's where the paper is silent), and each family builds at the smallest
values its config accepts (the validation bounds are the documented ones, not stricter)."""

from __future__ import annotations

import pytest

from tests.policies.conftest import tiny_config
from wam.configure import load_config
from wam.policies import make_policy


def paper(name: str):
    return load_config("paper", (f"policy.name={name}",))


def test_agile_wam_paper_sizes_and_loss_weights():
    c = paper("agile_wam")
    m = c.model
    assert (c.loss.fm, c.loss.ae, c.loss.act, c.loss.vis, c.loss.tac, c.loss.consistency) == (
        1.0,
        0.5,
        0.5,
        1.0,
        1.0,
        0,
    )
    assert (m.action_latent_dim, m.vis_latent_dim, m.tac_latent_dim) == (512, 256, 128)
    assert (m.velocity_width, m.velocity_hidden, m.velocity_blocks, m.flow_steps) == (512, 2048, 4, 6)
    assert (m.action_ae_hidden, m.action_encoder_layers, m.action_encoder_kernel, m.action_encoder_stride) == (
        512,
        3,
        5,
        2,
    )
    assert m.action_decoder_layers == 4 and m.target_ema_decay == 0.995 and not m.parallel_encoders


def test_vita_predicts_no_future_and_vita_vt_only_reads_touch():
    for name in ("vita", "vita_vt"):
        c = paper(name)
        assert not c.predict.vis and not c.predict.tac and c.loss.vis == 0 and c.loss.tac == 0, name


def test_tactile_wam_paper_sizes_bias_and_losses():
    c = paper("tactile_wam")
    m = c.model
    assert (m.d_model, m.heads, m.layers, m.ff_ratio, m.vis_queries, m.vis_latent_dim) == (512, 8, 6, 4, 4, 128)
    assert (m.bias_alpha, m.bias_theta, m.bias_temperature, m.bias_max) == (2.0, 0.1, 0.5, 2.0)
    assert (c.loss.diffusion, c.loss.vis, c.loss.touch) == (1.0, 1.0, 1.0)
    assert m.target_ema_decay == 0.995 and c.horizon.obs == 2


def test_diffusion_policy_paper_loss_and_step_embedding():
    c = paper("dp")
    assert c.loss.diffusion == 1.0 and c.model.step_embed_dim == 128 and c.model.n_groups == 8


@pytest.mark.parametrize(
    "name, smallest",
    [
        (
            "agile_wam",
            (
                "model.flow_steps=1",
                "model.velocity_blocks=1",
                "model.action_latent_dim=1",
                "model.vis_latent_dim=1",
                "model.tac_latent_dim=1",
                "model.velocity_width=1",
                "model.velocity_hidden=1",
                "model.action_ae_hidden=1",
                "model.action_encoder_layers=1",
                "model.action_encoder_kernel=1",
                "model.action_encoder_stride=1",
                "loss.fm=0",
                "model.target_ema_decay=0",
            ),
        ),
        (
            "tactile_wam",
            (
                "model.d_model=8",
                "model.heads=1",
                "model.layers=1",
                "model.ff_ratio=1",
                "model.vis_queries=1",
                "model.vis_latent_dim=1",
                "model.bias_alpha=0",
                "model.bias_max=0",
                "loss.vis=0",
                "loss.touch=0",
                "diffusion.train_steps=1",
                "diffusion.inference_steps=1",
            ),
        ),
        (
            "dp",
            (
                "diffusion.train_steps=1",
                "diffusion.inference_steps=1",
                "model.down_dims=[16]",
                "model.kernel_size=1",
                "model.n_groups=1",
                "model.step_embed_dim=2",
            ),
        ),
    ],
)
def test_the_smallest_accepted_values_build_a_policy(name, smallest):
    make_policy(tiny_config(name, *smallest))


def test_ema_decays_must_stay_below_one():
    from wam.config import ConfigError

    for name in ("agile_wam", "tactile_wam"):
        with pytest.raises(ConfigError, match="target_ema_decay"):
            tiny_config(name, "model.target_ema_decay=1.0")
