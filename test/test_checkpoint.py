"""Checkpoints round-trip as data (weights_only) and refuse other classes or damaged files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from videopose_ros.data.shapes import YCB_CLASSES
from videopose_ros.model import ModelConfig, Rois, VideoPose
from videopose_ros.model.checkpoint import (
    DENSE_MODULES,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
    warm_start,
)

TINY = ModelConfig(input_height=64, input_width=64, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=8, head_width=16)


def test_round_trip_gives_the_same_outputs(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = VideoPose(TINY).eval()
    save_checkpoint(tmp_path / "m.pt", model, YCB_CLASSES, epoch=3)
    loaded, classes, extra = load_checkpoint(tmp_path / "m.pt", expected_classes=YCB_CLASSES)
    assert classes == list(YCB_CLASSES) and extra == {"epoch": 3} and loaded.config == TINY
    image, pose = torch.rand(1, 3, 64, 64), torch.eye(4)[None]
    K = torch.tensor([[[60.0, 0.0, 31.5], [0.0, 60.0, 31.5], [0.0, 0.0, 1.0]]])
    rois = Rois(torch.tensor([[4.0, 4.0, 40.0, 50.0]]), torch.tensor([0]), torch.tensor([5]))
    with torch.no_grad():
        a = model.step(image, K, pose, rois).pose.translation
        b = loaded.step(image, K, pose, rois).pose.translation
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    # plain data: loads with weights_only=True, no pickled classes
    assert set(torch.load(tmp_path / "m.pt", weights_only=True)) == {"format", "config", "classes", "state_dict",
                                                                      "extra"}


def test_refuses_a_checkpoint_for_other_classes(tmp_path: Path) -> None:
    five = ModelConfig(**{**TINY.to_dict(), "num_classes": 5})
    save_checkpoint(tmp_path / "five.pt", VideoPose(five), YCB_CLASSES[:5])
    with pytest.raises(CheckpointError, match="trained for other classes"):
        load_checkpoint(tmp_path / "five.pt", expected_classes=YCB_CLASSES)
    with pytest.raises(ValueError, match="class names"):
        save_checkpoint(tmp_path / "x.pt", VideoPose(five), YCB_CLASSES)


def test_damaged_or_foreign_files_are_named(tmp_path: Path) -> None:
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"junk\.pt: not a readable checkpoint") as junk:
        load_checkpoint(tmp_path / "junk.pt")
    assert "weights_only" not in str(junk.value)  # torch's advice to unpickle code is not passed on
    torch.save({"format": "videopose-checkpoint-1", "extra": Path("x")}, tmp_path / "code.pt")  # a pickled class
    with pytest.raises(CheckpointError, match="read as data only"):
        load_checkpoint(tmp_path / "code.pt")
    (tmp_path / "cut.pt").write_bytes((tmp_path / "code.pt").read_bytes()[:100])  # a truncated zip archive
    with pytest.raises(CheckpointError, match=r"cut\.pt: not a readable checkpoint \(RuntimeError"):
        load_checkpoint(tmp_path / "cut.pt")
    torch.save({"weights": torch.zeros(1)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a videopose checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")


def test_recurrent_model_warm_started_from_single_frame_twin_computes_the_same(tmp_path) -> None:
    config = ModelConfig(input_height=64, input_width=96, width=0.125, embed_channels=8, decoder_channels=8,
                         memory_channels=8, fused_channels=16, head_width=32, temporal="none")
    torch.manual_seed(0)
    single = VideoPose(config).eval()
    torch.nn.init.normal_(single.heads.rot_out.weight, std=0.5)
    path = tmp_path / "single.pt"
    save_checkpoint(path, single, YCB_CLASSES)
    torch.manual_seed(1)
    recurrent = VideoPose(dataclasses.replace(config, temporal="rnn")).eval()
    kept = warm_start(recurrent, path, YCB_CLASSES)
    assert kept == ["temporal.conv2.weight[:8]", "temporal.conv2.bias[:8]"]
    images = torch.rand(1, 3, 64, 96)
    K = torch.tensor([[[90.0, 0, 47.5], [0, 90.0, 31.5], [0, 0, 1]]])
    rois = Rois(torch.tensor([[10.0, 10.0, 40.0, 50.0]]), torch.zeros(1, dtype=torch.long), torch.tensor([4]))
    with torch.no_grad():
        first = recurrent.step(images, K, torch.eye(4)[None], rois)
        second = recurrent.step(images, K, torch.eye(4)[None], rois, first.state)  # with (non-zero) memory
        reference = single.step(images, K, torch.eye(4)[None], rois)
    for out in (first, second):
        torch.testing.assert_close(out.pose.quaternion, reference.pose.quaternion)
        torch.testing.assert_close(out.pose.translation, reference.pose.translation)
    assert first.state.memory.abs().sum() > 0
    with pytest.raises(CheckpointError, match="other classes"):
        warm_start(recurrent, path, YCB_CLASSES[::-1])


def test_strip_writes_a_model_only_float16_checkpoint(tmp_path: Path) -> None:
    import subprocess
    import sys

    torch.manual_seed(0)
    model = VideoPose(TINY).eval()
    save_checkpoint(tmp_path / "m.pt", model, YCB_CLASSES, step=7)
    done = subprocess.run([sys.executable, "-m", "videopose_ros.cli", "strip", str(tmp_path / "m.pt"),
                           str(tmp_path / "half.pt"), "--half"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    payload = torch.load(tmp_path / "half.pt", weights_only=True)
    assert "training" not in payload and payload["state_dict"]["heads.rot_out.weight"].dtype == torch.float16
    assert (tmp_path / "half.pt").stat().st_size < 0.6 * (tmp_path / "m.pt").stat().st_size
    loaded, _, extra = load_checkpoint(tmp_path / "half.pt")
    assert extra == {"step": 7} and loaded.heads.rot_out.weight.dtype == torch.float32
    for name, value in model.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[name], value, atol=2e-3, rtol=1e-3)


def test_dense_warm_start_takes_the_maps_from_one_run_and_the_pose_from_another(tmp_path: Path) -> None:
    """``init_dense_from``: a pose model whose dense-reading weights are zero (the object-branch
    stage) keeps its poses exactly and gains the dense run's depth and label maps exactly."""
    config = dataclasses.replace(TINY, object_crop=56, object_channels=8)
    torch.manual_seed(0)
    dense_run = VideoPose(config).eval()
    save_checkpoint(tmp_path / "dense.pt", dense_run, YCB_CLASSES)
    torch.manual_seed(1)
    pose_run = VideoPose(config).eval()
    with torch.no_grad():
        for weight in pose_run.dense_input_weights():
            weight.zero_()
    image, pose = torch.rand(1, 3, 64, 64), torch.eye(4)[None]
    K = torch.tensor([[[60.0, 0.0, 31.5], [0.0, 60.0, 31.5], [0.0, 0.0, 1.0]]])
    rois = Rois(torch.tensor([[4.0, 4.0, 40.0, 50.0]]), torch.tensor([0]), torch.tensor([5]))
    with torch.no_grad():
        before = pose_run.step(image, K, pose, rois)
        maps = dense_run.step(image, K, pose, rois).maps
        kept = warm_start(pose_run, tmp_path / "dense.pt", YCB_CLASSES, only=DENSE_MODULES)
        after = pose_run.step(image, K, pose, rois)
    assert kept == []
    torch.testing.assert_close(after.maps.label_logits, maps.label_logits, rtol=0, atol=0)
    torch.testing.assert_close(after.maps.depth, maps.depth, rtol=0, atol=0)
    torch.testing.assert_close(after.pose.quaternion, before.pose.quaternion, rtol=0, atol=0)
    torch.testing.assert_close(after.pose.translation, before.pose.translation, rtol=0, atol=0)
    assert not torch.equal(before.maps.label_logits, maps.label_logits)


