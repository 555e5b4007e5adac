"""Inference backends of the engine: eager torch, and the ONNX export on ONNX Runtime or OpenVINO.

Importing this package does not import torch (``videopose --help`` and the backend choice stay
fast); ``InferenceBackend`` and ``TorchBackend`` load on first use."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from videopose_ros.backends.names import BACKENDS, PRECISIONS, available_cores, check_choice

if TYPE_CHECKING:
    from videopose_ros.backends.base import InferenceBackend
    from videopose_ros.backends.torch_backend import TorchBackend

MANIFEST = "manifest.json"  # an export folder's manifest (``onnx_export`` writes it)

__all__ = ["BACKENDS", "PRECISIONS", "InferenceBackend", "TorchBackend", "available_cores", "model_classes",
           "open_backend"]


def __getattr__(name: str) -> Any:
    if name == "InferenceBackend":
        from videopose_ros.backends.base import InferenceBackend

        return InferenceBackend
    if name == "TorchBackend":
        from videopose_ros.backends.torch_backend import TorchBackend

        return TorchBackend
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _is_export(path: str | Path | None) -> bool:
    return path is not None and (Path(path) / MANIFEST).exists()


def model_classes(path: str | Path | None) -> list[str]:
    """The class names of a checkpoint (None: the shipped one) or an export folder."""
    if _is_export(path):
        from videopose_ros.backends.onnx_export import read_export

        return read_export(path).classes  # type: ignore[arg-type]
    from videopose_ros.model.checkpoint import load_checkpoint

    return load_checkpoint(path)[1]


def open_backend(path: str | Path | None, backend: str = "torch", device: str = "cpu", precision: str = "float32",
                 threads: int | None = None) -> tuple[InferenceBackend, list[str]]:
    """The backend that runs checkpoint ``path`` (None: the shipped one) or an export folder, and
    its class names. ONNX backends export a checkpoint on first use into the cache."""
    check_choice("backend", backend, BACKENDS)
    check_choice("precision", precision, PRECISIONS)
    from videopose_ros.backends.onnx_export import export_for_checkpoint, read_export
    from videopose_ros.backends.torch_backend import TorchBackend

    is_export = _is_export(path)
    if backend == "torch":
        if is_export:
            raise ValueError(f"{path}: an export folder runs on onnxruntime or openvino, not torch")
        from videopose_ros.model.checkpoint import load_checkpoint

        model, classes, _ = load_checkpoint(path, map_location=device)
        return TorchBackend(model, device, precision, threads), classes
    if device != "cpu":
        raise ValueError(f"backend {backend} runs on the CPU here, not on {device}")
    if backend == "onnxruntime" and precision == "bfloat16":
        raise ValueError("onnxruntime runs the export in float32 or int8 (bfloat16: torch or openvino)")
    exported = read_export(path) if is_export else export_for_checkpoint(path)
    if precision == "int8":
        from videopose_ros.backends.quantize import quantize_dense

        exported = quantize_dense(exported)
    if backend == "onnxruntime":
        from videopose_ros.backends.onnxruntime_backend import OnnxRuntimeBackend

        return OnnxRuntimeBackend(exported, threads, precision), exported.classes
    from videopose_ros.backends.openvino_backend import OpenVinoBackend

    return OpenVinoBackend(exported, threads, precision), exported.classes
