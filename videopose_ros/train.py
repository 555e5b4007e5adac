"""Training pieces: the loss of a clip batch, the paper's optimiser and learning-rate schedule,
and model points per class for the pose loss."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import torch

from videopose_ros.data.ycb_video import load_model_points
from videopose_ros.geometry import project
from videopose_ros.losses import LossTerms, videopose_loss
from videopose_ros.metrics import SYMMETRIC_CLASSES
from videopose_ros.model import VideoPose
from videopose_ros.model.videopose import ClipOutput, shallow_fields

LEARNING_RATE = 5e-4
WEIGHT_DECAY = 1e-5
LR_DECAY, LR_DECAY_EVERY, LR_FLOOR = 0.8, 5, 1e-6


def class_points(root: str | Path, classes: Sequence[str], count: int = 500, seed: int = 0) -> torch.Tensor:
    """``count`` model points per class (C, count, 3), drawn from ``models/<name>/points.xyz``."""
    rng = np.random.default_rng(seed)
    rows = []
    for name in classes:
        points = load_model_points(root, name)
        rows.append(points[rng.choice(len(points), size=count, replace=len(points) < count)])
    return torch.from_numpy(np.stack(rows)).float()


def symmetric_mask(classes: Sequence[str], symmetric: Iterable[str] = SYMMETRIC_CLASSES) -> torch.Tensor:
    """(C,) bool: which classes use the closest-point pose loss."""
    names = set(symmetric)
    return torch.tensor([name in names for name in classes])


def clip_loss(
    model: VideoPose | torch.nn.parallel.DistributedDataParallel,
    batch: dict[str, torch.Tensor],
    points: torch.Tensor,
    symmetric: torch.Tensor,
    dense: bool = True,
    bf16: bool = False,
    roi_keep: torch.Tensor | None = None,
    first_frame_weight: float = 1.0,
) -> LossTerms:
    """Forward a batch of clips (from ``YCBVideoClips``, collated) and compute the loss terms over
    all frames and all valid objects. ``dense=False``: the object-branch stage (no encoder or
    decoders; the memory is warped with the true depth; no depth or label loss). ``bf16``: the
    forward pass under bfloat16 autocast (float32 weights, optimiser and loss). ``roi_keep``
    (B, T, N): which objects' features reach the temporal block per frame (``feature_dropout_mask``).
    ``first_frame_weight``: the weight of each clip's first frame in the per-object terms (1: equal)."""
    frames = batch["frames"]
    dtype = frames.dtype
    K = batch["K"].to(dtype)
    extra = () if dense else (batch["depth"].to(dtype),)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        out = model(frames, K, batch["camera_poses"].to(dtype), batch["boxes"].to(dtype), batch["class_ids"], *extra,
                    roi_keep=roi_keep)
    if bf16:
        out = ClipOutput(*(None if x is None else x.float() for x in shallow_fields(out)))
    B, T, N = batch["boxes"].shape[:3]
    valid = batch["valid"][:, None, :].expand(B, T, N)
    ids = batch["class_ids"][:, None, :].expand(B, T, N)[valid] - 1
    t_gt = batch["poses"][..., :3, 3].to(dtype)[valid]
    boxes = batch["boxes"].to(dtype)[valid]
    center_gt = project(t_gt[:, None, :], K[:, None, None].expand(B, T, N, 3, 3)[valid])[:, 0]
    weights = None
    if first_frame_weight != 1.0:
        frame_weights = torch.ones(T, dtype=dtype, device=frames.device)
        frame_weights[0] = first_frame_weight
        weights = frame_weights[None, :, None].expand(B, T, N)[valid]
    return videopose_loss(
        depth_pred=None if out.depth is None else out.depth.flatten(0, 1),
        depth_gt=batch["depth"].flatten(0, 1),
        label_logits=None if out.label_logits is None else out.label_logits.flatten(0, 1),
        label_gt=batch["label"].flatten(0, 1),
        q_est=out.quaternion[valid],
        t_est=out.translation[valid],
        q_gt=batch["quaternions"].to(dtype)[valid],
        t_gt=t_gt,
        points=points[ids],
        symmetric=symmetric[ids],
        center_est=out.center[valid],
        center_gt=center_gt,
        box_side=(boxes[:, 2:] - boxes[:, :2]).amax(dim=-1),
        weights=weights,
        own_tz_est=out.own_tz[valid],
    )


def feature_dropout_mask(shape: tuple[int, ...], rate: float, seed: int) -> torch.Tensor:
    """(B, T, N) of 1 and 0: each object in each frame after the first is dropped with chance
    ``rate``; the first frame is always kept, since its memory is still empty. Drawn from a
    generator of its own seeded per step (``seed``), so that a resumed run draws the same masks
    whatever else used torch's global generator."""
    keep = (torch.rand(shape, generator=torch.Generator().manual_seed(seed)) >= rate).float()
    keep[:, 0] = 1.0
    return keep


def make_optimizer(
    model: torch.nn.Module, lr: float = LEARNING_RATE, weight_decay: float = WEIGHT_DECAY,
    gate_lr: float | None = None, temporal_lr: float | None = None,
) -> torch.optim.Optimizer:
    """Adam with the paper's learning rate and weight decay, over the parameters that train; with
    ``gate_lr``, the Tz prior's gate (``heads.tz_gate``) in a group of its own at that rate, and
    with ``temporal_lr`` the temporal block (``temporal``, a grafted memory's zero-started input
    weights among them) in another. The first group is always the rest, at ``lr``."""
    own_rates = [(getattr(getattr(model, "heads", None), "tz_gate", None), gate_lr),
                 (getattr(model, "temporal", None), temporal_lr)]
    groups = [{"params": [param for param in module.parameters() if param.requires_grad], "lr": rate}
              for module, rate in own_rates if module is not None and rate is not None]
    grouped = {id(param) for group in groups for param in group["params"]}
    rest = [param for param in model.parameters() if param.requires_grad and id(param) not in grouped]
    return torch.optim.Adam([{"params": rest}, *groups], lr=lr, weight_decay=weight_decay)


def make_scheduler(
    optimizer: torch.optim.Optimizer, decay: float = LR_DECAY, every: int = LR_DECAY_EVERY, floor: float = LR_FLOOR
) -> torch.optim.lr_scheduler.LambdaLR:
    """lr x 0.8 every 5 epochs (call ``step()`` once per epoch), never below 1e-6."""
    base = optimizer.param_groups[0]["lr"]
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda epoch: max(decay ** (epoch // every), floor / base))
