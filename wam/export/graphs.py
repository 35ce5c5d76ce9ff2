"""Tracing a policy's inference graphs (wam.policies.base.InferenceGraphs) to files.

Every graph has a dynamic batch axis (axis 0 of every input and output), so one file serves
batch 1 on a robot and a batch of observations offline. ONNX goes through the dynamo exporter
(torch.onnx.export(dynamo=True), onnxscript); pt2 through torch.export.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import torch

from wam.policies.base import Graph

MAX_BATCH = 4096
SUFFIX = {"onnx": ".onnx", "pt2": ".pt2"}


def _dynamic_batch(graph: Graph) -> tuple[dict[int, torch.export.Dim], ...]:
    batch = torch.export.Dim("batch", min=1, max=MAX_BATCH)
    return tuple({0: batch} for _ in graph.inputs)


def _args(graph: Graph) -> tuple[torch.Tensor, ...]:
    """The example inputs, each its own copy and with a batch of at least 2. Copies: two inputs
    that are one tensor (Tactile-WAM's first touch_hat is its touch_now) would be traced as one
    input used twice. A batch of 1 would let the tracer specialise on it."""
    return tuple(torch.cat([x, x]) if x.shape[0] == 1 else x.clone() for x in graph.inputs.values())


class TraceError(RuntimeError):
    """torch.export could not trace a graph as it is (e.g. it pins the batch size)."""


def trace(graph: Graph) -> torch.export.ExportedProgram:
    """The graph as a torch.export program with a dynamic batch axis. torch.export itself, not
    the ONNX exporter's fallbacks: those may specialise the batch silently, this raises."""
    try:
        with torch.no_grad():
            return torch.export.export(graph.module, _args(graph), dynamic_shapes={"tensors": _dynamic_batch(graph)})
    except Exception as exc:  # torch.export raises many types (UserError, GuardOnDataDependentSymNode, ...)
        first = str(exc).strip().splitlines()[:3]
        raise TraceError(
            f"torch.export cannot trace graph {graph.outputs}: {type(exc).__name__}: {' '.join(first)}"
        ) from exc


def write_graph(graph: Graph, path: Path, graph_format: str) -> None:
    """Trace `graph` (in eval mode, no grad) and write it to `path` (.onnx or .pt2)."""
    if graph_format not in SUFFIX:
        raise ValueError(f"unknown graph format {graph_format!r}; expected one of {sorted(SUFFIX)}")
    program = trace(graph)
    if graph_format == "pt2":
        torch.export.save(program, str(path))
        return
    with torch.no_grad(), _quiet():
        onnx_program = torch.onnx.export(
            program, dynamo=True, input_names=list(graph.inputs), output_names=list(graph.outputs), optimize=True
        )
    onnx_program.save(str(path))


@contextlib.contextmanager
def _quiet():
    """The exporters print their progress on stdout; keep the command's output to ours."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield
