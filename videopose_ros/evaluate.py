"""``videopose eval``: a dataset split run as video and scored as the YCB-Video toolbox does.

Every sequence that the split names is streamed frame by frame through the model (``encode`` and
``temporal_step``, memory carried per track and warped with the camera poses of ``meta.mat``);
the split's frames are scored with ADD and ADD-S. ROIs are the ground-truth boxes of ``box.txt``
(``boxes="gt"``) or the label head's proposals (``boxes="predicted"``), matched to the ground
truth by class and best IoU; a ground-truth object without an estimate is a miss.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from videopose_ros.backends import InferenceBackend
from videopose_ros.data.ycb_video import Frame, list_frames, load_classes, load_frame, load_model_points, read_image_set
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import DEFAULT_ROI_GROWTH, EngineConfig, EngineFrame, ExternalBox, ObjectPose
from videopose_ros.inference.proposals import DEFAULT_MIN_AREA, box_iou, match_to_ground_truth
from videopose_ros.metrics import SYMMETRIC_CLASSES, ResultsTable, add, adds
from videopose_ros.model import VideoPose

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


@dataclass(frozen=True)
class MatchedPose:
    """One scored object's estimate beside its ground truth, for analyses beyond the table (errors
    by visibility, by distance, ...)."""

    sequence: str
    class_name: str
    rotation: np.ndarray  # 3 x 3, object -> camera
    translation: np.ndarray  # (3,) metres
    true_pose: np.ndarray  # 4 x 4, object -> camera
    true_box: np.ndarray  # (4,) its annotated box: x1 y1 x2 y2, pixel edges


@dataclass
class EvalResult:
    table: ResultsTable
    label_iou: LabelIoU
    proposals_found: int = 0  # ground-truth objects with a proposal of IoU >= 0.5 (predicted boxes)
    proposals_wanted: int = 0
    frames_run: int = 0
    seconds: float = 0.0
    boxes: str = "gt"
    rotation_errors_deg: list[float] = field(default_factory=list)  # matched objects of asymmetric classes
    translation_errors_m: list[float] = field(default_factory=list)  # every matched object
    tz_errors_m: list[float] = field(default_factory=list)
    sequence: str = ""  # the sequence being scored: its objects also go to ``sequence_tables``
    sequence_tables: dict[str, ResultsTable] = field(default_factory=dict)  # per sequence, for bootstraps
    matched: list[MatchedPose] = field(default_factory=list)  # every matched object, in scoring order
    frame_index: int = 0  # the scored frame's place in its sequence, 1-based: how much history it has
    age_edges: tuple[int, ...] = ()  # where ``age_tables``' bins end (none: no tables by age)
    age_tables: dict[str, ResultsTable] = field(default_factory=dict)

    def record(self, class_name: str, add_error: float, adds_error: float) -> None:
        """One object's errors (inf: a miss), in the table, its sequence's table and, where bins
        are set, its frame index's bin."""
        self.table.add_result(class_name, add_error, adds_error)
        keyed = [(self.sequence_tables, self.sequence)]
        if self.age_edges:
            keyed.append((self.age_tables, age_bin(self.frame_index, self.age_edges)))
        for tables, key in keyed:
            if key not in tables:
                tables[key] = ResultsTable(self.table.classes, self.table.symmetric)
            tables[key].add_result(class_name, add_error, adds_error)

    def add_errors(self, class_name: str, R: np.ndarray, t: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray) -> None:
        """The rotation (asymmetric classes only: a symmetric one has no single right rotation),
        translation and Tz errors of one matched estimate."""
        if class_name not in SYMMETRIC_CLASSES:
            cosine = np.clip((np.trace(R @ R_gt.T) - 1.0) / 2.0, -1.0, 1.0)
            self.rotation_errors_deg.append(float(np.degrees(np.arccos(cosine))))
        self.translation_errors_m.append(float(np.linalg.norm(t - t_gt)))
        self.tz_errors_m.append(float(abs(t[2] - t_gt[2])))

    def error_medians(self) -> dict[str, float]:
        """Median rotation error (degrees, asymmetric classes), the share under 30 degrees, and the
        median translation and Tz errors (cm) of the matched objects."""
        out: dict[str, float] = {}
        if self.rotation_errors_deg:
            rotation = np.asarray(self.rotation_errors_deg)
            out["rotation_median_deg"] = float(np.median(rotation))
            out["rotation_under_30deg_percent"] = float(100.0 * np.mean(rotation < 30.0))
        if self.translation_errors_m:
            out["translation_median_cm"] = float(100.0 * np.median(self.translation_errors_m))
            out["tz_median_cm"] = float(100.0 * np.median(self.tz_errors_m))
        return out

    def to_dict(self) -> dict:
        """``ResultsTable``'s layout plus the symmetric and the asymmetric classes' pooled rows, the
        label IoU (where label maps were scored), the proposal recall and speed."""
        out = self.table.summary()
        out["by_symmetry"] = self.table.by_symmetry()
        if self.label_iou.union:
            out["label_mIoU"] = self.label_iou.mean()
        if self.boxes == "predicted":
            out["proposal_recall@0.5"] = 100.0 * self.proposals_found / max(self.proposals_wanted, 1)
        out.update(self.error_medians())
        if self.age_tables:
            order = age_bin_names(self.age_edges)
            out["by_age"] = {b: self.age_tables[b].summary()["ALL"] for b in order if b in self.age_tables}
        out["boxes"] = self.boxes
        out["frames_run"] = self.frames_run
        out["frames_per_s"] = self.frames_run / self.seconds if self.seconds else 0.0
        return out

    def summary(self) -> dict[str, float]:
        """The ALL row and the auxiliary figures as flat numbers (for the training log)."""
        full = self.to_dict()
        flat = {f"ALL {k}": float(v) for k, v in full["ALL"].items() if k != "count"}
        for key in ("label_mIoU", "proposal_recall@0.5"):
            if key in full:
                flat[key] = full[key]
        return flat


