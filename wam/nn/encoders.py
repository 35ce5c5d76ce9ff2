"""Observation encoders: wrist image -> (B, F_vis), force field -> (B, F_tac). Each has `.out_dim`.

Visual (`model.visual_encoder`): torchvision ResNet-18 (fc removed, 512 features), ImageNet
input normalisation inside, optional pretrained weights from a local torchvision state_dict
(nothing is ever downloaded); or `small_cnn`, a 4-layer CNN for laptop presets whose
spatial-softmax keypoints keep where things are in the image (global pooling loses it).
Tactile: one pad's reading (C, h, w), standardised by the Normalizer before it gets here (the
simulator's 3x10x14 force field: normal, shear x, shear y; a 1x32x32 pressure map), through
either a from-scratch ResNet-18 or a small 3-layer CNN, each taking C input channels. The
ResNet's stem adapts to the reading's size: below 64 taxels a side a 3x3 stride-1 stem and
no max-pool, so a small sensor keeps its resolution into the residual stages (10x14 -> 10x14
-> 5x7 -> 3x4 -> 2x2; 32x32 -> 32x32 -> 16 -> 8 -> 4); from 64 up (an optical sensor's
image) torchvision's 7x7 stride-2 stem and max-pool.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torchvision.models import resnet18

from wam.config import ConfigError
from wam.shapes import TACTILE_SHAPE

RESNET_FEATURES = 512
SMALL_CNN_FEATURES = 128
KEYPOINTS = 32
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with 16 channels per group: Diffusion Policy's BatchNorm replacement (the
    statistics of a batch of noisy samples are not those of one observation at inference)."""
    return nn.GroupNorm(max(1, channels // 16), channels)


NORMS = {"batch": None, "group": group_norm}  # ResNet-18 norm layers; None: torchvision's BatchNorm2d


class VisualEncoder(nn.Module):
    """(B, 3, S, S) float in [0, 1] -> (B, 512) ResNet-18 global-pooled features."""

    out_dim = RESNET_FEATURES

    def __init__(self, pretrained: str | None = None, norm: str = "batch"):
        super().__init__()
        self.backbone = resnet18(weights=None, norm_layer=NORMS[norm])
        self.backbone.fc = nn.Identity()
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1))
        if pretrained is not None:
            load_resnet18_weights(self.backbone, pretrained)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        assert image.dim() == 4 and image.shape[1] == 3, f"image must be (B, 3, S, S), got {tuple(image.shape)}"
        return self.backbone((image - self.mean) / self.std)


def load_resnet18_weights(backbone: nn.Module, path: str) -> None:
    """Load a torchvision ResNet-18 state_dict (.pth) into `backbone` (its fc head is dropped).

    Raises ConfigError naming `model.visual_pretrained` and the path when the file is
    missing, unreadable, or not a ResNet-18 state_dict.
    """
    file = Path(path).expanduser()
    where = f"model.visual_pretrained={path!r}"
    if not file.is_file():
        raise ConfigError(f"{where}: no such file (expected a torchvision ResNet-18 state_dict .pth)")
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling errors come in many types
        raise ConfigError(f"{where}: cannot load as a weights-only torch file ({exc})") from exc
    if not isinstance(state, dict):
        raise ConfigError(f"{where}: expected a state_dict (dict of tensors), got {type(state).__name__}")
    state = {k: v for k, v in state.items() if not k.startswith("fc.")}
    try:
        backbone.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ConfigError(f"{where}: not a torchvision ResNet-18 state_dict: {exc}") from exc


SMALL_SENSOR_SIDE = 64  # taxels: below it on the shorter side, the ResNet keeps a stride-1 stem


