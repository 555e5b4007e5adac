"""Inference backends: the ONNX export (checker, manifest, cache), onnxruntime and OpenVINO
streaming a synthetic sequence as eager torch does, with the memory carried frame to frame, and
the errors a user gets for a wrong folder or option."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from videopose_ros.backends import TorchBackend, open_backend
from videopose_ros.backends.onnx_export import ExportError, export_for_checkpoint, read_export
from videopose_ros.backends.quantize import calibration_images
from videopose_ros.cli import main
from videopose_ros.data.synthetic import SynthConfig, SyntheticSequence
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import EngineFrame, ExternalBox, ObjectPose
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.model.checkpoint import load_checkpoint, save_checkpoint

POSITION_TOLERANCE_M = 1e-4
ROTATION_TOLERANCE_RAD = 1e-3
SEQUENCE = SynthConfig(sequences=1, frames=8, seed=5, width=640, height=480)
TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32)


@pytest.fixture(scope="module")
def shipped_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped temporal checkpoint exported once into a private cache."""
    return export_for_checkpoint(None, cache=tmp_path_factory.mktemp("cache")).folder


@pytest.fixture(scope="module")
def frames() -> list[EngineFrame]:
    """A moving camera over a synthetic scene at 640x480, ground-truth boxes as external boxes."""
    _, classes, _ = load_checkpoint()
    sequence = SyntheticSequence(SEQUENCE, 0)
    out = []
    for i in range(SEQUENCE.frames):
        frame = sequence.frame(i)
        boxes = [ExternalBox(classes[c - 1], b + np.array([-0.5, -0.5, 0.5, 0.5]))
                 for c, b in zip(frame.class_ids, frame.boxes, strict=True)]
        out.append(EngineFrame(frame.rgb, frame.K, i / 30.0, frame.camera_pose, boxes))
    return out


def _stream(engine: PoseEstimator, frames: list[EngineFrame]) -> list[list[ObjectPose]]:
    return [engine.step(frame) for frame in frames]


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _largest_differences(a: list[list[ObjectPose]], b: list[list[ObjectPose]]) -> tuple[float, float]:
    """Largest position (m) and rotation (rad) difference between two runs, object by object."""
    dt, dr = 0.0, 0.0
    for frame_a, frame_b in zip(a, b, strict=True):
        assert [p.class_id for p in frame_a] == [p.class_id for p in frame_b]
        for pa, pb in zip(frame_a, frame_b, strict=True):
            dt = max(dt, float(np.abs(pa.translation - pb.translation).max()))
            dr = max(dr, _rotation_angle(pa.rotation, pb.rotation))
    return dt, dr


def _assert_rounded_not_broken(a: list[list[ObjectPose]], b: list[list[ObjectPose]], rotation_rad: float) -> None:
    """A lower precision moves every translation a little (not at all: it was not applied) and
    leaves the rotations of all tracks but one within ``rotation_rad``, their median far below.
    One track may turn away: near a shape's ambiguity (measured: the potted meat can of this
    sequence, 63 degrees in frame 2 under bf16 with the default roi_growth) the rotation output
    changes discontinuously, and the memory carries the difference on."""
    dt, _ = _largest_differences(a, b)
    assert 0.0 < dt < 0.05
    by_track: dict[int, float] = {}
    angles = []
    for frame_a, frame_b in zip(a, b, strict=True):
        for pa, pb in zip(frame_a, frame_b, strict=True):
            angles.append(_rotation_angle(pa.rotation, pb.rotation))
            by_track[pa.track_id] = max(by_track.get(pa.track_id, 0.0), angles[-1])
    assert float(np.median(angles)) < 0.02
    assert sum(angle > rotation_rad for angle in by_track.values()) <= 1, by_track


@pytest.fixture(scope="module")
def eager(frames: list[EngineFrame]) -> list[list[ObjectPose]]:
    return _stream(PoseEstimator.from_checkpoint(backend="torch"), frames)