def check_age_edges(edges: Sequence[int]) -> tuple[int, ...]:
    """Bin edges for scores by frame index: positive and increasing, or a ValueError."""
    edges = tuple(int(e) for e in edges)
    if any(e < 1 for e in edges) or any(b <= a for a, b in itertools.pairwise(edges)):
        raise ValueError(f"age bin edges must be positive and increasing, got {list(edges)}")
    return edges


def age_bin_names(edges: Sequence[int]) -> list[str]:
    """The bins that ``edges`` cut the frame indices 1, 2, ... into: (15, 35) -> 1-15, 16-35, 36+."""
    starts = [1, *(e + 1 for e in edges)]
    return [f"{a}-{b}" for a, b in zip(starts, edges, strict=False)] + [f"{starts[-1]}+"]


def age_bin(index: int, edges: Sequence[int]) -> str:
    """The name of the bin of ``age_bin_names(edges)`` that frame index ``index`` (1-based) falls in."""
    return age_bin_names(edges)[sum(index > e for e in edges)]


RATE_HZ = 30.0  # YCB-Video's recording rate: frame number -> stamp


def label_at(frame: Frame, width: int, height: int) -> np.ndarray:
    """The true label map at the model input size (nearest neighbour)."""
    h, w = frame.label.shape
    if (w, h) == (width, height):
        return frame.label
    return cv2.resize(frame.label, (width, height), interpolation=cv2.INTER_NEAREST)


def gt_boxes(frame: Frame) -> np.ndarray:
    """``box.txt`` boxes (inclusive pixel indices) as pixel edges, (N, 4)."""
    return (frame.boxes + np.array([-0.5, -0.5, 0.5, 0.5])).reshape(-1, 4)


