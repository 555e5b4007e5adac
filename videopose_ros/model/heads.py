"""Pose regressors: two disconnected 2-layer FC heads of width 512 (configurable), class-specific.

Translation: a shared hidden layer, then separate last layers for (Δcx, Δcy) (2n outputs) and Tz
(n outputs). Rotation: a hidden layer, then a quaternion per class (4n outputs). The outputs of
each ROI's own class are selected. Δc is predicted in units of the box size; Tz through softplus.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from videopose_ros.geometry import translation_from_center


@dataclass
class PoseOutput:
    quaternion: torch.Tensor  # (R, 4) raw (w, x, y, z); normalise for the rotation
    translation: torch.Tensor  # (R, 3) metres, camera frame
    center: torch.Tensor  # (R, 2) predicted object-centre pixel
    tz: torch.Tensor  # (R,)


def _select(out: torch.Tensor, class_ids: torch.Tensor, size: int) -> torch.Tensor:
    """Rows of per-class outputs (R, n * size) for each ROI's 1-based class -> (R, size)."""
    per_class = out.view(out.shape[0], -1, size)
    return per_class[torch.arange(out.shape[0], device=out.device), class_ids.long() - 1]


class PoseHeads(nn.Module):
    def __init__(self, in_features: int, width: int, num_classes: int) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.trans_hidden = nn.Linear(in_features, width)
        self.trans_xy = nn.Linear(width, 2 * num_classes)
        self.trans_z = nn.Linear(width, num_classes)
        self.rot_hidden = nn.Linear(in_features, width)
        self.rot_out = nn.Linear(width, 4 * num_classes)
        nn.init.zeros_(self.trans_xy.weight)
        nn.init.zeros_(self.trans_xy.bias)
        nn.init.normal_(self.trans_z.weight, std=1e-3)
        nn.init.constant_(self.trans_z.bias, 0.5413)  # softplus -> 1 m
        nn.init.normal_(self.rot_out.weight, std=1e-3)
        with torch.no_grad():
            self.rot_out.bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]).repeat(num_classes))

    def forward(
        self, fused: torch.Tensor, class_ids: torch.Tensor, boxes: torch.Tensor, K: torch.Tensor
    ) -> PoseOutput:
        flat = fused.flatten(1)
        hidden_t = torch.relu(self.trans_hidden(flat))
        hidden_r = torch.relu(self.rot_hidden(flat))
        offset = _select(self.trans_xy(hidden_t), class_ids, 2)
        tz = F.softplus(_select(self.trans_z(hidden_t), class_ids, 1))[:, 0]
        quaternion = _select(self.rot_out(hidden_r), class_ids, 4)
        size = boxes[:, 2:] - boxes[:, :2]
        center = 0.5 * (boxes[:, :2] + boxes[:, 2:]) + offset * size
        return PoseOutput(quaternion, translation_from_center(center, tz, K), center, tz)
