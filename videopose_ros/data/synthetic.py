"""Synthetic data in YCB-Video's own layout, so every tool runs without the real dataset.

Each sequence is a static scene of 3-8 of the 21 objects (simple shapes of their real size, see
``shapes``) standing or lying on a textured table, seen by a camera that moves smoothly like a
hand-held one, with an occasional faster sweep, while the light moves and dims. Frames are ray
cast (exact depth and labels) and written exactly as YCB-Video stores them. Everything is
deterministic for a seed, frame by frame: ``SyntheticSequence(config, s).frame(f)`` rebuilds any
frame without rendering the ones before it.

Options for what single frames get wrong and video can fix, all off by default (the data of a
seed stays what it was): foreground occluders that pass in front of the objects, motion blur
from the camera's motion, sudden exposure changes, and stronger sensor noise. Each draws from a
random stream of its own, so turning one on leaves every other draw of the seed unchanged.
"""

from __future__ import annotations

import dataclasses
import io
import multiprocessing
import os
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import scipy.io
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from videopose_ros.data.render import Lighting, Renderer, SceneObject, TableTexture
from videopose_ros.data.shapes import CLASS_SHAPES, YCB_CLASSES, Appearance, ClassShape, Primitive
from videopose_ros.data.ycb_video import DatasetError, fresh_partial
from videopose_ros.geometry import (
    compose,
    look_at,
    make_pose,
    project,
    rotation_about_axis,
    scale_intrinsics,
)

#: YCB-Video's intrinsics for sequences 0000-0059 at 640 x 480.
YCB_K_0000_0059 = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
FACTOR_DEPTH = 10000
MODEL_POINTS = 2620  # about as many as YCB-Video's points.xyz


def scaled_intrinsics(width: int, height: int) -> np.ndarray:
    """YCB-Video's 640x480 intrinsics resampled to another image size (pixel centres kept aligned)."""
    return scale_intrinsics(YCB_K_0000_0059, width / 640.0, height / 480.0)


@dataclass(frozen=True)
class SynthConfig:
    sequences: int = 2
    frames: int = 60
    seed: int = 0
    width: int = 640
    height: int = 480
    min_objects: int = 3
    max_objects: int = 8
    noise_sigma: float = 2.0 / 255.0
    keyframe_step: int = 5
    moving_object: bool = False  # one object is pushed across the table during the sequence, then left still
    occluders: bool = False  # an arm-like cylinder passes in front of the objects once or twice a sequence
    motion_blur: bool = False  # colour blurred along the objects' image motion while the shutter is open
    exposure_changes: bool = False  # sudden exposure steps (x0.55-1.6) that recover over about 10 frames

    def __post_init__(self) -> None:
        if not 1 <= self.min_objects <= self.max_objects <= len(YCB_CLASSES):
            raise ValueError(f"objects per scene must satisfy 1 <= min <= max <= {len(YCB_CLASSES)}, "
                             f"got {self.min_objects}-{self.max_objects}")
        if self.noise_sigma < 0:
            raise ValueError(f"noise must be >= 0, got {self.noise_sigma}")


@dataclass
class SyntheticFrame:
    """A rendered frame with its annotation, in the order YCB-Video stores objects."""

    rgb: np.ndarray
    depth_raw: np.ndarray  # uint16, 1 / FACTOR_DEPTH metres
    label: np.ndarray
    class_ids: np.ndarray  # listed objects (at least one visible pixel), 1-based
    poses: np.ndarray  # N x 4 x 4 object -> camera
    camera_pose: np.ndarray  # world -> camera
    K: np.ndarray
    centers: np.ndarray
    boxes: np.ndarray  # N x 4 label extents x1 y1 x2 y2 (inclusive pixel indices)
    occluded_pixels: int
    silhouette_pixels: int


