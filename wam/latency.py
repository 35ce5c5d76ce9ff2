"""Inference latency of policies: batch 1, FP32, median and spread over timed runs.

Two runtimes: "eager" (the PyTorch policy) and "onnxruntime" (the policy exported by
wam.export, parity-checked, run by wam.runtime with as many intra-op threads as torch uses).
Ratios and rates are computed from medians, the statistic robust to a shared machine's stalls
(one 224 ms outlier in 50 runs moves a mean, not a median).
Every (policy, image size, runtime) case is built and warmed up on its own input shape first (the
first calls of a new shape are ~40x slower on CPU), then all cases are timed round-robin,
one call each per round, so slow drift of a shared machine hits every case alike.
Encoder "floors" time the observation encoders alone (visual; visual + tactile), the part
no flow policy can avoid. `wam latency --experiment E` records one MLflow run per policy
and image size (tags wam.role=latency, wam.policy, wam.device).
"""

from __future__ import annotations

import copy
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, cast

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

DEFAULT_POLICIES = registered_policies()
EAGER, ONNXRUNTIME = "eager", "onnxruntime"
RUNTIMES = (EAGER, ONNXRUNTIME)


@dataclass(frozen=True)
class Case:
    """One thing to time: `label` names it; `kind` is "policy" (predict_action_chunk), "visual"
    or "visual+tactile" (encoders alone) or "flow" (the Euler unroll of the velocity net alone);
    `runtime` is EAGER or ONNXRUNTIME (policy cases only)."""

    label: str
    policy: str
    image_size: int
    kind: str = "policy"
    overrides: tuple[str, ...] = ()
    runtime: str = EAGER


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
    runtime: str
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
        "tactile": torch.randn(batch, *frames, *config.obs.tactile_input_shape, device=device),
        "proprio": torch.randn(batch, *frames, P, device=device),
    }


def case_config(base_tree: dict, case: Case) -> Config:
    """The base config tree with the case's policy name, image size and overrides."""
    tree = copy.deepcopy(base_tree)
    delta = {"policy.name": case.policy, "obs.image_size": case.image_size}
    delta.update(parse_override(text) for text in case.overrides)
    apply_delta(tree, delta)
    return build_config(tree, f"<latency case {case.label}>")


def case_callable(case: Case, config: Config, device: torch.device, workdir: Path) -> Callable[[], object]:
    """A no-argument function doing one batch-1 inference of `case` (under no_grad); an
    onnxruntime case is exported to a folder under `workdir` first."""
    policy = make_policy(config).to(device).eval()
    obs = dummy_obs(config, device)
    if case.runtime == ONNXRUNTIME:
        return _exported_callable(case, policy, config, device, workdir)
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


def _exported_callable(
    case: Case, policy: Any, config: Config, device: torch.device, workdir: Path
) -> Callable[[], object]:
    from wam.export.write import export_policy
    from wam.runtime import load_exported

    if case.kind != "policy" or device.type != "cpu":
        raise ValueError(f"{case.label}: onnxruntime cases time whole policies on the cpu")
    out = workdir / case.label.replace("@", "-").replace(" ", "")
    export_policy(policy, dummy_obs(config, device, batch=2), out, "onnx")  # ParityError unless it matches
    # no spinning: its idle threads would take the cores from the case timed next (round-robin)
    exported = load_exported(out, threads=torch.get_num_threads(), spin=False)
    obs = {k: v.numpy() for k, v in dummy_obs(config, device).items()}  # keys it does not read are ignored

    def call() -> object:
        exported.reset()
        return exported.predict_action_chunk(obs)

    return call


def module_times(
    policy: torch.nn.Module, obs: dict[str, torch.Tensor], n_runs: int, depth: int = 2
) -> dict[str, float]:
    """Median ms per batch-1 chunk (eager) spent inside each submodule of `policy` down to
    `depth` dotted levels, from forward hooks; a module called several times per chunk (the
    velocity net, once per Euler step) is summed over its calls; "(chunk)" is the whole call.
    Run after a warm-up: the first calls of a shape are slow."""
    spent: dict[str, float] = defaultdict(float)
    started: dict[str, float] = {}
    handles = []
    for name, module in policy.named_modules():
        if name and name.count(".") < depth and not isinstance(module, (torch.nn.ModuleList, torch.nn.ModuleDict)):
            handles.append(
                module.register_forward_pre_hook(lambda m, a, n=name: started.__setitem__(n, time.perf_counter()))
            )
            handles.append(
                module.register_forward_hook(
                    lambda m, a, o, n=name: spent.__setitem__(n, spent[n] + time.perf_counter() - started[n])
                )
            )
    runs: dict[str, list[float]] = defaultdict(list)
    try:
        for _ in range(n_runs):
            spent.clear()
            start = time.perf_counter()
            with torch.no_grad():
                policy.reset()
                policy.predict_action_chunk(obs)
            runs["(chunk)"].append((time.perf_counter() - start) * 1e3)
            for name, seconds in spent.items():
                runs[name].append(seconds * 1e3)
    finally:
        for handle in handles:
            handle.remove()
    return {name: statistics.median(ms) for name, ms in runs.items()}


