"""An export directory's manifest.json: what a robot-side program needs to know about the policy.

    {"format": "wam-export/1",
     "policy": "agile_wam",              policy.name
     "kind": "chunk" | "ddpm",           one graph (observation -> chunk) | encoder + denoiser, DDPM loop on the host
     "graph_format": "onnx" | "pt2",
     "graphs": {name: {"file", "inputs": [names], "outputs": [names]}},
     "observations": [{"name", "shape" (one sample, no batch axis), "dtype", "unit"}],
     "action": {"dim", "layout": [{"name", "size", "unit"}], "unit"},
     "horizon": {"action": H, "execute": h, "obs": T},
     "context": [names], "state": [names],       (ddpm) the encoder's outputs the denoiser reads / carries
     "schedule": "schedule.json" | null,          (ddpm) the host loop's numbers (wam.runtime.ddpm)
     "config": the resolved config dict, "checkpoint": {"path", "sha256"},
     "parity": {"max_abs_error", "tolerance", "observations", "passed"}, "exported_with": {package versions}}

Written by wam.export (with torch), read here (without it). An observation's `shape` includes
the time axis (T, ...) when horizon.obs = T > 1.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

FORMAT = "wam-export/1"
MANIFEST = "manifest.json"
KINDS = ("chunk", "ddpm")
GRAPH_FORMATS = ("onnx", "pt2")


class ExportFormatError(ValueError):
    """An export directory that cannot be run; the message names the file and the key."""


@dataclass(frozen=True)
class ObservationSpec:
    name: str
    shape: tuple[int, ...]  # one sample, no batch axis
    dtype: str  # numpy dtype name
    unit: str


@dataclass(frozen=True)
class GraphSpec:
    file: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]


@dataclass(frozen=True)
class Manifest:
    policy: str
    kind: str
    graph_format: str
    graphs: dict[str, GraphSpec]
    observations: tuple[ObservationSpec, ...]
    action: dict[str, Any]
    horizon: dict[str, int]
    context: tuple[str, ...] = ()
    state: tuple[str, ...] = ()
    schedule: str | None = None
    config: dict[str, Any] = field(default_factory=dict)
    checkpoint: dict[str, str] = field(default_factory=dict)
    parity: dict[str, Any] = field(default_factory=dict)
    exported_with: dict[str, str] = field(default_factory=dict)

    @property
    def chunk_shape(self) -> tuple[int, int]:
        """(H, A) of one action chunk."""
        return int(self.horizon["action"]), int(self.action["dim"])

    def observation(self, name: str) -> ObservationSpec:
        return next(o for o in self.observations if o.name == name)

    def to_json(self) -> str:
        return json.dumps({"format": FORMAT, **asdict(self)}, indent=2) + "\n"

    @classmethod
    def read(cls, directory: str | Path) -> Manifest:
        """The manifest of an export directory; ExportFormatError naming the file and key otherwise."""
        path = Path(directory) / MANIFEST
        if not path.is_file():
            raise ExportFormatError(f"{path}: no such file: {directory} is not a `wam export` directory")
        try:
            raw = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ExportFormatError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(raw, str(path))

    @classmethod
    def from_dict(cls, raw: Any, source: str) -> Manifest:
        def need(key: str, kind: type | tuple[type, ...]) -> Any:
            if key not in raw:
                raise ExportFormatError(f"{source}: missing key '{key}'")
            if not isinstance(raw[key], kind):
                raise ExportFormatError(f"{source}: key '{key}' must be a {kind}, got {type(raw[key]).__name__}")
            return raw[key]

        if not isinstance(raw, dict):
            raise ExportFormatError(f"{source}: expected a JSON object, got {type(raw).__name__}")
        if raw.get("format") != FORMAT:
            raise ExportFormatError(f"{source}: key 'format' is {raw.get('format')!r}, expected {FORMAT!r}")
        for key, allowed in (("kind", KINDS), ("graph_format", GRAPH_FORMATS)):
            if need(key, str) not in allowed:
                raise ExportFormatError(f"{source}: key '{key}' is {raw[key]!r}, expected one of {allowed}")
        try:
            graphs = {
                name: GraphSpec(g["file"], tuple(g["inputs"]), tuple(g["outputs"]))
                for name, g in need("graphs", dict).items()
            }
            observations = tuple(
                ObservationSpec(o["name"], tuple(int(n) for n in o["shape"]), o["dtype"], o["unit"])
                for o in need("observations", list)
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ExportFormatError(f"{source}: malformed 'graphs' or 'observations' entry ({exc!r})") from None
        expected = {"chunk": {"policy"}, "ddpm": {"encoder", "denoiser"}}[raw["kind"]]
        if set(graphs) != expected:
            raise ExportFormatError(
                f"{source}: key 'graphs' has {sorted(graphs)}, kind {raw['kind']!r} needs {sorted(expected)}"
            )
        horizon = need("horizon", dict)
        for key in ("action", "execute", "obs"):
            if not isinstance(horizon.get(key), int) or horizon[key] < 1:
                raise ExportFormatError(
                    f"{source}: key 'horizon.{key}' must be a positive integer, got {horizon.get(key)!r}"
                )
        action = need("action", dict)
        if not isinstance(action.get("dim"), int) or action["dim"] < 1:
            raise ExportFormatError(f"{source}: key 'action.dim' must be a positive integer, got {action.get('dim')!r}")
        if raw["kind"] == "ddpm" and not isinstance(raw.get("schedule"), str):
            raise ExportFormatError(f"{source}: key 'schedule' must name the schedule file of a ddpm export")
        return cls(
            policy=need("policy", str),
            kind=raw["kind"],
            graph_format=raw["graph_format"],
            graphs=graphs,
            observations=observations,
            action=action,
            horizon=horizon,
            context=tuple(raw.get("context", ())),
            state=tuple(raw.get("state", ())),
            schedule=raw.get("schedule"),
            config=raw.get("config", {}),
            checkpoint=raw.get("checkpoint", {}),
            parity=raw.get("parity", {}),
            exported_with=raw.get("exported_with", {}),
        )
