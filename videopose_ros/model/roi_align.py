"""ROI Align in plain torch (no torchvision), with torchvision's ``roi_align`` semantics.

Each output bin averages ``sampling_ratio`` x ``sampling_ratio`` bilinear samples. Bilinear
interpolation on a grid is separable, so for every ROI the samples are gathered with two small
interpolation matrices, ``Wy`` (rows) and ``Wx`` (columns): ``out = (Wy @ F) @ Wx^T``. That is
exact, differentiable in the features, and fast for the few ROIs of a frame.

Sampling rules (as torchvision / Detectron2): with ``aligned=True`` box corners are shifted by
-0.5 pixel so that a box [0, W] covers pixel centres exactly; with ``aligned=False`` ROI sizes are
at least 1. A sample more than one pixel outside the map reads 0; a sample within one pixel is
clamped to the border.
"""

from __future__ import annotations

import torch


def _interpolation_weights(coords: torch.Tensor, size: int) -> torch.Tensor:
    """Bilinear weights (R, S, size) of sample positions ``coords`` (R, S) along one axis."""
    outside = (coords < -1.0) | (coords > size)
    c = coords.clamp(min=0.0)
    low = c.floor().clamp(max=size - 1)
    at_end = low >= size - 1
    c = torch.where(at_end, low, c)
    frac = c - low
    high = torch.where(at_end, low, low + 1)
    grid = torch.arange(size, device=coords.device, dtype=coords.dtype)
    weights = (1 - frac)[..., None] * (grid == low[..., None]) + frac[..., None] * (grid == high[..., None])
    return weights * (~outside)[..., None]


def roi_align(
    features: torch.Tensor,
    boxes: torch.Tensor,
    batch_index: torch.Tensor,
    output_size: int | tuple[int, int],
    spatial_scale: float,
    sampling_ratio: int = 2,
    aligned: bool = True,
) -> torch.Tensor:
    """Pool ``features`` (B, C, H, W) over ``boxes`` (R, 4: x1 y1 x2 y2 in input pixels) of images
    ``batch_index`` (R,) into (R, C, out_h, out_w). ``spatial_scale`` maps input pixels to feature
    cells (1/stride). ``sampling_ratio`` must be positive (torchvision's adaptive mode, <= 0,
    gives each ROI its own sample count and is not supported)."""
    if sampling_ratio <= 0:
        raise ValueError(f"sampling_ratio must be positive, got {sampling_ratio}")
    out_h, out_w = (output_size, output_size) if isinstance(output_size, int) else output_size
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(f"boxes must be (R, 4), got {tuple(boxes.shape)}")
    _, channels, height, width = features.shape
    if boxes.shape[0] == 0:
        return features.new_zeros((0, channels, out_h, out_w))
    boxes = boxes.to(features.dtype)
    offset = 0.5 if aligned else 0.0
    x1, y1, x2, y2 = (boxes * spatial_scale - offset).unbind(1)
    roi_w, roi_h = x2 - x1, y2 - y1
    if not aligned:
        roi_w, roi_h = roi_w.clamp(min=1.0), roi_h.clamp(min=1.0)
    like = dict(device=features.device, dtype=features.dtype)
    steps_y = (torch.arange(out_h * sampling_ratio, **like) + 0.5) / sampling_ratio
    steps_x = (torch.arange(out_w * sampling_ratio, **like) + 0.5) / sampling_ratio
    ys = y1[:, None] + steps_y[None, :] * (roi_h / out_h)[:, None]  # (R, out_h * s)
    xs = x1[:, None] + steps_x[None, :] * (roi_w / out_w)[:, None]
    wy = _interpolation_weights(ys, height)  # (R, out_h * s, H)
    wx = _interpolation_weights(xs, width)  # (R, out_w * s, W)
    # two batched matrix products, rows then columns: an einsum over all three is evaluated by some
    # ONNX runtimes as one (i, h, w, j) outer product, 3 GB per ROI for a crop of a 320x240 image
    rows = torch.matmul(wy[:, None], features[batch_index.long()])  # (R, C, out_h * s, W)
    samples = torch.matmul(rows, wx[:, None].transpose(-1, -2))  # (R, C, out_h * s, out_w * s)
    pooled = samples.reshape(-1, channels, out_h, sampling_ratio, out_w, sampling_ratio)
    return pooled.mean(dim=(3, 5))
