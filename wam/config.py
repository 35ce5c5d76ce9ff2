"""Typed, validated configuration, the bottom layer: the sections, ConfigError, rule_violation and
the parsing of config files and overrides. One place for every default.

One config path: defaults (the classes below and the policy family's) <- preset or YAML
file <- dotted overrides. Unknown keys and wrong types fail with the key path and the file.
The builder that resolves a tree into a config (`load_config`, `build_config`, `with_values`)
is wam.configure, above the policy registry and the simulator's task list.

The shared sections live here (meta, policy, obs, action, horizon, data, task, train,
eval). `policy.name` selects a policy family (wam.policies.registry); the family adds its
own sections (the flow family: predict, loss, model) and its cross-field rules, which run
when the config is built, so `wam sweep plan` rejects what a worker could not train.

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

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from wam.shapes import ACTION_DIM, TACTILE_SHAPE
from wam.yamlio import YamlFileError, read_mapping

PRESET_DIR = Path(__file__).parent / "presets"
# task.name of the data-only task (wam.data.synthetic): no simulator, so no closed-loop evaluation.
# Every other task.name is a simulated task (wam.sim.TASKS).
SYNTHETIC_TASK = "synthetic"
# No simulator: train on the store at data.path (e.g. a robot's demonstrations, `wam data
# import`) and measure the held-out errors only; there is no closed-loop evaluation.
DATASET_TASK = "dataset"
NO_SIMULATOR_TASKS = (SYNTHETIC_TASK, DATASET_TASK)


def store_task_label(path: str | Path) -> str:
    """A dataset task's name in trial ids, tags and reports: its store's file name without .zarr."""
    return Path(path).name.removesuffix(".zarr")


def task_label(config: Config) -> str:
    """The task's name in trial ids, tags and reports: task.name, a dataset task's store label."""
    if config.task.name == DATASET_TASK and config.data.path is not None:
        return store_task_label(config.data.path)
    return config.task.name


# Keys that label or pace a run, or choose where it runs, but do not change what it learns:
# left out of the sweep's config hash (dedup) and free to change when a trial resumes.
RESULT_NEUTRAL_KEYS = frozenset(
    {
        "meta.preset",
        "train.log_every",
        "train.checkpoint_every",
        "train.keep_last",
        "train.device",
        "train.threads",
        "train.num_workers",
        "eval.workers",
        "eval.batch",
        "eval.video",
    }
)


class ConfigError(ValueError):
    """A config that cannot be used. The message names the file and the key path."""


class Section(BaseModel):
    """Base of every config section, and of every other YAML schema we read (sweeps, ablations,
    report definitions): unknown keys are errors, assignments are validated."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class MetaConfig(Section):
    preset: str = "paper"  # the named preset these values came from; reports print it


class PolicyConfig(Section):
    name: str  # a registered policy (wam.policies.registry); build_config's default: the main method


class ObsConfig(Section):
    image_size: int = Field(256, gt=0)  # square wrist image side the policy sees, px
    # how a store image of another size (e.g. a 320x240 camera) becomes image_size x image_size:
    # "exact" (no conversion: a store of another size is an error), "resize" (the whole frame,
    # aspect ratio not kept), "center_crop" (the central square, then resized)
    image_fit: Literal["exact", "resize", "center_crop"] = "exact"
    proprio_dim: int = Field(10, gt=0)  # q_t: EE position (3), EE rotation 6D (6), gripper width (1)
    tactile: bool = True  # use the force field as an input
    # which gripper pad feeds `tactile`; "both": the two pads' fields stacked on the channel
    # axis, left then right (the policy's input is then tactile_input_shape, 2C channels)
    tactile_pad: Literal["left", "right", "both"] = "left"
    # (C, H, W) of one pad's reading: the simulator's force field (normal, shear x, shear y) x
    # taxel rows x columns, or e.g. (1, 32, 32) for a pressure map; channel 0 is the normal
    # force / pressure (Tactile-WAM's touch state reads it)
    tactile_shape: tuple[int, int, int] = TACTILE_SHAPE
    tactile_floor_n: float = Field(0.01, gt=0)  # N: least per-channel std the force field is standardised by

    @property
    def tactile_pads(self) -> tuple[str, ...]:
        """The pads that feed `tactile`, in channel order: ("left",), ("right",) or both."""
        return ("left", "right") if self.tactile_pad == "both" else (self.tactile_pad,)

    @property
    def tactile_input_shape(self) -> tuple[int, int, int]:
        """(C, H, W) of the policy's `tactile` input: the pads' fields stacked on the channel axis."""
        c, h, w = self.tactile_shape
        return (c * len(self.tactile_pads), h, w)

    @field_validator("tactile_shape")
    @classmethod
    def _positive_shape(cls, shape: tuple[int, int, int]) -> tuple[int, int, int]:
        if min(shape) < 1:
            raise ValueError(f"obs.tactile_shape must be three positive sizes (C, H, W), got {list(shape)}")
        return shape


