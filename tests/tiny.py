"""Narrow policy nets shared by the policy, sim and latency tests (dotted overrides).

Small enough to build and run an Agile-WAM / VITA policy on one CPU thread in well under a
second; image size and task are left to each test package.
"""

TINY_MODEL = (
    "model.velocity_width=64",
    "model.velocity_hidden=128",
    "model.velocity_blocks=2",
    "model.action_latent_dim=16",
    "model.vis_latent_dim=8",
    "model.tac_latent_dim=8",
    "model.action_ae_hidden=32",
    "model.tactile_encoder=small_cnn",
)
