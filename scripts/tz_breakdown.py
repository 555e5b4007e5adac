"""Where the network's Tz error comes from: a split run as video (`videopose eval`'s path, ground-truth
boxes), the matched objects binned by how much of them their box shows, and for each bin the median
Tz error and the ADD-S AUC of the whole split had that bin's Tz been the true one (x and y kept on
the estimated ray).

    .venv/bin/python scripts/tz_breakdown.py --data out/data/val15 [--checkpoint C] [--json F]

The visible share of an object is sqrt(w h) of its annotated box (the label's extent: the visible
pixels) over sqrt(w h) of its model points projected at the true pose: 1 for an object in full
view, lower where another object, an occluder or the image border hides part of it.

The objects in full view are also binned by their box's size (quartiles of sqrt(w h), image
pixels): a relative Tz error that grows as objects get smaller would say that the crops' resolution
limits the depth, one that does not, that it does not.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.backends import open_backend
from videopose_ros.data.ycb_video import list_frames, load_meta, load_model_points
from videopose_ros.evaluate import MatchedPose, evaluate_dataset
from videopose_ros.geometry import project, transform_points
from videopose_ros.metrics import ResultsTable, add, adds
from videopose_ros.weights import default_checkpoint

#: lower edges of the visible-share bins
BINS = (0.0, 0.7, 0.9, 0.97)
#: the visible share from which an object counts as in full view
FULL_VIEW = BINS[-1]


def box_side(box: np.ndarray) -> float:
    """sqrt(w h) of a box in pixel edges (x1 y1 x2 y2)."""
    return float(np.sqrt(max(box[2] - box[0], 1e-6) * max(box[3] - box[1], 1e-6)))


def visible_share(box: np.ndarray, pose: np.ndarray, points: np.ndarray, K: np.ndarray) -> float:
    """sqrt(w h) of ``box`` over that of the bounding box of ``points`` projected at ``pose``."""
    uv = project(transform_points(pose, points), K)
    full = np.concatenate([uv.min(axis=0), uv.max(axis=0)])
    return box_side(box) / box_side(full)


def _table(matched: Sequence[MatchedPose], classes: list[str], points: dict[str, np.ndarray],
           true_tz: np.ndarray) -> dict[str, float]:
    """ADD-S / ADD AUC of ``matched``, each object's Tz replaced by the true one where ``true_tz``."""
    table = ResultsTable(classes)
    for m, swap in zip(matched, true_tz, strict=True):
        t = m.translation * (m.true_pose[2, 3] / m.translation[2]) if swap else m.translation
        R_gt, t_gt = m.true_pose[:3, :3], m.true_pose[:3, 3]
        table.add_result(m.class_name, add(m.rotation, t, R_gt, t_gt, points[m.class_name]),
                         adds(m.rotation, t, R_gt, t_gt, points[m.class_name]))
    row = table.summary()["ALL"]
    return {"ADD-S": row["ADD-S"], "ADD": row["ADD"]}


def breakdown(matched: Sequence[MatchedPose], shares: np.ndarray, classes: list[str],
              points: dict[str, np.ndarray]) -> dict:
    """The split's AUCs as estimated and with the true Tz everywhere, and per visible-share bin."""
    tz_error = np.array([abs(m.translation[2] - m.true_pose[2, 3]) for m in matched])
    nowhere = np.zeros(len(matched), bool)
    out = {"objects": len(matched), "estimated": _table(matched, classes, points, nowhere),
           "true_tz": _table(matched, classes, points, ~nowhere), "bins": []}
    edges = (*BINS, np.inf)
    for lo, hi in itertools.pairwise(edges):
        inside = (shares >= lo) & (shares < hi)
        if not inside.any():
            continue
        out["bins"].append({"visible_share": [lo, hi], "objects": int(inside.sum()),
                            "tz_median_cm": float(100.0 * np.median(tz_error[inside])),
                            "true_tz_here": _table(matched, classes, points, inside)})
    out["full_view_by_size"] = by_size(matched, shares)
    return out


def by_size(matched: Sequence[MatchedPose], shares: np.ndarray) -> list[dict]:
    """The objects in full view in four bins of box side (quartiles), each with its median
    relative Tz error, |log(Tz / true Tz)|, in percent."""
    full = [m for m, share in zip(matched, shares, strict=True) if share >= FULL_VIEW]
    if not full:
        return []
    sides = np.array([box_side(m.true_box) for m in full])
    errors = np.array([abs(np.log(m.translation[2] / m.true_pose[2, 3])) for m in full])
    edges = np.quantile(sides, [0.0, 0.25, 0.5, 0.75, 1.0])
    rank = np.searchsorted(edges[1:-1], sides, side="right")  # 0..3, a side on an edge goes up
    return [{"side_px": [float(edges[q]), float(edges[q + 1])], "objects": int((rank == q).sum()),
             "log_tz_error_median_pct": float(100.0 * np.median(errors[rank == q]))}
            for q in range(4) if (rank == q).any()]


def markdown(report: dict) -> str:
    est, true = report["estimated"], report["true_tz"]
    lines = [f"{report['objects']} objects: ADD-S / ADD {est['ADD-S']:.2f} / {est['ADD']:.2f} as estimated, "
             f"{true['ADD-S']:.2f} / {true['ADD']:.2f} with the true Tz everywhere", "",
             "| visible share | objects | median Tz error | ADD-S / ADD, true Tz in this bin only |",
             "|---|---|---|---|"]
    for b in report["bins"]:
        lo, hi = b["visible_share"]
        span = f">= {lo:g}" if hi == np.inf else f"{lo:g} - {hi:g}"
        here = b["true_tz_here"]
        lines.append(f"| {span} | {b['objects']} ({100.0 * b['objects'] / report['objects']:.0f} %) | "
                     f"{b['tz_median_cm']:.2f} cm | {here['ADD-S']:.2f} / {here['ADD']:.2f} |")
    lines += ["", f"Objects in full view (visible share >= {FULL_VIEW:g}) by box side:", "",
              "| box side (image pixels) | objects | median abs(log(Tz / true Tz)) |", "|---|---|---|"]
    lines += [f"| {b['side_px'][0]:.0f} - {b['side_px'][1]:.0f} | {b['objects']} | "
              f"{b['log_tz_error_median_pct']:.2f} % |" for b in report["full_view_by_size"]]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="dataset root (YCB-Video layout)")
    parser.add_argument("--checkpoint", help="model checkpoint (default: the shipped temporal model)")
    parser.add_argument("--split", default="all", help="image set to score (default all)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", help="write the breakdown as JSON")
    args = parser.parse_args(argv)
    model, classes = open_backend(args.checkpoint or default_checkpoint(), "torch", "cpu", "float32", args.threads)
    result = evaluate_dataset(model, classes, args.data, split=args.split, boxes="gt")
    points = {name: load_model_points(args.data, name) for name in classes}
    intrinsics = {s: load_meta(args.data, list_frames(args.data, s)[0])["intrinsic_matrix"]
                  for s in {m.sequence for m in result.matched}}
    shares = np.array([visible_share(m.true_box, m.true_pose, points[m.class_name], intrinsics[m.sequence])
                       for m in result.matched])
    report = breakdown(result.matched, shares, list(classes), points)
    print(markdown(report))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
