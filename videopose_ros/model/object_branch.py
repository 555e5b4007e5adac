"""The object-resolution branch: each object's own pixels, cropped from the input image.

The paper pools conv5 (stride 16) and the depth features (stride 8) over each box; a 30-pixel
object of a 320x240 input then covers about 2x2 conv5 cells, and the 7x7 ROI grid only
interpolates a few numbers per channel. This branch instead cuts a square S x S crop around each
box straight from the input image (ROI Align at stride 1, the box's longer side grown by
``context``, so that the aspect ratio survives) and runs a small CNN on it. Its three stride-2
blocks bring S down to the ROI grid (S = 8 x roi_size), so its features join the paper's pooled
features cell for cell in the temporal block.
"""

from __future__ import annotations

import torch
from torch import nn

from videopose_ros.model.roi_align import roi_align

BRANCH_STRIDE = 8  # three stride-2 blocks


def square_boxes(boxes: torch.Tensor, context: float) -> torch.Tensor:
    """Squares (R, 4) centred on ``boxes`` (R, 4 x1 y1 x2 y2), side = longer side x ``context``."""
    centre = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    half = 0.5 * context * (boxes[:, 2:] - boxes[:, :2]).amax(dim=1, keepdim=True)
    return torch.cat([centre - half, centre + half], dim=1)


def _block(c_in: int, c_out: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
    )


class ObjectBranch(nn.Module):
    """Image crops (R, 3, S, S) of each ROI -> features (R, channels, S/8, S/8)."""

    def __init__(self, crop_size: int, channels: int, context: float = 1.2) -> None:
        super().__init__()
        if crop_size % BRANCH_STRIDE:
            raise ValueError(f"object crop size must be a multiple of {BRANCH_STRIDE}, got {crop_size}")
        self.crop_size, self.context = crop_size, context
        widths = (max(8, channels // 4), max(8, channels // 2), channels)
        self.blocks = nn.Sequential(
            _block(3, widths[0], 2), _block(widths[0], widths[1], 2), _block(widths[1], widths[2], 2),
            _block(widths[2], channels, 1),
        )

    def crops(self, images: torch.Tensor, boxes: torch.Tensor, batch_index: torch.Tensor) -> torch.Tensor:
        """Square crops (R, 3, S, S) of ``images`` (B, 3, H, W) around ``boxes`` (input pixel
        coordinates, pixel centres at integers, as ``Rois``)."""
        edges = square_boxes(boxes, self.context) + 0.5
        return roi_align(images, edges, batch_index, self.crop_size, spatial_scale=1.0, sampling_ratio=1)

    def forward(self, images: torch.Tensor, boxes: torch.Tensor, batch_index: torch.Tensor) -> torch.Tensor:
        # centred on mid-grey so that the first layer starts near zero mean
        return self.blocks(self.crops(images, boxes, batch_index) - 0.5)
