"""The inference graph rewrites: ReLU fused into the convolution before it, with the outputs unchanged."""

import copy

import pytest
import torch
from torch import nn

from baselines.vdn import fusion
from baselines.vdn.configs import get_config
from baselines.vdn.fusion import ConvReLU, fold_batchnorm, fuse_conv_relu
from baselines.vdn.method import _Body
from baselines.vdn.model import VDN


def folded_body(name="vdn_r18_256"):
    torch.manual_seed(0)
    vdn = VDN.from_config(get_config(name)).eval()
    return fold_batchnorm(_Body(vdn.backbone, vdn.deconv))


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_fused_body_matches_the_folded_body(dtype):
    plain = folded_body().to(dtype=dtype, memory_format=torch.channels_last)
    fused = fuse_conv_relu(copy.deepcopy(plain))
    # ResNet-18: the stem, the first convolution of each of the 8 blocks, the 3 deconvolutions.
    assert sum(isinstance(m, ConvReLU) for m in fused.modules()) == 12
    x = torch.randn(2, 3, 64, 64).to(dtype=dtype, memory_format=torch.channels_last)
    with torch.inference_mode():
        a, b = plain(x).float(), fused(x).float()
    assert (a - b).abs().max() <= (1e-5 if dtype == torch.float32 else 2e-2) * a.abs().max()


@pytest.mark.parametrize("name, fused_pairs", [("vdn_r34_384", 20), ("vdn_r50_384", 36), ("vdn_res2net50_384", 68)])
def test_every_backbone_fuses_each_conv_relu_and_keeps_its_output(name, fused_pairs):
    plain = folded_body(name)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in plain.modules())
    fused = fuse_conv_relu(copy.deepcopy(plain))
    assert sum(isinstance(m, ConvReLU) for m in fused.modules()) == fused_pairs
    x = torch.randn(1, 3, 64, 64)
    with torch.inference_mode():
        a, b = plain(x), fused(x)
    assert (a - b).abs().max() <= 1e-5 * a.abs().max()


def test_conv_relu_falls_back_to_the_plain_pair(monkeypatch):
    torch.manual_seed(0)
    conv = nn.ConvTranspose2d(4, 3, 4, 2, 1)
    x = torch.randn(1, 4, 5, 5)
    with torch.inference_mode():
        fused = ConvReLU(conv)(x)
        monkeypatch.setattr(fusion, "ONEDNN_POINTWISE", False)
        plain = ConvReLU(conv)(x)
        assert torch.allclose(plain, torch.relu(conv(x)), atol=1e-6)
        assert torch.allclose(fused, torch.relu(conv(x)), atol=1e-5)


def test_bf16_runs_unfused_where_onednn_has_no_bf16_convolution(monkeypatch):
    """On a CPU without AVX-512 (BW/VL/DQ) or AVX-NE-CONVERT the fused bf16 op raises; the pair runs instead."""
    torch.manual_seed(0)
    conv = nn.Conv2d(4, 3, 3, padding=1).to(torch.bfloat16)
    x = torch.randn(1, 4, 6, 6, dtype=torch.bfloat16)
    monkeypatch.setattr(fusion, "ONEDNN_BF16", False)
    with torch.inference_mode():
        assert torch.equal(ConvReLU(conv)(x), torch.relu(conv(x)))


class _Shared(nn.Module):
    """A convolution whose output feeds both a ReLU and a sum: the ReLU must not swallow it."""

    def __init__(self):
        super().__init__()
        self.conv, self.relu = nn.Conv2d(3, 3, 3, padding=1), nn.ReLU()

    def forward(self, x):
        y = self.conv(x)
        return self.relu(y) + y


class _Reflected(nn.Module):
    """A convolution padded by reflection, which oneDNN's fused op does not do."""

    def __init__(self):
        super().__init__()
        self.conv, self.relu = nn.Conv2d(3, 3, 3, padding=1, padding_mode="reflect"), nn.ReLU()

    def forward(self, x):
        return self.relu(self.conv(x))


@pytest.mark.parametrize("module_class", [_Shared, _Reflected])
def test_a_convolution_the_fused_op_cannot_replace_is_left_alone(module_class):
    module = module_class().eval()
    fused = fuse_conv_relu(torch.fx.symbolic_trace(module))
    assert not any(isinstance(m, ConvReLU) for m in fused.modules())
    x = torch.randn(1, 3, 8, 8)
    assert torch.equal(fused(x), module(x))


def test_conv_relu_runs_the_plain_pair_where_autograd_records():
    torch.manual_seed(0)
    conv = nn.Conv2d(3, 4, 3, padding=1)
    ConvReLU(conv)(torch.randn(1, 3, 8, 8)).sum().backward()
    assert conv.weight.grad is not None
