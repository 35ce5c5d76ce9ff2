"""The flow family: Agile-WAM, and VITA / VITA-VT as its presets (wam.policies.flow.model)."""

from wam.policies.family import Family
from wam.policies.flow.config import POLICIES, PRESETS, FlowConfig

FAMILY = Family(
    name="flow",
    config=FlowConfig,
    policies=POLICIES,
    presets=PRESETS,
    model="wam.policies.flow.model:AgileWAM",
    latency=lambda config: f"{config.model.flow_steps} Euler steps",
)
