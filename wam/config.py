"""Typed, validated configuration: one place for every default.

One config path: defaults (the classes below) <- preset or YAML file <- dotted overrides.
Unknown keys and wrong types fail with the key path and the file in the message.

Horizons (declared once, here; everything else derives from them). With t the step of
the current observation:

    horizon.obs      n_obs_steps: observation frames t-obs+1 .. t are the policy input
    horizon.action   H: the action chunk a_t .. a_{t+H-1} is predicted
    horizon.execute  h: the first h actions of a chunk are executed before replanning
    horizon.vis      h_vis: the visual target is the frame at t + h_vis
    horizon.tac      h_tac: the tactile target is the force field at t + h_tac

Units: images are float in [0, 1]; force fields in newtons; positions in metres;
frequencies in Hz.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

PRESET_DIR = Path(__file__).parent / "presets"

PolicyName = Literal["agile_wam", "vita", "vita_vt", "dp", "dp_vt", "tactile_wam"]


class ConfigError(ValueError):
    """A config that cannot be used. The message names the file and the key path."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class MetaConfig(_Section):
    preset: str = "paper"  # the named preset these values came from; reports print it


class PolicyConfig(_Section):
    name: PolicyName = "agile_wam"


class ObsConfig(_Section):
    image_size: int = Field(256, gt=0)  # square wrist image side, px
    proprio_dim: int = Field(10, gt=0)  # q_t: EE position (3), EE rotation 6D (6), gripper width (1)
    tactile: bool = True  # use the force field as an input
    tactile_pad: Literal["left", "right"] = "left"  # which gripper pad feeds `tactile`


class ActionConfig(_Section):
    dim: int = Field(7, gt=0)  # delta EE position (3), delta rotation (3), gripper (1)


class HorizonConfig(_Section):
    obs: int = Field(1, ge=1)
    action: int = Field(16, ge=1)
    execute: int = Field(8, ge=1)
    vis: int = Field(8, ge=0)
    tac: int = Field(1, ge=0)

    @model_validator(mode="after")
    def _execute_within_chunk(self) -> "HorizonConfig":
        if self.execute > self.action:
            raise ValueError(
                f"horizon.execute ({self.execute}) must be <= horizon.action ({self.action})"
            )
        return self


class PredictConfig(_Section):
    vis: bool = True  # the flow target carries a future visual latent segment
    tac: bool = True  # the flow target carries a future tactile latent segment


class LossConfig(_Section):
    """The λ weights. A weight of 0 skips computing that term (it is logged as 0)."""

    fm: float = Field(1.0, ge=0)
    ae: float = Field(0.5, ge=0)
    act: float = Field(0.5, ge=0)
    vis: float = Field(1.0, ge=0)
    tac: float = Field(1.0, ge=0)


class ModelConfig(_Section):
    """Sizes and the decisions the paper leaves open (see README, "Design decisions")."""

    visual_pretrained: str | None = None  # path to torchvision ResNet-18 weights (.pth)
    tactile_encoder: Literal["resnet18", "small_cnn"] = "resnet18"
    action_latent_dim: int = Field(128, gt=0)  # dim(z_a)
    vis_latent_dim: int = Field(64, gt=0)  # dim(z_vis)
    tac_latent_dim: int = Field(32, gt=0)  # dim(z_tac)
    velocity_width: int = Field(512, gt=0)
    velocity_hidden: int = Field(2048, gt=0)
    velocity_blocks: int = Field(4, ge=1)
    flow_steps: int = Field(6, ge=1)  # explicit Euler steps at training unroll and inference
    target_encoder: Literal["ema", "stop_grad"] = "ema"  # how future targets are encoded
    target_ema_decay: float = Field(0.995, ge=0, lt=1)
    unsupervised_future: Literal["zeros", "future"] = "zeros"  # predict.* on, λ = 0
    pairing: Literal["linear", "minibatch_ot"] = "linear"
    detach_action_target: bool = True  # FM target z_a = sg(E_a(a)); only L_AE trains E_a
    action_ae_hidden: int = Field(256, gt=0)  # width of the action autoencoder
    parallel_encoders: bool = False  # run visual and tactile encoders in two threads


