"""Report definitions (reports/*.yaml): which outputs, method order, labels, bootstrap settings."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from wam.report.errors import ReportError
from wam.report.stats import BOOT_SEED, N_BOOT
from wam.yamlio import YamlFileError, read_mapping

OUTPUTS = ("success_table", "heldout_table", "ablation_figure", "learning_curves", "latency_table", "statistics")
_KEYS = {"outputs", "main_study", "reference_variant", "latency_reference", "bootstrap", "method_order", "labels"}


@dataclass(frozen=True)
class ReportDefinition:
    outputs: tuple[str, ...] = OUTPUTS
    main_study: str = "policies"
    reference_variant: str = "agile_wam"
    latency_reference: str = "vita"
    resamples: int = N_BOOT
    seed: int = BOOT_SEED
    method_order: tuple[str, ...] = ()
    labels: dict[str, str] = field(default_factory=dict)

    def order(self, variants) -> list[str]:
        """`variants` (deduplicated) sorted by method_order, unknown ones after, in given order."""
        variants = list(dict.fromkeys(variants))
        rank = {v: i for i, v in enumerate(self.method_order)}
        return sorted(variants, key=lambda v: (rank.get(v, len(rank)), variants.index(v)))


def load_definition(path: Path | None) -> ReportDefinition:
    """Read a report definition YAML; None -> defaults. Errors name the file and the key."""
    if path is None:
        return ReportDefinition()
    path = Path(path)
    if not path.is_file():
        raise ReportError(f"report definition {path} does not exist")
    try:
        data = read_mapping(path, "a mapping of report settings")[0]
    except YamlFileError as exc:
        raise ReportError(f"report definition {exc}") from None
    unknown = set(data) - _KEYS
    if unknown:
        raise ReportError(
            f"report definition {path}: unknown key(s) {sorted(unknown)}; expected some of {sorted(_KEYS)}"
        )
    default = ReportDefinition()
    outputs = tuple(data.get("outputs", default.outputs))
    bad = [o for o in outputs if o not in OUTPUTS]
    if bad:
        raise ReportError(f"report definition {path}: key 'outputs' has {bad}; known: {list(OUTPUTS)}")
    boot = data.get("bootstrap") or {}
    try:
        resamples, seed = int(boot.get("resamples", default.resamples)), int(boot.get("seed", default.seed))
    except (TypeError, ValueError):
        raise ReportError(
            f"report definition {path}: 'bootstrap.resamples' and 'bootstrap.seed' must be integers"
        ) from None
    return ReportDefinition(
        outputs,
        str(data.get("main_study", default.main_study)),
        str(data.get("reference_variant", default.reference_variant)),
        str(data.get("latency_reference", default.latency_reference)),
        resamples,
        seed,
        tuple(data.get("method_order") or default.method_order),
        dict(data.get("labels") or default.labels),
    )
