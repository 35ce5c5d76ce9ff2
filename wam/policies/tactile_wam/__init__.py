"""The tactile_wam family: Tactile-WAM's Tactile Asymmetric Attention in a diffusion policy."""

from wam.policies.family import Family
from wam.policies.tactile_wam.config import DEFAULTS, POLICIES, PRESETS, TaamConfig

FAMILY = Family(
    name="tactile_wam",
    config=TaamConfig,
    policies=POLICIES,
    defaults=DEFAULTS,
    presets=PRESETS,
    model="wam.policies.tactile_wam.model:TactileWAM",
    latency=lambda config: f"{config.diffusion.inference_steps} denoising steps",
    labels={"tactile_wam": "Tactile-WAM"},
)
