"""Depth and semantic-label decoders (3 conv layers each) on the fused stride-8 features."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

#: Output stride of both decoders; their maps are upsampled bilinearly to the input size.
DECODER_STRIDE = 8


class FeatureFusion(nn.Module):
    """PoseCNN's embedding: 1x1 projections of conv4_3 and conv5_3, the latter upsampled 2x, summed."""

    def __init__(self, conv4_channels: int, conv5_channels: int, out_channels: int) -> None:
        super().__init__()
        self.from_conv4 = nn.Conv2d(conv4_channels, out_channels, 1)
        self.from_conv5 = nn.Conv2d(conv5_channels, out_channels, 1)

    def forward(self, conv4: torch.Tensor, conv5: torch.Tensor) -> torch.Tensor:
        up = F.interpolate(self.from_conv5(conv5), size=conv4.shape[-2:], mode="bilinear", align_corners=False)
        return torch.relu(self.from_conv4(conv4) + up)


class Decoder(nn.Module):
    """conv3x3 - ReLU - conv3x3 - ReLU (the penultimate features) - conv1x1 to the output channels."""

    def __init__(self, in_channels: int, hidden: int, out_channels: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, hidden, 3, padding=1)
        self.conv2 = nn.Conv2d(hidden, hidden, 3, padding=1)
        self.out = nn.Conv2d(hidden, out_channels, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(output at stride 8, penultimate features at stride 8)."""
        hidden = torch.relu(self.conv2(torch.relu(self.conv1(x))))
        return self.out(hidden), hidden


class DepthDecoder(Decoder):
    """Depth in metres, positive (softplus), at stride 8."""

    def __init__(self, in_channels: int, hidden: int) -> None:
        super().__init__(in_channels, hidden, 1)
        nn.init.constant_(self.out.bias, 0.5413)  # softplus(0.5413) = 1 m, a sensible starting depth

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raw, hidden = super().forward(x)
        return F.softplus(raw), hidden


class LabelDecoder(Decoder):
    """Per-pixel logits over background + the object classes, at stride 8."""

    def __init__(self, in_channels: int, hidden: int, num_classes: int) -> None:
        super().__init__(in_channels, hidden, num_classes + 1)


def upsample_to(x: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Bilinear upsampling of decoder maps to the input size."""
    return F.interpolate(x, size=(height, width), mode="bilinear", align_corners=False)
