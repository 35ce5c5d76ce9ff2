"""Policy registry: `make_policy(config)` builds the policy named by `policy.name`."""

from __future__ import annotations

from typing import Callable

from wam.config import Config
from wam.policies.base import Policy


def _agile_wam(config: Config) -> Policy:
    from wam.policies.agile_wam import AgileWAM

    return AgileWAM(config)


# VITA and VITA-VT are presets of the Agile-WAM class (see wam.config.POLICY_PRESETS).
_BUILDERS: dict[str, Callable[[Config], Policy]] = {
    "agile_wam": _agile_wam,
    "vita": _agile_wam,
    "vita_vt": _agile_wam,
}
PLANNED = ("dp", "dp_vt", "tactile_wam")


def registered_policies() -> tuple[str, ...]:
    """The `policy.name` values make_policy can build."""
    return tuple(_BUILDERS)


def make_policy(config: Config) -> Policy:
    """The untrained policy `policy.name` names; NotImplementedError for a planned one."""
    name = config.policy.name
    if name in PLANNED:
        raise NotImplementedError(
            f"policy.name={name!r} is declared but not implemented yet; "
            f"available: {', '.join(_BUILDERS)}"
        )
    return _BUILDERS[name](config)


__all__ = ["Policy", "make_policy", "registered_policies"]
