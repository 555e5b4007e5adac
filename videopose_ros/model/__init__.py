"""The VideoPose network: encoder, decoders, ROI Align, temporal blocks with warped memory, heads."""

from videopose_ros.model.config import CPU, CPU_OBJECT, PAPER, ModelConfig
from videopose_ros.model.videopose import ClipOutput, Rois, StepOutput, TemporalState, VideoPose

__all__ = ["CPU", "CPU_OBJECT", "PAPER", "ClipOutput", "ModelConfig", "Rois", "StepOutput", "TemporalState",
           "VideoPose"]
