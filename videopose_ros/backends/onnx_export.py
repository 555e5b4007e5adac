"""ONNX export of ``VideoPose.step`` as two graphs, a manifest, and a cache keyed by checkpoint hash.

- ``dense.onnx``: image (1, 3, H, W) in [0, 1] at the model's fixed input size -> the ``FrameMaps``
  (depth, label logits, conv5, depth-decoder features, coarse depth);
- ``objects.onnx``: those maps, R boxes and class ids (R dynamic), K and the camera pose of the
  image and, for temporal models, the previous memory of each ROI with the boxes and camera poses
  it was pooled under (and, with ``tz_prior``, the previous translation estimates) -> quaternion,
  translation, centre, Tz and the new memory.

A new track enters with zero memory (its previous box and pose: the current ones), which is what
eager torch does without a state, since warping zeros gives zeros.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import logging
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from videopose_ros.backends import MANIFEST
from videopose_ros.model import Rois, TemporalState, VideoPose
from videopose_ros.model.checkpoint import CheckpointError, load_checkpoint
from videopose_ros.model.config import ModelConfig
from videopose_ros.model.videopose import FrameMaps

FORMAT = "videopose-onnx-1"
DEFAULT_OPSET = 18  # GridSample (16) and Einsum (12) are in; onnxruntime and OpenVINO read 18
DENSE_OUTPUTS = ("depth", "label_logits", "conv5", "depth_features", "depth_coarse")
FRAME_INPUTS = ("conv5", "depth_features", "depth_coarse", "boxes", "class_ids", "K", "camera_pose")
IMAGE_INPUT = "image"  # an input of objects.onnx too when the model has the object branch
MEMORY_INPUTS = ("memory", "prev_boxes", "prev_camera_pose")
PRIOR_INPUT = "prev_translation"  # a memory input too when the model has tz_prior
AGE_INPUT = "prev_estimates"  # and this one when it has tz_prior_age
PER_ROI_INPUTS = ("boxes", "class_ids", *MEMORY_INPUTS, PRIOR_INPUT, AGE_INPUT)  # one row per ROI: the dynamic axis
POSE_OUTPUTS = ("quaternion", "translation", "center", "tz")
MEMORY_OUTPUT = "new_memory"
MAX_ROIS = 256  # the bound of the dynamic ROI axis the exporter is given


class ExportError(ValueError):
    """An export folder that cannot be used; the message names the folder and the reason."""


class DenseGraph(nn.Module):
    """``VideoPose.encode`` with tensor outputs."""

    def __init__(self, model: VideoPose) -> None:
        super().__init__()
        self.model = model

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, ...]:
        maps = self.model.encode(image)
        return maps.depth, maps.label_logits, maps.conv5, maps.depth_features, maps.depth_coarse


def frame_inputs(config: ModelConfig) -> tuple[str, ...]:
    """The per-frame inputs of objects.onnx: the maps, the image where the object branch crops it,
    the ROIs and the camera."""
    return (*FRAME_INPUTS[:3], IMAGE_INPUT, *FRAME_INPUTS[3:]) if config.object_crop else FRAME_INPUTS


def memory_inputs(config: ModelConfig) -> tuple[str, ...]:
    """The previous-step inputs of objects.onnx: none for the single-frame model."""
    if config.temporal == "none":
        return ()
    prior = (PRIOR_INPUT,) if config.tz_prior else ()
    return (*MEMORY_INPUTS, *prior, *((AGE_INPUT,) if config.tz_prior_age else ()))


class ObjectGraph(nn.Module):
    """``VideoPose.temporal_step`` for the ROIs of one image, memory in and out as tensors."""

    def __init__(self, model: VideoPose) -> None:
        super().__init__()
        self.model = model

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``frame_inputs(config)`` in order, then ``memory_inputs(config)``."""
        image = None
        if self.model.config.object_crop:
            conv5, depth_features, depth_coarse, image, boxes, class_ids, K, camera_pose, *previous = inputs
        else:
            conv5, depth_features, depth_coarse, boxes, class_ids, K, camera_pose, *previous = inputs
        # the full-size maps are not read by the per-object part
        maps = FrameMaps(depth_coarse, depth_coarse, conv5, depth_features, depth_coarse, image)
        rois = Rois(boxes, torch.zeros_like(class_ids), class_ids)
        state = TemporalState(*previous) if previous else None
        pose, new_state = self.model.temporal_step(maps, rois, K, camera_pose, state)
        outputs = (pose.quaternion, pose.translation, pose.center, pose.tz)
        return (*outputs, new_state.memory) if previous else outputs


