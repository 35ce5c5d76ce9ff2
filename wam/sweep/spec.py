"""The sweep and ablation YAML schemas (wam.config.Section models: unknown keys are errors, and a
key is known only by its YAML spelling, "from", not "from_") and their loaders.

A sweep file names a base config, named variants (inline or pulled from ablations/*.yaml),
tasks, seeds, an optional grid and an optional Optuna search, a training budget and the
resources of one trial. `load_sweep(path) -> Sweep`; every problem is a `SweepError` that
names the file, the key path, what was expected and the line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, ValidationError, field_validator, model_validator

from wam import schema
from wam.config import Section
from wam.sweep.yamlfile import KeyPath, SweepError, read_yaml_lines, where

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"


class VariantEntry(Section):
    """Either an inline variant (`name`, `hypothesis`, `delta`) or `from: FILE` (+ `only`, and a
    `delta` every imported variant takes on top of its own: the sweep's recipe for them, which
    may not set a key the variant itself sets)."""

    name: str | None = Field(None, pattern=NAME_PATTERN)
    hypothesis: str = ""
    delta: dict[str, Any] = {}
    from_: str | None = Field(None, alias="from")
    only: list[str] | None = Field(None, min_length=1)

    @model_validator(mode="after")
    def _one_kind(self) -> VariantEntry:
        if (self.name is None) == (self.from_ is None):
            raise ValueError("a variant needs exactly one of 'name' (inline) or 'from' (an ablation file)")
        if self.from_ is None and self.only is not None:
            raise ValueError("'only' selects variants of a 'from' file; an inline variant cannot have it")
        if self.from_ is not None and self.hypothesis:
            raise ValueError("a 'from' entry takes 'only' and 'delta', not 'hypothesis'; put it in the ablation file")
        return self


class SpaceDim(Section):
    """One search dimension: float/int in [low, high] (log scale optional) or categorical."""

    type: Literal["float", "int", "categorical"]
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: list[Any] | None = Field(None, min_length=1)

    @model_validator(mode="after")
    def _bounds(self) -> SpaceDim:
        if self.type == "categorical":
            if self.choices is None or self.low is not None or self.high is not None:
                raise ValueError("a categorical dimension needs 'choices' (a non-empty list) and no low/high")
            return self
        if self.low is None or self.high is None or self.choices is not None:
            raise ValueError(f"a {self.type} dimension needs 'low' and 'high' and no 'choices'")
        if not self.low < self.high:
            raise ValueError(f"low ({self.low}) must be < high ({self.high})")
        if self.log and self.low <= 0:
            raise ValueError(f"log: true needs low > 0 (got {self.low})")
        return self


class SearchSpec(Section):
    sampler: Literal["tpe", "random"] = "tpe"
    metric: str = schema.SUCCESS_BEST
    direction: Literal["maximize", "minimize"] = "maximize"
    n_trials: int = Field(ge=1)
    seed: int = 0
    space: dict[str, SpaceDim] = Field(min_length=1)


class BudgetSpec(Section):
    steps: int | None = Field(None, ge=1)  # -> train.steps
    eval_every: int | None = Field(None, ge=0)  # -> eval.every (0 = never)
    eval_episodes: int | None = Field(None, ge=0)  # -> eval.episodes


class ResourcesSpec(Section):
    cpu: float = Field(1.0, gt=0)  # Ray CPUs per trial
    gpu: float = Field(0.0, ge=0)  # Ray GPUs per trial (fractions share a GPU)


class LatencySpec(Section):
    """Table III rows for the sweep's policies, measured by `wam sweep run` on the driver."""

    image_sizes: list[int] = Field(default_factory=list)  # px; empty: the first trial's obs.image_size
    runs: int = Field(50, ge=1)  # timed calls per policy, batch 1, FP32
    warmup: int = Field(10, ge=0)  # untimed calls per policy first
    device: Literal["auto", "cpu", "cuda"] = "cpu"


