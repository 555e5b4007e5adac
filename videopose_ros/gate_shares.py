"""The Tz prior gate's share of every ROI that has a prior, over a dataset split run as video.

The gate's bias alone says little: its weights on the translation head's hidden features move the
share of every ROI, so the shares a model applies are read here from the gate's own forward pass
(a hook on ``TzPriorGate``) while ``evaluate_dataset`` runs the split as ``videopose eval`` does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from videopose_ros.backends.torch_backend import TorchBackend
from videopose_ros.errors import CheckpointError
from videopose_ros.evaluate import evaluate_dataset


def collect_gate_shares(
    backend: TorchBackend, classes: list[str], data: str | Path, split: str = "all", boxes: str = "gt",
    progress: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """(shares, log gaps) of every ROI with a prior in ``split`` of ``data``: the gate's share g and
    the log ratio of the prior to the network's own Tz, both float32 arrays of one length."""
    gate = backend.model.heads.tz_gate
    if gate is None:
        raise CheckpointError("the model has no Tz prior (model.tz_prior is off)")
    shares: list[torch.Tensor] = []
    gaps: list[torch.Tensor] = []

    def record(module: torch.nn.Module, inputs: tuple[torch.Tensor, ...], _: torch.Tensor) -> None:
        share, gap = module.share_and_gap(*inputs)
        known = inputs[1] > 0
        shares.append(share[known].detach().float())
        gaps.append(gap[known].detach().float())

    handle = gate.register_forward_hook(record)
    try:
        evaluate_dataset(backend, classes, data, split=split, boxes=boxes, progress=progress)
    finally:
        handle.remove()
    if not any(len(s) for s in shares):
        raise ValueError(f"{data}: no ROI in split {split!r} had a prior (sequences of one frame?)")
    return torch.cat(shares).numpy(), torch.cat(gaps).numpy()