class DataConfig(_Section):
    path: str | None = None  # episode store (zarr); None: the task's demo cache
    demos: int = Field(50, ge=1)  # demonstrations to collect when the cache is empty
    val_fraction: float = Field(0.0, ge=0, lt=1)
    synthetic_episodes: int = Field(32, ge=1)  # task "synthetic": episodes generated
    synthetic_steps: int = Field(40, ge=2)  # task "synthetic": steps per episode


class TaskConfig(_Section):
    name: str = "peg_insertion"
    control_hz: float = Field(10.0, gt=0)
    max_steps: int = Field(150, ge=1)  # time limit of one episode, control steps
    physics_hz: float = Field(240.0, gt=0)  # physics step rate; substeps = physics_hz / control_hz
    solver_iterations: int = Field(150, ge=1)  # >= 150 keeps a rim solid under a pushing peg
    max_delta_m: float = Field(0.01, gt=0)  # per-step clip of the EE position delta, m
    max_delta_rad: float = Field(0.1, gt=0)  # per-step clip of the EE rotation delta norm, rad
    clearance_mm: float | None = Field(None, gt=0)  # hole minus plug width; None: the task's range
    offset_mm: tuple[float, float] = (2.0, 4.0)  # the expert's coarse hole estimate is off by this much
    tactile_tare: bool = True  # also tare the normal channel (shear is always tared)


class TrainConfig(_Section):
    steps: int = Field(40_000, ge=1)
    batch_size: int = Field(64, ge=1)
    lr: float = Field(1e-4, gt=0)
    weight_decay: float = Field(1e-6, ge=0)
    warmup_steps: int = Field(500, ge=0)
    grad_clip: float = Field(1.0, gt=0)
    ema_decay: float = Field(0.999, ge=0, lt=1)  # EMA of policy weights used for eval/export
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"
    log_every: int = Field(50, ge=1)
    checkpoint_every: int = Field(500, ge=1)
    num_workers: int = Field(0, ge=0)
    threads: int = Field(0, ge=0)  # torch intra-op threads; 0 leaves torch's default


class EvalConfig(_Section):
    every: int = Field(500, ge=0)  # training steps between closed-loop evaluations; 0 = never
    episodes: int = Field(50, ge=0)
    seed: int = 100_000  # episode i starts from seed + i, the same for every policy
    workers: int = Field(1, ge=1)
    video: bool = False


class Config(_Section):
    meta: MetaConfig = MetaConfig()
    policy: PolicyConfig = PolicyConfig()
    obs: ObsConfig = ObsConfig()
    action: ActionConfig = ActionConfig()
    horizon: HorizonConfig = HorizonConfig()
    predict: PredictConfig = PredictConfig()
    loss: LossConfig = LossConfig()
    model: ModelConfig = ModelConfig()
    data: DataConfig = DataConfig()
    task: TaskConfig = TaskConfig()
    train: TrainConfig = TrainConfig()
    eval: EvalConfig = EvalConfig()

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    def flat(self) -> dict[str, Any]:
        """Dotted-path view, e.g. {"loss.vis": 1.0, ...}."""
        return flatten(self.to_dict())


# Policy presets: what a policy name implies. A user value that contradicts one is an error.
POLICY_PRESETS: dict[str, dict[str, Any]] = {
    "agile_wam": {},
    "vita": {
        "obs.tactile": False,
        "predict.vis": False,
        "predict.tac": False,
        "loss.vis": 0.0,
        "loss.tac": 0.0,
    },
    "vita_vt": {"predict.vis": False, "predict.tac": False, "loss.vis": 0.0, "loss.tac": 0.0},
    "dp": {"obs.tactile": False, "horizon.obs": 2},
    "dp_vt": {"horizon.obs": 2},
    "tactile_wam": {"horizon.obs": 2},
}


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"a": {"b": 1}} -> {"a.b": 1}."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{path}."))
        else:
            out[path] = value
    return out


