"""VGG-16 feature extractor as PoseCNN uses it: conv1_1 ... conv5_3, taps at conv4_3 (stride 8)
and conv5_3 (stride 16), with a channel multiplier for CPU-sized variants."""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

# Convolutions per VGG-16 stage; a 2x2 max-pool precedes stages 2-5 (the pool after conv5_3 is unused).
_STAGE_DEPTHS = (2, 2, 3, 3, 3)
# ImageNet statistics, which VGG-16 weights (PoseCNN's included) expect.
_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


class VGG16Encoder(nn.Module):
    """Returns (conv4_3, conv5_3) for RGB images in [0, 1], (B, 3, H, W).

    ``norm="batch"`` puts a BatchNorm after every convolution (as torchvision's vgg16_bn): a plain
    VGG-16 trained from scratch, with no ImageNet weights to start from, learns far slower.
    """

    def __init__(self, channels: tuple[int, int, int, int, int], norm: str = "none") -> None:
        super().__init__()
        if norm not in ("none", "batch"):
            raise ValueError(f"encoder norm must be none or batch, got {norm!r}")
        self.channels = channels
        layers: dict[str, nn.Module] = {}
        norms: dict[str, nn.Module] = {}
        in_ch = 3
        for stage, (depth, out_ch) in enumerate(zip(_STAGE_DEPTHS, channels, strict=True), start=1):
            for i in range(1, depth + 1):
                layers[f"conv{stage}_{i}"] = nn.Conv2d(in_ch, out_ch, 3, padding=1)
                norms[f"conv{stage}_{i}"] = nn.BatchNorm2d(out_ch) if norm == "batch" else nn.Identity()
                in_ch = out_ch
        self.convs = nn.ModuleDict(layers)
        self.norms = nn.ModuleDict(norms)
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)
        for conv in self.convs.values():
            nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(conv.bias)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = (images - self.mean) / self.std
        taps = []
        for stage, depth in enumerate(_STAGE_DEPTHS, start=1):
            if stage > 1:
                x = nn.functional.max_pool2d(x, 2)
            for i in range(1, depth + 1):
                name = f"conv{stage}_{i}"
                x = torch.relu(self.norms[name](self.convs[name](x)))
            if stage >= 4:
                taps.append(x)
        return taps[0], taps[1]

    @torch.no_grad()
    def fuse_batchnorm(self) -> None:
        """Fold each BatchNorm (its running statistics) into the convolution before it, for
        inference: the same outputs (to float rounding) with one pass over the data less per layer.
        Training afterwards would no longer normalise by batch statistics."""
        for name, norm in self.norms.items():
            if not isinstance(norm, nn.BatchNorm2d):
                continue
            conv = self.convs[name]
            scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
            conv.weight.mul_(scale[:, None, None, None])
            conv.bias.copy_((conv.bias - norm.running_mean) * scale + norm.bias)
            self.norms[name] = nn.Identity()

    def load_vgg_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        """Load VGG-16 convolution weights given either with this module's names
        (``convs.conv1_1.weight``) or torchvision's / PoseCNN's ``features.N.weight`` numbering
        (plain VGG-16 only: an encoder with BatchNorm has no such weights)."""
        if any(isinstance(n, nn.BatchNorm2d) for n in self.norms.values()):
            raise ValueError("VGG-16 weights load into the plain encoder only (encoder_norm: none)")
        if any(key.startswith("features.") for key in state):
            indices = sorted({int(key.split(".")[1]) for key in state if key.startswith("features.")})
            names = list(self.convs.keys())
            if len(indices) < len(names):
                raise ValueError(f"expected {len(names)} convolutions in the VGG state dict, found {len(indices)}")
            state = {
                f"convs.{name}.{kind}": state[f"features.{index}.{kind}"]
                for name, index in zip(names, indices, strict=False)
                for kind in ("weight", "bias")
            }
        try:
            missing, unexpected = self.load_state_dict(state, strict=False)
        except RuntimeError as exc:  # shape mismatches
            raise ValueError(f"VGG state dict does not fit: {exc}") from exc
        if missing or unexpected:
            raise ValueError(f"VGG state dict does not fit: missing {missing}, unexpected {unexpected}")
