"""``videopose eval``: a dataset split run as video and scored as the YCB-Video toolbox does.

Every sequence that the split names is streamed frame by frame through the model (``encode`` and
``temporal_step``, memory carried per track and warped with the camera poses of ``meta.mat``);
the split's frames are scored with ADD and ADD-S. ROIs are the ground-truth boxes of ``box.txt``
(``boxes="gt"``) or the label head's proposals (``boxes="predicted"``), matched to the ground
truth by class and best IoU; a ground-truth object without an estimate is a miss.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from videopose_ros.data.ycb_video import Frame, list_frames, load_classes, load_frame, load_model_points, read_image_set
from videopose_ros.geometry import quat_to_matrix, scale_intrinsics, scale_pixels
from videopose_ros.metrics import ResultsTable, add, adds
from videopose_ros.model import Rois, VideoPose
from videopose_ros.proposals import DEFAULT_MIN_AREA, box_iou, label_proposals, match_to_ground_truth
from videopose_ros.tracks import TrackMemory

BOX_MODES = ("gt", "predicted")


@dataclass
class LabelIoU:
    """Per-class intersection and union of the predicted and true label maps, summed over frames."""

    intersection: dict[int, int] = field(default_factory=lambda: defaultdict(int))
    union: dict[int, int] = field(default_factory=lambda: defaultdict(int))

    def add(self, predicted: np.ndarray, truth: np.ndarray) -> None:
        for class_id in np.union1d(np.unique(predicted), np.unique(truth)):
            if class_id == 0:
                continue
            p, t = predicted == class_id, truth == class_id
            self.intersection[int(class_id)] += int(np.count_nonzero(p & t))
            self.union[int(class_id)] += int(np.count_nonzero(p | t))

    def mean(self) -> float:
        """Mean IoU in percent over the object classes seen (predicted or true)."""
        values = [self.intersection[c] / self.union[c] for c in self.union if self.union[c]]
        return float(100.0 * np.mean(values)) if values else 0.0


@dataclass
class EvalResult:
    table: ResultsTable
    label_iou: LabelIoU
    proposals_found: int = 0  # ground-truth objects with a proposal of IoU >= 0.5 (predicted boxes)
    proposals_wanted: int = 0
    frames_run: int = 0
    seconds: float = 0.0
    boxes: str = "gt"

    def to_dict(self) -> dict:
        """``ResultsTable``'s layout plus the label IoU, proposal recall and speed."""
        out = self.table.summary()
        out["label_mIoU"] = self.label_iou.mean()
        if self.boxes == "predicted":
            out["proposal_recall@0.5"] = 100.0 * self.proposals_found / max(self.proposals_wanted, 1)
        out["boxes"] = self.boxes
        out["frames_run"] = self.frames_run
        out["frames_per_s"] = self.frames_run / self.seconds if self.seconds else 0.0
        return out

    def summary(self) -> dict[str, float]:
        """The ALL row and the auxiliary figures as flat numbers (for the training log)."""
        full = self.to_dict()
        flat = {f"ALL {k}": float(v) for k, v in full["ALL"].items() if k != "count"}
        flat["label_mIoU"] = full["label_mIoU"]
        if "proposal_recall@0.5" in full:
            flat["proposal_recall@0.5"] = full["proposal_recall@0.5"]
        return flat


@dataclass
class PreparedFrame:
    """A dataset frame at the model's input size, as tensors, with its ground truth."""

    frame: Frame
    image: torch.Tensor  # (1, 3, H, W) in [0, 1]
    K: torch.Tensor  # (1, 3, 3) of the model input
    camera_pose: torch.Tensor  # (1, 4, 4)
    gt_boxes: np.ndarray  # (N, 4) pixel edges on the model input
    label: np.ndarray  # (H, W) true labels at the model input


def prepare_frame(frame: Frame, width: int, height: int, device: torch.device | str = "cpu") -> PreparedFrame:
    h, w = frame.label.shape
    sx, sy = width / w, height / h
    rgb, label, K = frame.rgb, frame.label, frame.K
    if (w, h) != (width, height):
        rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA if width < w else cv2.INTER_LINEAR)
        label = cv2.resize(label, (width, height), interpolation=cv2.INTER_NEAREST)
        K = scale_intrinsics(K, sx, sy)
    image = torch.from_numpy(rgb).to(device).permute(2, 0, 1)[None].float().div_(255.0)
    edges = frame.boxes + np.array([-0.5, -0.5, 0.5, 0.5])
    return PreparedFrame(
        frame, image, torch.as_tensor(K, dtype=torch.float32, device=device)[None],
        torch.as_tensor(frame.camera_pose, dtype=torch.float32, device=device)[None],
        scale_pixels(edges, sx, sy).reshape(-1, 4), label,
    )