@dataclass(frozen=True)
class ExportedModel:
    """An export folder that has been checked: its manifest, config and graph files."""

    folder: Path
    manifest: dict

    @property
    def config(self) -> ModelConfig:
        return ModelConfig.from_dict(self.manifest["config"])

    @property
    def classes(self) -> list[str]:
        return list(self.manifest["classes"])

    def graph(self, name: str) -> Path:
        return self.folder / self.manifest["graphs"][name]["file"]


def _shape(x: torch.Tensor, dynamic_rows: bool = False) -> list[int | str]:
    return ["rois" if dynamic_rows and i == 0 else int(s) for i, s in enumerate(x.shape)]


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """The dynamo exporter's progress lines, deprecation warnings and torchvision notes are noise
    for a user who asked for an export; errors still raise."""
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with open(os.devnull, "w") as devnull, warnings.catch_warnings(), contextlib.redirect_stdout(devnull):
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)


def _example_inputs(model: VideoPose, rois: int = 2) -> tuple[torch.Tensor, tuple[torch.Tensor, ...]]:
    """An image and per-object inputs of the right shapes (values only steer tracing)."""
    cfg = model.config
    generator = torch.Generator().manual_seed(0)
    image = torch.rand(1, 3, cfg.input_height, cfg.input_width, generator=generator)
    with torch.inference_mode():
        maps = model.encode(image)
    w, h = cfg.input_width, cfg.input_height
    boxes = torch.tensor([[0.1 * w, 0.1 * h, 0.4 * w, 0.5 * h], [0.5 * w, 0.3 * h, 0.9 * w, 0.9 * h]])[:rois]
    class_ids = torch.arange(1, rois + 1, dtype=torch.long)
    f = 1066.778 * w / 640.0
    K = torch.tensor([[[f, 0.0, w / 2], [0.0, f, h / 2], [0.0, 0.0, 1.0]]])
    pose = torch.eye(4)[None]
    image_input = (image.clone(),) if cfg.object_crop else ()
    frame = (maps.conv5.clone(), maps.depth_features.clone(), maps.depth_coarse.clone(), *image_input, boxes,
             class_ids, K, pose)
    if not model.temporal.has_memory:
        return image, frame
    memory = torch.rand(rois, cfg.memory_channels, cfg.roi_size, cfg.roi_size, generator=generator)
    previous = (memory, boxes + 2.0, pose.expand(rois, 4, 4).clone())
    if cfg.tz_prior:
        previous += (torch.tensor([[0.1, -0.05, 0.8], [0.0, 0.0, 0.0]])[:rois],)  # one track with a prior, one without
    if cfg.tz_prior_age:
        previous += (torch.tensor([3.0, 0.0])[:rois],)  # three estimates behind the prior, none
    return image, (*frame, *previous)


