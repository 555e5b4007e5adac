"""A picture of a few frames of a YCB-Video-layout sequence: colour with the ground-truth poses
drawn (projected model points and object axes), depth and label, side by side."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from videopose_ros.data.ycb_video import load_classes, load_frame, load_model_points
from videopose_ros.geometry import project, transform_points

AXIS_LENGTH = 0.05  # metres


def save_preview(root: str | Path, frame_ids: list[str], out: str | Path) -> None:
    """Save a figure with one row per frame: colour + poses, depth (m), label."""
    classes = load_classes(root)
    points = {}
    fig, axes = plt.subplots(len(frame_ids), 3, figsize=(13.5, 3.4 * len(frame_ids)), squeeze=False)
    colours = plt.get_cmap("tab20", len(classes) + 1)(np.arange(len(classes) + 1))
    colours[0] = (0.0, 0.0, 0.0, 1.0)  # background
    cmap = matplotlib.colors.ListedColormap(colours)
    for row, frame_id in zip(axes, frame_ids, strict=True):
        frame = load_frame(root, frame_id, classes)
        row[0].imshow(frame.rgb)
        for cid, pose in zip(frame.class_ids, frame.poses, strict=True):
            name = classes[cid - 1]
            if name not in points:
                points[name] = load_model_points(root, name)
            uv = project(transform_points(pose, points[name][::8]), frame.K)
            row[0].scatter(uv[:, 0], uv[:, 1], s=0.2, color=cmap(int(cid)), alpha=0.5)
            axes_uv = project(transform_points(pose, np.vstack([np.zeros(3), AXIS_LENGTH * np.eye(3)])), frame.K)
            for end, colour in zip(axes_uv[1:], ("r", "g", "b"), strict=True):
                row[0].plot([axes_uv[0, 0], end[0]], [axes_uv[0, 1], end[1]], color=colour, linewidth=1.5)
        row[0].set_title(f"{frame_id}: colour, GT poses ({len(frame.class_ids)} objects)")
        # scale to the objects (and a little beyond), so that a far floor does not flatten them
        on_objects = frame.depth[(frame.label > 0) & (frame.depth > 0)]
        top = float(on_objects.max()) + 0.3 if on_objects.size else None
        shown = row[1].imshow(np.where(frame.depth > 0, frame.depth, np.nan), cmap="viridis", vmax=top)
        fig.colorbar(shown, ax=row[1], fraction=0.035, label="m")
        row[1].set_title("depth")
        row[2].imshow(frame.label, cmap=cmap, vmin=0, vmax=len(classes), interpolation="nearest")
        row[2].set_title("label")
        for ax in row:
            ax.set_xlim(0, frame.rgb.shape[1])
            ax.set_ylim(frame.rgb.shape[0], 0)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