class SyntheticSequence:
    """One static scene and its camera path; frames are rendered on demand."""

    def __init__(self, config: SynthConfig, index: int) -> None:
        self.config, self.index = config, index
        rng = np.random.default_rng([config.seed, index])
        self.K = scaled_intrinsics(config.width, config.height)
        self.objects = _place_objects(rng, config, np.random.default_rng([config.seed, index, 5]))
        self._path = _CameraPath(rng, config.frames)
        self._light = _LightPath(rng)
        self.renderer = Renderer(self.K, config.width, config.height, TableTexture(rng))
        # drawn last, from a stream of its own, so that every other draw is the same with or without it
        self.push = _Push(np.random.default_rng([config.seed, index, 2]), config.frames) if (
            config.moving_object and self.objects) else None
        self.occluder = _Occluder(np.random.default_rng([config.seed, index, 3]), config.frames) if (
            config.occluders) else None
        self.exposure = _ExposureSteps(np.random.default_rng([config.seed, index, 4]), config.frames) if (
            config.exposure_changes) else None

    @property
    def name(self) -> str:
        return f"{self.index:04d}"

    def camera_pose(self, frame: int) -> np.ndarray:
        return self._path.world_to_cam(frame)

    def image_motion(self, frame: int, open_share: float = 1.0) -> np.ndarray:
        """(du, dv) pixels that the objects' centres move, on average, while the shutter is open
        (``open_share`` of the time since the previous frame; indoors a camera keeps it open about
        the whole frame time): the streak that motion blur draws."""
        centres = self._centres_in_camera(frame, frame)
        if not len(centres):
            return np.zeros(2)
        now = project(centres[None], self.K)[0]
        before = project(self._centres_in_camera(frame, max(frame - 1, 0))[None], self.K)[0]
        return open_share * (now - before).mean(axis=0)

    def _centres_in_camera(self, frame: int, seen_from: int) -> np.ndarray:
        """(N, 3) the objects' centres at ``frame`` in the camera of frame ``seen_from``."""
        centres = np.array([o.object_to_world[:, 3] for o in self.objects_at(frame)]).reshape(-1, 4)
        return (centres @ self.camera_pose(seen_from).T)[:, :3]

    def _nearest_z(self, frame: int) -> float:
        centres = self._centres_in_camera(frame, frame)
        return float(centres[:, 2].min()) if len(centres) else 1.0

    def objects_at(self, frame: int) -> list[SceneObject]:
        """The scene at ``frame``: every object where it was placed, but the pushed one on its way."""
        if self.push is None:
            return self.objects
        moved = self.objects[0]
        offset = make_pose(np.eye(3), self.push.offset(frame))
        return [dataclasses.replace(moved, object_to_world=compose(offset, moved.object_to_world)), *self.objects[1:]]

    def frame(self, frame: int) -> SyntheticFrame:
        world_to_cam = self.camera_pose(frame)
        lighting = self._light.at(frame, world_to_cam)
        if self.exposure is not None:
            lighting = dataclasses.replace(lighting, exposure=lighting.exposure * self.exposure.gain(frame))
        rng = np.random.default_rng([self.config.seed, self.index, frame, 1])
        objects = self.objects_at(frame)
        scene = objects
        if self.occluder is not None and (occluder := self.occluder.at(frame, world_to_cam,
                                                                        self._nearest_z(frame))) is not None:
            scene = [*objects, occluder]  # class 0: background in the labels, never listed
        out = self.renderer.render(scene, world_to_cam, lighting, self.config.noise_sigma, rng)
        if self.config.motion_blur:
            out.rgb = blur_along(out.rgb, self.image_motion(frame))
        listed = np.flatnonzero(out.visible_pixels[: len(objects)] > 0)
        poses = np.array([compose(world_to_cam, objects[k].object_to_world) for k in listed]).reshape(-1, 4, 4)
        class_ids = np.array([objects[k].class_id for k in listed], dtype=np.int64)
        centers = project(poses[:, :3, 3][:, None, :], self.K)[:, 0, :] if len(listed) else np.zeros((0, 2))
        boxes = out.extents[listed].reshape(-1, 4)
        depth_raw = np.rint(out.depth * FACTOR_DEPTH)
        depth_raw[depth_raw > np.iinfo(np.uint16).max] = 0  # beyond the 16-bit range: unknown
        depth_raw = depth_raw.astype(np.uint16)
        silhouette = int(out.silhouette_pixels[listed].sum())
        return SyntheticFrame(
            rgb=out.rgb,
            depth_raw=depth_raw,
            label=out.label,
            class_ids=class_ids,
            poses=poses,
            camera_pose=world_to_cam,
            K=self.K,
            centers=centers,
            boxes=boxes,
            occluded_pixels=silhouette - int(out.visible_pixels[listed].sum()),
            silhouette_pixels=silhouette,
        )


