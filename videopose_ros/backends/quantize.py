"""Static INT8 quantisation of the dense graph (ONNX Runtime's QDQ format), calibrated on
synthetic frames, for ``precision="int8"`` (the per-object part stays float32).

Weights are quantised per output channel, activations per tensor from their min/max over the
calibration frames; both onnxruntime and OpenVINO run the QDQ graph with integer kernels. The
calibration scenes use their own seed, so they are not the held-out ones the AUC change is
measured on.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from videopose_ros.backends.onnx_export import MANIFEST, ExportedModel
from videopose_ros.data.synthetic import SynthConfig, SyntheticSequence
from videopose_ros.model.config import ModelConfig

INT8_GRAPH = "dense_int8"
CALIBRATION_SEED = 101
CALIBRATION_FRAMES = 32


def calibration_images(config: ModelConfig, count: int = CALIBRATION_FRAMES,
                       seed: int = CALIBRATION_SEED) -> Iterator[np.ndarray]:
    """``count`` synthetic frames at the model input, as the engine feeds them: (1, 3, H, W) in [0, 1],
    spread over a few scenes and along their camera paths."""
    scenes = max(1, count // 8)
    per_scene = -(-count // scenes)
    synth = SynthConfig(sequences=scenes, frames=per_scene * 4, seed=seed, width=640, height=480)
    made = 0
    for index in range(scenes):
        sequence = SyntheticSequence(synth, index)
        for frame_number in range(0, synth.frames, 4):
            if made == count:
                return
            rgb = cv2.resize(sequence.frame(frame_number).rgb, (config.input_width, config.input_height),
                             interpolation=cv2.INTER_AREA)
            made += 1
            yield np.ascontiguousarray(rgb.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0


def quantize_dense(exported: ExportedModel, count: int = CALIBRATION_FRAMES) -> ExportedModel:
    """Add ``dense_int8.onnx`` to an export folder (written under a temporary name, then renamed,
    and the manifest rewritten the same way); a folder that has it already is returned as it is."""
    if INT8_GRAPH in exported.manifest["graphs"] and exported.graph(INT8_GRAPH).is_file():
        return exported
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Frames(CalibrationDataReader):
        def __init__(self) -> None:
            self.images = calibration_images(exported.config, count)

        def get_next(self) -> dict[str, np.ndarray] | None:
            image = next(self.images, None)
            return None if image is None else {"image": image}

    folder = exported.folder
    with tempfile.TemporaryDirectory(dir=folder, prefix=".int8-") as scratch:
        prepared = Path(scratch) / "prepared.onnx"
        quant_pre_process(str(exported.graph("dense")), str(prepared), skip_symbolic_shape=True)
        staged = Path(scratch) / "dense_int8.onnx"
        quantize_static(str(prepared), str(staged), Frames(), quant_format=QuantFormat.QDQ, per_channel=True,
                        activation_type=QuantType.QInt8, weight_type=QuantType.QInt8,
                        extra_options={"ActivationSymmetric": False, "WeightSymmetric": True})
        os.replace(staged, folder / "dense_int8.onnx")
    dense = exported.manifest["graphs"]["dense"]
    manifest = {**exported.manifest, "graphs": {**exported.manifest["graphs"], INT8_GRAPH: {
        **dense, "file": "dense_int8.onnx",
        "quantization": {"format": "QDQ", "weights": "int8 per channel", "activations": "int8 per tensor, min/max",
                         "calibration": f"{count} synthetic frames, seed {CALIBRATION_SEED}"}}}}
    staged_manifest = folder / f".{MANIFEST}.tmp"
    staged_manifest.write_text(json.dumps(manifest, indent=1) + "\n")
    os.replace(staged_manifest, folder / MANIFEST)
    return ExportedModel(folder, manifest)