def export_onnx(model: VideoPose, classes: Sequence[str], out_dir: str | Path, opset: int = DEFAULT_OPSET,
                source: dict | None = None) -> ExportedModel:
    """Export ``model`` (BatchNorm folded, eval mode; the caller's model is not changed) into
    ``out_dir``: both graphs, each passing ``onnx.checker``, and ``manifest.json``."""
    import onnx

    if len(classes) != model.config.num_classes:
        raise ValueError(f"{len(classes)} class names for a model of {model.config.num_classes} classes")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    net = copy.deepcopy(model).cpu().float().eval()
    net.encoder.fuse_batchnorm()
    image, object_inputs = _example_inputs(net)
    object_names = frame_inputs(net.config) + memory_inputs(net.config)
    output_names = POSE_OUTPUTS + ((MEMORY_OUTPUT,) if net.temporal.has_memory else ())
    rows = torch.export.Dim("rois", min=1, max=MAX_ROIS)
    per_frame = {"conv5": None, "depth_features": None, "depth_coarse": None, IMAGE_INPUT: None,
                 "boxes": {0: rows}, "class_ids": {0: rows}, "K": None, "camera_pose": None}
    dynamic = [per_frame[name] for name in frame_inputs(net.config)]
    dynamic += [{0: rows}] * len(memory_inputs(net.config))
    dynamic = {"inputs": tuple(dynamic)}
    with torch.no_grad(), _quiet_exporter():
        dense_outputs = DenseGraph(net)(image)
        torch.onnx.export(DenseGraph(net), (image,), str(out / "dense.onnx"), input_names=["image"],
                          output_names=list(DENSE_OUTPUTS), opset_version=opset, dynamo=True,
                          external_data=False)
        torch.onnx.export(ObjectGraph(net), object_inputs, str(out / "objects.onnx"),
                          input_names=list(object_names), output_names=list(output_names), opset_version=opset,
                          dynamo=True, dynamic_shapes=dynamic, external_data=False)
        pose_outputs = ObjectGraph(net)(*object_inputs)
    for name in ("dense.onnx", "objects.onnx"):
        onnx.checker.check_model(str(out / name), full_check=True)
    manifest = {
        "format": FORMAT,
        "opset": opset,
        "torch": torch.__version__,
        "config": net.config.to_dict(),
        "classes": list(classes),
        "source": source or {},
        "graphs": {
            "dense": {"file": "dense.onnx", "inputs": {"image": _shape(image)},
                      "outputs": {n: _shape(t) for n, t in zip(DENSE_OUTPUTS, dense_outputs, strict=True)}},
            "objects": {"file": "objects.onnx",
                        "inputs": {n: _shape(t, n in PER_ROI_INPUTS)
                                   for n, t in zip(object_names, object_inputs, strict=True)},
                        "outputs": {n: _shape(t, True) for n, t in zip(output_names, pose_outputs, strict=True)}},
        },
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return ExportedModel(out, manifest)


def read_export(folder: str | Path) -> ExportedModel:
    """A checked export folder; a folder without a readable manifest or a graph file is refused."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise ExportError(f"{folder}: not an export folder (no {MANIFEST}; run `videopose export`)")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ExportError(f"{path}: unreadable manifest ({exc})") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise ExportError(f"{path}: not a videopose export manifest (format {FORMAT!r} expected)")
    exported = ExportedModel(folder, manifest)
    try:
        exported.config  # noqa: B018 - validates the stored config
        graphs = [exported.graph(name) for name in ("dense", "objects")]
    except (KeyError, TypeError, ValueError) as exc:
        raise ExportError(f"{path}: incomplete manifest ({exc})") from exc
    for graph in graphs:
        if not graph.is_file():
            raise ExportError(f"{folder}: {graph.name} is missing")
    return exported


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def cache_root() -> Path:
    """Where exports made on first use are kept: ``$VIDEOPOSE_CACHE``, else the XDG cache folder."""
    if os.environ.get("VIDEOPOSE_CACHE"):
        return Path(os.environ["VIDEOPOSE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "videopose_ros"


def export_for_checkpoint(checkpoint: str | Path | None, opset: int = DEFAULT_OPSET,
                          cache: str | Path | None = None) -> ExportedModel:
    """The export of a checkpoint (None: the shipped one), made once and then found again in the
    cache by the checkpoint file's SHA-256 (and the opset and torch version that made it)."""
    if checkpoint is None:
        from videopose_ros.weights import default_checkpoint

        checkpoint = default_checkpoint()
    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise CheckpointError(f"{checkpoint}: no such file")
    sha = file_sha256(checkpoint)
    root = Path(cache) if cache is not None else cache_root()
    target = root / "onnx" / f"{sha[:20]}-opset{opset}-torch{torch.__version__.split('+')[0]}"
    if (target / MANIFEST).is_file():
        return read_export(target)
    model, classes, _ = load_checkpoint(checkpoint)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".export-", dir=target.parent))
    try:
        export_onnx(model, classes, staging, opset, source={"checkpoint": str(checkpoint), "sha256": sha})
        try:
            os.replace(staging, target)
        except OSError:  # another process finished the same export first
            if not (target / MANIFEST).is_file():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return read_export(target)
