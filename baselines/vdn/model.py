"""The VDN network (Sec. III, DESIGN §9): backbone → three 4×4 stride-2 deconvolutions → heatmap and scalar-map heads."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .backbones import build_backbone
from .configs import VDNConfig

# ImageNet statistics (RGB), so torchvision-pretrained backbones see what they were trained on.
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class VDN(nn.Module):
    """Returns (heatmap N×1×h×w, scalar map N×2×h×w in [-1, 1]) at 1/4 of the input resolution."""

    def __init__(self, backbone: str = "resnet18", deconv_filters: int = 256, num_deconv: int = 3):
        super().__init__()
        self.backbone = build_backbone(backbone)
        layers: list[nn.Module] = []
        channels = self.backbone.out_channels
        for _ in range(num_deconv):
            layers += [nn.ConvTranspose2d(channels, deconv_filters, kernel_size=4, stride=2, padding=1, bias=False),
                       nn.BatchNorm2d(deconv_filters), nn.ReLU(inplace=True)]
            channels = deconv_filters
        self.deconv = nn.Sequential(*layers)
        self.heatmap_head = nn.Conv2d(channels, 1, kernel_size=1)
        self.scalar_head = nn.Conv2d(channels, 2, kernel_size=1)
        for m in self.deconv.modules():
            if isinstance(m, nn.ConvTranspose2d):
                nn.init.normal_(m.weight, std=0.001)
        for head in (self.heatmap_head, self.scalar_head):
            nn.init.normal_(head.weight, std=0.001)
            nn.init.zeros_(head.bias)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1) * 255, persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1) * 255, persistent=False)

    @classmethod
    def from_config(cls, config: VDNConfig) -> "VDN":
        return cls(config.backbone, config.deconv_filters, config.num_deconv)

    def preprocess(self, patches_bgr: Tensor) -> Tensor:
        """uint8 BGR batch N×S×S×3 (as the patch protocol makes it) → normalised float RGB N×3×S×S."""
        x = patches_bgr.permute(0, 3, 1, 2).flip(1).float()
        return ((x - self.mean) / self.std).contiguous(memory_format=torch.channels_last)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        features = self.deconv(self.backbone.forward_features(x))
        return self.heatmap_head(features), torch.tanh(self.scalar_head(features))
