"""A pt2 export (torch.export programs) run through wam.runtime's ExportedPolicy, under torch."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from wam.runtime.manifest import ExportFormatError, Manifest
from wam.runtime.policy import ExportedPolicy


class Pt2Graphs:
    """run(graph, inputs) -> outputs, by name, for the torch.export programs of a pt2 export."""

    def __init__(self, directory: Path, manifest: Manifest):
        self.manifest, self.modules = manifest, {}
        for name, graph in manifest.graphs.items():
            path = directory / graph.file
            if not path.is_file():
                raise ExportFormatError(
                    f"{directory / 'manifest.json'}: graph '{name}' names {graph.file}, which is missing"
                )
            self.modules[name] = torch.export.load(str(path)).module()

    def run(self, graph: str, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        spec = self.manifest.graphs[graph]
        with torch.no_grad():
            out = self.modules[graph](*(torch.from_numpy(np.asarray(inputs[name])) for name in spec.inputs))
        return {name: value.numpy() for name, value in zip(spec.outputs, out)}


def load_pt2(directory: str | Path, seed: int = 0) -> ExportedPolicy:
    """The policy of a pt2 export directory (`wam export --format pt2`)."""
    manifest = Manifest.read(directory)
    if manifest.graph_format != "pt2":
        raise ExportFormatError(
            f"{Path(directory) / 'manifest.json'}: key 'graph_format' is {manifest.graph_format!r}, not 'pt2'"
        )
    return ExportedPolicy(directory, manifest, Pt2Graphs(Path(directory), manifest), seed)