def set_dotted(tree: dict[str, Any], path: str, value: Any, source: str = "<overrides>") -> None:
    """Set tree["a"]["b"] = value for path "a.b"; unknown sections fail naming the path."""
    parts = path.split(".")
    node: Any = tree
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"{source}: key '{'.'.join(parts[: i + 1])}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def parse_override(text: str) -> tuple[str, Any]:
    """'loss.vis=0.5' -> ("loss.vis", 0.5). The value is read as a YAML scalar."""
    if "=" not in text:
        raise ConfigError(f"override '{text}': expected key=value, e.g. loss.vis=0.5")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"override '{text}': empty key")
    return key, yaml.safe_load(raw) if raw.strip() else None


def describe_yaml_error(exc: yaml.YAMLError) -> str:
    """' line 3, column 7: invalid YAML (...)' from a PyYAML error, for messages after a path."""
    mark = getattr(exc, "problem_mark", None)
    where = f" line {mark.line + 1}, column {mark.column + 1}:" if mark else ""
    problem = getattr(exc, "problem", None) or str(exc)
    return f"{where} invalid YAML ({problem})"


def read_yaml(path: Path) -> dict[str, Any]:
    """Safe-load a YAML mapping; parse errors name the file and the line."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}:{describe_yaml_error(exc)}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of config sections, got {type(data).__name__}")
    return data


def resolve_config_path(path: str | Path) -> Path:
    """A file path, or the name of a preset shipped in wam/presets (e.g. "cpu_small")."""
    candidate = Path(path)
    if candidate.exists():
        return candidate
    preset = PRESET_DIR / f"{path}.yaml"
    if preset.exists():
        return preset
    known = sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))
    raise ConfigError(f"{path}: no such file, and not a preset (known presets: {', '.join(known)})")


def build_config(tree: Mapping[str, Any], source: str = "<dict>") -> Config:
    """Validate a nested dict into a Config, applying the policy-name preset.

    Preset values fill keys the user did not set; a user value that contradicts the preset
    (e.g. policy.name=vita with obs.tactile=true) is an error.
    """
    tree = copy.deepcopy(dict(tree))
    user = flatten(tree)
    name = user.get("policy.name", PolicyConfig().name)
    for key, value in POLICY_PRESETS.get(name, {}).items():
        if key in user and user[key] != value:
            raise ConfigError(
                f"{source}: policy.name={name} requires {key}={value!r}, but {key}={user[key]!r} was set"
            )
        set_dotted(tree, key, value, source)
    try:
        return Config.model_validate(tree)
    except ValidationError as exc:
        raise ConfigError(_describe_validation_error(exc, source)) from None


def _describe_validation_error(exc: ValidationError, source: str) -> str:
    lines = []
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "<root>"
        if err["type"] == "extra_forbidden":
            lines.append(f"{source}: unknown key '{key}'")
        else:
            got = err.get("input")
            got_text = "" if isinstance(got, dict) else f" (got {got!r})"
            lines.append(f"{source}: key '{key}': {err['msg']}{got_text}")
    return "\n".join(lines)


def load_tree(path: str | Path | None = None, overrides: Sequence[str] = ()) -> tuple[dict[str, Any], str]:
    """The user's raw (unvalidated) tree: YAML file or preset name <- dotted overrides.

    Returns (tree, source) where source names the file for error messages. Sweeps add
    their deltas to this tree and validate once with build_config, so policy presets
    always follow the final policy.name.
    """
    tree: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        file = resolve_config_path(path)
        source = str(file)
        tree = read_yaml(file)
    apply_delta(tree, dict(parse_override(text) for text in overrides), "<overrides>")
    if overrides:
        source = f"{source} + overrides"
    return tree, source


def apply_delta(tree: dict[str, Any], delta: Mapping[str, Any], source: str = "<delta>") -> None:
    """Set dotted-path values in a raw tree in place (an ablation variant, a grid point)."""
    for key, value in delta.items():
        set_dotted(tree, key, value, source)


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Config:
    """Defaults <- YAML file or preset name <- dotted overrides ("loss.vis=0.5")."""
    tree, source = load_tree(path, overrides)
    return build_config(tree, source)
