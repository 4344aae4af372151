"""Graph rewrites behind `InferenceVDN`: BatchNorm folded into convolutions, ReLU fused into them on the CPU.

Both act on a `torch.fx` trace of an eval-mode module and keep its outputs: folding is exact up
to rounding, and the fused ReLU is oneDNN's post-op on the very convolution PyTorch runs anyway.
"""

from __future__ import annotations

import torch
import torch.fx as fx
import torch.nn.functional as F
from torch import Tensor, nn
from torch.fx.experimental.optimization import matches_module_pattern, replace_node_module
from torch.nn.utils.fusion import fuse_conv_bn_eval

ONEDNN_POINTWISE = torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_convolution_pointwise") \
    and hasattr(torch.ops.mkldnn, "_convolution_transpose_pointwise")
# oneDNN's bf16 convolutions need AVX-512 (BW, VL, DQ) or AVX-NE-CONVERT; elsewhere bf16 runs unfused.
ONEDNN_BF16 = ONEDNN_POINTWISE and torch.ops.mkldnn._is_mkldnn_bf16_supported()


def fold_batchnorm(module: nn.Module) -> fx.GraphModule:
    """`module` (eval mode) traced with every BatchNorm2d that only follows a Conv2d/ConvTranspose2d folded into it."""
    traced = fx.symbolic_trace(module)
    modules = dict(traced.named_modules())
    for pattern, transpose in (((nn.Conv2d, nn.BatchNorm2d), False), ((nn.ConvTranspose2d, nn.BatchNorm2d), True)):
        for node in list(traced.graph.nodes):
            if matches_module_pattern(pattern, node, modules) and len(node.args[0].users) == 1:
                conv, bn = modules[node.args[0].target], modules[node.target]
                replace_node_module(node.args[0], modules, fuse_conv_bn_eval(conv, bn, transpose=transpose))
                node.replace_all_uses_with(node.args[0])
                traced.graph.erase_node(node)
    traced.graph.lint()
    traced.delete_all_unused_submodules()
    traced.recompile()
    return traced


class ConvReLU(nn.Module):
    """A Conv2d or ConvTranspose2d and the ReLU after it, as one oneDNN call on CPU tensors.

    Eager PyTorch runs that ReLU as a pass of its own over the activation; in bf16 on the 2-core
    AMX machine those passes took about a quarter of the VDN's forward time. oneDNN applies the ReLU
    while it writes the convolution's output (the op PyTorch's Inductor emits for the same pattern),
    with identical results. The op has no backward, so where autograd is recording, on other
    devices, without oneDNN, or for bf16 on a CPU whose oneDNN has no bf16 convolution, it is the
    plain pair: the module is for inference graphs.
    """

    def __init__(self, conv: nn.Conv2d | nn.ConvTranspose2d):
        super().__init__()
        self.conv = conv

    def forward(self, x: Tensor) -> Tensor:
        c = self.conv
        if not (ONEDNN_POINTWISE and x.device.type == "cpu") or torch.is_grad_enabled() \
                or (x.dtype == torch.bfloat16 and not ONEDNN_BF16):
            return F.relu(c(x), inplace=True)
        if isinstance(c, nn.ConvTranspose2d):
            return torch.ops.mkldnn._convolution_transpose_pointwise(
                x, c.weight, c.bias, c.padding, c.output_padding, c.stride, c.dilation, c.groups, "relu", [], "")
        return torch.ops.mkldnn._convolution_pointwise(
            x, c.weight, c.bias, c.padding, c.stride, c.dilation, c.groups, "relu", [], "")


def fuse_conv_relu(traced: fx.GraphModule) -> fx.GraphModule:
    """`traced` with every ReLU module whose input is a zero-padded convolution used only by it merged into a `ConvReLU`."""
    modules = dict(traced.named_modules())
    for node in list(traced.graph.nodes):
        if not (node.op == "call_module" and isinstance(modules[node.target], nn.ReLU)):
            continue
        source = node.args[0]
        conv = modules.get(source.target) if source.op == "call_module" else None
        if not isinstance(conv, (nn.Conv2d, nn.ConvTranspose2d)) or conv.padding_mode != "zeros" \
                or isinstance(conv.padding, str) or len(source.users) != 1:
            continue
        name = source.target.replace(".", "_") + "_relu"
        traced.add_submodule(name, ConvReLU(conv))
        with traced.graph.inserting_after(node):
            fused = traced.graph.call_module(name, source.args)
        node.replace_all_uses_with(fused)
        traced.graph.erase_node(node)
        traced.graph.erase_node(source)
    traced.graph.lint()
    traced.delete_all_unused_submodules()
    traced.recompile()
    return traced
