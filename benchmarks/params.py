"""Parameter counts per component of Agile-WAM / VITA / VITA-VT for the paper and cpu_small presets.

    .venv/bin/python benchmarks/params.py      # prints a table, saves benchmarks/results/params.json

Trainable parameters only (the EMA target encoders and the fixed target projections are
listed separately as "targets (frozen)").
"""

from __future__ import annotations

import json
from pathlib import Path

from torch import nn

from wam.configure import load_config
from wam.policies import family_of, make_policy
from wam.policies.family import MAIN
from wam.policies.registry import with_role

RESULTS = Path(__file__).parent / "results"
PRESETS = ("paper", "cpu_small")
POLICIES = tuple(family_of(with_role(MAIN)).policies)  # the flow family's


def _count(module: nn.Module | None, trainable: bool = True) -> int:
    if module is None:
        return 0
    return sum(p.numel() for p in module.parameters() if p.requires_grad == trainable)


def components(policy) -> dict[str, int]:
    enc = policy.obs_encoder
    counts = {
        "visual_encoder": _count(enc.visual),
        "tactile_encoder": _count(enc.tactile),
        "fusion": _count(enc.fusion),
        "action_ae": _count(policy.action_ae),
        "velocity_net": _count(policy.velocity),
        "targets (frozen)": _count(policy.targets, trainable=False),
    }
    counts["total_trainable"] = _count(policy)
    return counts


def main() -> None:
    table = {}
    for preset in PRESETS:
        for name in POLICIES:
            for tactile in ("resnet18", "small_cnn"):
                config = load_config(preset, (f"policy.name={name}", f"model.tactile_encoder={tactile}"))
                if not config.obs.tactile and tactile == "small_cnn":
                    continue  # a vision-only policy has no tactile encoder to vary
                key = f"{preset}/{name}/{tactile if config.obs.tactile else '-'}"
                table[key] = components(make_policy(config))
    columns = list(next(iter(table.values())))
    print(f"{'preset/policy/tactile':34s}" + "".join(f"{c:>18s}" for c in columns))
    for key, counts in table.items():
        print(f"{key:34s}" + "".join(f"{counts[c]:18,d}" for c in columns))
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "params.json").write_text(json.dumps(table, indent=2))
    print(f"saved {RESULTS / 'params.json'}")


if __name__ == "__main__":
    main()
