"""onnxruntime sessions for an ONNX export: one per graph of the manifest."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from wam.runtime.manifest import ExportFormatError, Manifest


def _onnxruntime():
    try:
        import onnxruntime
    except ImportError:
        raise ImportError(
            "running an exported policy needs onnxruntime: pip install onnxruntime "
            "(or onnxruntime-gpu), or install this package with its [export] extra"
        ) from None
    return onnxruntime


class OnnxGraphs:
    """run(graph, inputs) -> outputs, by name, for the graphs of an ONNX export.

    threads: onnxruntime's intra-op threads (0: its default). providers: execution providers in
    order of preference (default: CPU). spin: onnxruntime's default, its idle threads spin for a
    while after each call (lower latency for back-to-back calls, the cores kept busy); False
    when the process does other work between calls that should get the cores (a benchmark
    timing other cases in turn: spinning threads slow whatever runs next)."""

    def __init__(
        self,
        directory: Path,
        manifest: Manifest,
        threads: int = 0,
        providers: Sequence[str] | None = None,
        spin: bool = True,
    ):
        ort = _onnxruntime()
        options = ort.SessionOptions()
        if threads:
            options.intra_op_num_threads = threads
        if not spin:
            options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.sessions = {}
        for name, graph in manifest.graphs.items():
            path = directory / graph.file
            if not path.is_file():
                raise ExportFormatError(
                    f"{directory / 'manifest.json'}: graph '{name}' names {graph.file}, which is missing"
                )
            try:
                session = ort.InferenceSession(
                    str(path), options, providers=list(providers or ["CPUExecutionProvider"])
                )
            except Exception as exc:  # onnxruntime raises its own exception types for unreadable models
                raise ExportFormatError(f"{path}: onnxruntime cannot load it ({type(exc).__name__}: {exc})") from None
            _check_inputs(session, graph.inputs, manifest, path)
            self.sessions[name] = session
        self.outputs = {name: list(g.outputs) for name, g in manifest.graphs.items()}

    def run(self, graph: str, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        values = self.sessions[graph].run(self.outputs[graph], dict(inputs))
        return dict(zip(self.outputs[graph], values))


def _check_inputs(session, names: tuple[str, ...], manifest: Manifest, path: Path) -> None:
    """The graph's inputs are the manifest's, in order, and each observation it reads has the
    manifest's per-sample shape (a checkpoint exported at another size, a hand-edited manifest)."""
    inputs = session.get_inputs()
    have = [i.name for i in inputs]
    if have != list(names):
        raise ExportFormatError(f"{path}: the graph's inputs {have} are not the manifest's {list(names)}")
    specs = {o.name: o.shape for o in manifest.observations}
    for i in inputs:
        if i.name in specs and tuple(i.shape[1:]) != specs[i.name]:
            raise ExportFormatError(
                f"{path}: input '{i.name}' takes samples of shape {tuple(i.shape[1:])}, "
                f"the manifest says {specs[i.name]} (manifest.json and the graph come from different exports)"
            )
