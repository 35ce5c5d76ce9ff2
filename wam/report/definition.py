"""Report definitions (reports/*.yaml): which outputs, the main study, bootstrap settings, labels,
and the paper's claims the report gives a verdict on.

What the policy registry declares is not repeated here: the reference of every ablation (the
main method), the latency tables' 1.00x (the vision-only baseline), the method order
(registry order) and the policies' labels are its, unless a definition names others; a
definition's `labels` add to the policies' (e.g. a task's label) or replace them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

from pydantic import Field, ValidationError

from wam.config import Section, describe_validation_error
from wam.policies.family import MAIN, VISION_BASELINE
from wam.policies.registry import labels, policy_names, with_role
from wam.report.claims import LatencyClaim, SuccessClaim
from wam.report.errors import ReportError
from wam.report.stats import BOOT_SEED, N_BOOT
from wam.yamlio import YamlFileError, read_mapping

Output = Literal[
    "success_table",
    "heldout_table",
    "ablation_figure",
    "learning_curves",
    "latency_table",
    "statistics",
    "robot_table",
    "claims",
]
OUTPUTS: tuple[str, ...] = get_args(Output)


@dataclass(frozen=True)
class ReportDefinition:
    outputs: tuple[str, ...] = OUTPUTS
    main_study: str = "policies"
    reference_variant: str = field(default_factory=lambda: with_role(MAIN))
    latency_reference: str = field(default_factory=lambda: with_role(VISION_BASELINE))
    resamples: int = N_BOOT
    seed: int = BOOT_SEED
    method_order: tuple[str, ...] = field(default_factory=policy_names)
    labels: dict[str, str] = field(default_factory=labels)
    success_claims: tuple[SuccessClaim, ...] = ()
    latency_claims: tuple[LatencyClaim, ...] = ()

    def order(self, variants) -> list[str]:
        """`variants` (deduplicated) sorted by method_order, unknown ones after, in given order."""
        variants = list(dict.fromkeys(variants))
        rank = {v: i for i, v in enumerate(self.method_order)}
        return sorted(variants, key=lambda v: (rank.get(v, len(rank)), variants.index(v)))


class _Bootstrap(Section):
    resamples: int = Field(N_BOOT, ge=1)
    seed: int = BOOT_SEED


class _Claims(Section):
    """The paper's claims a report gives a verdict on (wam/report/claims.py)."""

    success: tuple[SuccessClaim, ...] = ()
    latency: tuple[LatencyClaim, ...] = ()


class _DefinitionFile(Section):
    """The keys a definition file may hold (unknown ones are errors); left out: the defaults."""

    outputs: tuple[Output, ...] = get_args(Output)
    main_study: str = "policies"
    reference_variant: str | None = None
    latency_reference: str | None = None
    bootstrap: _Bootstrap = _Bootstrap()
    method_order: tuple[str, ...] | None = None
    labels: dict[str, str] = {}
    claims: _Claims = _Claims()


def load_definition(path: Path | None) -> ReportDefinition:
    """Read a report definition YAML; None -> defaults. Errors name the file and the key."""
    if path is None:
        return ReportDefinition()
    path = Path(path)
    if not path.is_file():
        raise ReportError(f"report definition {path} does not exist")
    try:
        spec = _DefinitionFile.model_validate(read_mapping(path, "a mapping of report settings")[0])
    except YamlFileError as exc:
        raise ReportError(f"report definition {exc}") from None
    except ValidationError as exc:
        raise ReportError(describe_validation_error(exc, f"report definition {path}")) from None
    default = ReportDefinition()
    return ReportDefinition(
        spec.outputs,
        spec.main_study,
        spec.reference_variant or default.reference_variant,
        spec.latency_reference or default.latency_reference,
        spec.bootstrap.resamples,
        spec.bootstrap.seed,
        spec.method_order or default.method_order,
        {**default.labels, **spec.labels},
        spec.claims.success,
        spec.claims.latency,
    )