def _rest_rotation(rng: np.random.Generator, name: str) -> np.ndarray:
    """A stable resting orientation: upright, or (for some objects) lying on a side; random yaw."""
    yaw = rotation_about_axis((0, 0, 1), rng.uniform(0, 2 * np.pi))
    flat = name in {"011_banana", "037_scissors", "051_large_clamp", "052_extra_large_clamp"}
    if not flat and rng.random() < 0.3:
        return yaw @ rotation_about_axis((1, 0, 0) if rng.random() < 0.5 else (0, 1, 0), np.pi / 2)
    return yaw


def _place_objects(rng: np.random.Generator, config: SynthConfig, spare: np.random.Generator) -> list[SceneObject]:
    """``min_objects``-``max_objects`` distinct objects resting on the table top, close together but
    not interpenetrating. When the table is full before ``min_objects``, other classes are tried
    (from ``spare``, a stream of its own, so that scenes that fit stay as they were)."""
    count = int(rng.integers(config.min_objects, config.max_objects + 1))
    names = rng.choice(len(YCB_CLASSES), size=count, replace=False)
    placed: list[tuple[np.ndarray, float]] = []
    objects: list[SceneObject] = []
    for class_index in names:
        if (obj := _place_one(rng, int(class_index), placed)) is not None:
            objects.append(obj)
    for class_index in spare.permutation(np.setdiff1d(np.arange(len(YCB_CLASSES)), names)):
        if len(objects) >= config.min_objects:
            break
        if (obj := _place_one(spare, int(class_index), placed)) is not None:
            objects.append(obj)
    return objects


def _place_one(rng: np.random.Generator, class_index: int,
               placed: list[tuple[np.ndarray, float]]) -> SceneObject | None:
    """The object of ``class_index`` at a free spot of the table (appended to ``placed``), or None
    when 200 tries find none."""
    name = YCB_CLASSES[class_index]
    shape = CLASS_SHAPES[name]
    R = _rest_rotation(rng, name)
    pts = shape.sample_surface(800, np.random.default_rng(0)) @ R.T
    footprint = float(np.max(np.linalg.norm(pts[:, :2], axis=1)))
    for _ in range(200):
        xy = rng.uniform(-0.18, 0.18, size=2)
        if all(np.linalg.norm(xy - c) > r + footprint + 0.005 for c, r in placed):
            break
    else:
        return None  # the table is full
    placed.append((xy, footprint))
    position = np.array([xy[0], xy[1], -pts[:, 2].min()])
    return SceneObject(class_index + 1, shape, make_pose(R, position))


class _Push:
    """The first object pushed 12-18 cm across the table, along a straight line away from the
    table's centre, between a third and a half of the sequence (smoothly started and stopped),
    then left still."""

    def __init__(self, rng: np.random.Generator, frames: int) -> None:
        self.start, self.stop = frames // 3, max(frames // 3 + 1, frames // 2)
        angle = rng.uniform(0, 2 * np.pi)
        self.vector = rng.uniform(0.12, 0.18) * np.array([np.cos(angle), np.sin(angle), 0.0])

    def offset(self, frame: int) -> np.ndarray:
        s = np.clip((frame - self.start) / (self.stop - self.start), 0.0, 1.0)
        return self.vector * (3 * s**2 - 2 * s**3)