def test_a_warm_start_from_a_tz_prior_model_into_one_without_it_is_refused(tmp_path: Path) -> None:
    source = tmp_path / "prior.pt"
    save_checkpoint(source, VideoPose(dataclasses.replace(TINY, tz_prior=True)), YCB_CLASSES)
    with pytest.raises(CheckpointError, match=r"set model\.tz_prior=true"):
        warm_start(VideoPose(TINY), source, YCB_CLASSES)
    assert warm_start(VideoPose(dataclasses.replace(TINY, tz_prior=True)), source, YCB_CLASSES) == []
    warm_start(VideoPose(TINY), source, YCB_CLASSES, only=DENSE_MODULES)  # the dense stage alone: no heads


@pytest.mark.parametrize("tz_prior_age", [False, True])
def test_wider_heads_warm_started_from_narrower_ones_compute_the_same(tmp_path: Path, tz_prior_age: bool) -> None:
    """model.head_width raised over a trained model's: the same poses at the start (a capacity stage
    continues from the shipped weights instead of from scratch), with new units that already compute
    something, so that their zero outgoing weights get a gradient."""
    narrow = dataclasses.replace(TINY, tz="box_scale", tz_prior=True, head_width=16)
    torch.manual_seed(0)
    source = VideoPose(narrow).eval()
    with torch.no_grad():  # trained-looking heads: every weight the widening must carry over matters
        for parameter in source.heads.parameters():
            parameter.normal_(std=0.3)
        gate = source.heads.tz_gate.gate  # unsaturated, so that its gap weights move the share
        gate.weight[:, :16].mul_(0.01)
        gate.weight[:, 16:] = torch.tensor([0.8, -0.6])
        gate.bias.zero_()
    path = tmp_path / "narrow.pt"
    save_checkpoint(path, source, YCB_CLASSES)
    torch.manual_seed(1)
    wide = VideoPose(dataclasses.replace(narrow, head_width=40, tz_prior_age=tz_prior_age)).eval()
    kept = warm_start(wide, path, YCB_CLASSES)
    assert sorted(kept) == sorted(f"heads.{layer}_hidden.{part}[16:]" for layer in ("trans", "rot")
                                  for part in ("weight", "bias"))
    image, camera = torch.rand(1, 3, 64, 64), torch.eye(4)[None]
    K = torch.tensor([[[60.0, 0.0, 31.5], [0.0, 60.0, 31.5], [0.0, 0.0, 1.0]]])
    rois = Rois(torch.tensor([[4.0, 4.0, 40.0, 50.0], [20.0, 8.0, 60.0, 30.0]]), torch.tensor([0, 0]),
                torch.tensor([5, 9]))
    with torch.no_grad():
        first = (wide.step(image, K, camera, rois), source.step(image, K, camera, rois))
        # the second step, its boxes shrunk (the box-scale Tz grows), reads a Tz prior far from its own
        # Tz: every carried weight of the gate counts too
        later = Rois(rois.boxes * 0.6 + 8.0, rois.batch_index, rois.class_ids)
        second = (wide.step(image, K, camera, later, first[0].state),
                  source.step(image, K, camera, later, first[1].state))
    for widened, reference in (first, second):
        torch.testing.assert_close(widened.pose.quaternion, reference.pose.quaternion)
        torch.testing.assert_close(widened.pose.translation, reference.pose.translation)
    assert wide.heads.trans_hidden.weight[16:].abs().sum() > 0  # the new units compute something already
