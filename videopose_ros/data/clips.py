"""Training clips from the YCB-Video layout: sampling, augmentation, and a torch Dataset.

A clip is ``clip_length`` frames 1:n:(clip_length * n) of a sequence with n random in 1..max_step,
ending on the key frame (the frame the image set lists). It keeps the objects present in every
frame of the clip. Augmentation (training only): colour jitter and Gaussian noise on the images,
each ground-truth box grown by a random 0-10 % of its width and height, and (``box_fragment``) some
boxes cut to a part of their object.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from videopose_ros.data.ycb_video import DatasetError, Frame, list_frames, load_classes, load_frame, read_image_set
from videopose_ros.geometry import matrix_to_quat, scale_intrinsics, scale_pixels


def feasible_steps(key_index: int, clip_length: int, max_step: int) -> list[int]:
    """The steps n for which all of key, key - n, ..., key - (clip_length - 1) n exist (index >= 0)."""
    if clip_length == 1:
        return [1]
    return [n for n in range(1, max_step + 1) if key_index - (clip_length - 1) * n >= 0]


def clip_indices(key_index: int, clip_length: int, step: int) -> list[int]:
    """Frame indices of a clip with the key frame last: key - (L-1) n, ..., key - n, key."""
    return [key_index - (clip_length - 1 - i) * step for i in range(clip_length)]


def common_objects(frames: Sequence[Frame]) -> list[int]:
    """Class ids present in every frame, in the order of the key (last) frame."""
    shared = set(frames[0].class_ids.tolist())
    for frame in frames[1:]:
        shared &= set(frame.class_ids.tolist())
    return [c for c in frames[-1].class_ids.tolist() if c in shared]


def grow_boxes(boxes: np.ndarray, rng: np.random.Generator, max_fraction: float = 0.1) -> np.ndarray:
    """Grow each box (N, 4) by a random 0..max_fraction of its width and of its height, split at
    random between the two sides, as a stand-in for a detector's loose boxes."""
    growth = rng.uniform(0, max_fraction, size=(len(boxes), 2)) * (boxes[:, 2:] - boxes[:, :2])  # (gw, gh)
    share = rng.uniform(0, 1, size=(len(boxes), 2))  # how much of it goes to the left / top side
    return boxes + np.concatenate([-share * growth, (1 - share) * growth], axis=1)


def fragment_boxes(boxes: np.ndarray, rng: np.random.Generator, probability: float,
                   side: tuple[float, float] = (0.35, 0.75)) -> np.ndarray:
    """Replace each box (N, 4) with probability ``probability`` by a random part of it (a share in
    ``side`` of its width and, drawn apart, of its height, placed at random inside it): what a
    label head gives for an object it segments only in part, whose box-scale depth is then too far."""
    out = boxes.copy()
    hit = rng.uniform(0, 1, size=len(boxes)) < probability
    size = boxes[hit, 2:] - boxes[hit, :2]
    keep = rng.uniform(*side, size=(int(hit.sum()), 2)) * size
    start = boxes[hit, :2] + rng.uniform(0, 1, size=keep.shape) * (size - keep)
    out[hit] = np.concatenate([start, start + keep], axis=1)
    return out


def colour_jitter(images: np.ndarray, rng: np.random.Generator, strength: float = 0.2) -> np.ndarray:
    """Brightness, contrast and saturation changes drawn once per clip, on float RGB (T, H, W, 3) in [0, 1]."""
    brightness = 1 + rng.uniform(-strength, strength)
    contrast = 1 + rng.uniform(-strength, strength)
    saturation = 1 + rng.uniform(-strength, strength)
    grey = images.mean(axis=-1, keepdims=True)
    out = grey + (images - grey) * saturation
    mean = out.mean(axis=(1, 2, 3), keepdims=True)
    out = (out - mean) * contrast + mean
    return np.clip(out * brightness, 0.0, 1.0)


def add_noise(images: np.ndarray, rng: np.random.Generator, sigma: float = 0.02) -> np.ndarray:
    return np.clip(images + rng.normal(0.0, sigma, size=images.shape).astype(images.dtype), 0.0, 1.0)


@dataclass(frozen=True)
class ClipConfig:
    clip_length: int = 10
    max_step: int = 10
    input_height: int = 240
    input_width: int = 320
    max_objects: int = 8
    augment: bool = True
    box_growth: float = 0.1
    box_fragment: float = 0.0  # share of (frame, object) boxes cut to a part of the object (augment only)


