"""Model configuration: one frozen dataclass, loadable from YAML, stored inside checkpoints."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal

import yaml

TemporalKind = Literal["none", "rnn", "convgru"]
RotationKind = Literal["egocentric", "allocentric"]
TzKind = Literal["absolute", "roi_depth", "box_scale"]
RotationForm = Literal["quaternion", "6d"]


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of every part of VideoPose. The defaults are the paper's configuration at 640x480."""

    num_classes: int = 21  # object classes; the label decoder adds background as class 0
    input_height: int = 480
    input_width: int = 640
    width: float = 1.0  # VGG-16 channel multiplier (1.0 = conv1 64 ... conv5 512 channels)
    encoder_norm: str = "none"  # the paper's plain VGG-16; "batch": BatchNorm after each conv
    embed_channels: int = 64  # fused conv4_3 + conv5_3 features at stride 8, fed to the decoders
    decoder_channels: int = 64  # hidden width of the depth and label decoders
    roi_size: int = 7
    sampling_ratio: int = 2
    temporal: TemporalKind = "rnn"
    memory_channels: int = 128
    fused_channels: int = 256
    head_width: int = 512
    freeze_encoder: bool = False
    rotation: RotationKind = "egocentric"  # the paper's; "allocentric": relative to the viewing ray
    tz: TzKind = "absolute"  # the paper's; "roi_depth": from the depth decoder; "box_scale": from the box size
    rotation_form: RotationForm = "quaternion"  # the paper's; "6d": two matrix columns (Zhou et al. 2019)
    object_crop: int = 0  # 0: the paper's ROI features; S > 0: also an S x S image crop per object (8 x roi_size)
    object_channels: int = 128  # channels of the object branch's features
    tz_prior: bool = False  # temporal models: also read the track's previous Tz, moved by the camera motion
    tz_prior_age: bool = False  # tz_prior: its gate also reads how many estimates lie behind the prior

    def __post_init__(self) -> None:
        if self.temporal not in ("none", "rnn", "convgru"):
            raise ValueError(f"temporal must be none, rnn or convgru, got {self.temporal!r}")
        if self.encoder_norm not in ("none", "batch"):
            raise ValueError(f"encoder_norm must be none or batch, got {self.encoder_norm!r}")
        if self.rotation not in ("egocentric", "allocentric"):
            raise ValueError(f"rotation must be egocentric or allocentric, got {self.rotation!r}")
        if self.tz not in ("absolute", "roi_depth", "box_scale"):
            raise ValueError(f"tz must be absolute, roi_depth or box_scale, got {self.tz!r}")
        if self.rotation_form not in ("quaternion", "6d"):
            raise ValueError(f"rotation_form must be quaternion or 6d, got {self.rotation_form!r}")
        if self.object_crop and self.object_crop != 8 * self.roi_size:
            raise ValueError(f"object_crop must be 0 or 8 x roi_size = {8 * self.roi_size}, got {self.object_crop}")
        if self.tz_prior and self.temporal == "none":
            raise ValueError("tz_prior needs a temporal model (temporal: rnn or convgru): it reads the track's history")
        if self.tz_prior_age and not self.tz_prior:
            raise ValueError("tz_prior_age gives the Tz prior's gate the prior's age: it needs tz_prior")
        if self.input_height % 16 or self.input_width % 16:
            raise ValueError(f"input size must be a multiple of 16, got {self.input_width}x{self.input_height}")
        if not 0 < self.width <= 4:
            raise ValueError(f"width multiplier must be in (0, 4], got {self.width}")

    def vgg_channels(self) -> tuple[int, int, int, int, int]:
        return tuple(max(4, round(c * self.width)) for c in (64, 128, 256, 512, 512))  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ModelConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"unknown model config keys: {sorted(unknown)}")
        return cls(**values)

    @classmethod
    def from_yaml(cls, path: str | Path) -> ModelConfig:
        data = yaml.safe_load(Path(path).read_text()) or {}
        try:
            return cls.from_dict(data.get("model", data))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from exc


#: The paper's network (VGG-16 at 640x480).
PAPER = ModelConfig()
#: A CPU-sized variant: quarter-width VGG at 320x240, narrower temporal block and heads, and the
#: BatchNorm encoder, allocentric rotation and box-scale Tz that train in far fewer steps (README, "Training").
CPU = ModelConfig(
    input_height=240, input_width=320, width=0.25, embed_channels=32, decoder_channels=32,
    memory_channels=64, fused_channels=128, head_width=256, encoder_norm="batch",
    rotation="allocentric", tz="box_scale",
)
#: The CPU variant with the object-resolution branch (a 56x56 image crop per object) and the 6D
#: rotation: what ``config/train_cpu_object.yaml`` trains.
CPU_OBJECT = replace(CPU, object_crop=56, object_channels=128, rotation_form="6d")
