"""The registry of policy families: the one list every policy name, preset, latency default,
evaluation preload and contract test derives from. Adding a family = its package + one line."""

from __future__ import annotations

from wam.policies.diffusion import FAMILY as DIFFUSION
from wam.policies.family import Family
from wam.policies.flow import FAMILY as FLOW
from wam.policies.tactile_wam import FAMILY as TACTILE_WAM

FAMILIES: tuple[Family, ...] = (FLOW, DIFFUSION, TACTILE_WAM)


def policy_names() -> tuple[str, ...]:
    """Every `policy.name` that can be built, in registry order."""
    return tuple(name for family in FAMILIES for name in family.policies)


def family_of(name: str, source: str = "<config>") -> Family:
    """The family serving policy `name`; ConfigError listing the known names otherwise."""
    for family in FAMILIES:
        if name in family.policies:
            return family
    from wam.config import ConfigError

    raise ConfigError(
        f"{source}: key 'policy.name': unknown policy {name!r}; expected one of: {', '.join(policy_names())}"
    )


def model_modules() -> tuple[str, ...]:
    """The modules of every family's model class (what evaluation workers preload)."""
    return tuple(dict.fromkeys(family.module for family in FAMILIES))
