"""Eager PyTorch inference: BatchNorm folded, inference mode, channels-last convolutions on the
CPU, optional bfloat16 autocast."""

from __future__ import annotations

import copy
from contextlib import AbstractContextManager, nullcontext

import torch

from videopose_ros.backends.names import PRECISIONS, available_cores, check_choice
from videopose_ros.model import Rois, TemporalState, VideoPose
from videopose_ros.model.heads import PoseOutput
from videopose_ros.model.videopose import FrameMaps


def _float32(x: torch.Tensor | None) -> torch.Tensor | None:
    return None if x is None else x.float()


class TorchBackend:
    """Runs a copy of ``model`` (the caller's model, e.g. one being trained, is left as it is)."""

    name = "torch"

    def __init__(self, model: VideoPose, device: str | torch.device = "cpu", precision: str = "float32",
                 threads: int | None = None, channels_last: bool | None = None) -> None:
        self.precision = check_choice("precision", precision, PRECISIONS)
        if precision == "int8":
            raise ValueError("precision int8 runs on onnxruntime or openvino (the quantised export), not torch")
        # torch's intra-op pool (process-wide) sized to the cores this process may use, not the
        # machine's: in a container or under taskset more threads only contend
        torch.set_num_threads(threads or min(torch.get_num_threads(), available_cores()))
        self.device = torch.device(device)
        self.model = copy.deepcopy(model).to(self.device).eval()
        self.model.encoder.fuse_batchnorm()
        # channels-last lets oneDNN skip its layout reorders around each convolution (about a
        # third off the CPU configuration's encoder here); on a GPU the default layout is kept
        self.channels_last = self.device.type == "cpu" if channels_last is None else channels_last
        if self.channels_last:
            self.model.to(memory_format=torch.channels_last)
        self.config = self.model.config
        self.has_memory = bool(self.model.temporal.has_memory)

    def wait_until_compiled(self) -> None:
        """Nothing compiles in the background in eager torch."""

    def _autocast(self) -> AbstractContextManager[object]:
        if self.precision == "bfloat16":
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return nullcontext()

    @torch.inference_mode()
    def encode(self, image: torch.Tensor) -> FrameMaps:
        if self.channels_last:
            image = image.contiguous(memory_format=torch.channels_last)
        with self._autocast():
            maps = self.model.encode(image)
        if self.precision == "float32":
            return maps
        return FrameMaps(maps.depth.float(), maps.label_logits.float(), maps.conv5.float(),
                         maps.depth_features.float(), maps.depth_coarse.float(), image)

    @torch.inference_mode()
    def objects(self, maps: FrameMaps, rois: Rois, K: torch.Tensor, camera_pose: torch.Tensor,
                state: TemporalState | None) -> tuple[PoseOutput, TemporalState]:
        with self._autocast():
            pose, new_state = self.model.temporal_step(maps, rois, K, camera_pose, state)
        if self.precision == "float32":
            return pose, new_state
        return (PoseOutput(pose.quaternion.float(), pose.translation.float(), pose.center.float(), pose.tz.float()),
                TemporalState(_float32(new_state.memory), new_state.boxes, new_state.camera_pose,
                              _float32(new_state.translation), _float32(new_state.estimates)))