def _resize_frame(frame: Frame, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """RGB (area / linear), depth and label (nearest) at the model input size, and K scaled to it."""
    h, w = frame.label.shape
    if (w, h) == (width, height):
        return frame.rgb, frame.depth, frame.label, frame.K
    shrink = width < w
    rgb = cv2.resize(frame.rgb, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    depth = cv2.resize(frame.depth, (width, height), interpolation=cv2.INTER_NEAREST)
    label = cv2.resize(frame.label, (width, height), interpolation=cv2.INTER_NEAREST)
    return rgb, depth, label, scale_intrinsics(frame.K, width / w, height / h)


class YCBVideoClips(Dataset):
    """Clips for training (key frames from an image set, e.g. ``train``) as dicts of tensors.

    Per item: ``frames`` (T, 3, H, W) float in [0, 1], ``depth`` (T, H, W) metres, ``label`` (T, H, W)
    long, ``K`` (3, 3), ``camera_poses`` (T, 4, 4) world->camera, and per object slot (padded to
    ``max_objects``, ``valid`` says which are real): ``class_ids`` (N,), ``boxes`` (T, N, 4) in the
    model input's pixel coordinates (see ``Rois``), ``poses`` (T, N, 4, 4), ``quaternions`` (T, N, 4).
    """

    def __init__(self, root: str | Path, image_set: str = "train", config: ClipConfig = ClipConfig(),
                 seed: int = 0) -> None:
        self.root, self.config, self.seed = Path(root), config, seed
        self.classes = load_classes(root)
        keyframes = read_image_set(root, image_set)
        # The clip's earlier frames come from the sequence folder, so that sparse image sets
        # (keyframe.txt) still get their full history.
        self.sequences = {s: list_frames(root, s) for s in sorted({f.split("/")[0] for f in keyframes})}
        position = {s: {f: i for i, f in enumerate(ids)} for s, ids in self.sequences.items()}
        self.keys = []
        for frame_id in keyframes:
            sequence = frame_id.split("/")[0]
            if frame_id not in position[sequence]:
                raise DatasetError(f"{self.root / 'image_sets' / (image_set + '.txt')}: {frame_id} is not on disk")
            index = position[sequence][frame_id]
            if feasible_steps(index, config.clip_length, config.max_step):
                self.keys.append((sequence, index))
        if not self.keys:
            raise DatasetError(
                f"{self.root / 'image_sets' / (image_set + '.txt')}: no key frame has {config.clip_length - 1} "
                "frames before it"
            )
        self._epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Draw different steps and augmentations each epoch, reproducibly."""
        self._epoch = epoch

    def __len__(self) -> int:
        return len(self.keys)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        cfg = self.config
        rng = np.random.default_rng([self.seed, self._epoch, index])
        sequence, key = self.keys[index]
        step = int(rng.choice(feasible_steps(key, cfg.clip_length, cfg.max_step)))
        ids = self.sequences[sequence]
        frames = [load_frame(self.root, ids[i], self.classes) for i in clip_indices(key, cfg.clip_length, step)]
        objects = common_objects(frames)[: cfg.max_objects]
        resized = [_resize_frame(f, cfg.input_width, cfg.input_height) for f in frames]
        h0, w0 = frames[0].label.shape
        sx, sy = cfg.input_width / w0, cfg.input_height / h0
        images = np.stack([r[0] for r in resized]).astype(np.float32) / 255.0
        if cfg.augment:
            images = add_noise(colour_jitter(images, rng), rng)
        T, N = cfg.clip_length, cfg.max_objects
        boxes = np.tile(np.array([0.0, 0.0, 1.0, 1.0]), (T, N, 1))
        poses = np.tile(np.eye(4), (T, N, 1, 1))
        class_ids = np.ones(N, dtype=np.int64)
        valid = np.zeros(N, dtype=bool)
        for slot, cid in enumerate(objects):
            class_ids[slot], valid[slot] = cid, True
            for t, frame in enumerate(frames):
                row = int(np.flatnonzero(frame.class_ids == cid)[0])
                box = frame.boxes[row] + np.array([-0.5, -0.5, 0.5, 0.5])  # pixel indices -> pixel edges
                boxes[t, slot] = scale_pixels(box, sx, sy)
                poses[t, slot] = frame.poses[row]
        if cfg.augment and objects:
            n = len(objects)
            flat = grow_boxes(boxes[:, :n].reshape(-1, 4), rng, cfg.box_growth)
            if cfg.box_fragment > 0:  # drawn only when asked, so earlier recipes keep their random streams
                flat = fragment_boxes(flat, rng, cfg.box_fragment)
            boxes[:, :n] = flat.reshape(T, n, 4)
        return {
            "frames": torch.from_numpy(images).permute(0, 3, 1, 2).contiguous(),
            "depth": torch.from_numpy(np.stack([r[1] for r in resized])),
            "label": torch.from_numpy(np.stack([r[2] for r in resized]).astype(np.int64)),
            "K": torch.from_numpy(resized[0][3]),
            "camera_poses": torch.from_numpy(np.stack([f.camera_pose for f in frames])),
            "class_ids": torch.from_numpy(class_ids),
            "valid": torch.from_numpy(valid),
            "boxes": torch.from_numpy(boxes),
            "poses": torch.from_numpy(poses),
            "quaternions": torch.from_numpy(matrix_to_quat(poses[..., :3, :3])),
        }
