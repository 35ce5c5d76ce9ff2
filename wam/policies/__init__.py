"""Policies: `make_policy(config)` builds the policy `policy.name` names (wam.policies.registry).

Importing this package loads no torch: the registry and the families' configs are pure
pydantic; a family's model module is imported when a policy of it is first built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from wam.policies.registry import FAMILIES, family_of, model_modules, policy_names

if TYPE_CHECKING:
    from wam.config import Config
    from wam.policies.base import Policy


def registered_policies() -> tuple[str, ...]:
    """The `policy.name` values make_policy can build (every family's, registry order)."""
    return policy_names()


def make_policy(config: Config) -> Policy:
    """The untrained policy `policy.name` names (a torch.nn.Module)."""
    return family_of(config.policy.name).build(config)


def __getattr__(name: str) -> Any:
    if name == "Policy":
        from wam.policies.base import Policy

        return Policy
    raise AttributeError(f"module 'wam.policies' has no attribute {name!r}")


__all__ = ["FAMILIES", "Policy", "family_of", "make_policy", "model_modules", "registered_policies"]
