"""CPU (or GPU) batch-1 FP32 latency: the paper's Table III (all six policies) under PyTorch
eager and, on the CPU, under ONNX Runtime (each policy exported by wam.export and
parity-checked first), the flow family's variants and encoder floors, side by side; then the
eager time per module of the flow policies (where the time goes).

    .venv/bin/python benchmarks/latency.py            # 96 and 256 px, 50 runs, 10 warm-up per case
    .venv/bin/python benchmarks/latency.py --quick    # smoke: 96 px, 5 runs
    .venv/bin/python benchmarks/latency.py --slow-runs 10   # fewer timed runs for DP / DP-VT / TAAM

Cases per image size: every registered policy at the paper preset (6 Euler steps, 100
denoising steps); Agile-WAM and VITA-VT with model.parallel_encoders=true and with
model.tactile_encoder=small_cnn; the encoder floors (visual; visual + tactile in each variant);
the flow unroll alone. The diffusion-sampled policies (seconds per call on a CPU) are timed as
their own round-robin group with --slow-runs. Prints the table and the ratios to VITA and
Agile-WAM / its encoders (targets: <= 1.05 and <= 1.25), every ratio from medians, under each
runtime; saves JSON to benchmarks/results/.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import torch

from wam.config import load_tree
from wam.device import resolve_device
from wam.latency import (
    EAGER,
    ONNXRUNTIME,
    Case,
    case_module_times,
    format_module_times,
    format_table,
    measure_cases,
    policy_case,
)
from wam.policies import family_of, registered_policies
from wam.policies.family import MAIN, VISION_BASELINE, VISUOTACTILE_BASELINE
from wam.policies.registry import with_role

RESULTS = Path(__file__).parent / "results"
VARIANTS = {  # label suffix -> overrides for the tactile policies
    "": (),
    "+parallel": ("model.parallel_encoders=true",),
    "+small_cnn": ("model.tactile_encoder=small_cnn",),
}


MAIN_POLICY, VISION, VISUOTACTILE = (with_role(r) for r in (MAIN, VISION_BASELINE, VISUOTACTILE_BASELINE))
FLOW = set(family_of(MAIN_POLICY).policies)
SLOW = [p for p in registered_policies() if p not in FLOW]  # 100 denoising steps per chunk


def cases_for(size: int, onnxruntime: bool) -> list[Case]:
    cases = [Case(f"{VISION}@{size}", VISION, size), Case(f"encoders:visual@{size}", VISION, size, "visual")]
    for suffix, overrides in VARIANTS.items():
        cases += [
            Case(f"{MAIN_POLICY}{suffix}@{size}", MAIN_POLICY, size, "policy", overrides),
            Case(f"{VISUOTACTILE}{suffix}@{size}", VISUOTACTILE, size, "policy", overrides),
            Case(f"encoders:visual+tactile{suffix}@{size}", MAIN_POLICY, size, "visual+tactile", overrides),
        ]
    cases.append(Case(f"flow:{MAIN_POLICY}@{size}", MAIN_POLICY, size, "flow"))
    if onnxruntime:
        cases += [policy_case(p, size, ONNXRUNTIME) for p in registered_policies() if p in FLOW]
    return cases


def runtime_ratios(by_label: dict[str, float], size: int, runtimes: list[str]) -> dict[str, float]:
    """Each policy / the vision-only baseline at `size` under each runtime, from medians."""
    out = {}
    for runtime in runtimes:
        ref = by_label[policy_case(VISION, size, runtime).label]
        for p in registered_policies():
            label = policy_case(p, size, runtime).label
            if label in by_label:
                out[f"{label}/{VISION}"] = by_label[label] / ref
    return out


def ratios(by_label: dict[str, float], size: int) -> dict[str, float]:
    """The main method / the vision-only baseline and the main method / its encoders, per
    variant, from medians."""
    out = {}
    for suffix in VARIANTS:
        main = by_label[f"{MAIN_POLICY}{suffix}@{size}"]
        out[f"{MAIN_POLICY}{suffix}/{VISION}@{size}"] = main / by_label[f"{VISION}@{size}"]
        out[f"{MAIN_POLICY}{suffix}/encoders{suffix}@{size}"] = (
            main / by_label[f"encoders:visual+tactile{suffix}@{size}"]
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smoke run: 96 px only, 5 runs, 3 warm-up")
    parser.add_argument("--config", default="paper", help="preset or YAML (default: paper)")
    parser.add_argument("--sizes", type=int, nargs="+", default=None)
    parser.add_argument("--n-runs", type=int, default=None)
    parser.add_argument("--warmup", type=int, default=None)
    parser.add_argument(
        "--slow-runs", type=int, default=None, help="timed runs of DP / DP-VT / TAAM (default: --n-runs)"
    )
    parser.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: default)")
    parser.add_argument("--no-onnxruntime", action="store_true", help="PyTorch eager rows only")
    parser.add_argument("--device", default="cpu", choices=["cpu", "cuda", "auto"])
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    sizes = args.sizes or ([96] if args.quick else [96, 256])
    n_runs = args.n_runs or (5 if args.quick else 50)
    warmup = args.warmup if args.warmup is not None else (3 if args.quick else 10)
    device = resolve_device(args.device, "--device")
    tree, _ = load_tree(args.config)
    runtimes = [EAGER] + ([ONNXRUNTIME] if device.type == "cpu" and not args.no_onnxruntime else [])
    cases = [case for size in sizes for case in cases_for(size, ONNXRUNTIME in runtimes)]
    results = measure_cases(cases, tree, n_runs, warmup, device)
    slow = [policy_case(p, size, runtime) for runtime in runtimes for size in sizes for p in SLOW]
    slow_runs = args.slow_runs or n_runs
    results += measure_cases(slow, tree, slow_runs, min(warmup, 3), device)
    print(format_table(results))
    medians = {r.label: r.median_ms for r in results}
    ratio = {k: v for size in sizes for k, v in ratios(medians, size).items()}
    for size in sizes:
        ratio.update(runtime_ratios(medians, size, runtimes))
    for key, value in ratio.items():
        print(f"{key:44s} {value:6.3f}")
    modules = {}
    for size in sizes:
        for policy in (MAIN_POLICY, VISUOTACTILE, VISION):
            case = policy_case(policy, size)
            modules[case.label] = case_module_times(case, tree, n_runs, warmup, device)
            print(format_module_times(case.label, modules[case.label]))
    report = {
        "config": args.config,
        "quick": args.quick,
        "device": str(device),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "machine": platform.machine(),
        "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "results": [r.as_dict() for r in results],
        "ratios": ratio,
        "module_ms": modules,
        "slow_runs": slow_runs,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"latency{'_quick' if args.quick else ''}_{device.type}.json"
    path.write_text(json.dumps(report, indent=2))
    print(f"saved {path}")


if __name__ == "__main__":
    main()
