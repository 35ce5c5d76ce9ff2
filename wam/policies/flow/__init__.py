"""The flow family: Agile-WAM, and VITA / VITA-VT as its presets (wam.policies.flow.model)."""

from wam.policies.family import MAIN, VISION_BASELINE, VISUOTACTILE_BASELINE, Family
from wam.policies.flow.config import POLICIES, PRESETS, FlowConfig

FAMILY = Family(
    name="flow",
    config=FlowConfig,
    policies=POLICIES,
    presets=PRESETS,
    model="wam.policies.flow.model:AgileWAM",
    latency=lambda config: f"{config.model.flow_steps} Euler steps",
    labels={"agile_wam": "Agile-WAM", "vita_vt": "VITA-VT", "vita": "VITA"},
    roles={MAIN: "agile_wam", VISION_BASELINE: "vita", VISUOTACTILE_BASELINE: "vita_vt"},
)
