"""The small presets hold the sizes the preset table of docs/configuration.md documents, family by family:
`cpu_small` (paper encoders, laptop widths), `cpu_study` (the same widths on the small CNN
encoders: the committed laptop study was trained with them) and `tiny` (the tests' nets).
A change to one of them changes every result made with it, so it is made here, in docs/configuration.md
and in the presets together."""

from __future__ import annotations

import pytest

from wam.configure import load_config
from wam.policies.registry import policy_names

# (velocity width, hidden, blocks; action, visual, tactile latent; action AE hidden; decoder layers)
FLOW = {
    "cpu_small": (256, 1024, 4, 64, 32, 16, 128, 4),
    "cpu_study": (256, 1024, 4, 64, 32, 16, 128, 4),
    "tiny": (64, 128, 2, 16, 8, 8, 32, 2),
}
# (U-Net widths per level, step embedding; DDPM training, inference steps)
DIFFUSION = {
    "cpu_small": ((64, 128, 256), 64, 100, 100),
    "cpu_study": ((64, 128, 256), 64, 100, 100),
    "tiny": ((16, 32), 16, 10, 10),
}
# (width, heads, layers, visual queries, visual latent; DDPM training, inference steps)
TACTILE_WAM = {
    "cpu_small": (128, 4, 3, 4, 32, 100, 100),
    "cpu_study": (128, 4, 3, 4, 32, 100, 100),
    "tiny": (32, 2, 2, 2, 8, 10, 10),
}
ENCODERS = {"cpu_small": ("resnet18", "resnet18"), "cpu_study": ("small_cnn", "small_cnn")}
ENCODERS["tiny"] = ENCODERS["cpu_study"]


def resolved(preset: str, name: str):
    if preset == "tiny":  # a meta.preset of its own, on any preset file
        return load_config("cpu_small", (f"policy.name={name}", "meta.preset=tiny"))
    return load_config(preset, (f"policy.name={name}",))


def sizes(config) -> tuple:
    m = config.model
    if config.policy.name in ("agile_wam", "vita", "vita_vt"):
        return (
            m.velocity_width,
            m.velocity_hidden,
            m.velocity_blocks,
            m.action_latent_dim,
            m.vis_latent_dim,
            m.tac_latent_dim,
            m.action_ae_hidden,
            m.action_decoder_layers,
        )
    schedule = (config.diffusion.train_steps, config.diffusion.inference_steps)
    if config.policy.name == "tactile_wam":
        return (m.d_model, m.heads, m.layers, m.vis_queries, m.vis_latent_dim, *schedule)
    return (m.down_dims, m.step_embed_dim, *schedule)


EXPECTED = {
    **{name: FLOW for name in ("agile_wam", "vita", "vita_vt")},
    **{name: DIFFUSION for name in ("dp", "dp_vt")},
    "tactile_wam": TACTILE_WAM,
}


def test_every_policy_has_its_documented_small_sizes():
    assert set(EXPECTED) == set(policy_names())


@pytest.mark.parametrize("preset", ["cpu_small", "cpu_study", "tiny"])
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_small_preset_sizes(preset, name):
    config = resolved(preset, name)
    assert config.meta.preset == preset
    assert sizes(config) == EXPECTED[name][preset]
    assert (config.model.visual_encoder, config.model.tactile_encoder) == ENCODERS[preset]
