"""Uniform averages of checkpoints of one model: stochastic weight averaging over the ends of the
annealed training stages (each stage restarts the rate from the last one's end, so the stage ends
are the points of a cyclic schedule that SWA averages; Izmailov et al., 2018).

Floating-point tensors (weights and BatchNorm statistics) are averaged in float64; integer buffers
(BatchNorm's batch counters) are taken from the last checkpoint. The checkpoints must share their
model config, class names and tensor names and shapes."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from videopose_ros.errors import CheckpointError
from videopose_ros.model.checkpoint import read_payload
from videopose_ros.model.config import ModelConfig
from videopose_ros.model.videopose import VideoPose


def average_checkpoints(paths: Sequence[str | Path]) -> tuple[VideoPose, list[str]]:
    """The model (eval mode) whose tensors are the mean of those of ``paths``, and its class names.
    Raises ``CheckpointError`` naming the checkpoint that does not fit the first."""
    if len(paths) < 2:
        raise CheckpointError(f"averaging needs at least two checkpoints, got {len(paths)}")
    first = read_payload(paths[0])
    first_config = ModelConfig.from_dict(first["config"]).to_dict()
    sums = {name: value.double() if value.is_floating_point() else value.clone()
            for name, value in first["state_dict"].items()}
    for path in paths[1:]:
        payload = read_payload(path)
        if list(payload["classes"]) != list(first["classes"]):
            raise CheckpointError(f"{path}: trained for other classes than {paths[0]}")
        config = ModelConfig.from_dict(payload["config"]).to_dict()
        if config != first_config:  # as loaded: a key older checkpoints lack counts as its default
            differing = sorted(k for k in first_config if first_config[k] != config[k])
            raise CheckpointError(f"{path}: another model than {paths[0]} (config differs in {', '.join(differing)})")
        state = payload["state_dict"]
        if state.keys() != sums.keys() or any(state[k].shape != sums[k].shape for k in sums):
            raise CheckpointError(f"{path}: other tensors than {paths[0]}")
        for name, value in state.items():
            sums[name] = sums[name] + value.double() if value.is_floating_point() else value.clone()
    average = {name: (value / len(paths)).float() if value.is_floating_point() else value
               for name, value in sums.items()}
    model = VideoPose(ModelConfig.from_dict(first_config))
    model.load_state_dict(average)
    return model.eval(), list(first["classes"])
