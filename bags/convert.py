"""``videopose convert``: a YCB-Video sequence (real or synthetic) -> one rosbag2 bag in MCAP.

Frames stream one at a time (memory stays flat in the sequence length). Stamps follow the frame
number at the recording rate, so ``step`` keeps the real time gaps. A bag is written under a
temporary name and renamed when complete: a failure (an unreadable frame, reported with its
path) never leaves a half-written bag under the final name.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import shutil
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bags import topics
from msg_adapters.detections import boxes_to_detection2d_array, detection3d, poses_to_marker_array
from msg_adapters.sensors import camera_pose_to_odometry, metres_to_depth_image, model_to_camera_info, rgb_to_image
from msg_adapters.types import header
from msg_adapters.typestore import bag_types, bag_typestore
from videopose_ros.data.ycb_video import (
    DatasetError,
    Frame,
    list_frames,
    list_sequences,
    load_classes,
    load_frame,
    load_model_points,
    read_image_set,
)
from videopose_ros.geometry import matrix_to_quat
from videopose_ros.inference.frames import ObjectPose

DEFAULT_RATE_HZ = 30.0
DATASET_KEY = "videopose.dataset_root"


def object_extents(root: str | Path, classes: Sequence[str]) -> dict[str, np.ndarray]:
    """Per class, the size (x, y, z, metres) of its model points' bounding box."""
    extents = {}
    for name in classes:
        points = load_model_points(root, name)
        extents[name] = points.max(axis=0) - points.min(axis=0)
    return extents


def frame_stamp_ns(frame_id: str, rate_hz: float) -> int:
    """Stamp of a frame: its number (1-based, as YCB-Video counts) at the recording rate."""
    return round(int(frame_id.split("/")[1]) * 1e9 / rate_hz)


def _frame_messages(frame: Frame, classes: Sequence[str], extents: dict[str, np.ndarray], stamp: int) -> dict:
    """Every topic's message of one frame (rosbags classes)."""
    types = bag_types()
    cam = header(types, stamp, topics.CAMERA_FRAME)
    h, w = frame.label.shape
    names = [classes[int(c) - 1] for c in frame.class_ids]
    instances = [str(names[: i + 1].count(name)) for i, name in enumerate(names)]  # 1, 2, ... per class
    objects = [detection3d(types, cam, name, frame.poses[i], 1.0, extents[name], instances[i])
               for i, name in enumerate(names)]
    edges = frame.boxes + np.array([-0.5, -0.5, 0.5, 0.5])
    gt_poses = [ObjectPose(int(c), names[i], int(c), frame.poses[i][:3, :3], matrix_to_quat(frame.poses[i][:3, :3]),
                           frame.poses[i][:3, 3], edges[i], 1.0) for i, c in enumerate(frame.class_ids)]
    return {
        topics.CAMERA_INFO: model_to_camera_info(types, frame.K, w, h, cam),
        topics.ODOM: camera_pose_to_odometry(types, frame.camera_pose, header(types, stamp, topics.WORLD_FRAME),
                                             topics.CAMERA_FRAME),
        topics.COLOR: rgb_to_image(types, frame.rgb, cam),
        topics.DEPTH: metres_to_depth_image(types, frame.depth, cam),
        topics.GT_OBJECTS: types.new("vision_msgs/msg/Detection3DArray", header=cam, detections=objects),
        topics.GT_BOXES: boxes_to_detection2d_array(types, cam, names, edges, ids=instances),
        topics.GT_MARKERS: poses_to_marker_array(types, cam, gt_poses, extents, namespace="ground_truth"),
    }


