"""Box proposals from the label head, box IoU and ground-truth matching, against label maps
whose components are known."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from videopose_ros.inference.proposals import box_iou, label_map, label_proposals, match_to_ground_truth

NUM_CLASSES = 21


def _logits(label: np.ndarray, confidence: np.ndarray | float = 3.0) -> torch.Tensor:
    """Logits whose argmax is ``label``: ``confidence`` for the labelled class, 0 for the rest."""
    logits = np.zeros((NUM_CLASSES + 1, *label.shape), dtype=np.float32)
    np.put_along_axis(logits, label[None].astype(np.int64), np.broadcast_to(confidence, label.shape)[None], axis=0)
    return torch.from_numpy(logits)


def _softmax_top(confidence: float) -> float:
    return math.exp(confidence) / (math.exp(confidence) + NUM_CLASSES)


def test_components_give_pixel_edge_boxes_and_mean_probability_scores() -> None:
    label = np.zeros((60, 80), dtype=np.uint8)
    label[10:20, 5:25] = 3  # 20 x 10 pixels: x 5..24, y 10..19
    label[40:50, 60:70] = 3  # a second component of the same class
    label[30:36, 30:42] = 7
    label[55:57, 2:4] = 9  # 4 pixels: below the minimum area
    confidence = np.full(label.shape, 3.0, dtype=np.float32)
    confidence[30:33, 30:42] = 1.0  # half of class 7's component is less sure
    found = label_proposals(_logits(label, confidence), min_area=10)
    assert sorted((p.class_id, p.area) for p in found) == [(3, 100), (3, 200), (7, 72)]
    by_area = {p.area: p for p in found}
    np.testing.assert_allclose(by_area[200].box, [4.5, 9.5, 24.5, 19.5])
    np.testing.assert_allclose(by_area[100].box, [59.5, 39.5, 69.5, 49.5])
    assert by_area[200].score == pytest.approx(_softmax_top(3.0), rel=1e-5)
    assert by_area[72].score == pytest.approx(0.5 * (_softmax_top(3.0) + _softmax_top(1.0)), rel=1e-5)
    assert [p.score for p in found] == sorted((p.score for p in found), reverse=True)


def test_diagonal_pixels_are_one_component_and_max_per_class_keeps_the_best() -> None:
    label = np.zeros((20, 20), dtype=np.uint8)
    for i in range(6):
        label[2 + i, 2 + i] = 4  # an 8-connected diagonal line
    label[15:19, 15:19] = 4
    confidence = np.full(label.shape, 2.0, dtype=np.float32)
    confidence[15:19, 15:19] = 4.0
    found = label_proposals(_logits(label, confidence), min_area=1)
    assert sorted(p.area for p in found) == [6, 16]
    best = label_proposals(_logits(label, confidence), min_area=1, max_per_class=1)
    assert len(best) == 1 and best[0].area == 16


def _reference_proposals(logits: torch.Tensor, min_area: int) -> list[tuple[int, int, tuple, float]]:
    """The definition, computed the direct way: the softmax everywhere, every class's components
    over the whole image."""
    probabilities = torch.softmax(logits, dim=0).numpy()
    labels = logits.numpy().argmax(axis=0)
    out = []
    for class_id in range(1, logits.shape[0]):
        count, components, stats, _ = cv2.connectedComponentsWithStats((labels == class_id).astype(np.uint8),
                                                                       connectivity=8)
        for index in range(1, count):
            x, y, w, h, area = (int(v) for v in stats[index])
            if area >= min_area:
                box = (x - 0.5, y - 0.5, x + w - 0.5, y + h - 0.5)
                out.append((class_id, area, box, float(probabilities[class_id][components == index].mean())))
    return sorted(out)


@pytest.mark.parametrize("channels_last", [False, True])
def test_proposals_agree_with_the_direct_computation_on_noisy_maps(channels_last: bool) -> None:
    generator = torch.Generator().manual_seed(11)
    # smooth blobs of a few classes over a noisy background: many components, some tiny
    logits = torch.nn.functional.interpolate(torch.randn(1, NUM_CLASSES + 1, 15, 20, generator=generator) * 3,
                                             size=(120, 160), mode="bilinear")[0]
    logits += 0.7 * torch.randn(logits.shape, generator=generator)
    if channels_last:  # as the exported backends hand the maps over
        logits = logits.permute(1, 2, 0).contiguous().permute(2, 0, 1)
    expected = _reference_proposals(logits, min_area=5)
    found = sorted((p.class_id, p.area, tuple(p.box), p.score) for p in label_proposals(logits, min_area=5))
    assert len(expected) > 20 and len({e[0] for e in expected}) > 5
    assert [f[:3] for f in found] == [e[:3] for e in expected]
    np.testing.assert_allclose([f[3] for f in found], [e[3] for e in expected], rtol=1e-5)


def test_background_only_gives_no_proposal_and_bad_shapes_are_refused() -> None:
    assert label_proposals(_logits(np.zeros((8, 8), dtype=np.uint8))) == []
    with pytest.raises(ValueError, match="C \\+ 1, H, W"):
        label_proposals(torch.zeros(22, 8))


def test_box_iou_matches_hand_computed_areas() -> None:
    a = np.array([[0.0, 0.0, 10.0, 10.0]])
    b = np.array([[5.0, 5.0, 15.0, 15.0], [20.0, 20.0, 30.0, 30.0], [0.0, 0.0, 10.0, 10.0]])
    np.testing.assert_allclose(box_iou(a, b), [[25.0 / 175.0, 0.0, 1.0]])


def test_matching_is_by_class_and_best_iou_each_estimate_used_once() -> None:
    gt_ids = np.array([3, 3, 5])
    gt_boxes = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [0, 20, 10, 30]], dtype=float)
    est_ids = np.array([3, 5, 3])
    est_boxes = np.array([[21, 0, 31, 10], [40, 40, 50, 50], [1, 0, 11, 10]], dtype=float)
    # class 5's estimate does not overlap its object: a miss; the two class-3 estimates pair up
    assert match_to_ground_truth(gt_ids, gt_boxes, est_ids, est_boxes) == [2, 0, None]
    # a class-5 box exactly on a class-3 object is not a match for it
    assert match_to_ground_truth(np.array([3]), gt_boxes[:1], np.array([5]), gt_boxes[:1]) == [None]
    assert match_to_ground_truth(gt_ids, gt_boxes, np.zeros(0), np.zeros((0, 4))) == [None, None, None]


def test_label_map_is_the_argmax_over_classes_first_class_on_ties() -> None:
    logits = torch.randn(22, 48, 64, generator=torch.Generator().manual_seed(4))
    logits[:, :4, :4] = 0.0  # every class tied: argmax takes the first, background
    logits[3, 5, 5] = logits[7, 5, 5] = 50.0  # a two-way tie: class 3
    labels = label_map(logits)
    assert labels.dtype == np.int64
    np.testing.assert_array_equal(labels, logits.numpy().argmax(axis=0))
    assert labels[0, 0] == 0 and labels[5, 5] == 3


@settings(max_examples=40, deadline=None)
@given(arrays(np.float32, st.tuples(st.integers(1, 6), st.integers(1, 9), st.integers(1, 9)),
              elements=st.integers(-2, 2).map(float)))
def test_label_map_is_numpys_argmax_on_maps_full_of_ties(logits: np.ndarray) -> None:
    """Few distinct values, so most pixels tie between classes: numpy's argmax (first on ties)
    is the reference, for arrays and tensors alike."""
    expected = logits.argmax(axis=0)
    np.testing.assert_array_equal(label_map(logits), expected)
    np.testing.assert_array_equal(label_map(torch.from_numpy(logits)), expected)


def test_touching_objects_of_different_classes_are_separate_proposals() -> None:
    """Two objects that touch (a shared edge, even overlapping boxes) but differ in class give one
    proposal each, with each box around its own pixels only."""
    label = np.zeros((40, 40), dtype=np.uint8)
    label[10:30, 5:20] = 2
    label[15:25, 20:35] = 11  # shares the column edge x = 19 | 20 with class 2
    found = label_proposals(_logits(label), min_area=10)
    assert sorted((p.class_id, p.area) for p in found) == [(2, 300), (11, 150)]
    boxes = {p.class_id: p.box for p in found}
    np.testing.assert_allclose(boxes[2], [4.5, 9.5, 19.5, 29.5])
    np.testing.assert_allclose(boxes[11], [19.5, 14.5, 34.5, 24.5])