def test_both_graphs_pass_the_checker_and_the_manifest_describes_them(shipped_export: Path) -> None:
    manifest = json.loads((shipped_export / "manifest.json").read_text())
    for graph in ("dense", "objects"):
        path = shipped_export / manifest["graphs"][graph]["file"]
        onnx.checker.check_model(str(path), full_check=True)
        loaded = onnx.load(str(path), load_external_data=False)
        assert [i.name for i in loaded.graph.input] == list(manifest["graphs"][graph]["inputs"])
        assert [o.name for o in loaded.graph.output] == list(manifest["graphs"][graph]["outputs"])
    config = ModelConfig.from_dict(manifest["config"])
    assert manifest["graphs"]["dense"]["inputs"]["image"] == [1, 3, config.input_height, config.input_width]
    objects = manifest["graphs"]["objects"]["inputs"]
    assert objects["memory"] == ["rois", config.memory_channels, config.roi_size, config.roi_size]
    assert objects["boxes"] == ["rois", 4] and objects["K"] == [1, 3, 3]
    assert len(manifest["classes"]) == config.num_classes and manifest["opset"] == 18


@pytest.mark.slow
def test_the_cache_is_keyed_by_the_checkpoint_and_reused(tmp_path: Path) -> None:
    torch.manual_seed(2)
    model = VideoPose(TINY)
    classes = [f"c{i}" for i in range(TINY.num_classes)]
    first, second = tmp_path / "a.pt", tmp_path / "b.pt"
    save_checkpoint(first, model, classes)
    with torch.no_grad():
        model.heads.trans_z.bias.add_(0.1)  # other weights: another export
    save_checkpoint(second, model, classes)
    cache = tmp_path / "cache"
    exported = export_for_checkpoint(first, cache=cache)
    made = exported.graph("dense").stat().st_mtime_ns
    again = export_for_checkpoint(first, cache=cache)
    assert again.folder == exported.folder and again.graph("dense").stat().st_mtime_ns == made
    assert export_for_checkpoint(second, cache=cache).folder != exported.folder
    assert exported.folder.name.startswith(exported.manifest["source"]["sha256"][:20])
    assert sorted(p.name for p in (cache / "onnx").iterdir()) == sorted(
        p.folder.name for p in (exported, export_for_checkpoint(second, cache=cache)))  # no staging left behind


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
def test_backend_streams_the_poses_of_eager_torch(backend: str, shipped_export: Path, frames: list[EngineFrame],
                                                  eager: list[list[ObjectPose]]) -> None:
    engine = PoseEstimator.from_checkpoint(shipped_export, backend=backend)
    assert engine.backend.name == backend and engine.uses_memory
    dt, dr = _largest_differences(_stream(engine, frames), eager)
    assert dt <= POSITION_TOLERANCE_M and dr <= ROTATION_TOLERANCE_RAD
    assert engine.memory.tracks and all(t.memory is not None for t in engine.memory.tracks.values())


def test_the_memory_carried_between_frames_changes_the_poses(frames: list[EngineFrame],
                                                             eager: list[list[ObjectPose]]) -> None:
    """Without this, the equality above would not show that the backends carry the memory."""
    engine = PoseEstimator.from_checkpoint(backend="torch")
    fresh = []
    for frame in frames:
        engine.reset()
        fresh.append(engine.step(frame))
    assert max(_largest_differences(fresh[:1], eager[:1])) < 1e-6  # the first frame has no history
    dt, dr = _largest_differences(fresh[1:], eager[1:])
    assert dt > 10 * POSITION_TOLERANCE_M or dr > 10 * ROTATION_TOLERANCE_RAD


def test_label_head_proposals_agree_across_backends(shipped_export: Path, frames: list[EngineFrame]) -> None:
    unboxed = [EngineFrame(f.rgb, f.K, f.stamp, f.camera_pose) for f in frames[:3]]
    torch_run = _stream(PoseEstimator.from_checkpoint(backend="torch"), unboxed)
    ort_run = _stream(PoseEstimator.from_checkpoint(shipped_export, backend="onnxruntime"), unboxed)
    assert any(torch_run)
    dt, dr = _largest_differences(ort_run, torch_run)
    assert dt <= POSITION_TOLERANCE_M and dr <= ROTATION_TOLERANCE_RAD


