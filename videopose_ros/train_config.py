"""The training configuration: one YAML file with model, data, clip, loss and schedule sections,
each field overridable from the command line as ``section.field=value`` or ``field=value``."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

from videopose_ros.data.clips import ClipConfig
from videopose_ros.losses import LossWeights
from videopose_ros.model.config import ModelConfig


@dataclass(frozen=True)
class DataConfig:
    root: str = "out/data/train"  # dataset root in YCB-Video's layout
    split: str = "train"  # image set of the training key frames
    val_root: str | None = None  # validation dataset (another seed); None: no validation
    val_split: str = "val"
    val_boxes: str = "gt"  # gt | predicted
    workers: int = 1  # loader processes (each runs one thread)
    model_points: int = 500  # model points per class in the pose loss


@dataclass(frozen=True)
class ScheduleConfig:
    """The paper's optimiser and schedule, plus the run's length and bookkeeping."""

    epochs: int = 100
    max_steps: int | None = None  # stop after this many optimiser steps in all (None: run all epochs)
    clips_per_epoch: int | None = None  # None: every key frame once per epoch
    batch_size: int = 2  # clips per process and step
    lr: float = 5e-4
    weight_decay: float = 1e-5
    lr_decay: float = 0.8
    lr_decay_every: int = 5  # epochs
    lr_floor: float = 1e-6
    checkpoint_every: int = 200  # steps; a checkpoint is also written at each epoch end
    keep_every: int | None = None  # steps between kept model-only snapshots step_NNNNNN.pt (None: none)
    log_every: int = 1  # steps between JSON-lines records
    seed: int = 0
    threads: int | None = None  # torch threads of the training process (None: cores / processes)
    init_from: str | None = None  # checkpoint to warm-start from (e.g. the single-frame twin)
    init_dense_from: str | None = None  # then the encoder and decoders from this one (a dense-stage run)
    size_prior: bool = False  # box_scale: start the Tz layer at the training data's apparent sizes
    dense: bool = True  # False: train the object branch alone (no encoder / decoders; needs model.object_crop)
    bf16: bool = False  # forward under bfloat16 autocast (CPUs with AMX or AVX-512 BF16); float32 weights
    # model.tz_prior: the rate of the prior's gate, new weights beside warm-started ones that a
    # fine-tune's small rate would barely move (None: lr; 0 holds a warm-started gate as it is)
    gate_lr: float | None = None
    # the temporal block's rate (None: lr): a memory grafted on a single-frame twin starts with its
    # input weights at zero, and a fine-tune's annealed rate moves them by a few thousandths (stage AY)
    temporal_lr: float | None = None
    # per object and frame after a clip's first, the chance that its pooled features are zeroed, so
    # that the pose must come from the warped memory: an objective that needs the memory (0: off)
    feature_dropout: float = 0.0


@dataclass(frozen=True)
class TrainConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    clip: ClipConfig = field(default_factory=ClipConfig)
    loss: LossWeights = field(default_factory=LossWeights)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)

    def __post_init__(self) -> None:
        if (self.clip.input_height, self.clip.input_width) != (self.model.input_height, self.model.input_width):
            raise ValueError(
                f"clip size {self.clip.input_width}x{self.clip.input_height} differs from the model input "
                f"{self.model.input_width}x{self.model.input_height}"
            )
        if self.data.val_boxes not in ("gt", "predicted"):
            raise ValueError(f"data.val_boxes must be gt or predicted, got {self.data.val_boxes!r}")
        if self.schedule.batch_size < 1 or self.schedule.epochs < 1:
            raise ValueError("schedule.batch_size and schedule.epochs must be at least 1")
        if not 0.0 <= self.schedule.feature_dropout < 1.0:
            raise ValueError(f"schedule.feature_dropout must be in [0, 1), got {self.schedule.feature_dropout}")
        if not 0.0 <= self.clip.box_fragment <= 1.0:
            raise ValueError(f"clip.box_fragment is a probability: it must be in [0, 1], got {self.clip.box_fragment}")
        if self.schedule.gate_lr is not None and not self.model.tz_prior:
            raise ValueError("schedule.gate_lr sets the rate of the Tz prior's gate: it needs model.tz_prior")
        if self.schedule.gate_lr is not None and self.schedule.gate_lr < 0:
            raise ValueError(f"schedule.gate_lr is a learning rate (0 holds the gate): it must be >= 0, got "
                             f"{self.schedule.gate_lr}")
        if self.schedule.temporal_lr is not None and self.model.temporal == "none":
            raise ValueError("schedule.temporal_lr sets the rate of the temporal block: model.temporal is none")
        if self.schedule.temporal_lr is not None and self.schedule.temporal_lr < 0:
            raise ValueError(f"schedule.temporal_lr is a learning rate: it must be >= 0, got "
                             f"{self.schedule.temporal_lr}")
        if self.loss.first_frame <= 0:
            raise ValueError(f"loss.first_frame is the weight of a clip's first frame: it must be > 0, got "
                             f"{self.loss.first_frame}")
        if self.schedule.feature_dropout and self.model.temporal == "none":
            raise ValueError("schedule.feature_dropout needs a temporal block with memory (model.temporal is none)")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        unknown = set(values) - set(SECTIONS)
        if unknown:
            raise ValueError(f"unknown config sections: {sorted(unknown)} (known: {sorted(SECTIONS)})")
        parts = {}
        for name, kind in SECTIONS.items():
            section = values.get(name) or {}
            known = {f.name for f in fields(kind)}
            extra = set(section) - known
            if extra:
                raise ValueError(f"unknown keys in {name}: {sorted(extra)}")
            section = _coerce(name, kind, section)
            parts[name] = ModelConfig.from_dict(section) if kind is ModelConfig else kind(**section)
        return cls(**parts)

    @classmethod
    def from_yaml(cls, path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"{path}: no such config file")
        try:
            values = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML ({exc})") from exc
        try:
            return apply_overrides(cls.from_dict(values), overrides)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from exc


def _coerce(section: str, kind: type, values: dict[str, Any]) -> dict[str, Any]:
    """Values converted to their fields' types: YAML reads ``1e-3`` as a string (YAML 1.1 floats
    need a dot), and an int where a float is due is fine; anything else wrong is an error."""
    types = {f.name: str(f.type) for f in fields(kind)}
    out = {}
    for name, value in values.items():
        wanted = types.get(name, "")
        optional = "None" in wanted
        if value is None and optional:
            out[name] = None
            continue
        try:
            if wanted.startswith("float") and not isinstance(value, bool):
                value = float(value)
            elif wanted.startswith("int") and not isinstance(value, bool):
                if float(value) != int(float(value)):
                    raise ValueError
                value = int(float(value))
            elif wanted.startswith("bool") and not isinstance(value, bool):
                raise ValueError
        except (TypeError, ValueError):
            raise ValueError(f"{section}.{name} must be {wanted}, got {value!r}") from None
        out[name] = value
    return out


SECTIONS: dict[str, type] = {
    "model": ModelConfig, "data": DataConfig, "clip": ClipConfig, "loss": LossWeights, "schedule": ScheduleConfig,
}


def _locate(key: str) -> tuple[str, str]:
    """``section.field``, or a bare field name: the first section that has it, in the order model,
    data, clip, loss, schedule (so ``input_height`` is the model's, which the clips follow)."""
    if "." in key:
        section, name = key.split(".", 1)
        if section not in SECTIONS or name not in {f.name for f in fields(SECTIONS[section])}:
            raise ValueError(f"unknown setting {key!r}")
        return section, name
    for section, kind in SECTIONS.items():
        if key in {f.name for f in fields(kind)}:
            return section, key
    raise ValueError(f"unknown setting {key!r}")


def apply_overrides(config: TrainConfig, overrides: list[str] | tuple[str, ...]) -> TrainConfig:
    """``key=value`` strings (values parsed as YAML scalars) applied to ``config``."""
    sections = {name: getattr(config, name) for name in SECTIONS}
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r} is not key=value")
        key, text = item.split("=", 1)
        section, name = _locate(key.strip())
        value = _coerce(section, SECTIONS[section], {name: yaml.safe_load(text)})
        sections[section] = replace(sections[section], **value)
    tied = {"input_height": sections["model"].input_height, "input_width": sections["model"].input_width}
    if any(o.split("=", 1)[0].strip().split(".")[-1] in tied for o in overrides):
        sections["clip"] = replace(sections["clip"], **tied)  # the clips follow the model's input size
    return TrainConfig(**sections)