def engine_frame(frame: Frame, classes: Sequence[str], boxes: str, depth: bool = False) -> EngineFrame:
    """A dataset frame as the engine takes it: stamp from the frame number, the camera pose of
    ``meta.mat``, for ``boxes="gt"`` the boxes of ``box.txt`` and, with ``depth``, its depth image."""
    external = None
    if boxes == "gt":
        external = [ExternalBox(classes[int(c) - 1], b) for c, b in zip(frame.class_ids, gt_boxes(frame), strict=True)]
    number = int(frame.frame_id.split("/")[1])
    return EngineFrame(frame.rgb, frame.K, number / RATE_HZ, frame.camera_pose, external,
                       frame.depth if depth else None)


def _split_plan(root: Path, split: str) -> dict[str, set[str]]:
    """Sequence -> the frame ids of the split in it (the whole sequence is run, these are scored)."""
    plan: dict[str, set[str]] = defaultdict(set)
    for frame_id in read_image_set(root, split):
        plan[frame_id.split("/")[0]].add(frame_id)
    return dict(sorted(plan.items()))


@dataclass(frozen=True)
class GroundTruth:
    """The annotated objects of one frame, from a dataset frame or from a bag."""

    class_ids: np.ndarray  # (N,) 1-based
    boxes: np.ndarray  # (N, 4) pixel edges in the image
    poses: np.ndarray  # (N, 4, 4) object -> camera

    @classmethod
    def of_frame(cls, frame: Frame) -> GroundTruth:
        return cls(frame.class_ids, gt_boxes(frame), frame.poses)


def score_frame(result: EvalResult, frame: GroundTruth, estimates: Sequence[ObjectPose], labels: np.ndarray | None,
                true_labels: np.ndarray | None, classes: Sequence[str], points: dict[str, np.ndarray]) -> None:
    """Add one frame's errors (and misses) to ``result``: each ground-truth object takes the
    estimate of its class with the best box IoU; one without is a miss."""
    if labels is not None and true_labels is not None:
        result.label_iou.add(labels, true_labels)
    truth_boxes = frame.boxes
    est_ids = np.array([e.class_id for e in estimates], dtype=np.int64)
    est_boxes = np.array([e.box for e in estimates]).reshape(-1, 4)
    matches = match_to_ground_truth(frame.class_ids, truth_boxes, est_ids, est_boxes)
    if result.boxes == "predicted":
        if len(est_ids):
            iou = box_iou(truth_boxes, est_boxes)
            same = frame.class_ids[:, None] == est_ids[None, :]
            result.proposals_found += int(((iou >= 0.5) & same).any(axis=1).sum())
        result.proposals_wanted += len(frame.class_ids)
    for g, class_id in enumerate(frame.class_ids):
        name = classes[int(class_id) - 1]
        e = matches[g]
        if e is None:
            result.record(name, math.inf, math.inf)
            continue
        R_gt, t_gt = frame.poses[g][:3, :3], frame.poses[g][:3, 3]
        R, t = estimates[e].rotation, estimates[e].translation
        result.record(name, add(R, t, R_gt, t_gt, points[name]), adds(R, t, R_gt, t_gt, points[name]))
        result.add_errors(name, R, t, R_gt, t_gt)
        result.matched.append(MatchedPose(result.sequence, name, R, t, frame.poses[g], truth_boxes[g]))