class SweepSpec(Section):
    name: str = Field(pattern=NAME_PATTERN)
    experiment: str | None = None
    base: str = "paper"
    overrides: dict[str, Any] = {}
    variants: list[VariantEntry] = []
    tasks: list[str] = Field(["peg_insertion"], min_length=1)
    seeds: list[int] = Field([0], min_length=1)
    grid: dict[str, list[Any]] = {}
    search: SearchSpec | None = None
    budget: BudgetSpec = BudgetSpec()
    resources: ResourcesSpec = ResourcesSpec()
    concurrency: int = Field(1, ge=1)
    max_failures: int = Field(0, ge=0)
    max_trials: int = Field(10_000, ge=1)  # a larger expansion is refused (a typo in a grid, say)
    latency: LatencySpec | None = None

    @field_validator("grid")
    @classmethod
    def _axes_not_empty(cls, grid: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, values in grid.items():
            if not values:
                raise ValueError(f"grid axis '{key}' is empty; give at least one value")
        return grid

    @field_validator("tasks", "seeds")
    @classmethod
    def _unique(cls, values: list[Any]) -> list[Any]:
        duplicates = sorted({str(v) for v in values if values.count(v) > 1})
        if duplicates:
            raise ValueError(f"duplicate entries: {', '.join(duplicates)}")
        return values


class AblationVariant(Section):
    hypothesis: str = Field(min_length=1)
    delta: dict[str, Any] = {}


class AblationSpec(Section):
    study: str = Field(pattern=NAME_PATTERN)
    title: str = ""
    variants: dict[str, AblationVariant] = Field(min_length=1)


@dataclass(frozen=True)
class Variant:
    """A resolved variant; `origin` is where its delta was written (for error messages)."""

    name: str
    hypothesis: str
    delta: dict[str, Any]
    study: str = ""
    origin: str = ""


@dataclass
class Sweep:
    """A loaded sweep file: the validated spec, its path, its variants and key lines."""

    spec: SweepSpec
    path: Path
    variants: list[Variant]
    lines: dict[KeyPath, int] = field(default_factory=dict)

    @property
    def experiment(self) -> str:
        return self.spec.experiment or self.spec.name

    def where(self, key: KeyPath) -> str:
        return where(self.path, self.lines, key)


def _validate(model: type[BaseModel], data: Any, path: Path, lines: dict[KeyPath, int]) -> Any:
    """model.model_validate(data), turning the first error into a located SweepError."""
    if not isinstance(data, dict):
        raise SweepError(f"{path}: expected a mapping at the top level, got {type(data).__name__}.")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        key = ".".join(str(p) for p in loc) or "<top level>"
        if err["type"] == "extra_forbidden":
            allowed = _allowed_keys(model, loc[:-1])
            msg = f"unknown key '{loc[-1]}'" + (f"; expected one of: {', '.join(allowed)}" if allowed else "")
        elif err["type"] == "missing":
            msg = "this required key is missing"
        else:
            got = err.get("input")
            shown = "" if isinstance(got, (dict, list)) else f" (got {got!r})"
            msg = f"{err['msg'].removeprefix('Value error, ')}{shown}"
        more = f" ({len(exc.errors()) - 1} more problem(s) after this one.)" if len(exc.errors()) > 1 else ""
        raise SweepError(f"{where(path, lines, loc)}: key '{key}': {msg}.{more}") from None


def _allowed_keys(model: type[BaseModel], loc: KeyPath) -> list[str]:
    """Field names (YAML spelling) of the model reached by `loc` (ints and dict keys skipped)."""
    current: Any = model
    for part in loc:
        info = current.model_fields.get(part) if hasattr(current, "model_fields") else None
        if info is None:
            continue
        current = _model_in(info.annotation)
    if not hasattr(current, "model_fields"):  # None included
        return []
    return [info.alias or name for name, info in current.model_fields.items()]


def _model_in(annotation: Any) -> Any:
    """The BaseModel class inside an annotation such as `list[X]`, `X | None`, `dict[str, X]`."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def load_ablation(path: Path) -> tuple[AblationSpec, dict[KeyPath, int]]:
    data, lines = read_yaml_lines(path)
    return _validate(AblationSpec, data, path, lines), lines


def _variants_from(entry: VariantEntry, index: int, sweep_path: Path, lines: dict[KeyPath, int]) -> list[Variant]:
    file = (sweep_path.parent / str(entry.from_)).resolve()
    if not file.exists():
        raise SweepError(
            f"{where(sweep_path, lines, ('variants', index, 'from'))}: key 'variants.{index}.from': "
            f"no ablation file at {file} (paths are relative to the sweep file)."
        )
    ablation, ab_lines = load_ablation(file)
    names = entry.only or list(ablation.variants)
    unknown = [n for n in names if n not in ablation.variants]
    if unknown:
        raise SweepError(
            f"{where(sweep_path, lines, ('variants', index, 'only'))}: key 'variants.{index}.only': "
            f"unknown variant(s) {', '.join(unknown)} in {file}; it defines: {', '.join(ablation.variants)}."
        )
    recipe_where = where(sweep_path, lines, ("variants", index, "delta"))
    for n in names:
        own = sorted(set(entry.delta) & set(ablation.variants[n].delta))
        if own:
            raise SweepError(
                f"{recipe_where}: key 'variants.{index}.delta': {', '.join(own)} is set by variant '{n}' "
                f"itself in {file}; a 'from' entry's delta may only add keys the variants leave alone."
            )
    return [
        Variant(
            n,
            ablation.variants[n].hypothesis,
            {**ablation.variants[n].delta, **entry.delta},
            ablation.study,
            where(file, ab_lines, ("variants", n, "delta")) + (f" + {recipe_where}" if entry.delta else ""),
        )
        for n in names
    ]


def _resolve_variants(spec: SweepSpec, path: Path, lines: dict[KeyPath, int]) -> list[Variant]:
    if not spec.variants:
        return [Variant("base", "the base config unchanged", {}, "", str(path))]
    variants: list[Variant] = []
    for i, entry in enumerate(spec.variants):
        if entry.from_ is not None:
            variants.extend(_variants_from(entry, i, path, lines))
        else:
            origin = where(path, lines, ("variants", i, "delta"))
            variants.append(Variant(str(entry.name), entry.hypothesis, dict(entry.delta), "", origin))
    seen: set[str] = set()
    for v in variants:
        if v.name in seen:
            raise SweepError(
                f"{path}: key 'variants': the variant name '{v.name}' appears twice; names must be unique."
            )
        seen.add(v.name)
    return variants


def _check_search(spec: SweepSpec, variants: list[Variant], path: Path, lines: dict[KeyPath, int]) -> None:
    if spec.search is None:
        return
    many = [
        what
        for what, n in (("variants", len(variants)), ("tasks", len(spec.tasks)), ("seeds", len(spec.seeds)))
        if n > 1
    ]
    if many or spec.grid:
        axes = many + (["grid"] if spec.grid else [])
        raise SweepError(
            f"{where(path, lines, ('search',))}: key 'search': a search runs over one variant, one task and "
            f"one seed without a grid, but this sweep has several {', '.join(axes)}; "
            f"split it into one sweep per search."
        )
    metric = spec.search.metric
    if not metric.startswith((schema.TRAIN_PREFIX, schema.EVAL_PREFIX)) and metric not in schema.SUCCESS_SUMMARIES:
        raise SweepError(
            f"{where(path, lines, ('search', 'metric'))}: key 'search.metric': {metric!r} is not a reported "
            f"metric; expected {', '.join(schema.SUCCESS_SUMMARIES)} or a {schema.TRAIN_PREFIX}... or "
            f"{schema.EVAL_PREFIX}... name."
        )


def _check_size(spec: SweepSpec, variants: list[Variant], path: Path, lines: dict[KeyPath, int]) -> None:
    """The number of trials before anything is built: variants x tasks x seeds x grid points."""
    n = len(variants) * len(spec.tasks) * len(spec.seeds) * math.prod(len(v) for v in spec.grid.values())
    if n > spec.max_trials:
        raise SweepError(
            f"{where(path, lines, ('grid',) if spec.grid else ('variants',))}: this sweep expands to {n} trials, "
            f"more than the limit of {spec.max_trials} ({len(variants)} variants x {len(spec.tasks)} tasks x "
            f"{len(spec.seeds)} seeds x {math.prod(len(v) for v in spec.grid.values())} grid points); check the "
            f"grid, or raise the limit with the top-level key 'max_trials'."
        )


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (resolved configs are checked later, by `expand`)."""
    path = Path(path)
    data, lines = read_yaml_lines(path)
    spec: SweepSpec = _validate(SweepSpec, data, path, lines)
    variants = _resolve_variants(spec, path, lines)
    _check_size(spec, variants, path, lines)
    _check_search(spec, variants, path, lines)
    return Sweep(spec, path, variants, lines)
