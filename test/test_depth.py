"""The depth input and the depth stage: any depth Image decodes right or is refused with
``MessageError`` (generated messages), ICP against a rendered depth image recovers the pose, the
rigid fit agrees with scipy's, and bad depth keeps the RGB estimate with the reason."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from msg_adapters.sensors import MessageError, depth_to_metres
from videopose_ros.data.ycb_video import list_frames, load_classes, load_frame, load_model_points
from videopose_ros.evaluate import gt_boxes
from videopose_ros.inference.depth import (
    DepthTask,
    ObjectModel,
    kabsch,
    refine_objects,
    refine_with_depth,
    spread_rotations,
)
from videopose_ros.inference.frames import DepthConfig


def _depth_message(values: np.ndarray, encoding: str, big_endian: bool, padding: int) -> SimpleNamespace:
    """An Image as a driver would send it: ``values`` (H x W) in the encoding's unit and byte order,
    each row followed by ``padding`` bytes."""
    height, width = values.shape
    dtype = np.dtype("u2" if encoding == "16UC1" else "f4").newbyteorder(">" if big_endian else "<")
    rows = values.astype(dtype).view(np.uint8).reshape(height, -1)
    padded = np.concatenate([rows, np.full((height, padding), 0xAB, np.uint8)], axis=1)
    return SimpleNamespace(height=height, width=width, step=padded.shape[1], encoding=encoding,
                           is_bigendian=int(big_endian), data=padded.tobytes())


@settings(max_examples=150, deadline=None)
@given(height=st.integers(1, 9), width=st.integers(1, 9), padding=st.integers(0, 7), big_endian=st.booleans(),
       encoding=st.sampled_from(["16UC1", "32FC1"]), seed=st.integers(0, 2**32 - 1))
def test_any_depth_image_decodes_to_metres(height: int, width: int, padding: int, big_endian: bool, encoding: str,
                                          seed: int) -> None:
    rng = np.random.default_rng(seed)
    if encoding == "16UC1":
        raw = rng.integers(0, 65536, size=(height, width))
        expected = raw / 1000.0
    else:
        raw = rng.uniform(0.0, 10.0, size=(height, width)).astype(np.float32)
        raw[rng.random(raw.shape) < 0.2] = np.nan  # no reading
        raw[rng.random(raw.shape) < 0.1] = -1.0  # nonsense: no reading either
        expected = np.where(np.isfinite(raw) & (raw > 0), raw, 0.0)
    depth = depth_to_metres(_depth_message(raw, encoding, big_endian, padding))
    assert depth.shape == (height, width) and depth.dtype == np.float32
    np.testing.assert_allclose(depth, expected, rtol=1e-6, atol=1e-6)


@settings(max_examples=150, deadline=None)
@given(height=st.integers(1, 6), width=st.integers(1, 6), cut=st.integers(1, 40),
       encoding=st.sampled_from(["16UC1", "32FC1", "16SC1", "mono16", "rgb8", "", "32FC3"]), step_short=st.booleans())
def test_a_malformed_depth_image_is_refused_with_a_reason(height: int, width: int, cut: int, encoding: str,
                                                          step_short: bool) -> None:
    size = 2 if encoding == "16UC1" else 4
    msg = _depth_message(np.ones((height, width)), "16UC1" if size == 2 else "32FC1", False, 0)
    msg.encoding = encoding
    if encoding in ("16UC1", "32FC1"):
        if step_short:
            msg.step = width * size - 1
        else:
            msg.data = msg.data[: max(0, len(msg.data) - cut)]
    with pytest.raises(MessageError):
        depth_to_metres(msg)


def test_the_rigid_fit_agrees_with_scipy() -> None:
    rng = np.random.default_rng(4)
    source = rng.normal(size=(50, 3))
    truth = Rotation.random(random_state=5)
    target = truth.apply(source) + np.array([0.1, -0.2, 0.7])
    R, t = kabsch(source, target)
    expected, _ = Rotation.align_vectors(target - target.mean(0), source - source.mean(0))
    np.testing.assert_allclose(R, expected.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(source @ R.T + t, target, atol=1e-9)


def test_spread_rotations_cover_the_rotation_group() -> None:
    """Every probe rotation lies within 75 degrees of one of the 24 (the best 24, the binary
    octahedral group, reach 63), and the spread covers better than 24 random rotations do: the
    restarts leave no region of SO(3) unvisited."""

    def covering_degrees(rotations: Rotation) -> float:
        probes = Rotation.random(500, random_state=1)
        return float(np.degrees(max(np.min((rotations * p.inv()).magnitude()) for p in probes)))

    spread = covering_degrees(Rotation.from_matrix(np.stack(spread_rotations(24))))
    random_sets = [covering_degrees(Rotation.random(24, random_state=seed)) for seed in range(5)]
    assert spread < 75.0 and spread < min(random_sets), (spread, random_sets)


def _objects(root: Path) -> list[tuple]:
    classes = load_classes(root)
    models = {n: ObjectModel.from_points(load_model_points(root, n)) for n in classes}
    out = []
    for frame_id in list_frames(root, "0000")[:3]:
        frame = load_frame(root, frame_id, classes)
        for i, class_id in enumerate(frame.class_ids):
            if np.count_nonzero(frame.label == class_id) > 150:  # well visible
                out.append((frame, gt_boxes(frame)[i], frame.poses[i], models[classes[class_id - 1]]))
    return out


@pytest.mark.parametrize("turn_degrees", [0.0, 25.0])
def test_icp_recovers_the_pose_from_the_rendered_depth(synthetic_root: Path, turn_degrees: float) -> None:
    """From a translation 8 cm off along the ray and a rotation off by ``turn_degrees``, the depth
    stage lands within 1 cm of the true position of well visible objects (median)."""
    errors = []
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    turn = Rotation.from_rotvec(np.radians(turn_degrees) * axis).as_matrix()
    for frame, box, pose, model in _objects(synthetic_root):
        start_t = pose[:3, 3] * (pose[2, 3] + 0.08) / pose[2, 3]
        result = refine_with_depth(turn @ pose[:3, :3], start_t, box, frame.depth, frame.K, model, None, DepthConfig())
        assert result.measured and result.pixels >= 30
        errors.append(np.linalg.norm(result.translation - pose[:3, 3]))
    assert len(errors) >= 5 and np.median(errors) < 0.01, errors


@pytest.mark.parametrize("max_ms", [None, 1000.0])
def test_a_frames_objects_refined_together_give_what_each_gives_alone(synthetic_root: Path, max_ms: float | None
                                                                      ) -> None:
    """The batched ICP keeps the objects apart: every object of a frame (starts spread over SO(3)
    for some, an object off the image between them) gets the result it gets on its own."""
    objects = _objects(synthetic_root)
    frame = objects[0][0]
    own = [(box, pose, model) for f, box, pose, model in objects if f is frame]
    assert len(own) >= 2
    config = DepthConfig(max_ms=max_ms)
    spread = spread_rotations(6)
    tasks = [DepthTask(pose[:3, :3], pose[:3, 3] * 1.05, box, model, None, spread[: 3 * (i % 2)])
             for i, (box, pose, model) in enumerate(own)]
    tasks.insert(1, DepthTask(own[0][1][:3, :3], own[0][1][:3, 3], np.array([-50.0, -50.0, -10.0, -10.0]),
                              own[0][2]))
    together = refine_objects(tasks, frame.depth, frame.K, config)
    alone = [refine_objects([task], frame.depth, frame.K, config)[0] for task in tasks]
    assert [r.measured for r in together] == [r.measured for r in alone] == [True, False] + [True] * (len(own) - 1)
    for a, b in zip(together, alone, strict=True):
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-9)
        np.testing.assert_allclose(a.translation, b.translation, atol=1e-9)
        assert a.pixels == b.pixels and a.reason == b.reason
        assert np.isnan(a.rms_m) == np.isnan(b.rms_m) and (np.isnan(a.rms_m) or abs(a.rms_m - b.rms_m) < 1e-9)


@pytest.mark.parametrize("bad", ["zeros", "nan", "outside"])
def test_without_depth_pixels_the_rgb_estimate_is_kept_with_the_reason(synthetic_root: Path, bad: str) -> None:
    frame, box, pose, model = _objects(synthetic_root)[0]
    depth = np.zeros_like(frame.depth) if bad == "zeros" else np.full_like(frame.depth, np.nan)
    if bad == "outside":
        depth, box = frame.depth, np.array([-50.0, -50.0, -10.0, -10.0])  # a box off the image
    result = refine_with_depth(pose[:3, :3], pose[:3, 3], box, depth, frame.K, model, None, DepthConfig())
    assert not result.measured and result.reason == "too few depth pixels"
    np.testing.assert_array_equal(result.translation, pose[:3, 3])
    np.testing.assert_array_equal(result.rotation, pose[:3, :3])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.floats(0.02, 0.4), spread=st.floats(0.5, 3.0))
def test_nearest_point_table_is_within_a_cell_diagonal_of_the_exact_search(seed: int, size: float,
                                                                          spread: float) -> None:
    """ICP's nearest points come from a lookup table: each returned distance is a true distance to a
    model point, and exceeds scipy's exact nearest distance by at most one cell diagonal (inside the
    table's box); far outside it the answers are still real model points."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    points = rng.normal(size=(500, 3)) * size * rng.uniform(0.2, 1.0, size=3)
    model = ObjectModel.from_points(points)
    query = rng.normal(size=(400, 3)) * size * spread
    distance, index = model.query(query)
    exact, _ = cKDTree(points).query(query)
    np.testing.assert_allclose(distance, np.linalg.norm(query - points[index], axis=1))
    table = model.closest
    inside = np.all((query >= table.origin) & (query < table.origin + np.array(table.index.shape) * table.cell), axis=1)
    assert np.all(distance[inside] <= exact[inside] + np.sqrt(3.0) * table.cell + 1e-12)
    assert np.all(distance >= exact - 1e-12)
    bounded, _ = model.query(query, upper=float(np.median(distance)))
    assert np.array_equal(np.isinf(bounded), distance > np.median(distance))