#: The occluder: a cylinder of an arm's size (radius 3 cm, 50 cm long).
OCCLUDER_SHAPE = ClassShape("occluder", (Primitive("cylinder", (0.03, 0.03, 0.25)),),
                            Appearance((0.62, 0.48, 0.40), (0.55, 0.42, 0.35), "grain", symmetric=True))


class _Occluder:
    """One or two passes of an arm in front of the objects: it enters at one side of the image,
    crosses it between the camera and the nearest object (55-90 % of the way to 15 cm before that
    object's centre) and leaves at the other, each pass over 20-35 % of the sequence."""

    def __init__(self, rng: np.random.Generator, frames: int) -> None:
        self.passes = []
        for _ in range(int(rng.integers(1, 3))):
            length = max(2, int(rng.uniform(0.2, 0.35) * frames))
            start = int(rng.integers(0, max(frames - length, 0) + 1))
            self.passes.append((start, length, rng.uniform(0.55, 0.9), rng.uniform(-0.08, 0.08),
                                float(np.sign(rng.uniform(-1, 1))), rng.uniform(-0.5, 0.5)))

    def at(self, frame: int, world_to_cam: np.ndarray, nearest_z: float) -> SceneObject | None:
        """The arm at ``frame`` (None between passes); ``nearest_z``: the nearest object centre's depth."""
        for start, length, share, height, direction, tilt in self.passes:
            s = (frame - start) / length
            if 0.0 <= s <= 1.0:
                distance = share * max(nearest_z - 0.15, 0.2)
                x = direction * (2.0 * s - 1.0) * 0.6 * distance  # the view is about +-0.3 x distance wide
                arm = make_pose(rotation_about_axis((0, 0, 1), tilt) @ rotation_about_axis((1, 0, 0), np.pi / 2),
                                np.array([x, height, distance]))  # long axis roughly along the image's columns
                return SceneObject(0, OCCLUDER_SHAPE, compose(np.linalg.inv(world_to_cam), arm))
        return None


class _ExposureSteps:
    """An auto-exposure that misjudges: 1-3 times a sequence the gain jumps by x0.55-1.6 and
    recovers exponentially (time constant 4 frames)."""

    def __init__(self, rng: np.random.Generator, frames: int) -> None:
        count = int(rng.integers(1, 4))
        self.steps = [(int(rng.integers(0, max(frames, 1))), float(rng.choice([rng.uniform(0.55, 0.8),
                                                                                rng.uniform(1.25, 1.6)])))
                      for _ in range(count)]

    def gain(self, frame: int) -> float:
        gain = 1.0
        for start, factor in self.steps:
            if frame >= start:
                gain *= 1.0 + (factor - 1.0) * np.exp(-(frame - start) / 4.0)
        return gain


