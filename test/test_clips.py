"""Clip sampling and augmentation over the YCB-Video layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from videopose_ros.data import clips
from videopose_ros.data.synthetic import SynthConfig, generate_dataset
from videopose_ros.data.ycb_video import DatasetError, load_frame
from videopose_ros.model import CPU
from videopose_ros.train_config import TrainConfig


def test_steps_and_indices_end_on_the_key_frame() -> None:
    assert clips.feasible_steps(9, 10, 10) == [1]
    assert clips.feasible_steps(8, 10, 10) == []
    assert clips.feasible_steps(27, 10, 10) == [1, 2, 3]
    assert clips.clip_indices(27, 10, 3) == [0, 3, 6, 9, 12, 15, 18, 21, 24, 27]


def test_grown_boxes_contain_the_original_and_grow_at_most_ten_percent() -> None:
    rng = np.random.default_rng(0)
    boxes = np.tile([10.0, 20.0, 110.0, 70.0], (2000, 1))
    grown = clips.grow_boxes(boxes, rng)
    assert np.all(grown[:, :2] <= boxes[:, :2]) and np.all(grown[:, 2:] >= boxes[:, 2:])
    growth = (grown[:, 2:] - grown[:, :2]) / (boxes[:, 2:] - boxes[:, :2]) - 1
    assert growth.min() >= 0 and growth.max() <= 0.1 + 1e-12 and growth.max() > 0.09


@given(st.floats(0.05, 0.95), st.integers(0, 2**31 - 1))
@settings(max_examples=25, deadline=None)
def test_fragments_lie_inside_their_box_at_their_share_of_each_side(probability: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    boxes = np.tile([10.0, 20.0, 110.0, 70.0], (400, 1)) + rng.uniform(0, 50, size=(400, 1))
    cut = clips.fragment_boxes(boxes, rng, probability)
    changed = np.any(cut != boxes, axis=1)
    assert np.all(cut[:, :2] >= boxes[:, :2] - 1e-9) and np.all(cut[:, 2:] <= boxes[:, 2:] + 1e-9)
    share = (cut[changed, 2:] - cut[changed, :2]) / (boxes[changed, 2:] - boxes[changed, :2])
    assert np.all((share >= 0.35 - 1e-9) & (share <= 0.75 + 1e-9))
    # binomial: 400 draws, 5 standard deviations
    assert abs(changed.mean() - probability) <= 5 * np.sqrt(probability * (1 - probability) / 400)


def test_colour_jitter_and_noise_keep_the_range_and_change_the_image() -> None:
    rng = np.random.default_rng(0)
    images = rng.random((3, 8, 8, 3)).astype(np.float32)
    out = clips.add_noise(clips.colour_jitter(images, rng), rng)
    assert out.min() >= 0 and out.max() <= 1 and not np.allclose(out, images)


@pytest.fixture(scope="module")
def clip_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("clips")
    generate_dataset(root, SynthConfig(sequences=2, frames=12, seed=3, width=320, height=240), progress=False,
                     workers=1)
    return root


def test_dataset_item_reads_the_clip_frames_at_the_model_size(clip_root: Path) -> None:
    config = clips.ClipConfig(clip_length=4, max_step=3, input_height=120, input_width=160, augment=False)
    data = clips.YCBVideoClips(clip_root, "train", config)
    assert len(data) == 12 - 3  # key frames with three frames before them
    item = data[len(data) - 1]
    sequence, key = data.keys[len(data) - 1]
    ids = data.sequences[sequence]
    # find the step by matching camera poses against the frames on disk
    frames = None
    for n in clips.feasible_steps(key, 4, 3):
        candidate = [load_frame(clip_root, ids[i]) for i in clips.clip_indices(key, 4, n)]
        if all(np.allclose(c.camera_pose, item["camera_poses"][t].numpy()) for t, c in enumerate(candidate)):
            frames = candidate
    assert frames is not None, "the clip's frames are frames of its sequence, 1:n:4n ending on the key"
    assert item["frames"].shape == (4, 3, 120, 160) and item["label"].shape == (4, 120, 160)
    valid = item["valid"].numpy()
    common = set(frames[0].class_ids.tolist())
    for f in frames[1:]:
        common &= set(f.class_ids.tolist())
    assert set(item["class_ids"].numpy()[valid].tolist()) == common
    # K scaled to the model size: projecting a pose origin gives the halved (pixel-centre aligned) centre
    K = item["K"].numpy()
    for slot in np.flatnonzero(valid):
        cid = item["class_ids"][slot].item()
        row = int(np.flatnonzero(frames[-1].class_ids == cid)[0])
        t = item["poses"][-1, slot, :3, 3].numpy()
        uv = (K @ t)[:2] / t[2]
        np.testing.assert_allclose(uv, (frames[-1].centers[row] + 0.5) / 2 - 0.5, atol=1e-9)
        box = item["boxes"][-1, slot].numpy()
        edges = frames[-1].boxes[row] + np.array([-0.5, -0.5, 0.5, 0.5])  # pixel extents -> edges
        np.testing.assert_allclose(box, (edges + 0.5) / 2 - 0.5, atol=1e-9)
    q = item["quaternions"][-1, 0].numpy()
    assert abs(np.linalg.norm(q) - 1) < 1e-12


def test_augmented_items_differ_by_epoch_but_repeat_for_the_same_epoch(clip_root: Path) -> None:
    data = clips.YCBVideoClips(clip_root, "train", clips.ClipConfig(clip_length=3, max_step=2, input_height=240,
                                                                     input_width=320))
    a, b = data[5], data[5]
    torch.testing.assert_close(a["frames"], b["frames"])
    data.set_epoch(1)
    c = data[5]
    assert not torch.equal(a["frames"], c["frames"])


def test_too_short_sequences_are_a_clear_error(clip_root: Path) -> None:
    with pytest.raises(DatasetError, match="no key frame has 19 frames before it"):
        clips.YCBVideoClips(clip_root, "train", clips.ClipConfig(clip_length=20))


def test_sparse_key_frames_take_their_history_from_the_sequence_folder(clip_root: Path) -> None:
    # keyframe.txt lists every 5th frame of the validation sequence: 0001/000005 and 0001/000010
    data = clips.YCBVideoClips(clip_root, "keyframe", clips.ClipConfig(clip_length=5, max_step=2, augment=False))
    assert data.keys == [("0001", 4), ("0001", 9)]
    item = data[1]
    assert item["frames"].shape[0] == 5
    last = load_frame(clip_root, "0001/000010")
    np.testing.assert_allclose(item["camera_poses"][-1].numpy(), last.camera_pose)


def test_box_fragment_cuts_the_clip_boxes_inside_the_annotated_ones(clip_root: Path) -> None:
    plain = clips.ClipConfig(clip_length=3, max_step=2, input_height=120, input_width=160, augment=False)
    cut = clips.ClipConfig(clip_length=3, max_step=2, input_height=120, input_width=160, augment=True,
                           box_growth=0.0, box_fragment=1.0)
    a, b = clips.YCBVideoClips(clip_root, "train", plain)[5], clips.YCBVideoClips(clip_root, "train", cut)[5]
    assert torch.equal(a["camera_poses"], b["camera_poses"])  # the same frames: only the boxes differ
    valid = a["valid"]
    box, part = a["boxes"][:, valid], b["boxes"][:, valid]
    assert torch.all(part[..., :2] >= box[..., :2] - 1e-9) and torch.all(part[..., 2:] <= box[..., 2:] + 1e-9)
    sides = (part[..., 2:] - part[..., :2]) / (box[..., 2:] - box[..., :2])
    assert torch.all(sides <= 0.75 + 1e-9) and torch.all(sides >= 0.35 - 1e-9)


def test_a_box_fragment_rate_outside_zero_to_one_is_refused() -> None:
    with pytest.raises(ValueError, match=r"clip\.box_fragment is a probability"):
        TrainConfig(model=CPU, clip=clips.ClipConfig(box_fragment=1.5))
    assert TrainConfig(model=CPU, clip=clips.ClipConfig(box_fragment=0.1)).clip.box_fragment == 0.1
