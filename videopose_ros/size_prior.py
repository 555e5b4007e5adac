"""A starting point for the box-scale depth head, measured from the training data: per class, the
median of Tz · sqrt(w h) / f over the annotated objects (the object's apparent size at 1 m). The
head then starts from Tz = f · s_c / sqrt(w h) and learns only the corrections, instead of first
finding 21 constants through its class-specific last layer (like anchor statistics in a detector).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from videopose_ros.data.ycb_video import load_boxes, load_meta, read_image_set
from videopose_ros.model import VideoPose
from videopose_ros.model.heads import BOX_SCALE_MIN_SIDE, BOX_SCALE_SIZE


def apparent_sizes(root: str | Path, split: str, classes: Sequence[str], every: int = 3) -> dict[int, float]:
    """Class id -> median Tz · sqrt(w h) / f (metres) over every ``every``-th frame of ``split``."""
    samples: dict[int, list[float]] = defaultdict(list)
    for frame_id in read_image_set(root, split)[::every]:
        meta, boxes = load_meta(root, frame_id), load_boxes(root, frame_id)
        K = meta["intrinsic_matrix"]
        focal = float(np.sqrt(K[0, 0] * K[1, 1]))
        for class_id, pose in zip(meta["cls_indexes"], meta["poses"], strict=True):
            box = boxes.get(classes[int(class_id) - 1])
            if box is None:
                continue
            side = np.sqrt(max((box[2] - box[0] + 1) * (box[3] - box[1] + 1), BOX_SCALE_MIN_SIDE**2))
            samples[int(class_id)].append(float(pose[2, 3]) * side / focal)
    return {c: float(np.median(v)) for c, v in samples.items() if v}


def set_box_scale_prior(model: VideoPose, sizes: dict[int, float]) -> None:
    """Start the Tz layer of a box-scale model at the measured sizes (classes not seen keep 0)."""
    if model.config.tz != "box_scale":
        raise ValueError(f"a size prior needs tz: box_scale, the model has tz: {model.config.tz}")
    layer = model.heads.trans_z
    with torch.no_grad():
        layer.weight.zero_()
        for class_id, size in sizes.items():
            layer.bias[class_id - 1] = float(np.log(size / BOX_SCALE_SIZE))
