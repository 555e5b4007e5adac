"""Reader for the YCB-Video dataset's on-disk layout (also what ``videopose synth`` writes).

``root/data/SSSS/FFFFFF-{color.png, depth.png, label.png, meta.mat, box.txt}``,
``root/image_sets/*.txt``, ``root/models/<name>/points.xyz`` and ``root/classes.txt``.
Every failure raises ``DatasetError`` whose message starts with the offending file.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import scipy.io

from videopose_ros.geometry import make_pose

FRAME_FILES = ("color.png", "depth.png", "label.png", "meta.mat", "box.txt")


class DatasetError(ValueError):
    """A dataset file is missing or malformed; the message names the file."""


@dataclass(frozen=True)
class Frame:
    """One annotated frame. Per-object arrays follow the order of ``class_ids``."""

    frame_id: str
    rgb: np.ndarray  # H x W x 3 uint8, RGB
    depth: np.ndarray  # H x W float32, metres, 0 where unknown
    label: np.ndarray  # H x W uint8, 0 background, 1..n the line of classes.txt
    class_ids: np.ndarray  # N int64, 1-based
    poses: np.ndarray  # N x 4 x 4 float64, object -> camera
    K: np.ndarray  # 3 x 3 float64
    camera_pose: np.ndarray  # 4 x 4 float64, world -> camera
    centers: np.ndarray  # N x 2 float64, projected object origins (u, v)
    boxes: np.ndarray  # N x 4 float64, x1 y1 x2 y2
    factor_depth: float


def frame_path(root: str | Path, frame_id: str, suffix: str) -> Path:
    """Path of one per-frame file, e.g. ``frame_path(root, "0048/000001", "meta.mat")``."""
    sequence, index = _split_frame_id(frame_id)
    return Path(root) / "data" / sequence / f"{index}-{suffix}"


def _split_frame_id(frame_id: str) -> tuple[str, str]:
    parts = frame_id.strip().split("/")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise DatasetError(f"{frame_id!r}: a frame id looks like '0048/000001'")
    return parts[0], parts[1]


def load_classes(root: str | Path) -> list[str]:
    """Class names in the order of ``classes.txt`` (class id = line number, from 1)."""
    path = Path(root) / "classes.txt"
    names = [line.strip() for line in _read_text(path).splitlines() if line.strip()]
    if not names:
        raise DatasetError(f"{path}: no class names")
    return names


def load_model_points(root: str | Path, class_name: str) -> np.ndarray:
    """Model points (M x 3, metres) of ``models/<class_name>/points.xyz``."""
    path = Path(root) / "models" / class_name / "points.xyz"
    _require(path)
    try:
        points = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise DatasetError(f"{path}: not 'x y z' lines of numbers ({exc})") from exc
    if points.shape[1] != 3 or len(points) == 0:
        raise DatasetError(f"{path}: expected 'x y z' lines, got shape {points.shape}")
    return points


def read_image_set(root: str | Path, name: str) -> list[str]:
    """Frame ids listed in ``image_sets/<name>.txt`` (e.g. ``train``, ``val``, ``keyframe``)."""
    path = Path(root) / "image_sets" / f"{name}.txt"
    ids = [line.strip() for line in _read_text(path).splitlines() if line.strip()]
    for frame_id in ids:
        try:
            _split_frame_id(frame_id)
        except DatasetError as exc:
            raise DatasetError(f"{path}: {exc}") from exc
    return ids


def list_sequences(root: str | Path) -> list[str]:
    """Sequence folders under ``data/`` (e.g. ``['0000', '0001']``)."""
    data = Path(root) / "data"
    if not data.is_dir():
        raise DatasetError(f"{data}: no such folder (is {root} a YCB-Video root?)")
    return sorted(p.name for p in data.iterdir() if p.is_dir() and p.name.isdigit())


def list_frames(root: str | Path, sequence: str) -> list[str]:
    """Frame ids of one sequence, from the ``*-meta.mat`` files present in its folder."""
    folder = Path(root) / "data" / sequence
    if not folder.is_dir():
        raise DatasetError(f"{folder}: no such sequence folder")
    return sorted(f"{sequence}/{p.name.split('-')[0]}" for p in folder.glob("*-meta.mat"))


def every_frame(root: str | Path) -> list[str]:
    """Frame ids of every sequence on disk, in order (what an ``all`` image set lists)."""
    return [f for s in list_sequences(root) for f in list_frames(root, s)]


def write_every_frame_set(root: str | Path, name: str = "all") -> str:
    """Write ``image_sets/<name>.txt`` listing every frame of every sequence (to score a held-out
    set whole) and return ``name``, the split to pass on."""
    (Path(root) / "image_sets" / f"{name}.txt").write_text("".join(f + "\n" for f in every_frame(root)))
    return name


def load_meta(root: str | Path, frame_id: str) -> dict[str, np.ndarray]:
    """The fields of ``meta.mat`` with YCB-Video's quirks normalised (shapes below)."""
    path = frame_path(root, frame_id, "meta.mat")
    _require(path)
    try:
        mat = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises several types for damaged files
        raise DatasetError(f"{path}: cannot read MATLAB file ({exc})") from exc
    try:
        cls = np.asarray(mat["cls_indexes"]).astype(np.int64).reshape(-1)
        raw_poses = np.asarray(mat["poses"], dtype=np.float64)
        if raw_poses.ndim == 2:  # a single object is stored as 3 x 4
            raw_poses = raw_poses[:, :, None]
        if raw_poses.shape[:2] != (3, 4) or raw_poses.shape[2] != len(cls):
            raise DatasetError(f"{path}: poses has shape {raw_poses.shape} for {len(cls)} objects")
        poses = make_pose(
            np.moveaxis(raw_poses[:, :3, :], 2, 0), np.moveaxis(raw_poses[:, 3, :], 1, 0)
        )
        K = np.asarray(mat["intrinsic_matrix"], dtype=np.float64).reshape(3, 3)
        factor = float(np.asarray(mat["factor_depth"]).reshape(-1)[0])
        centers = np.asarray(mat["center"], dtype=np.float64).reshape(len(cls), 2)
        rt = np.asarray(mat["rotation_translation_matrix"], dtype=np.float64).reshape(3, 4)
    except DatasetError:
        raise
    except KeyError as exc:
        raise DatasetError(f"{path}: missing field {exc.args[0]!r}") from exc
    except ValueError as exc:
        raise DatasetError(f"{path}: malformed field ({exc})") from exc
    if factor <= 0:
        raise DatasetError(f"{path}: factor_depth must be positive, got {factor}")
    return {
        "cls_indexes": cls,
        "poses": poses,
        "intrinsic_matrix": K,
        "factor_depth": np.float64(factor),
        "center": centers,
        "rotation_translation_matrix": make_pose(rt[:, :3], rt[:, 3]),
    }


