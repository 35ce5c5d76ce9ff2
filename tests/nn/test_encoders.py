"""Encoders: output shapes; pretrained ResNet-18 weights load from a local path; clear errors."""

import pytest
import torch
from torchvision.models import resnet18

from wam.config import ConfigError
from wam.nn.encoders import SmallTactileCNN, TactileResNet18, VisualEncoder, build_tactile_encoder


def test_visual_encoder_shape():
    assert VisualEncoder()(torch.rand(2, 3, 32, 32)).shape == (2, 512)


@pytest.mark.parametrize("name, dim", [("resnet18", 512), ("small_cnn", 128)])
def test_tactile_encoders_take_the_force_field(name, dim):
    enc = build_tactile_encoder(name)
    assert enc.out_dim == dim
    assert enc(torch.randn(2, 3, 10, 14)).shape == (2, dim)


def test_tactile_resnet_has_a_small_input_stem():
    enc = TactileResNet18()
    assert enc.backbone.conv1.stride == (1, 1) and isinstance(enc.backbone.maxpool, torch.nn.Identity)
    assert isinstance(SmallTactileCNN(), torch.nn.Module)


def test_unknown_tactile_encoder():
    with pytest.raises(ConfigError, match="model.tactile_encoder"):
        build_tactile_encoder("vit")


def test_pretrained_weights_load_from_a_local_path(tmp_path):
    source = resnet18(weights=None)
    path = tmp_path / "resnet18.pth"
    torch.save(source.state_dict(), path)  # includes the 1000-class fc head, which is dropped
    enc = VisualEncoder(pretrained=str(path))
    assert torch.equal(enc.backbone.conv1.weight, source.conv1.weight)
    assert torch.equal(enc.backbone.layer4[1].bn2.running_var, source.layer4[1].bn2.running_var)


def test_missing_or_wrong_pretrained_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match=r"model.visual_pretrained=.*no such file"):
        VisualEncoder(pretrained=str(tmp_path / "nope.pth"))
    bad = tmp_path / "bad.pth"
    torch.save({"conv1.weight": torch.zeros(3)}, bad)
    with pytest.raises(ConfigError, match="not a torchvision ResNet-18 state_dict"):
        VisualEncoder(pretrained=str(bad))
    garbage = tmp_path / "garbage.pth"
    garbage.write_text("not a checkpoint")
    with pytest.raises(ConfigError, match="cannot load"):
        VisualEncoder(pretrained=str(garbage))


class NotATensor:
    """Pickled by reference: a weights-only load must refuse it."""


def test_visual_encoder_standardises_with_the_imagenet_statistics_of_torchvision_weights():
    enc = VisualEncoder().eval()
    mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    image = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        assert torch.allclose(enc(image), enc.backbone((image - mean) / std), atol=1e-6)
    with pytest.raises(AssertionError, match=r"image must be \(B, 3, S, S\)"):
        enc(torch.rand(2, 1, 32, 32))


def test_pretrained_files_load_weights_only_and_every_key_must_match(tmp_path):
    state = resnet18(weights=None).state_dict()
    unsafe = tmp_path / "unsafe.pth"
    torch.save({**state, "extra": NotATensor()}, unsafe)
    with pytest.raises(ConfigError, match="cannot load as a weights-only torch file"):
        VisualEncoder(pretrained=str(unsafe))
    partial = tmp_path / "partial.pth"
    torch.save({k: v for k, v in state.items() if k != "layer4.1.bn2.weight"}, partial)
    with pytest.raises(ConfigError, match="layer4.1.bn2.weight"):
        VisualEncoder(pretrained=str(partial))


def feature_map_sizes(module: torch.nn.Module, tactile: torch.Tensor) -> list[tuple[int, int]]:
    """(h, w) after every Conv2d of `module`, in call order."""
    sizes: list[tuple[int, int]] = []
    hooks = [
        m.register_forward_hook(lambda _m, _i, out: sizes.append(tuple(out.shape[-2:])))
        for m in module.modules()
        if isinstance(m, torch.nn.Conv2d)
    ]
    module(tactile)
    for hook in hooks:
        hook.remove()
    return sizes


def test_the_tactile_encoders_keep_the_10x14_field_at_their_first_layer():
    field = torch.randn(2, 3, 10, 14)
    assert feature_map_sizes(TactileResNet18(), field)[:2] == [(10, 14), (10, 14)]  # stem, then layer1
    assert feature_map_sizes(SmallTactileCNN(), field) == [(10, 14), (5, 7), (3, 4)]
