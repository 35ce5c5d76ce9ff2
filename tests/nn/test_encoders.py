"""Encoders: output shapes; pretrained ResNet-18 weights load from a local path; clear errors."""

import pytest
import torch
from torchvision.models import resnet18

from wam.config import ConfigError
from wam.nn.encoders import (
    KEYPOINTS,
    SmallTactileCNN,
    SmallVisualCNN,
    SpatialSoftmax,
    TactileResNet18,
    VisualEncoder,
    build_tactile_encoder,
    build_visual_encoder,
    group_norm,
)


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


def test_the_tactile_resnet_is_resnet18_with_a_bias_free_3x3_stem_and_no_head():
    reference = resnet18(weights=None)
    stem_7x7, stem_3x3 = 64 * 3 * 7 * 7, 64 * 3 * 3 * 3
    head = sum(p.numel() for p in reference.fc.parameters())
    expected = sum(p.numel() for p in reference.parameters()) - head - stem_7x7 + stem_3x3
    assert sum(p.numel() for p in TactileResNet18().parameters()) == expected


def test_the_small_visual_cnn_centres_its_input_at_zero():
    """Images in [0, 1] reach the first convolution in [-1, 1] (black -1, white +1)."""
    enc, seen = SmallVisualCNN(), []
    enc.trunk[0].register_forward_pre_hook(lambda _, args: seen.append(args[0]))
    image = torch.zeros(1, 3, 8, 8)
    image[..., 4:, :] = 1.0
    enc(image)
    assert torch.equal(seen[0], image * 2 - 1)


def test_the_small_visual_cnns_keypoints_are_taken_at_a_quarter_of_the_image_size():
    """A 1x1 convolution turns the trunk's 64 channels into 32 heat maps at S/4 x S/4 (8 x 8 at
    32 px), whose spatial softmax gives each keypoint."""
    enc, seen = SmallVisualCNN(), []
    enc.keypoints[1].register_forward_pre_hook(lambda _, args: seen.append(args[0].shape))
    enc(torch.rand(2, 3, 32, 32))
    assert seen == [torch.Size([2, 32, 8, 8])]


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


def test_spatial_softmax_returns_each_channels_peak_position_x_first():
    maps = torch.full((1, 2, 5, 9), -30.0)
    maps[0, 0, 1, 6] = 30.0  # row 1 of 5, column 6 of 9
    maps[0, 1, 4, 0] = 30.0
    keypoints = SpatialSoftmax()(maps)
    xs, ys = torch.linspace(-1, 1, 9), torch.linspace(-1, 1, 5)
    assert keypoints.shape == (1, 4)
    assert torch.allclose(keypoints[0], torch.stack([xs[6], xs[0], ys[1], ys[4]]), atol=1e-4)


def test_the_small_visual_cnn_sees_where_things_are():
    enc = SmallVisualCNN().eval()
    left, right = torch.zeros(1, 3, 32, 32), torch.zeros(1, 3, 32, 32)
    left[..., 12:20, 2:10], right[..., 12:20, 22:30] = 1.0, 1.0
    with torch.no_grad():
        out_left, out_right = enc(left), enc(right)
        assert enc.trunk(left).shape == (1, 64, 8, 8)  # S -> S / 4
    assert out_left.shape == (1, SmallVisualCNN.out_dim) == (1, 128)
    keypoints = out_left[0, : 2 * KEYPOINTS]
    assert keypoints.abs().max() <= 1.0
    assert not torch.allclose(out_left[0, :KEYPOINTS], out_right[0, :KEYPOINTS], atol=1e-3)  # x moves
    with pytest.raises(AssertionError, match="image must be"):
        enc(torch.zeros(1, 1, 32, 32))


def test_visual_encoders_by_name_and_norm():
    assert isinstance(build_visual_encoder("resnet18"), VisualEncoder)
    assert isinstance(build_visual_encoder("small_cnn"), SmallVisualCNN)
    grouped_encoder = build_visual_encoder("resnet18", norm="group")
    grouped = grouped_encoder.backbone
    assert isinstance(grouped.bn1, torch.nn.GroupNorm) and grouped.bn1.num_groups == 4  # 64 channels / 16
    assert grouped_encoder(torch.rand(2, 3, 32, 32)).shape == (2, 512)  # and it runs
    assert isinstance(build_visual_encoder("resnet18").backbone.bn1, torch.nn.BatchNorm2d)
    assert group_norm(8).num_groups == 1 and group_norm(512).num_groups == 32
    with pytest.raises(ConfigError, match="model.visual_pretrained is set but model.visual_encoder='small_cnn'"):
        build_visual_encoder("small_cnn", pretrained="weights.pth")
    with pytest.raises(ConfigError, match="model.visual_encoder='vit': expected 'resnet18' or 'small_cnn'"):
        build_visual_encoder("vit")


def test_the_tactile_stems_take_any_reading_and_keep_a_small_sensors_resolution():
    """A 1x32x32 pressure map and the 3x10x14 field keep a stride-1 stem; an optical sensor's
    3x96x128 image gets the 7x7 stride-2 stem and the max-pool."""
    from wam.nn.encoders import build_tactile_encoder

    for shape, stride in (((1, 32, 32), 1), ((3, 10, 14), 1), ((3, 96, 128), 2)):
        for name in ("resnet18", "small_cnn"):
            encoder = build_tactile_encoder(name, shape).eval()
            with torch.no_grad():
                out = encoder(torch.randn(2, *shape))
            assert out.shape == (2, encoder.out_dim)
        resnet = build_tactile_encoder("resnet18", shape)
        assert resnet.backbone.conv1.in_channels == shape[0] and resnet.backbone.conv1.stride == (stride, stride)
        assert isinstance(resnet.backbone.maxpool, torch.nn.Identity) == (stride == 1)