def convert_sequence(root: str | Path, sequence: str, out_dir: str | Path, step: int = 1,
                     rate_hz: float = DEFAULT_RATE_HZ, compression: str = "zstd", progress: object = None) -> Path:
    """Write ``out_dir/<sequence>`` (a rosbag2 folder with one .mcap) and return it.

    ``progress`` is an optional ``multiprocessing.Value`` counting converted frames."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    if step < 1:
        raise ValueError(f"step must be at least 1, got {step}")
    if compression not in ("zstd", "none"):
        raise ValueError(f"compression must be zstd or none, got {compression!r}")
    root, out_dir = Path(root), Path(out_dir)
    classes = load_classes(root)
    extents = object_extents(root, classes)
    frame_ids = list_frames(root, sequence)[::step]
    if not frame_ids:
        raise DatasetError(f"{root / 'data' / sequence}: no frames")
    final = out_dir / sequence
    partial = out_dir / f".{sequence}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = bag_typestore()
    writer = Writer(partial, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression == "zstd":
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.set_custom_data(DATASET_KEY, str(root.resolve()))  # where replay finds the model points
    try:
        writer.open()
        connections = {topic: writer.add_connection(topic, msgtype, typestore=store)
                       for topic, msgtype in topics.TYPES.items()}
        for frame_id in frame_ids:
            frame = load_frame(root, frame_id, classes)
            stamp = frame_stamp_ns(frame_id, rate_hz)
            for topic, msg in _frame_messages(frame, classes, extents, stamp).items():
                writer.write(connections[topic], stamp, store.serialize_cdr(msg, topics.TYPES[topic]))
            if progress is not None:
                with progress.get_lock():
                    progress.value += 1
        writer.close()
    except BaseException:
        with contextlib.suppress(Exception):  # the original error is the one to report
            writer.close()
        shutil.rmtree(partial, ignore_errors=True)
        raise
    shutil.rmtree(final, ignore_errors=True)
    for mcap in partial.glob("*.mcap"):  # rosbags names the file after the folder; keep them in step
        mcap.rename(partial / f"{sequence}.mcap")
    metadata = partial / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace(f".{sequence}.partial", sequence))
    partial.rename(final)
    return final


def sequences_of(root: str | Path, sequences: Sequence[str] | None, split: str | None) -> list[str]:
    """The sequences to convert: those named, those of an image set, or all of them."""
    if sequences:
        return list(sequences)
    if split:
        return sorted({f.split("/")[0] for f in read_image_set(root, split)})
    return list_sequences(root)


_PROGRESS = None


def _init_worker(counter: object) -> None:
    global _PROGRESS
    _PROGRESS = counter
    import cv2

    cv2.setNumThreads(1)


def _convert_one(args: tuple) -> Path:
    return convert_sequence(*args, progress=_PROGRESS)


@dataclass
class ConvertReport:
    written: list[Path]
    failed: dict[str, str]  # sequence -> error
    frames: int
    seconds: float


def convert_dataset(root: str | Path, out_dir: str | Path, sequences: Sequence[str] | None = None,
                    split: str | None = None, step: int = 1, rate_hz: float = DEFAULT_RATE_HZ, jobs: int = 1,
                    compression: str = "zstd", show_progress: bool = True) -> ConvertReport:
    """Convert sequences in parallel; one failing sequence does not stop the others."""
    names = sequences_of(root, sequences, split)
    total = sum(len(list_frames(root, s)[::step]) for s in names)
    ctx = multiprocessing.get_context("spawn")
    counter = ctx.Value("i", 0)
    written, failed = [], {}
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx, initializer=_init_worker,
                             initargs=(counter,)) as pool, tqdm(total=total, unit="frame", desc="convert",
                                                                disable=not show_progress) as bar:
        futures = {pool.submit(_convert_one, (root, s, out_dir, step, rate_hz, compression)): s for s in names}
        pending = set(futures)
        while pending:
            done = {f for f in pending if f.done()}
            for future in as_completed(done) if done else ():
                try:
                    written.append(future.result())
                except (DatasetError, OSError, ValueError) as exc:
                    failed[futures[future]] = str(exc)
            pending -= done
            bar.update(counter.value - bar.n)
            time.sleep(0.1)
        bar.update(counter.value - bar.n)
    return ConvertReport(sorted(written), failed, counter.value, time.perf_counter() - start)