def case_module_times(case: Case, tree: dict, n_runs: int, warmup: int, device: torch.device) -> dict[str, float]:
    """module_times of a policy case (eager), after `warmup` untimed calls."""
    config = case_config(tree, case)
    policy = make_policy(config).to(device).eval()
    obs = dummy_obs(config, device)
    with torch.no_grad():
        for _ in range(warmup):
            policy.predict_action_chunk(obs)
    return module_times(policy, obs, n_runs)


def format_module_times(label: str, times: dict[str, float]) -> str:
    """One line per module, slowest first, with its share of the chunk."""
    total = times["(chunk)"]
    lines = [f"{label}: {total:.2f} ms per chunk (median), by module (nested modules are part of their parent)"]
    for name, ms in sorted(times.items(), key=lambda kv: -kv[1]):
        if name != "(chunk)":
            lines.append(f"  {name:40s} {ms:8.2f} ms  {100 * ms / total:5.1f} %")
    return "\n".join(lines)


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
    with tempfile.TemporaryDirectory(prefix="wam-latency-") as workdir:
        fns = [case_callable(case, config, device, Path(workdir)) for case, config in zip(cases, configs)]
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
            c.runtime,
            statistics.median(t),
            statistics.fmean(t),
            statistics.pstdev(t),
        )
        for c, config, t in zip(cases, configs, times)
    ]


def policy_case(policy: str, size: int, runtime: str = EAGER, overrides: tuple[str, ...] = ()) -> Case:
    """The whole-policy case of `policy` at `size` px under `runtime` (labelled "name@size",
    "name@size [onnxruntime]")."""
    suffix = "" if runtime == EAGER else f" [{runtime}]"
    return Case(f"{policy}@{size}{suffix}", policy, size, "policy", overrides, runtime)


def default_cases(
    policies: Sequence[str], image_sizes: Sequence[int], floors: bool, runtimes: Sequence[str] = (EAGER,)
) -> list[Case]:
    """Each policy at each size under each runtime, plus the encoder floors (visual: of the
    vision-only baseline; visual + tactile: of the visuo-tactile baseline; eager)."""
    cases = [policy_case(p, s, r) for r in runtimes for s in image_sizes for p in policies]
    if floors:
        for s in image_sizes:
            cases += [
                Case(f"encoders:visual@{s}", with_role(VISION_BASELINE), s, "visual"),
                Case(f"encoders:visual+tactile@{s}", with_role(VISUOTACTILE_BASELINE), s, "visual+tactile"),
            ]
    return cases


def format_table(results: Sequence[LatencyResult], reference: str | None = None) -> str:
    """Table III form: per case median / mean ± std ms, the ratio of medians to `reference`
    (default: the vision-only baseline) at the same image size under the same runtime (policy
    cases; encoder floors against the eager reference), Hz = 1000 / median, and the inference
    settings. Median is the one statistic of the ratio and the rate."""
    reference = reference or with_role(VISION_BASELINE)
    ref_ms = {(r.image_size, r.runtime): r.median_ms for r in results if r.kind == "policy" and r.policy == reference}
    ratio_head = f"x {reference} (median)"
    lines = [f"{'case':44s} {'median ms':>10s} {'mean ms':>9s} {'std ms':>8s} {ratio_head:>17s} {'Hz':>8s}  inference"]
    for r in results:
        ref = ref_ms.get((r.image_size, r.runtime))
        ratio = f"{r.median_ms / ref:.2f}" if ref else "-"
        lines.append(
            f"{r.label:44s} {r.median_ms:10.2f} {r.mean_ms:9.2f} {r.std_ms:8.2f} "
            f"{ratio:>17s} {1000.0 / r.median_ms:8.2f}  {r.inference if r.kind == 'policy' else r.kind}"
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
        values = ("fp32", 1, r.image_size, r.n_runs, r.warmup, r.device_name, r.inference, r.runtime)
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
@click.option(
    "--runtimes",
    default=EAGER,
    show_default=True,
    help=f"Comma-separated, of: {', '.join(RUNTIMES)} (onnxruntime: the policy exported and parity-checked first).",
)
@click.option("--breakdown", is_flag=True, help="Also print each policy's eager time per module.")
@click.option("--experiment", default=None, help="Log one MLflow run per policy case to this experiment.")
@clean_errors
def latency_command(
    config_path,
    overrides,
    policies,
    image_sizes,
    n_runs,
    warmup,
    device,
    threads,
    floors,
    runtimes,
    breakdown,
    experiment,
):
    """Batch-1 FP32 inference latency of policies (median/mean/std in ms; ratios and Hz from medians)."""
    if threads:
        torch.set_num_threads(threads)
    chosen = tuple(runtimes.split(","))
    unknown = [r for r in chosen if r not in RUNTIMES]
    if unknown:
        raise ValueError(f"--runtimes: unknown {unknown}; expected a comma-separated list of {', '.join(RUNTIMES)}")
    tree, _ = load_tree(config_path, overrides)
    sizes = image_sizes or (build_config(tree).obs.image_size,)
    dev = resolve_device(device, "--device")
    results = measure_cases(default_cases(policies.split(","), sizes, floors, chosen), tree, n_runs, warmup, dev)
    click.echo(format_table(results))
    if breakdown:
        for case in default_cases(policies.split(","), sizes, floors=False):
            click.echo(format_module_times(case.label, case_module_times(case, tree, n_runs, warmup, dev)))
    if experiment:
        log_to_mlflow(results, experiment, dev)
