"""Temporal blocks over per-object ROI features: none (single frame), the paper's simple recurrent
block, and a ConvGRU. Each maps (ROI features, warped memory) to (fused features, new memory)."""

from __future__ import annotations

import torch
from torch import nn


class SingleFrame(nn.Module):
    """The single-frame ablation: the same two-layer encoder, no memory."""

    has_memory = False

    def __init__(self, in_channels: int, memory_channels: int, fused_channels: int) -> None:
        super().__init__()
        self.memory_channels = 0
        self.conv1 = nn.Conv2d(in_channels, memory_channels + fused_channels, 3, padding=1)
        self.conv2 = nn.Conv2d(memory_channels + fused_channels, fused_channels, 3, padding=1)

    def forward(self, x: torch.Tensor, memory: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor | None]:
        return torch.relu(self.conv2(torch.relu(self.conv1(x)))), None


class SimpleRecurrentBlock(nn.Module):
    """The paper's block: [features, warped memory] -> conv - ReLU - conv, output split into the
    new memory (first ``memory_channels``, tanh) and the fused features (the rest, ReLU)."""

    has_memory = True

    def __init__(self, in_channels: int, memory_channels: int, fused_channels: int) -> None:
        super().__init__()
        self.memory_channels = memory_channels
        width = memory_channels + fused_channels
        self.conv1 = nn.Conv2d(in_channels + memory_channels, width, 3, padding=1)
        self.conv2 = nn.Conv2d(width, width, 3, padding=1)

    def forward(self, x: torch.Tensor, memory: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        if memory is None:
            memory = x.new_zeros((x.shape[0], self.memory_channels, *x.shape[2:]))
        out = self.conv2(torch.relu(self.conv1(torch.cat([x, memory], dim=1))))
        new_memory, fused = out.split([self.memory_channels, out.shape[1] - self.memory_channels], dim=1)
        return torch.relu(fused), torch.tanh(new_memory)


class ConvGRUBlock(nn.Module):
    """A convolutional GRU whose hidden state is the memory, then a conv to the fused features."""

    has_memory = True

    def __init__(self, in_channels: int, memory_channels: int, fused_channels: int) -> None:
        super().__init__()
        self.memory_channels = memory_channels
        self.gates = nn.Conv2d(in_channels + memory_channels, 2 * memory_channels, 3, padding=1)
        self.candidate = nn.Conv2d(in_channels + memory_channels, memory_channels, 3, padding=1)
        self.fuse = nn.Conv2d(in_channels + memory_channels, fused_channels, 3, padding=1)

    def forward(self, x: torch.Tensor, memory: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        if memory is None:
            memory = x.new_zeros((x.shape[0], self.memory_channels, *x.shape[2:]))
        update, reset = torch.sigmoid(self.gates(torch.cat([x, memory], dim=1))).chunk(2, dim=1)
        candidate = torch.tanh(self.candidate(torch.cat([x, reset * memory], dim=1)))
        new_memory = (1 - update) * memory + update * candidate
        return torch.relu(self.fuse(torch.cat([x, new_memory], dim=1))), new_memory


TEMPORAL_BLOCKS: dict[str, type[nn.Module]] = {
    "none": SingleFrame,
    "rnn": SimpleRecurrentBlock,
    "convgru": ConvGRUBlock,
}
