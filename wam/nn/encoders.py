"""Observation encoders: wrist image -> (B, 512), force field -> (B, F).

Visual: torchvision ResNet-18 (fc removed), ImageNet input normalisation inside, optional
pretrained weights from a local torchvision state_dict (nothing is ever downloaded).
Tactile: the 3x10x14 force field (channels normal, shear x, shear y; standardised by the
Normalizer before it gets here) through either a from-scratch ResNet-18 with a 3x3 stride-1
stem and no max-pool (10x14 -> 10x14 -> 5x7 -> 3x4 -> 2x2), or a small 3-layer CNN.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torchvision.models import resnet18

from wam.config import ConfigError

RESNET_FEATURES = 512
SMALL_CNN_FEATURES = 128
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


class VisualEncoder(nn.Module):
    """(B, 3, S, S) float in [0, 1] -> (B, 512) ResNet-18 global-pooled features."""

    out_dim = RESNET_FEATURES

    def __init__(self, pretrained: str | None = None):
        super().__init__()
        self.backbone = resnet18(weights=None)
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


class TactileResNet18(nn.Module):
    """(B, 3, 10, 14) standardised force field -> (B, 512); ResNet-18 from scratch, small-input stem."""

    out_dim = RESNET_FEATURES

    def __init__(self):
        super().__init__()
        self.backbone = resnet18(weights=None)
        self.backbone.conv1 = nn.Conv2d(3, 64, kernel_size=3, stride=1, padding=1, bias=False)
        self.backbone.maxpool = nn.Identity()
        self.backbone.fc = nn.Identity()

    def forward(self, tactile: torch.Tensor) -> torch.Tensor:
        return self.backbone(tactile)


class SmallTactileCNN(nn.Module):
    """(B, 3, 10, 14) standardised force field -> (B, 128); three 3x3 conv layers + global pool."""

    out_dim = SMALL_CNN_FEATURES

    def __init__(self):
        super().__init__()
        widths = (3, 32, 64, SMALL_CNN_FEATURES)
        layers: list[nn.Module] = []
        for i, (c_in, c_out) in enumerate(zip(widths[:-1], widths[1:])):
            stride = 1 if i == 0 else 2  # 10x14 -> 10x14 -> 5x7 -> 3x4
            layers += [nn.Conv2d(c_in, c_out, 3, stride, 1), nn.GroupNorm(8, c_out), nn.GELU()]
        self.net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten())

    def forward(self, tactile: torch.Tensor) -> torch.Tensor:
        return self.net(tactile)


def build_tactile_encoder(name: str) -> nn.Module:
    """`model.tactile_encoder` -> module with `.out_dim`."""
    builders = {"resnet18": TactileResNet18, "small_cnn": SmallTactileCNN}
    if name not in builders:
        raise ConfigError(f"model.tactile_encoder={name!r}: expected one of {sorted(builders)}")
    return builders[name]()