@dataclass
class FrameEstimates:
    class_ids: np.ndarray  # (R,)
    boxes: np.ndarray  # (R, 4)
    scores: np.ndarray  # (R,)
    rotations: np.ndarray  # (R, 3, 3)
    translations: np.ndarray  # (R, 3)
    labels: np.ndarray  # (H, W) predicted segmentation


class VideoRunner:
    """Streams frames of one video through the model, keeping memory per track."""

    def __init__(self, model: VideoPose, boxes: str = "gt", min_area: int = DEFAULT_MIN_AREA) -> None:
        if boxes not in BOX_MODES:
            raise ValueError(f"boxes must be gt or predicted, got {boxes!r}")
        self.model, self.boxes, self.min_area = model, boxes, min_area
        self.memory = TrackMemory()
        cfg = model.config
        self.memory_shape = (cfg.memory_channels, cfg.roi_size, cfg.roi_size) if model.temporal.has_memory else None

    @torch.inference_mode()
    def step(self, prepared: PreparedFrame) -> FrameEstimates:
        maps = self.model.encode(prepared.image)
        labels = maps.label_logits[0].argmax(0).cpu().numpy()
        if self.boxes == "gt":
            class_ids = prepared.frame.class_ids.astype(np.int64)
            boxes = prepared.gt_boxes
            scores = np.ones(len(class_ids))
        else:
            found = label_proposals(maps.label_logits[0], self.min_area, max_per_class=1)
            class_ids = np.array([p.class_id for p in found], dtype=np.int64)
            boxes = np.array([p.box for p in found]).reshape(-1, 4)
            scores = np.array([p.score for p in found])
        if len(class_ids) == 0:
            self.memory.age()
            return FrameEstimates(class_ids, boxes, scores, np.zeros((0, 3, 3)), np.zeros((0, 3)), labels)
        device = prepared.image.device
        box_t = torch.as_tensor(boxes, dtype=torch.float32, device=device)
        rois = Rois(box_t, torch.zeros(len(class_ids), dtype=torch.long, device=device),
                    torch.as_tensor(class_ids, device=device))
        track_ids = self.memory.associate(class_ids, boxes, scores)
        state = self.memory.state(track_ids, box_t, prepared.camera_pose[0], self.memory_shape)
        pose, new_state = self.model.temporal_step(maps, rois, prepared.K, prepared.camera_pose, state)
        self.memory.update(track_ids, class_ids, new_state)
        rotations = quat_to_matrix(pose.quaternion.double()).cpu().numpy()
        return FrameEstimates(class_ids, boxes, scores, rotations, pose.translation.double().cpu().numpy(), labels)


def _split_plan(root: Path, split: str) -> dict[str, set[str]]:
    """Sequence -> the frame ids of the split in it (the whole sequence is run, these are scored)."""
    plan: dict[str, set[str]] = defaultdict(set)
    for frame_id in read_image_set(root, split):
        plan[frame_id.split("/")[0]].add(frame_id)
    return dict(sorted(plan.items()))


def score_frame(result: EvalResult, prepared: PreparedFrame, estimates: FrameEstimates, classes: Sequence[str],
                points: dict[str, np.ndarray], boxes_mode: str) -> None:
    """Add one frame's errors (and misses) to ``result``."""
    frame = prepared.frame
    result.label_iou.add(estimates.labels, prepared.label)
    if boxes_mode == "gt":
        matches: list[int | None] = list(range(len(frame.class_ids)))
    else:
        matches = match_to_ground_truth(frame.class_ids, prepared.gt_boxes, estimates.class_ids, estimates.boxes)
        if len(estimates.class_ids):
            iou = box_iou(prepared.gt_boxes, estimates.boxes)
            same = frame.class_ids[:, None] == estimates.class_ids[None, :]
            result.proposals_found += int(((iou >= 0.5) & same).any(axis=1).sum())
        result.proposals_wanted += len(frame.class_ids)
    for g, class_id in enumerate(frame.class_ids):
        name = classes[int(class_id) - 1]
        e = matches[g]
        if e is None:
            result.table.add_miss(name)
            continue
        R_gt, t_gt = frame.poses[g][:3, :3], frame.poses[g][:3, 3]
        R, t = estimates.rotations[e], estimates.translations[e]
        result.table.add_result(name, add(R, t, R_gt, t_gt, points[name]), adds(R, t, R_gt, t_gt, points[name]))


