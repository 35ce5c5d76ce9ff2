"""The diffusion family: Diffusion Policy (vision) and DP-VT (vision + touch)."""

from wam.policies.diffusion.config import DEFAULTS, POLICIES, PRESETS, DiffusionConfig
from wam.policies.family import Family

FAMILY = Family(
    name="diffusion",
    config=DiffusionConfig,
    policies=POLICIES,
    defaults=DEFAULTS,
    presets=PRESETS,
    model="wam.policies.diffusion.model:DiffusionPolicy",
    latency=lambda config: f"{config.diffusion.inference_steps} denoising steps",
    labels={"dp_vt": "DP-VT", "dp": "DP"},
)