def evaluate_dataset(
    model: VideoPose | InferenceBackend, classes: Sequence[str], root: str | Path, split: str = "keyframe",
    boxes: str = "gt", device: str = "cpu", progress: bool = True, min_area: int = DEFAULT_MIN_AREA,
    use_depth: bool = False, fusion: str = "none", roi_growth: float = DEFAULT_ROI_GROWTH,
    age_edges: Sequence[int] = (),
) -> EvalResult:
    """Run every sequence of ``split`` as video and score the split's frames; ``model`` is a network
    (run eagerly on a copy) or an inference backend. ``use_depth`` and ``fusion`` switch the
    engine's stages after the network (the network alone by default, as the paper scores it);
    ``roi_growth`` is the engine's (``EngineConfig``). ``age_edges`` also scores the frames by
    their index in the sequence, in the bins of ``age_bin_names`` (how the memory's history pays)."""
    if boxes not in BOX_MODES:
        raise ValueError(f"boxes must be gt or predicted, got {boxes!r}")
    root = Path(root)
    dataset_classes = load_classes(root)
    if list(dataset_classes) != list(classes):
        raise ValueError(f"{root / 'classes.txt'}: the dataset's classes differ from the model's")
    plan = _split_plan(root, split)
    sequences = {s: list_frames(root, s) for s in plan}
    points = {name: load_model_points(root, name) for name in classes}
    result = EvalResult(ResultsTable(list(classes)), LabelIoU(), boxes=boxes, age_edges=check_age_edges(age_edges))
    settings = EngineConfig(min_area=min_area, use_depth=use_depth, fusion=fusion, roi_growth=roi_growth)
    engine = PoseEstimator(model, list(classes), settings, device, model_points=points)
    cfg = engine.backend.config
    total = sum(len(f) for f in sequences.values())
    start = time.perf_counter()
    with tqdm(total=total, disable=not progress, unit="frame", desc=f"eval {split}") as bar:
        for sequence, frame_ids in sequences.items():
            engine.reset("new sequence")
            result.sequence = sequence
            for index, frame_id in enumerate(frame_ids, start=1):
                frame = load_frame(root, frame_id, dataset_classes)
                estimates = engine.step(engine_frame(frame, classes, boxes, use_depth))
                result.frames_run += 1
                if frame_id in plan[sequence]:
                    result.frame_index = index
                    score_frame(result, GroundTruth.of_frame(frame), estimates, engine.last_labels,
                                label_at(frame, cfg.input_width, cfg.input_height), classes, points)
                bar.update(1)
    result.seconds = time.perf_counter() - start
    return result


def evaluate_positions(
    model: VideoPose | InferenceBackend, classes: Sequence[str], root: str | Path, positions: Sequence[int],
    split: str = "keyframe", boxes: str = "gt", device: str = "cpu", clip_length: int = 20,
    max_keyframes: int | None = None, progress: bool = True, roi_growth: float = DEFAULT_ROI_GROWTH,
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
    results = {p: EvalResult(ResultsTable(list(classes)), LabelIoU(), boxes=boxes) for p in positions}
    engine = PoseEstimator(model, list(classes), EngineConfig(fusion="none", roi_growth=roi_growth), device)
    with tqdm(total=len(keys) * sum(positions), disable=not progress, unit="frame", desc="positions") as bar:
        for ids, key in keys:
            frames: dict[int, Frame] = {}
            for p in positions:
                engine.reset("new clip")
                for i in range(key - p + 1, key + 1):
                    if i not in frames:
                        frames[i] = load_frame(root, ids[i], dataset_classes)
                    estimates = engine.step(engine_frame(frames[i], classes, boxes))
                    bar.update(1)
                score_frame(results[p], GroundTruth.of_frame(frames[key]), estimates, None, None, classes, points)
    return {p: r.to_dict() for p, r in results.items()}


def positions_markdown(by_position: dict[int, dict]) -> str:
    """Table 4's layout: one row per key-frame position, the ALL AUCs."""
    return _all_rows_markdown("key-frame position", {str(p): row["ALL"] for p, row in sorted(by_position.items())})


def ages_markdown(by_age: dict[str, dict]) -> str:
    """One row per bin of frame index in the sequence (``EvalResult.to_dict()["by_age"]``), the ALL AUCs."""
    return _all_rows_markdown("frame index in its sequence", by_age)


def _all_rows_markdown(label: str, rows: dict[str, dict]) -> str:
    lines = [f"| {label} | ADD | ADD-S | ADD(-S) | <2cm | count |", "|---|---|---|---|---|---|"]
    for name, a in rows.items():
        cells = " | ".join(f"{a[c]:.1f}" for c in ("ADD", "ADD-S", "ADD(-S)", "<2cm"))
        lines.append(f"| {name} | {cells} | {a['count']} |")
    return "\n".join(lines) + "\n"