def blur_along(rgb: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """``rgb`` averaged along the streak ``motion`` (du, dv pixels): a line kernel as long as the
    motion, centred. Under a pixel of motion leaves the image as it is."""
    length = float(np.hypot(*motion))
    if length < 1.0:
        return rgb
    size = int(np.ceil(length)) | 1
    kernel = np.zeros((size, size), np.float32)
    c = size // 2
    direction = motion / length
    for s in np.linspace(-length / 2, length / 2, 4 * size):
        kernel[round(c + s * direction[1]), round(c + s * direction[0])] += 1.0
    return cv2.filter2D(rgb, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REPLICATE)


class _CameraPath:
    """Orbit around the table centre at a changing distance and height, hand-held jitter on top,
    and one or two short bursts of faster motion."""

    def __init__(self, rng: np.random.Generator, frames: int) -> None:
        self.frames = max(frames, 1)
        self.azimuth0 = rng.uniform(0, 2 * np.pi)
        self.sweep = np.radians(rng.uniform(40, 120)) * np.sign(rng.uniform(-1, 1))
        self.elev = (np.radians(rng.uniform(22, 42)), np.radians(rng.uniform(5, 12)), rng.uniform(0, 2 * np.pi))
        self.radius = (rng.uniform(0.9, 1.15), rng.uniform(0.05, 0.15), rng.uniform(0, 2 * np.pi))
        n_bursts = int(rng.integers(1, 3))
        self.bursts = [(rng.uniform(0.1, 0.9), rng.uniform(0.02, 0.06), rng.uniform(0.3, 0.6)) for _ in range(n_bursts)]
        self.jitter = [(rng.normal(0, 0.003, 3), rng.uniform(0.1, 0.6), rng.uniform(0, 2 * np.pi, 3)) for _ in range(3)]
        self.roll = (np.radians(rng.uniform(1, 4)), rng.uniform(0.05, 0.2), rng.uniform(0, 2 * np.pi))

    def _progress(self, s: float) -> float:
        """Fraction of the sweep done at time s in [0, 1]; each burst adds a smooth, quick step."""
        base = s
        for centre, width, extra in self.bursts:
            base += extra * 0.5 * (1 + np.tanh((s - centre) / width))
        total = 1 + sum(extra for _, _, extra in self.bursts)
        return base / total

    def world_to_cam(self, frame: int) -> np.ndarray:
        s = frame / self.frames
        azimuth = self.azimuth0 + self.sweep * self._progress(s)
        elevation = self.elev[0] + self.elev[1] * np.sin(2 * np.pi * s + self.elev[2])
        radius = self.radius[0] + self.radius[1] * np.sin(4 * np.pi * s + self.radius[2])
        eye = radius * np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        for amplitude, freq, phase in self.jitter:
            eye = eye + amplitude * np.sin(freq * frame + phase)
        target = np.array([0.0, 0.0, 0.04]) + 0.3 * self.jitter[0][0] * np.cos(0.07 * frame)
        world_to_cam = look_at(eye, target)
        roll = rotation_about_axis((0, 0, 1), self.roll[0] * np.sin(self.roll[1] * frame + self.roll[2]))
        world_to_cam[:3, :] = roll @ world_to_cam[:3, :]
        return world_to_cam


class _LightPath:
    """A light above the table that drifts around and slowly changes brightness."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.phase = rng.uniform(0, 2 * np.pi, 3)
        self.speed = rng.uniform(0.01, 0.04, 2)

    def at(self, frame: int, world_to_cam: np.ndarray) -> Lighting:
        angle = self.phase[0] + self.speed[0] * frame
        towards = np.array([0.5 * np.cos(angle), 0.5 * np.sin(angle), 1.0])
        direction = world_to_cam[:3, :3] @ (towards / np.linalg.norm(towards))
        exposure = 0.95 + 0.15 * np.sin(self.speed[1] * frame + self.phase[1])
        return Lighting(direction, ambient=0.35, diffuse=0.75, exposure=float(exposure))


def write_frame(root: Path, sequence: str, frame_number: int, frame: SyntheticFrame) -> None:
    """Write the five files of one frame exactly as YCB-Video stores them."""
    folder = root / "data" / sequence
    stem = folder / f"{frame_number:06d}"
    png = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]  # fast, still small
    cv2.imwrite(f"{stem}-color.png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR), png)
    cv2.imwrite(f"{stem}-depth.png", frame.depth_raw, png)
    rle = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]  # labels: runs
    cv2.imwrite(f"{stem}-label.png", frame.label, rle)
    n = len(frame.class_ids)
    poses = np.moveaxis(frame.poses[:, :3, :], 0, 2)  # 3 x 4 x N
    meta = {
        "poses": poses[:, :, 0] if n == 1 else poses,  # MATLAB drops a trailing singleton dimension
        "cls_indexes": frame.class_ids.astype(np.float64).reshape(n, 1),
        "intrinsic_matrix": frame.K,
        "factor_depth": np.array([[float(FACTOR_DEPTH)]]),
        "center": frame.centers.reshape(n, 2),
        "rotation_translation_matrix": frame.camera_pose[:3, :],
    }
    _save_mat(Path(f"{stem}-meta.mat"), meta)
    names = [YCB_CLASSES[c - 1] for c in frame.class_ids]
    lines = [f"{name} {b[0]:.2f} {b[1]:.2f} {b[2]:.2f} {b[3]:.2f}" for name, b in zip(names, frame.boxes, strict=True)]
    (folder / f"{frame_number:06d}-box.txt").write_text("".join(line + "\n" for line in lines))


def _save_mat(path: Path, fields: dict[str, np.ndarray]) -> None:
    """``scipy.io.savemat`` with a fixed header text instead of the creation time, so that the same
    seed writes byte-identical files (the header's 116 text bytes carry no data)."""
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, fields, do_compression=False)
    data = bytearray(buffer.getvalue())
    data[:116] = b"MATLAB 5.0 MAT-file, written by videopose synth".ljust(116)
    path.write_bytes(bytes(data))


def write_static_files(root: Path, config: SynthConfig, sequence_names: list[str]) -> None:
    """classes.txt, models/<name>/points.xyz and image_sets/{train,val,keyframe,all}.txt (``all``:
    every frame, so that a held-out set is scored whole with ``videopose eval --split all``)."""
    (root / "classes.txt").write_text("".join(f"{name}\n" for name in YCB_CLASSES))
    for i, name in enumerate(YCB_CLASSES):
        folder = root / "models" / name
        folder.mkdir(parents=True, exist_ok=True)
        points = CLASS_SHAPES[name].sample_surface(MODEL_POINTS, np.random.default_rng([config.seed, 1000 + i]))
        np.savetxt(folder / "points.xyz", points, fmt="%.6f")
    n_val = max(1, round(0.2 * len(sequence_names))) if len(sequence_names) > 1 else 0
    train_seqs = sequence_names[: len(sequence_names) - n_val] if n_val else sequence_names
    val_seqs = sequence_names[len(sequence_names) - n_val :] if n_val else sequence_names
    ids = {s: [f"{s}/{f:06d}" for f in range(1, config.frames + 1)] for s in sequence_names}
    sets = {
        "train": [i for s in train_seqs for i in ids[s]],
        "val": [i for s in val_seqs for i in ids[s]],
        "keyframe": [i for s in val_seqs for i in ids[s][config.keyframe_step - 1 :: config.keyframe_step]],
        "all": [i for s in sequence_names for i in ids[s]],
    }
    (root / "image_sets").mkdir(parents=True, exist_ok=True)
    for name, lines in sets.items():
        (root / "image_sets" / f"{name}.txt").write_text("".join(f"{line}\n" for line in lines))


@dataclass
class SynthSummary:
    """What a generated dataset looks like, for the demo's printout."""

    root: str
    sequences: int
    frames: int
    width: int
    height: int
    objects_per_frame: tuple[float, int, int]  # mean, min, max
    occluded_share: float  # occluded object pixels / all object silhouette pixels in the image
    camera_distance: tuple[float, float]  # metres, camera to object centres, min and max
    seconds: float

    @property
    def frames_per_second(self) -> float:
        return self.sequences * self.frames / self.seconds if self.seconds > 0 else float("inf")

    def format(self) -> str:
        mean, lo, hi = self.objects_per_frame
        return "\n".join(
            [
                f"synthetic YCB-Video dataset at {self.root}",
                f"  sequences x frames     {self.sequences} x {self.frames} at {self.width}x{self.height}",
                f"  objects per frame      mean {mean:.1f}, min {lo}, max {hi}",
                f"  occluded object pixels {100 * self.occluded_share:.1f} %",
                f"  camera-object distance {self.camera_distance[0]:.2f} - {self.camera_distance[1]:.2f} m",
                f"  speed                  {self.frames_per_second:.1f} frames/s ({self.seconds:.1f} s)",
            ]
        )


@dataclass
class _ChunkStats:
    counts: list[int]
    occluded: int
    silhouette: int
    distances: list[float]


_SEQUENCE_CACHE: dict[tuple[SynthConfig, int], SyntheticSequence] = {}


def _single_threaded() -> None:
    """Worker set-up: one BLAS and one OpenCV thread each, so processes do not fight over cores."""
    threadpool_limits(1)
    cv2.setNumThreads(1)


def _render_chunk(task: tuple[Path, SynthConfig, int, range]) -> _ChunkStats:
    """Render and write some frames of one sequence (runs in a worker process)."""
    root, config, index, frames = task
    key = (config, index)
    if key not in _SEQUENCE_CACHE:
        _SEQUENCE_CACHE.clear()
        _SEQUENCE_CACHE[key] = SyntheticSequence(config, index)
    sequence = _SEQUENCE_CACHE[key]
    stats = _ChunkStats([], 0, 0, [])
    for f in frames:
        frame = sequence.frame(f)
        write_frame(root, sequence.name, f + 1, frame)
        stats.counts.append(len(frame.class_ids))
        stats.occluded += frame.occluded_pixels
        stats.silhouette += frame.silhouette_pixels
        stats.distances.extend(np.linalg.norm(frame.poses[:, :3, 3], axis=1).tolist())
    return stats


def generate_dataset(
    root: str | Path, config: SynthConfig, progress: bool = True, workers: int | None = None
) -> SynthSummary:
    """Render and write ``config.sequences`` sequences of ``config.frames`` frames under ``root``,
    spreading chunks of frames over ``workers`` processes (default: one per core).

    ``root`` must be new or an empty folder. The dataset is written beside it, at
    ``<root>.partial``, and moved to ``root`` when every frame is on disk, so that a generation
    stopped midway (Ctrl-C, a session's end) never leaves a set that reads as complete; the next
    call starts ``<root>.partial`` afresh."""
    if config.sequences < 1 or config.frames < 1:
        raise ValueError(f"need at least one sequence and one frame, got {config.sequences} x {config.frames}")
    root = Path(root)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise DatasetError(f"{root}: already exists and is not empty; synth writes a new dataset "
                           "(remove it or name another folder)")
    partial = fresh_partial(root)
    names = [f"{s:04d}" for s in range(config.sequences)]
    for name in names:
        (partial / "data" / name).mkdir(parents=True)
    write_static_files(partial, config, names)
    chunk = 8
    tasks = [
        (partial, config, s, range(f, min(f + chunk, config.frames)))
        for s in range(config.sequences)
        for f in range(0, config.frames, chunk)
    ]
    workers = max(1, min(workers or os.cpu_count() or 1, len(tasks)))
    total = _ChunkStats([], 0, 0, [])
    start = time.perf_counter()
    with tqdm(total=config.sequences * config.frames, desc="synth", unit="frame", disable=not progress) as bar:
        if workers == 1:
            results = map(_render_chunk, tasks)
            pool = None
        else:
            pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_single_threaded)
            results = pool.imap(_render_chunk, tasks)
        try:
            for stats in results:
                total.counts += stats.counts
                total.occluded += stats.occluded
                total.silhouette += stats.silhouette
                total.distances += stats.distances
                bar.update(len(stats.counts))
        finally:
            if pool is not None:
                pool.close()
                pool.join()
    partial.replace(root)  # rename(2): atomic, and it may replace an empty folder
    seconds = time.perf_counter() - start
    return SynthSummary(
        root=str(root),
        sequences=config.sequences,
        frames=config.frames,
        width=config.width,
        height=config.height,
        objects_per_frame=(float(np.mean(total.counts)), int(np.min(total.counts)), int(np.max(total.counts))),
        occluded_share=total.occluded / total.silhouette if total.silhouette else 0.0,
        camera_distance=(min(total.distances), max(total.distances)) if total.distances else (0.0, 0.0),
        seconds=seconds,
    )