class TactileResNet18(nn.Module):
    """(B, C, h, w) standardised reading -> (B, 512); ResNet-18 from scratch, stem by size (module docstring)."""

    out_dim = RESNET_FEATURES

    def __init__(self, shape: tuple[int, int, int] = TACTILE_SHAPE, norm: str = "batch"):
        super().__init__()
        channels, h, w = shape
        self.backbone = resnet18(weights=None, norm_layer=NORMS[norm])
        if min(h, w) < SMALL_SENSOR_SIDE:
            self.backbone.conv1 = nn.Conv2d(channels, 64, kernel_size=3, stride=1, padding=1, bias=False)
            self.backbone.maxpool = nn.Identity()
        else:
            self.backbone.conv1 = nn.Conv2d(channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        self.backbone.fc = nn.Identity()

    def forward(self, tactile: torch.Tensor) -> torch.Tensor:
        return self.backbone(tactile)


class SmallTactileCNN(nn.Module):
    """(B, C, h, w) standardised reading -> (B, 128); three 3x3 conv layers + global pool."""

    out_dim = SMALL_CNN_FEATURES

    def __init__(self, channels: int = TACTILE_SHAPE[0]):
        super().__init__()
        widths = (channels, 32, 64, SMALL_CNN_FEATURES)
        layers: list[nn.Module] = []
        for i, (c_in, c_out) in enumerate(zip(widths[:-1], widths[1:])):
            stride = 1 if i == 0 else 2  # 10x14 -> 10x14 -> 5x7 -> 3x4
            layers += [nn.Conv2d(c_in, c_out, 3, stride, 1), nn.GroupNorm(8, c_out), nn.GELU()]
        self.net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten())

    def forward(self, tactile: torch.Tensor) -> torch.Tensor:
        return self.net(tactile)


class SpatialSoftmax(nn.Module):
    """(B, C, h, w) feature maps -> (B, 2C): the expected (x, y) position in [-1, 1] of each
    channel's softmax over the image (one soft keypoint per channel; x values first)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        attention = torch.softmax(x.flatten(2), dim=-1).view(b, c, h, w)
        xs = torch.linspace(-1.0, 1.0, w, device=x.device, dtype=x.dtype)
        ys = torch.linspace(-1.0, 1.0, h, device=x.device, dtype=x.dtype)
        return torch.cat([(attention.sum(2) * xs).sum(-1), (attention.sum(3) * ys).sum(-1)], dim=-1)


class SmallVisualCNN(nn.Module):
    """(B, 3, S, S) in [0, 1] -> (B, 128): the image centred to [-1, 1], four 3x3 conv layers
    with GroupNorm (S -> S/4), then a 1x1 conv to 32 heat maps at S/4 whose spatial softmax
    gives 32 keypoints (64 coordinates), beside the globally pooled features (64)."""

    out_dim = SMALL_CNN_FEATURES

    def __init__(self):
        super().__init__()
        layers: list[nn.Module] = []
        for c_in, c_out, stride in ((3, 16, 2), (16, 32, 2), (32, 64, 1), (64, 64, 1)):
            layers += [nn.Conv2d(c_in, c_out, 3, stride, 1), nn.GroupNorm(8, c_out), nn.GELU()]
        self.trunk = nn.Sequential(*layers)
        self.keypoints = nn.Sequential(nn.Conv2d(64, KEYPOINTS, 1), SpatialSoftmax())

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        assert image.dim() == 4 and image.shape[1] == 3, f"image must be (B, 3, S, S), got {tuple(image.shape)}"
        features = self.trunk(image * 2.0 - 1.0)  # (B, 64, S/4, S/4)
        return torch.cat([self.keypoints(features), features.mean((2, 3))], dim=-1)


def build_visual_encoder(name: str, pretrained: str | None = None, norm: str = "batch") -> nn.Module:
    """`model.visual_encoder` (+ `model.visual_pretrained` for resnet18) -> module with `.out_dim`.

    norm: "batch" (torchvision's BatchNorm) or "group" (GroupNorm, the diffusion families') for
    the ResNet; the small CNN always uses GroupNorm."""
    if name == "resnet18":
        return VisualEncoder(pretrained, norm)
    if pretrained is not None:
        raise ConfigError(
            f"model.visual_pretrained is set but model.visual_encoder={name!r}: "
            "pretrained weights exist only for resnet18"
        )
    if name == "small_cnn":
        return SmallVisualCNN()
    raise ConfigError(f"model.visual_encoder={name!r}: expected 'resnet18' or 'small_cnn'")


def build_tactile_encoder(name: str, shape: tuple[int, int, int] = TACTILE_SHAPE, norm: str = "batch") -> nn.Module:
    """`model.tactile_encoder` for readings of `shape` (C, h, w: obs.tactile_input_shape) -> module
    with `.out_dim` (norm as for build_visual_encoder)."""
    if name == "resnet18":
        return TactileResNet18(shape, norm)
    if name == "small_cnn":
        return SmallTactileCNN(shape[0])
    raise ConfigError(f"model.tactile_encoder={name!r}: expected 'resnet18' or 'small_cnn'")