def test_bfloat16_torch_stays_near_float32(frames: list[EngineFrame], eager: list[list[ObjectPose]]) -> None:
    engine = PoseEstimator.from_checkpoint(backend="torch", precision="bfloat16")
    _assert_rounded_not_broken(_stream(engine, frames[:3]), eager[:3], 0.1)


def test_int8_dense_graph_is_calibrated_and_stays_near_float32(shipped_export: Path, frames: list[EngineFrame],
                                                               eager: list[list[ObjectPose]]) -> None:
    engine = PoseEstimator.from_checkpoint(shipped_export, backend="onnxruntime", precision="int8")
    manifest = json.loads((shipped_export / "manifest.json").read_text())
    int8 = manifest["graphs"]["dense_int8"]
    assert int8["inputs"] == manifest["graphs"]["dense"]["inputs"]
    assert "synthetic frames" in int8["quantization"]["calibration"]
    graph = onnx.load(str(shipped_export / int8["file"]))
    onnx.checker.check_model(graph)
    assert any(node.op_type == "QuantizeLinear" for node in graph.graph.node)
    _assert_rounded_not_broken(_stream(engine, frames[:3]), eager[:3], 0.2)


def test_calibration_frames_are_what_the_engine_feeds() -> None:
    images = list(calibration_images(TINY, count=5))
    assert len(images) == 5 and all(i.shape == (1, 3, 96, 128) and i.dtype == np.float32 for i in images)
    assert all(i.min() >= 0.0 and i.max() <= 1.0 for i in images)
    np.testing.assert_array_equal(images[0], next(calibration_images(TINY, count=1)))  # same seed, same frames
    assert not np.array_equal(images[0], images[1])


def test_wrong_folders_and_options_are_refused_with_the_reason(shipped_export: Path, tmp_path: Path) -> None:
    with pytest.raises(ExportError, match=r"no manifest\.json"):
        read_export(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ExportError, match="unreadable manifest"):
        read_export(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "videopose-onnx-1", "config": {}, "classes": [],
                                                        "graphs": {"dense": {"file": "dense.onnx"},
                                                                   "objects": {"file": "objects.onnx"}}}))
    with pytest.raises(ExportError, match=r"dense\.onnx is missing"):
        read_export(tmp_path)
    damaged = tmp_path / "damaged"
    shutil.copytree(shipped_export, damaged)
    (damaged / "dense.onnx").write_bytes((shipped_export / "dense.onnx").read_bytes()[:1000])  # cut short
    for backend in ("onnxruntime", "openvino"):
        with pytest.raises(ExportError, match=rf"dense\.onnx: {backend} cannot load it \(.+\)"):
            open_backend(damaged, backend)
    with pytest.raises(ValueError, match="runs on onnxruntime or openvino, not torch"):
        open_backend(shipped_export, "torch")
    with pytest.raises(ValueError, match="float32 or int8"):
        open_backend(shipped_export, "onnxruntime", precision="bfloat16")
    with pytest.raises(ValueError, match="backend must be one of"):
        open_backend(None, "tensorrt")
    with pytest.raises(ValueError, match="int8 runs on onnxruntime or openvino"):
        open_backend(None, "torch", precision="int8")


def test_torch_backend_leaves_the_callers_model_alone() -> None:
    model, _, _ = load_checkpoint()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    TorchBackend(model, precision="bfloat16")
    after = model.state_dict()
    assert before.keys() == after.keys() and all(torch.equal(before[k], after[k]) for k in before)


