"""The registry of policy families: the one list every policy name, preset, latency default,
evaluation preload, display label, role and contract test derives from. Adding a family = its
package + one line. Registry order is the order of the paper's tables (Table I, Table III)."""

from __future__ import annotations

from wam.policies.diffusion import FAMILY as DIFFUSION
from wam.policies.family import ROLES, Family
from wam.policies.flow import FAMILY as FLOW
from wam.policies.tactile_wam import FAMILY as TACTILE_WAM

FAMILIES: tuple[Family, ...] = (FLOW, TACTILE_WAM, DIFFUSION)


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


def labels() -> dict[str, str]:
    """Every policy's display label (policy name -> label), registry order."""
    return {name: family.labels.get(name, name) for family in FAMILIES for name in family.policies}


def with_role(role: str) -> str:
    """The policy that plays `role` (wam.policies.family.ROLES); ValueError for an unknown role."""
    for family in FAMILIES:
        if role in family.roles:
            return family.roles[role]
    raise ValueError(f"no policy plays the role {role!r}; the roles are: {', '.join(ROLES)}")


def model_modules() -> tuple[str, ...]:
    """The modules of every family's model class (what evaluation workers preload)."""
    return tuple(dict.fromkeys(family.module for family in FAMILIES))
