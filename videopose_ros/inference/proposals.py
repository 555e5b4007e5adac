"""Object boxes from the network's own label head, so that it runs without an external detector.

Per class, the connected components (8-connected) of the predicted segmentation (argmax over the
classes) that cover at least ``min_area`` pixels each give a box and a score, the mean
probability of that class over the component's pixels. Boxes use the model's pixel-edge
convention: a component over pixels x1..x2 gives [x1 - 0.5, x2 + 0.5].
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from scipy import ndimage

from videopose_ros.inference.frames import DEFAULT_MIN_AREA


@dataclass(frozen=True)
class Proposal:
    class_id: int  # 1-based
    box: np.ndarray  # (4,) x1 y1 x2 y2, pixel edges
    score: float  # mean class probability over the component, in [0, 1]
    area: int  # pixels


def _as_logits(label_logits: torch.Tensor | np.ndarray) -> np.ndarray:
    """The logits as a C-contiguous float32 array (C + 1, H, W): one class's plane is then one
    block of memory, which the per-class passes below read."""
    if isinstance(label_logits, torch.Tensor):
        label_logits = label_logits.detach().float().cpu().numpy()
    logits = np.ascontiguousarray(label_logits, dtype=np.float32)
    if logits.ndim != 3:
        raise ValueError(f"label logits must be (C + 1, H, W), got shape {logits.shape}")
    return logits


def label_map(label_logits: torch.Tensor | np.ndarray) -> np.ndarray:
    """The predicted segmentation (H, W) int64: the argmax over the classes of logits (C + 1, H, W),
    the first class on ties. One running maximum over the class planes: at 320x240 with 22
    classes 0.9 ms on the AMX Xeon of ``docs/results/amx_object/``, against 4.6 ms for numpy's
    ``argmax(axis=0)`` (which walks the classes with a stride of a plane), and no torch thread
    pool to share the cores with."""
    logits = _as_logits(label_logits)
    best = logits[0].copy()
    labels = np.zeros(best.shape, dtype=np.int64)
    for class_id in range(1, logits.shape[0]):
        higher = logits[class_id] > best  # strictly: a tie keeps the earlier class
        labels[higher] = class_id
        np.maximum(best, logits[class_id], out=best)
    return labels


def label_proposals(
    label_logits: torch.Tensor | np.ndarray, min_area: int = DEFAULT_MIN_AREA, max_per_class: int | None = None,
    labels: np.ndarray | None = None,
) -> list[Proposal]:
    """Proposals from one frame's label logits (C + 1, H, W), background = channel 0, best first.

    ``max_per_class`` keeps only the best-scoring components of each class (YCB-Video shows each
    class at most once per frame, so 1 suits it); None keeps all. ``labels`` is
    ``label_map(label_logits)`` where the caller has it already.

    Only what a proposal needs is computed: classes with fewer than ``min_area`` pixels in all
    are skipped, components are searched within each class's bounding rectangle, and the softmax
    is taken at the pixels of kept components only. There the component's class holds the largest
    logit, so its probability is 1 / sum_k exp(logit_k - logit_class), which cannot overflow.
    """
    logits = _as_logits(label_logits)
    labels = label_map(logits) if labels is None else labels
    areas = np.bincount(labels.ravel(), minlength=logits.shape[0])
    rectangles = ndimage.find_objects(labels)  # each class's bounding rectangle, in one pass over the map
    found: list[Proposal] = []
    for class_id in np.flatnonzero(areas >= max(min_area, 1)):
        if class_id == 0:
            continue
        rows, cols = rectangles[class_id - 1]
        y0, x0 = rows.start, cols.start
        count, components, stats, _ = cv2.connectedComponentsWithStats(
            (labels[rows, cols] == class_id).astype(np.uint8), connectivity=8
        )
        mine: list[Proposal] = []
        for index in range(1, count):
            x, y, w, h, area = (int(v) for v in stats[index])
            if area < min_area:
                continue
            ys, xs = np.nonzero(components == index)
            own = logits[:, ys + y0, xs + x0]  # (C + 1, pixels)
            score = float(np.mean(1.0 / np.exp(own - own[class_id]).sum(axis=0)))
            box = np.array([x0 + x - 0.5, y0 + y - 0.5, x0 + x + w - 0.5, y0 + y + h - 0.5])
            mine.append(Proposal(int(class_id), box, score, area))
        mine.sort(key=lambda p: -p.score)
        found += mine[:max_per_class] if max_per_class is not None else mine
    found.sort(key=lambda p: -p.score)
    return found


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union (N, M) of continuous boxes a (N, 4) and b (M, 4), x1 y1 x2 y2."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(hi - lo, 0, None).prod(-1)
    area_a = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(-1)
    area_b = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(-1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def match_to_ground_truth(
    gt_class_ids: np.ndarray, gt_boxes: np.ndarray, class_ids: np.ndarray, boxes: np.ndarray, min_iou: float = 0.0
) -> list[int | None]:
    """For each ground-truth object, the index of the estimate of its class with the best IoU
    (above ``min_iou``), each estimate used at most once, best pairs first; None = a miss."""
    gt_class_ids, class_ids = np.asarray(gt_class_ids), np.asarray(class_ids)
    result: list[int | None] = [None] * len(gt_class_ids)
    if len(gt_class_ids) == 0 or len(class_ids) == 0:
        return result
    iou = box_iou(gt_boxes, boxes)
    iou[gt_class_ids[:, None] != class_ids[None, :]] = -1.0
    taken: set[int] = set()
    for flat in np.argsort(-iou, axis=None):
        g, e = divmod(int(flat), iou.shape[1])
        if iou[g, e] <= min_iou:
            break
        if result[g] is None and e not in taken:
            result[g] = e
            taken.add(e)
    return result
