"""``videopose replay``: bags through the engine offline, scored against their ground truth, and
compared with a baseline report for CI."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from tqdm import tqdm

from bags.convert import DATASET_KEY
from bags.reader import BagError, custom_data, gt_class_boxes, read_frames
from videopose_ros.data.ycb_video import load_model_points
from videopose_ros.evaluate import EvalResult, GroundTruth, LabelIoU, score_frame
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.metrics import COLUMNS, ResultsTable

AUC_COLUMNS = ("ADD", "ADD-S", "ADD(-S)")


def models_root(bags: Sequence[str | Path], models: str | Path | None) -> Path:
    """Where the model points are: ``models`` or the dataset root the converter recorded."""
    if models is not None:
        return Path(models)
    roots = {custom_data(b).get(DATASET_KEY) for b in bags}
    if len(roots) != 1 or None in roots:
        raise BagError(f"{bags[0]}: the bag does not name its dataset; pass --models ROOT (a folder with "
                       "models/<class>/points.xyz)")
    root = Path(roots.pop())
    if not (root / "models").is_dir():
        raise BagError(f"{bags[0]}: its dataset {root} has no models/ folder here; pass --models ROOT")
    return root


def replay(bags: Sequence[str | Path], engine: PoseEstimator, boxes: str = "gt", models: str | Path | None = None,
           progress: bool = True) -> dict:
    """Every frame of every bag through ``engine`` (memory reset per bag), scored as
    ``videopose eval`` scores; returns its JSON layout plus frames/s and the engine's share."""
    if boxes not in ("gt", "predicted"):
        raise ValueError(f"boxes must be gt or predicted, got {boxes!r}")
    root = models_root(bags, models)
    classes = engine.classes
    points = {name: load_model_points(root, name) for name in classes}
    result = EvalResult(ResultsTable(classes), LabelIoU(), boxes=boxes)
    engine_seconds = 0.0
    start = time.perf_counter()
    with tqdm(disable=not progress, unit="frame", desc="replay") as bar:
        for bag in bags:
            engine.reset("new bag")
            for frame in read_frames(bag, depth=engine.config.use_depth):
                truth = GroundTruth(*gt_class_boxes(frame, classes))
                tick = time.perf_counter()
                estimates = engine.step(frame.engine_input(boxes))
                engine_seconds += time.perf_counter() - tick
                score_frame(result, truth, estimates, None, None, classes, points)
                result.frames_run += 1
                bar.update(1)
    result.seconds = time.perf_counter() - start
    report = result.to_dict()
    report["bags"] = [str(b) for b in bags]
    report["engine_share"] = engine_seconds / result.seconds if result.seconds else 0.0
    report["engine_frames_per_s"] = result.frames_run / engine_seconds if engine_seconds else 0.0
    return report


def regressions(report: dict, baseline: dict, tolerance: float) -> list[str]:
    """Every AUC (per class and ALL) that fell by more than ``tolerance`` points, as text."""
    found = []
    rows = {**{f"class {k}": v for k, v in baseline.get("classes", {}).items()}, "ALL": baseline["ALL"]}
    for name, base in rows.items():
        now = report["ALL"] if name == "ALL" else report["classes"].get(name.removeprefix("class "))
        if not base.get("count"):
            continue
        if now is None or not now.get("count"):
            found.append(f"{name}: in the baseline ({base['count']} objects), missing now")
            continue
        for column in AUC_COLUMNS:
            if now[column] < base[column] - tolerance:
                found.append(f"{name} {column}: {now[column]:.2f} < baseline {base[column]:.2f} - {tolerance}")
    return found


def report_markdown(report: dict, all_classes: bool = False) -> str:
    """The per-object table of a report (the layout ``ResultsTable.to_markdown`` prints): the classes
    that occur, or every class with ``all_classes``."""
    lines = ["| object | " + " | ".join(COLUMNS) + " | count |", "|---" * (len(COLUMNS) + 2) + "|"]
    for name, row in [*report["classes"].items(), ("ALL", report["ALL"])]:
        if not (all_classes or row["count"] or name == "ALL"):
            continue
        lines.append(f"| {name} | " + " | ".join(f"{row[c]:.1f}" for c in COLUMNS) + f" | {row['count']} |")
    return "\n".join(lines) + "\n"
