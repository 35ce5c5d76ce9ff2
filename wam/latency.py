"""Inference latency of policies: batch 1, FP32, median and spread over timed runs.

Every (policy, image size) case is built and warmed up on its own input shape first (the
first calls of a new shape are ~40x slower on CPU), then all cases are timed round-robin,
one call each per round, so slow drift of a shared machine hits every case alike.
Encoder "floors" time the observation encoders alone (visual; visual + tactile), the part
no flow policy can avoid. `wam latency --experiment E` records one MLflow run per policy
and image size (tags wam.role=latency, wam.policy, wam.device).
"""

from __future__ import annotations

import copy
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import cast

import click
import torch

from wam import schema
from wam.cli_support import clean_errors
from wam.config import Config, apply_delta, load_tree, parse_override
from wam.configure import build_config
from wam.device import resolve_device
from wam.nn.flow import euler_integrate
from wam.policies import family_of, make_policy, registered_policies
from wam.policies.family import VISION_BASELINE, VISUOTACTILE_BASELINE
from wam.policies.flow.config import FlowConfig
from wam.policies.registry import with_role
from wam.shapes import TACTILE_SHAPE

DEFAULT_POLICIES = registered_policies()


@dataclass(frozen=True)
class Case:
    """One thing to time: `label` names it; `kind` is "policy" (predict_action_chunk), "visual"
    or "visual+tactile" (encoders alone) or "flow" (the Euler unroll of the velocity net alone)."""

    label: str
    policy: str
    image_size: int
    kind: str = "policy"
    overrides: tuple[str, ...] = ()


@dataclass
class LatencyResult:
    label: str
    policy: str
    kind: str
    image_size: int
    n_runs: int
    warmup: int
    device_name: str
    inference: str  # the family's inference settings, e.g. "6 Euler steps", "100 denoising steps"
    median_ms: float
    mean_ms: float
    std_ms: float

    def as_dict(self) -> dict:
        return asdict(self)


def dummy_obs(config: Config, device: torch.device, batch: int = 1) -> dict[str, torch.Tensor]:
    """A random batch-1 observation in physical units (wam.policies.base layout, with a time
    axis of horizon.obs frames when that is > 1)."""
    S, P, T = config.obs.image_size, config.obs.proprio_dim, config.horizon.obs
    frames = (T,) if T > 1 else ()
    return {
        "image": torch.rand(batch, *frames, 3, S, S, device=device),
        "tactile": torch.randn(batch, *frames, *TACTILE_SHAPE, device=device),
        "proprio": torch.randn(batch, *frames, P, device=device),
    }


def case_config(base_tree: dict, case: Case) -> Config:
    """The base config tree with the case's policy name, image size and overrides."""
    tree = copy.deepcopy(base_tree)
    delta = {"policy.name": case.policy, "obs.image_size": case.image_size}
    delta.update(parse_override(text) for text in case.overrides)
    apply_delta(tree, delta)
    return build_config(tree, f"<latency case {case.label}>")


def case_callable(case: Case, config: Config, device: torch.device) -> Callable[[], object]:
    """A no-argument function doing one batch-1 inference of `case` (under no_grad)."""
    policy = make_policy(config).to(device).eval()
    obs = dummy_obs(config, device)
    if case.kind == "policy":
        return lambda: (policy.reset(), policy.predict_action_chunk(obs))
    encoder = getattr(policy, "obs_encoder", None)
    if encoder is None:
        raise ValueError(f"{case.label}: encoder floors and the flow unroll are cases of the flow family only")
    if case.kind == "visual":
        return lambda: encoder.visual(obs["image"])
    if case.kind == "visual+tactile":
        tactile = policy.normalizer.normalize_tactile(obs["tactile"])
        return lambda: encoder.features(obs["image"], tactile)
    if case.kind == "flow":
        z0 = policy.encode(obs)
        steps = cast(FlowConfig, config).model.flow_steps  # the flow family's (checked above: it has an obs_encoder)
        return lambda: euler_integrate(policy.velocity.on_grid(steps, device), z0, steps)
    raise ValueError(f"{case.label}: unknown case kind {case.kind!r}")