class ActionConfig(Section):
    dim: int = Field(ACTION_DIM, gt=0)  # delta EE position (3), delta rotation (3), gripper (1)
    # how actions become network units (wam.nn.normalizer): "min_max" to [-1, 1] per dimension,
    # or "mean_std" (standardised). Min-max lets one rare large action (a 6 mm shift) set a
    # dimension's range, so the common ones (0.5 mm) become a few hundredths; see docs/design.md
    normalization: Literal["min_max", "mean_std"] = "min_max"


class HorizonConfig(Section):
    obs: int = Field(1, ge=1)
    action: int = Field(16, ge=1)
    execute: int = Field(8, ge=1)
    vis: int = Field(8, ge=0)
    tac: int = Field(1, ge=0)

    @model_validator(mode="after")
    def _execute_within_chunk(self) -> HorizonConfig:
        if self.execute > self.action:
            raise ValueError(f"horizon.execute ({self.execute}) must be <= horizon.action ({self.action})")
        return self


class EncoderConfig(Section):
    """The observation-encoder keys every family's `model` section starts with."""

    visual_encoder: Literal["resnet18", "small_cnn"] = "resnet18"  # small_cnn: laptop presets
    visual_pretrained: str | None = None  # path to torchvision ResNet-18 weights (.pth)
    tactile_encoder: Literal["resnet18", "small_cnn"] = "resnet18"


# The laptop presets' encoders (4-layer CNNs with spatial-softmax keypoints), every family alike.
SMALL_ENCODERS = {"model.visual_encoder": "small_cnn", "model.tactile_encoder": "small_cnn"}


class DataConfig(Section):
    path: str | None = None  # episode store (zarr); None: the task's demo cache
    demos: int = Field(50, ge=1)  # demonstrations to collect when the cache is empty
    expert_noise_mm: float = Field(0.0, ge=0)  # std of the noise the expert executes (recorded clean, DART)
    val_fraction: float = Field(0.1, ge=0, lt=1)  # held-out episodes (the last ones of the store)
    synthetic_episodes: int = Field(32, ge=1)  # task SYNTHETIC_TASK: episodes generated
    synthetic_steps: int = Field(40, ge=2)  # task SYNTHETIC_TASK: steps per episode


class TaskConfig(Section):
    name: str = (
        "peg_insertion"  # a simulated task (wam.sim.TASKS) or one of NO_SIMULATOR_TASKS; checked by build_config
    )
    setting: str = "standard"  # the named task setting these values came from (wam.sim.settings)
    control_hz: float = Field(10.0, gt=0)
    max_steps: int = Field(150, ge=1)  # time limit of one episode, control steps
    physics_hz: float = Field(240.0, gt=0)  # physics step rate; substeps = physics_hz / control_hz
    solver_iterations: int = Field(150, ge=1)  # >= 150 keeps a rim solid under a pushing peg
    max_delta_m: float = Field(0.01, gt=0)  # per-step clip of the EE position delta, m
    max_delta_rad: float = Field(0.1, gt=0)  # per-step clip of the EE rotation delta norm, rad
    clearance_mm: float | None = Field(None, gt=0)  # hole minus plug width; None: the task's range
    offset_mm: tuple[float, float] = (2.0, 4.0)  # the expert's coarse hole estimate is off by this much
    target_spread_mm: float = Field(20.0, ge=0)  # socket / cover placed within +- this (xy) of its nominal place
    start_spread_mm: float | None = Field(None, ge=0)  # EE start within +- this (xy); None: the task's own
    socket_yaw_deg: float = Field(
        30.0, ge=0, le=180
    )  # socket (hole, shaft, bolt, holder) yaw uniform in +- this per seed; 0 = off
    socket_width_mm: float | None = Field(None, gt=0)  # socket block's (gear: shaft base's) sides; None: the task's
    tactile_tare: bool = True  # also tare the normal channel (shear is always tared)
    correction: Literal["oracle", "touch"] = "oracle"  # how the expert corrects after its first contact
    # a touch correction starts with a shift by the expected miss (TouchInsertionExpert); else it
    # only slides. True here keeps earlier trials' hashes; the contact setting sets it false.
    touch_shift: bool = True
    slide_mm: float = Field(0.5, gt=0)  # a touch correction's step slid away from a felt rim contact, mm
    # power_plug_insertion: a grounding pin between the blades that leads them by 3 mm (a grounded
    # plug's), so that the first contact is one rim, not two blades' (docs/contact-setting.md)
    ground_pin: bool = False
    # what the camera sees of the socket: "geometry" (its holes / shaft as built) or "mark" (a
    # plain block with a printed mark at the coarse estimate; the holes are there, not drawn)
    socket_view: Literal["geometry", "mark"] = "geometry"


class TrainConfig(Section):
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
    keep_last: bool = False  # keep checkpoints/last.pt (the resume state) after the trial finished
    num_workers: int = Field(0, ge=0)
    threads: int = Field(0, ge=0)  # torch intra-op threads; 0 leaves torch's default


