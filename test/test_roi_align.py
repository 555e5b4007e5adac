"""ROI Align against a direct, loop-by-loop bilinear-sampling reference written here."""

from __future__ import annotations

import math

import pytest
import torch

from videopose_ros.model.roi_align import roi_align


def _bilinear(fmap: torch.Tensor, y: float, x: float) -> torch.Tensor:
    """torchvision's rule for one sample of a (C, H, W) map: zero beyond one pixel outside,
    clamped to the border within it."""
    _, height, width = fmap.shape
    if y < -1.0 or y > height or x < -1.0 or x > width:
        return torch.zeros(fmap.shape[0], dtype=fmap.dtype)
    y, x = max(y, 0.0), max(x, 0.0)
    y0, x0 = math.floor(y), math.floor(x)
    if y0 >= height - 1:
        y0 = y1 = height - 1
        y = float(y0)
    else:
        y1 = y0 + 1
    if x0 >= width - 1:
        x0 = x1 = width - 1
        x = float(x0)
    else:
        x1 = x0 + 1
    ly, lx = y - y0, x - x0
    return ((1 - ly) * (1 - lx) * fmap[:, y0, x0] + (1 - ly) * lx * fmap[:, y0, x1]
            + ly * (1 - lx) * fmap[:, y1, x0] + ly * lx * fmap[:, y1, x1])


def _reference(features, boxes, batch_index, size, scale, ratio, aligned):
    out = torch.zeros(len(boxes), features.shape[1], size, size, dtype=features.dtype)
    offset = 0.5 if aligned else 0.0
    for r, (box, b) in enumerate(zip(boxes.tolist(), batch_index.tolist(), strict=True)):
        x1, y1, x2, y2 = (v * scale - offset for v in box)
        w, h = x2 - x1, y2 - y1
        if not aligned:
            w, h = max(w, 1.0), max(h, 1.0)
        bin_w, bin_h = w / size, h / size
        for ph in range(size):
            for pw in range(size):
                acc = torch.zeros(features.shape[1], dtype=features.dtype)
                for iy in range(ratio):
                    for ix in range(ratio):
                        y = y1 + ph * bin_h + (iy + 0.5) * bin_h / ratio
                        x = x1 + pw * bin_w + (ix + 0.5) * bin_w / ratio
                        acc += _bilinear(features[b], y, x)
                out[r, :, ph, pw] = acc / (ratio * ratio)
    return out


BOXES = torch.tensor([
    [3.0, 4.0, 40.0, 30.0],      # inside
    [-12.0, -9.0, 20.0, 14.0],   # leaves the image top-left
    [50.0, 30.0, 90.0, 70.0],    # leaves bottom-right, partly beyond one pixel
    [10.2, 11.7, 10.9, 12.1],    # smaller than a cell
    [0.0, 0.0, 64.0, 48.0],      # the whole image
])


@pytest.mark.parametrize("aligned", [True, False])
@pytest.mark.parametrize(("scale", "ratio", "size"), [(1 / 8, 2, 7), (1 / 4, 1, 3), (1 / 16, 3, 2)])
def test_matches_direct_reference(aligned: bool, scale: float, ratio: int, size: int) -> None:
    torch.manual_seed(0)
    features = torch.randn(2, 3, int(48 * scale), int(64 * scale), dtype=torch.float64)
    batch_index = torch.tensor([0, 1, 1, 0, 1])
    got = roi_align(features, BOXES.double(), batch_index, size, scale, ratio, aligned)
    expected = _reference(features, BOXES.double(), batch_index, size, scale, ratio, aligned)
    torch.testing.assert_close(got, expected, rtol=0, atol=1e-12)


def test_constant_map_pools_to_the_constant_inside_and_zero_far_outside() -> None:
    features = torch.full((1, 1, 6, 8), 3.0)
    inside = roi_align(features, torch.tensor([[8.0, 8.0, 40.0, 30.0]]), torch.tensor([0]), 4, 1 / 8)
    torch.testing.assert_close(inside, torch.full((1, 1, 4, 4), 3.0))
    far = roi_align(features, torch.tensor([[200.0, 200.0, 260.0, 260.0]]), torch.tensor([0]), 4, 1 / 8)
    assert far.abs().max() == 0


def test_gradients_flow_to_the_features() -> None:
    features = torch.randn(1, 2, 6, 8, requires_grad=True)
    roi_align(features, BOXES[:2], torch.tensor([0, 0]), 3, 1 / 8).sum().backward()
    assert features.grad is not None and features.grad.abs().sum() > 0


def test_empty_and_invalid_inputs() -> None:
    features = torch.randn(1, 2, 6, 8)
    assert roi_align(features, torch.zeros(0, 4), torch.zeros(0, dtype=torch.long), 7, 1 / 8).shape == (0, 2, 7, 7)
    with pytest.raises(ValueError, match="sampling_ratio"):
        roi_align(features, BOXES[:1], torch.tensor([0]), 7, 1 / 8, sampling_ratio=0)
