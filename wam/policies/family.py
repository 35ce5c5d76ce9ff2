"""What a policy family declares, next to its code (see wam.policies.registry for the list).

A family serves one or more policy names with one model class, e.g. the flow family serves
agile_wam, vita and vita_vt. It declares:

- `config`: its Config subclass, i.e. the shared sections plus the family's own (pydantic
  models, unknown keys rejected) and its cross-field rules as validators, which run whenever
  a config is built (`wam.load_config`, `wam sweep plan`), never first on a worker;
- `policies`: each policy name it serves and the dotted keys that name implies
  (policy.name=vita implies obs.tactile=false, ...); a user value contradicting one is an error;
- `defaults`: values of shared keys this family prefers (e.g. horizon.obs=2 for Diffusion
  Policy); the user may change them, unlike what a policy name implies;
- `presets`: per size preset (`meta.preset`: paper, cpu_small, tiny, ...) the family's own
  keys for that size; the shared keys of a preset stay in wam/presets/<preset>.yaml;
- `model`: "module:Class" of its Policy subclass, imported on first build, so reading and
  validating configs never imports torch;
- `latency`: inference settings printed beside its latency row (e.g. "6 Euler steps");
- `labels`: each policy's display name in tables and figures (agile_wam -> "Agile-WAM");
- `roles`: which of its policies plays a role of the studies (ROLES below), e.g. the flow
  family's vita is the vision-only baseline. Over the registry each role is played once;
  every place that needs "the main method" or "the vision-only baseline" asks the registry
  (wam.policies.registry.with_role) instead of naming a policy.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wam.config import Config
    from wam.policies.base import Policy

MAIN = "main"  # the method the studies are about: the default policy.name, every ablation's reference
VISION_BASELINE = "vision_baseline"  # vision only: 1.00x of the latency tables, the visual encoder floor
VISUOTACTILE_BASELINE = "visuotactile_baseline"  # the same policy with touch: the visual+tactile encoder floor
ROLES = (MAIN, VISION_BASELINE, VISUOTACTILE_BASELINE)


@dataclass(frozen=True)
class Family:
    name: str
    config: type[Config]
    policies: Mapping[str, Mapping[str, Any]]
    model: str
    defaults: Mapping[str, Any] = field(default_factory=dict)
    presets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    latency: Callable[[Any], str] = field(default=lambda config: "")  # called with a config of this family
    labels: Mapping[str, str] = field(default_factory=dict)
    roles: Mapping[str, str] = field(default_factory=dict)

    @property
    def module(self) -> str:
        """The module that defines the model class (preloaded by evaluation workers)."""
        return self.model.split(":")[0]

    def build(self, config: Config) -> Policy:
        """An untrained policy for `config` (a config of this family)."""
        module, _, cls = self.model.partition(":")
        return getattr(importlib.import_module(module), cls)(config)