def evaluate_dataset(
    model: VideoPose, classes: Sequence[str], root: str | Path, split: str = "keyframe", boxes: str = "gt",
    device: str = "cpu", progress: bool = True, min_area: int = DEFAULT_MIN_AREA,
) -> EvalResult:
    """Run every sequence of ``split`` as video and score the split's frames."""
    root = Path(root)
    dataset_classes = load_classes(root)
    if list(dataset_classes) != list(classes):
        raise ValueError(f"{root / 'classes.txt'}: the dataset's classes differ from the model's")
    plan = _split_plan(root, split)
    sequences = {s: list_frames(root, s) for s in plan}
    points = {name: load_model_points(root, name) for name in classes}
    was_training = model.training
    model.eval()
    cfg = model.config
    result = EvalResult(ResultsTable(list(classes)), LabelIoU(), boxes=boxes)
    total = sum(len(f) for f in sequences.values())
    start = time.perf_counter()
    with tqdm(total=total, disable=not progress, unit="frame", desc=f"eval {split}") as bar:
        for sequence, frame_ids in sequences.items():
            runner = VideoRunner(model, boxes, min_area)
            for frame_id in frame_ids:
                prepared = prepare_frame(load_frame(root, frame_id, dataset_classes), cfg.input_width,
                                         cfg.input_height, device)
                estimates = runner.step(prepared)
                result.frames_run += 1
                if frame_id in plan[sequence]:
                    score_frame(result, prepared, estimates, classes, points, boxes)
                bar.update(1)
    result.seconds = time.perf_counter() - start
    model.train(was_training)
    return result


def evaluate_positions(
    model: VideoPose, classes: Sequence[str], root: str | Path, positions: Sequence[int], split: str = "keyframe",
    boxes: str = "gt", device: str = "cpu", clip_length: int = 20, max_keyframes: int | None = None,
    progress: bool = True,
) -> dict[int, dict]:
    """The paper's key-frame-position ablation: for each position p, each scored key frame is the
    p-th frame of a clip of consecutive frames (memory fresh at the clip's start, p - 1 frames of
    history), using the key frames that have ``clip_length - 1`` frames before them."""
    if any(not 1 <= p <= clip_length for p in positions):
        raise ValueError(f"positions must lie in 1..{clip_length}, got {list(positions)}")
    root = Path(root)
    dataset_classes = load_classes(root)
    plan = _split_plan(root, split)
    points = {name: load_model_points(root, name) for name in classes}
    keys: list[tuple[list[str], int]] = []
    for sequence, wanted in plan.items():
        ids = list_frames(root, sequence)
        keys += [(ids, i) for i, f in enumerate(ids) if f in wanted and i >= clip_length - 1]
    if max_keyframes is not None and len(keys) > max_keyframes:
        keys = [keys[i] for i in np.linspace(0, len(keys) - 1, max_keyframes).round().astype(int)]
    if not keys:
        raise ValueError(f"{root}: no key frame of {split!r} has {clip_length - 1} frames before it")
    cfg = model.config
    model.eval()
    results = {p: EvalResult(ResultsTable(list(classes)), LabelIoU(), boxes=boxes) for p in positions}
    with tqdm(total=len(keys) * sum(positions), disable=not progress, unit="frame", desc="positions") as bar:
        for ids, key in keys:
            frames = {}
            for p in positions:
                runner = VideoRunner(model, boxes)
                for i in range(key - p + 1, key + 1):
                    if i not in frames:
                        frames[i] = prepare_frame(load_frame(root, ids[i], dataset_classes), cfg.input_width,
                                                  cfg.input_height, device)
                    estimates = runner.step(frames[i])
                    bar.update(1)
                score_frame(results[p], frames[key], estimates, classes, points, boxes)
    return {p: r.to_dict() for p, r in results.items()}


def positions_markdown(by_position: dict[int, dict]) -> str:
    """Table 4's layout: one row per key-frame position, the ALL AUCs."""
    lines = ["| key-frame position | ADD | ADD-S | ADD(-S) | <2cm | count |", "|---|---|---|---|---|---|"]
    for p, row in sorted(by_position.items()):
        a = row["ALL"]
        cells = " | ".join(f"{a[c]:.1f}" for c in ("ADD", "ADD-S", "ADD(-S)", "<2cm"))
        lines.append(f"| {p} | {cells} | {a['count']} |")
    return "\n".join(lines) + "\n"