def _timed(fn: Callable[[], object], device: torch.device) -> float:
    """Milliseconds of one call, synchronising the GPU around it."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    start = time.perf_counter()
    with torch.no_grad():
        fn()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return (time.perf_counter() - start) * 1e3


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"cpu ({torch.get_num_threads()} threads)"


def time_round_robin(
    fns: Sequence[Callable[[], object]], n_runs: int, warmup: int, device: torch.device
) -> list[list[float]]:
    """`warmup` untimed calls of each function in turn, then `n_runs` rounds of one timed call
    of each: per function, the milliseconds of its n_runs timed calls (what the statistics see)."""
    for fn in fns:
        for _ in range(warmup):
            _timed(fn, device)
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(n_runs):
        for fn, bucket in zip(fns, times):
            bucket.append(_timed(fn, device))
    return times


def measure_cases(
    cases: Sequence[Case], base_tree: dict | Sequence[dict], n_runs: int, warmup: int, device: torch.device
) -> list[LatencyResult]:
    """Warm every case up on its own shape, then time all cases round-robin.

    base_tree: one config tree for every case, or one per case (a sweep's resolved configs)."""
    if n_runs < 1 or warmup < 0:
        raise ValueError(f"n_runs must be >= 1 and warmup >= 0, got {n_runs}, {warmup}")
    trees = [base_tree] * len(cases) if isinstance(base_tree, dict) else list(base_tree)
    configs = [case_config(tree, case) for tree, case in zip(trees, cases)]
    fns = [case_callable(case, config, device) for case, config in zip(cases, configs)]
    times = time_round_robin(fns, n_runs, warmup, device)
    name = device_name(device)
    return [
        LatencyResult(
            c.label,
            c.policy,
            c.kind,
            c.image_size,
            n_runs,
            warmup,
            name,
            family_of(c.policy).latency(config),
            statistics.median(t),
            statistics.fmean(t),
            statistics.pstdev(t),
        )
        for c, config, t in zip(cases, configs, times)
    ]


def default_cases(policies: Sequence[str], image_sizes: Sequence[int], floors: bool) -> list[Case]:
    """Each policy at each size, plus the encoder floors (visual: of the vision-only baseline;
    visual + tactile: of the visuo-tactile baseline; both flow policies)."""
    cases = [Case(f"{p}@{s}", p, s) for s in image_sizes for p in policies]
    if floors:
        for s in image_sizes:
            cases += [
                Case(f"encoders:visual@{s}", with_role(VISION_BASELINE), s, "visual"),
                Case(f"encoders:visual+tactile@{s}", with_role(VISUOTACTILE_BASELINE), s, "visual+tactile"),
            ]
    return cases


def format_table(results: Sequence[LatencyResult], reference: str | None = None) -> str:
    """Table III form: per case median / mean ± std ms, the ratio to `reference` (default: the
    vision-only baseline) at the same image size (policy cases), Hz = 1000 / mean, and the
    inference settings."""
    reference = reference or with_role(VISION_BASELINE)
    ref_ms = {r.image_size: r.mean_ms for r in results if r.kind == "policy" and r.policy == reference}
    lines = [
        f"{'case':44s} {'median ms':>10s} {'mean ms':>9s} {'std ms':>8s} {'x ' + reference:>8s} {'Hz':>8s}  inference"
    ]
    for r in results:
        ratio = f"{r.mean_ms / ref_ms[r.image_size]:.2f}" if r.image_size in ref_ms else "-"
        lines.append(
            f"{r.label:44s} {r.median_ms:10.2f} {r.mean_ms:9.2f} {r.std_ms:8.2f} "
            f"{ratio:>8s} {1000.0 / r.mean_ms:8.2f}  {r.inference if r.kind == 'policy' else r.kind}"
        )
    return "\n".join(lines)


def log_to_mlflow(
    results: Sequence[LatencyResult],
    experiment: str,
    device: torch.device,
    tracking_uri: str | None = None,
    tags: dict[str, str] | None = None,
) -> None:
    """One MLflow run per policy case, in the latency schema of wam.schema (plus `tags`)."""
    from wam.tracking.runs import Runs
    from wam.tracking.store import resolve_uri

    runs = Runs(resolve_uri(tracking_uri), experiment)
    for r in results:
        if r.kind != "policy":
            continue
        run = runs.client.create_run(
            runs.experiment_id,
            tags={
                **runs.common_tags(),
                schema.RUN_NAME: f"latency-{r.label}",
                schema.ROLE: schema.ROLE_LATENCY,
                schema.POLICY: r.policy,
                schema.DEVICE: device.type,
                **(tags or {}),
            },
        ).info.run_id
        values = ("fp32", 1, r.image_size, r.n_runs, r.warmup, r.device_name, r.inference)
        for key, value in zip(schema.LATENCY_PARAMS, values):
            runs.client.log_param(run, key, value)
        metrics = {schema.LATENCY_MEAN: r.mean_ms, schema.LATENCY_STD: r.std_ms, schema.LATENCY_MEDIAN: r.median_ms}
        runs.log_metrics(run, 0, metrics)
        runs.end(run, "FINISHED")


@click.command("latency")
@click.option("--config", "config_path", default="paper", show_default=True, help="YAML file or preset name.")
@click.option("--set", "overrides", multiple=True, help="Dotted override, e.g. model.parallel_encoders=true.")
@click.option("--policies", default=",".join(DEFAULT_POLICIES), show_default=True, help="Comma-separated policy names.")
@click.option(
    "--image-size", "image_sizes", type=int, multiple=True, help="Image side(s) in px; default: the config's."
)
@click.option("--n-runs", type=int, default=50, show_default=True)
@click.option("--warmup", type=int, default=10, show_default=True, help="Warm-up calls per case (each shape).")
@click.option("--device", type=click.Choice(["auto", "cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--threads", type=int, default=0, help="torch intra-op threads; 0 keeps torch's default.")
@click.option("--floors/--no-floors", default=True, show_default=True, help="Also time the encoders alone.")
@click.option("--experiment", default=None, help="Log one MLflow run per policy case to this experiment.")
@clean_errors
def latency_command(config_path, overrides, policies, image_sizes, n_runs, warmup, device, threads, floors, experiment):
    """Batch-1 FP32 inference latency of policies (median/mean/std in ms)."""
    if threads:
        torch.set_num_threads(threads)
    tree, _ = load_tree(config_path, overrides)
    sizes = image_sizes or (build_config(tree).obs.image_size,)
    dev = resolve_device(device, "--device")
    results = measure_cases(default_cases(policies.split(","), sizes, floors), tree, n_runs, warmup, dev)
    click.echo(format_table(results))
    if experiment:
        log_to_mlflow(results, experiment, dev)
