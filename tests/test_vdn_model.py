"""VDN backbones and model: torchvision key names and shapes, output shapes for every config."""

import json
from pathlib import Path

import pytest
import torch

from baselines.vdn.backbones import build_backbone, load_pretrained, res2net50_26w_4s, resnet18, resnet34, resnet50
from baselines.vdn.configs import CONFIGS, VDNConfig, get_config
from baselines.vdn.model import VDN

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "resnet_state_dict_keys.json").read_text())



pytestmark = pytest.mark.usefixtures("one_thread")

@pytest.mark.parametrize("name,factory", [("resnet18", resnet18), ("resnet34", resnet34), ("resnet50", resnet50)])
def test_resnet_state_dict_matches_torchvision(name, factory):
    state = factory().state_dict()
    assert [[k, list(v.shape)] for k, v in state.items()] == FIXTURE[name]


def test_fixture_counts():
    # 122 / 218 / 320 entries with BN's num_batches_tracked; torchvision's ImageNet files (saved without it) hold
    # 102 / 182 / 267.
    counts = {k: len(FIXTURE[k]) for k in ("resnet18", "resnet34", "resnet50")}
    tracked = {k: sum(n.endswith("num_batches_tracked") for n, _ in FIXTURE[k]) for k in counts}
    assert counts == {"resnet18": 122, "resnet34": 218, "resnet50": 320}
    assert {k: counts[k] - tracked[k] for k in counts} == {"resnet18": 102, "resnet34": 182, "resnet50": 267}


def test_parameter_counts_match_published_models():
    counts = {f.__name__: sum(p.numel() for p in f().parameters())
              for f in (resnet18, resnet34, resnet50, res2net50_26w_4s)}
    assert counts == {"resnet18": 11_689_512, "resnet34": 21_797_672, "resnet50": 25_557_032,
                      "res2net50_26w_4s": 25_699_120}


def test_res2net_names_follow_the_official_release():
    keys = res2net50_26w_4s().state_dict()
    assert tuple(keys["layer1.0.convs.2.weight"].shape) == (26, 26, 3, 3)
    assert tuple(keys["layer1.0.conv1.weight"].shape) == (104, 64, 1, 1)
    assert "layer4.2.bns.0.running_var" in keys and "layer1.0.downsample.0.weight" in keys


def test_pretrained_file_without_num_batches_tracked_loads(tmp_path):
    source = resnet18()
    torch.nn.init.constant_(source.layer3[1].conv2.weight, 0.5)
    state = {k: v for k, v in source.state_dict().items() if not k.endswith("num_batches_tracked")}
    torch.save(state, tmp_path / "resnet18.pth")
    backbone = build_backbone("resnet18")
    load_pretrained(backbone, tmp_path / "resnet18.pth")
    assert torch.equal(backbone.layer3[1].conv2.weight, source.layer3[1].conv2.weight)


def test_pretrained_file_of_another_backbone_fails(tmp_path):
    torch.save(resnet34().state_dict(), tmp_path / "resnet34.pth")
    with pytest.raises(ValueError, match="not an ImageNet state dict"):
        load_pretrained(build_backbone("resnet18"), tmp_path / "resnet34.pth")


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_output_shapes_for_every_config(name):
    config = get_config(name)
    model = VDN.from_config(config).eval()
    with torch.inference_mode():
        heatmap, scalar = model(torch.randn(2, 3, 64, 64))
    assert heatmap.shape == (2, 1, 16, 16) and scalar.shape == (2, 2, 16, 16)
    assert scalar.abs().max() <= 1
    assert config.heatmap_size * 4 == config.input_size


def test_paper_config_is_table_one():
    c = get_config("vdn_r18_384")
    assert (c.input_size, c.heatmap_size, c.batch_size, c.epochs, c.lr, c.deconv_filters) == (384, 96, 8, 200, 1e-3, 256)


def test_config_round_trip():
    c = get_config("vdn_r18_256")
    assert VDNConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="unknown fields"):
        VDNConfig.from_dict({**c.to_dict(), "colour": 1})


def test_preprocess_is_bgr_to_normalised_rgb():
    model = VDN("resnet18", deconv_filters=8)
    patch = torch.zeros(1, 4, 4, 3, dtype=torch.uint8)
    patch[..., 0] = 255  # blue in BGR
    x = model.preprocess(patch)
    assert x.shape == (1, 3, 4, 4)
    assert torch.allclose(x[0, 2], torch.full((4, 4), (1 - 0.406) / 0.225))
    assert torch.allclose(x[0, 0], torch.full((4, 4), -0.485 / 0.229))