def test_export_command_writes_a_folder_the_backends_open(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A single-frame model: the per-object graph then has no memory inputs or outputs."""
    config = dataclasses.replace(TINY, temporal="none")
    torch.manual_seed(1)
    model = VideoPose(config).eval()
    classes = [f"c{i}" for i in range(config.num_classes)]
    checkpoint = tmp_path / "tiny.pt"
    save_checkpoint(checkpoint, model, classes)
    main(["export", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "onnx")])
    assert "onnx.checker passed" in capsys.readouterr().out
    assert "memory" not in read_export(tmp_path / "onnx").manifest["graphs"]["objects"]["inputs"]
    rgb = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    K = np.array([[110.0, 0.0, 64.0], [0.0, 110.0, 48.0], [0.0, 0.0, 1.0]])
    boxes = [ExternalBox("c2", np.array([10.0, 12.0, 60.0, 70.0])),
             ExternalBox("c9", np.array([70.0, 20.0, 120.0, 90.0]))]
    frame = EngineFrame(rgb, K, 0.0, np.eye(4), boxes)
    for backend in ("onnxruntime", "openvino"):
        engine = PoseEstimator.from_checkpoint(tmp_path / "onnx", backend=backend)
        assert not engine.uses_memory and engine.classes == classes
        dt, dr = _largest_differences([engine.step(frame)], [PoseEstimator(model, classes).step(frame)])
        assert dt <= POSITION_TOLERANCE_M and dr <= ROTATION_TOLERANCE_RAD
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "--checkpoint", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "x")])
    assert exit_info.value.code == 2
    assert "missing.pt: no such file" in capsys.readouterr().err


def _object_branch_model(prior: str, gate_bias: float = 0.0, age_weight: float = -4.0) -> VideoPose:
    """The CPU configuration with the object branch and the 6D rotation, random weights; with
    ``prior`` "tz_prior" or "tz_prior_age", the prior's gate at ``gate_bias`` (0: half open) and,
    for the latter, ``age_weight`` on its age input."""
    from videopose_ros.model import CPU

    torch.manual_seed(3)
    model = VideoPose(dataclasses.replace(CPU, object_crop=56, rotation_form="6d", tz_prior=prior != "paper_tz",
                                          tz_prior_age=prior == "tz_prior_age"))
    torch.nn.init.normal_(model.heads.rot_out.weight, std=0.05)  # rotations that depend on the features
    torch.nn.init.normal_(model.heads.trans_z.weight, std=0.05)  # and depths
    if prior != "paper_tz":
        torch.nn.init.constant_(model.heads.tz_gate.gate.bias, gate_bias)
    if prior == "tz_prior_age":
        with torch.no_grad():
            model.heads.tz_gate.gate.weight[:, -1] = age_weight
    return model


@pytest.fixture(scope="module", params=["paper_tz", "tz_prior", "tz_prior_age"])
def object_branch_checkpoint(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    _, classes, _ = load_checkpoint()
    path = tmp_path_factory.mktemp("object_branch") / f"{request.param}.pt"
    save_checkpoint(path, _object_branch_model(request.param), classes)
    return path


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
def test_the_object_branch_exports_and_streams_as_eager_torch(backend: str, object_branch_checkpoint: Path,
                                                              frames: list[EngineFrame], tmp_path: Path) -> None:
    exported = export_for_checkpoint(object_branch_checkpoint, cache=tmp_path / "cache")
    inputs = exported.manifest["graphs"]["objects"]["inputs"]
    assert "image" in inputs
    eager_run = _stream(PoseEstimator.from_checkpoint(object_branch_checkpoint, backend="torch"), frames)
    engine = PoseEstimator.from_checkpoint(exported.folder, backend=backend)
    dt, dr = _largest_differences(_stream(engine, frames), eager_run)
    assert dt <= POSITION_TOLERANCE_M and dr <= ROTATION_TOLERANCE_RAD
    config = engine.backend.config
    prior = "tz_prior_age" if config.tz_prior_age else "tz_prior" if config.tz_prior else "paper_tz"
    if config.tz_prior:  # the carried estimates matter: with the gate shut the depths move
        assert inputs["prev_translation"] == ["rois", 3]
        shut = PoseEstimator(_object_branch_model(prior, gate_bias=-50.0), load_checkpoint()[1])
        assert _largest_differences(_stream(shut, frames), eager_run)[0] > 10 * POSITION_TOLERANCE_M
    if config.tz_prior_age:  # and so do the carried counts: without the age's weight the depths move
        assert inputs["prev_estimates"] == ["rois"]
        ageless = PoseEstimator(_object_branch_model(prior, age_weight=0.0), load_checkpoint()[1])
        assert _largest_differences(_stream(ageless, frames), eager_run)[0] > 10 * POSITION_TOLERANCE_M