class EvalConfig(Section):
    every: int = Field(500, ge=0)  # training steps between closed-loop evaluations; 0 = never
    episodes: int = Field(50, ge=0)
    seed: int = 100_000  # episode i starts from seed + i, the same for every policy
    workers: int = Field(1, ge=1)
    # > 1: evaluation episodes run that many at a time in lockstep in one process, the policy's
    # calls batched (wam.sim.lockstep); eval.workers then serves demonstration collection only
    batch: int = Field(1, ge=1)
    video: bool = False
    offline_windows: int = Field(512, ge=1)  # held-out windows scored at each evaluation (at most)


class Config(Section):
    """The shared sections. A built config is an instance of its policy family's subclass,
    which adds the family's sections (e.g. `model`, `loss`)."""

    meta: MetaConfig = MetaConfig()
    policy: PolicyConfig
    obs: ObsConfig = ObsConfig()
    action: ActionConfig = ActionConfig()
    horizon: HorizonConfig = HorizonConfig()
    data: DataConfig = DataConfig()
    task: TaskConfig = TaskConfig()
    train: TrainConfig = TrainConfig()
    eval: EvalConfig = EvalConfig()
    if TYPE_CHECKING:  # every family adds a `model` section that starts with the encoder keys
        model: EncoderConfig

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    def flat(self) -> dict[str, Any]:
        """Dotted-path view, e.g. {"loss.vis": 1.0, ...}."""
        return flatten(self.to_dict())


# Keys added after results were recorded, with the value every earlier config implicitly had:
# left out of the hash while they hold it, so a trial recorded before the key existed keeps its
# hash (its sweep still skips it, its report still finds it).
LATER_KEYS_AT_THEIR_ORIGIN = {
    "obs.image_fit": "exact",
    "obs.tactile_shape": list(TACTILE_SHAPE),
    "task.socket_view": "geometry",
    "action.normalization": "min_max",
    "model.action_ae_lr_scale": 1.0,
    "task.slide_mm": 0.5,
    "task.ground_pin": False,
}


def config_hash(config: Config) -> str:
    """sha256 of the canonical JSON of the resolved config, minus RESULT_NEUTRAL_KEYS and the
    LATER_KEYS_AT_THEIR_ORIGIN that hold their original value: the key of a trial's result
    (`wam.config_hash`: sweeps skip a FINISHED one, reports reuse it)."""
    flat = {
        k: v
        for k, v in config.flat().items()
        if k not in RESULT_NEUTRAL_KEYS and LATER_KEYS_AT_THEIR_ORIGIN.get(k, object()) != v
    }
    text = json.dumps(flat, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def rule_violation(key: str, text: str) -> ValueError:
    """The error a family rule raises: "key 'loss.vis': <text>", so messages (and `wam sweep
    plan`, which points at the line of the offending delta key) name the key."""
    return ValueError(f"key '{key}': {text}")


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
    try:
        return key, yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"override '{text}': the value is not a YAML scalar or list ({exc})") from None


def read_config_file(path: Path) -> dict[str, Any]:
    """A config YAML as a raw tree (wam.yamlio refuses what cannot be read safely)."""
    try:
        return read_mapping(path, "a mapping of config sections")[0]
    except YamlFileError as exc:
        raise ConfigError(str(exc)) from None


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


def describe_validation_error(exc: ValidationError, source: str) -> str:
    """One line per problem of a pydantic error: '<source>: unknown key 'a.b'' or
    '<source>: key 'a.b': <what was expected> (got <value>)'."""
    lines = []
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "<root>"
        if err["type"] == "extra_forbidden":
            lines.append(f"{source}: unknown key '{key}'")
        elif key == "<root>":
            lines.append(f"{source}: {err['msg'].removeprefix('Value error, ')}")
        else:
            got = err.get("input")
            got_text = "" if isinstance(got, dict) else f" (got {got!r})"
            lines.append(f"{source}: key '{key}': {err['msg']}{got_text}")
    return "\n".join(lines)


def load_tree(path: str | Path | None = None, overrides: Sequence[str] = ()) -> tuple[dict[str, Any], str]:
    """The user's raw (unvalidated) tree: YAML file or preset name <- dotted overrides.

    Returns (tree, source) where source names the file for error messages. Sweeps add
    their deltas to this tree and validate once with wam.configure.build_config, so what a
    policy name implies always follows the final policy.name.
    """
    tree: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        file = resolve_config_path(path)
        source = str(file)
        tree = read_config_file(file)
    apply_delta(tree, dict(parse_override(text) for text in overrides), "<overrides>")
    if overrides:
        source = f"{source} + overrides"
    return tree, source


def apply_delta(tree: dict[str, Any], delta: Mapping[str, Any], source: str = "<delta>") -> None:
    """Set dotted-path values in a raw tree in place (an ablation variant, a grid point)."""
    for key, value in delta.items():
        set_dotted(tree, key, value, source)