def load_boxes(root: str | Path, frame_id: str) -> dict[str, np.ndarray]:
    """``box.txt`` as {class name: [x1, y1, x2, y2]}."""
    path = frame_path(root, frame_id, "box.txt")
    boxes: dict[str, np.ndarray] = {}
    for number, line in enumerate(_read_text(path).splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        try:
            if len(fields) != 5:
                raise ValueError(f"{len(fields)} fields")
            boxes[fields[0]] = np.array([float(v) for v in fields[1:]], dtype=np.float64)
        except ValueError as exc:
            raise DatasetError(f"{path}:{number}: expected '<name> x1 y1 x2 y2' ({exc})") from exc
    return boxes


def load_frame(root: str | Path, frame_id: str, classes: list[str] | None = None) -> Frame:
    """Read every file of one frame; ``classes`` (from ``load_classes``) may be passed to save a read."""
    classes = classes if classes is not None else load_classes(root)
    meta = load_meta(root, frame_id)
    rgb = _read_image(frame_path(root, frame_id, "color.png"), cv2.IMREAD_COLOR, np.uint8)
    rgb = cv2.cvtColor(rgb, cv2.COLOR_BGR2RGB)
    depth_raw = _read_image(frame_path(root, frame_id, "depth.png"), cv2.IMREAD_UNCHANGED, np.uint16)
    label = _read_image(frame_path(root, frame_id, "label.png"), cv2.IMREAD_UNCHANGED, np.uint8)
    for name, image in (("depth.png", depth_raw), ("label.png", label)):
        if image.shape[:2] != rgb.shape[:2] or image.ndim != 2:
            raise DatasetError(
                f"{frame_path(root, frame_id, name)}: shape {image.shape} does not match color {rgb.shape[:2]}"
            )
    ids = meta["cls_indexes"]
    box_path = frame_path(root, frame_id, "box.txt")
    named = load_boxes(root, frame_id)
    boxes = np.zeros((len(ids), 4), dtype=np.float64)
    for i, cid in enumerate(ids):
        if not 1 <= cid <= len(classes):
            raise DatasetError(f"{frame_path(root, frame_id, 'meta.mat')}: class index {cid} outside 1..{len(classes)}")
        name = classes[cid - 1]
        if name not in named:
            raise DatasetError(f"{box_path}: no box for {name}")
        boxes[i] = named[name]
    return Frame(
        frame_id=frame_id,
        rgb=rgb,
        depth=depth_raw.astype(np.float32) / np.float32(meta["factor_depth"]),
        label=label,
        class_ids=ids,
        poses=meta["poses"],
        K=meta["intrinsic_matrix"],
        camera_pose=meta["rotation_translation_matrix"],
        centers=meta["center"],
        boxes=boxes,
        factor_depth=float(meta["factor_depth"]),
    )


def _require(path: Path) -> None:
    if not path.is_file():
        raise DatasetError(f"{path}: no such file")


def _read_text(path: Path) -> str:
    _require(path)
    try:
        return path.read_text()
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not a text file ({exc})") from exc


def _read_image(path: Path, flags: int, dtype: type) -> np.ndarray:
    _require(path)
    image = cv2.imread(str(path), flags)
    if image is None:
        raise DatasetError(f"{path}: not a readable image")
    if image.dtype != dtype:
        raise DatasetError(f"{path}: expected {np.dtype(dtype).name} pixels, got {image.dtype}")
    return image


def fresh_partial(root: str | Path) -> Path:
    """The empty sibling ``<root>.partial`` that a dataset writer fills and then renames to
    ``root``, so that a writer stopped midway leaves no folder that reads as a whole dataset (what
    an earlier stopped writer left there is removed)."""
    root = Path(root).resolve()
    partial = root.with_name(root.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    return partial
