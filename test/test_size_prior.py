"""The box-scale size prior: measured from the annotations, and the head starts from it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from videopose_ros.data.ycb_video import load_classes, load_frame, read_image_set
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.size_prior import apparent_sizes, set_box_scale_prior

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32, tz="box_scale")


def test_sizes_are_the_median_apparent_size_per_class(synthetic_root: Path) -> None:
    classes = load_classes(synthetic_root)
    sizes = apparent_sizes(synthetic_root, "train", classes, every=1)
    by_class: dict[int, list[float]] = {}
    for frame_id in read_image_set(synthetic_root, "train"):
        frame = load_frame(synthetic_root, frame_id, classes)
        for c, box, pose in zip(frame.class_ids, frame.boxes, frame.poses, strict=True):
            w, h = box[2] - box[0] + 1, box[3] - box[1] + 1
            side = max(np.sqrt(w * h), 16.0)
            by_class.setdefault(int(c), []).append(pose[2, 3] * side / np.sqrt(frame.K[0, 0] * frame.K[1, 1]))
    assert sizes == pytest.approx({c: float(np.median(v)) for c, v in by_class.items()})
    assert all(0.02 < s < 0.5 for s in sizes.values())  # object sizes of 2 to 50 cm


def test_the_head_starts_from_the_prior_and_other_tz_modes_are_refused() -> None:
    torch.manual_seed(0)
    model = VideoPose(TINY)
    set_box_scale_prior(model, {3: 0.2})
    K = torch.tensor([[[400.0, 0, 64], [0, 400.0, 48], [0, 0, 1]]])
    boxes = torch.tensor([[10.0, 10.0, 50.0, 50.0]])  # 40 x 40 px
    out = model.heads(torch.randn(1, TINY.fused_channels, 7, 7), torch.tensor([3]), boxes, K)
    torch.testing.assert_close(out.tz, torch.tensor([400.0 * 0.2 / 40.0]))
    with pytest.raises(ValueError, match="tz: box_scale"):
        set_box_scale_prior(VideoPose(dataclasses.replace(TINY, tz="absolute")), {3: 0.2})
