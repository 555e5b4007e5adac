"""VideoPose's training loss: L_depth + L_label + L_pose + L_reg + L_inner_prod (weights configurable),
plus an optional translation term.

- L_depth: L1 between predicted and true depth where the true depth is valid (> 0);
- L_label: cross entropy of the per-pixel class logits (background = 0);
- L_pose: mean squared distance of model points under the estimated and the true pose; for
  symmetric classes the closest-point form (each true-posed point to its nearest estimated-posed
  point), as PoseCNN's ShapeMatch loss;
- L_reg = |1 - ||q~|| | keeps the raw quaternion near unit norm;
- L_inner_prod = 1 - |<q~/||q~||, q>|, a cosine loss indifferent to the sign of q;
- L_translation (not in the paper; weight 0 by default): mean L1 distance (m) of the translation,
  which trains Tz and the centre offset directly instead of only through L_pose, where a wrong
  rotation of an off-centre model also pulls the translation (config ``loss.translation``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from torch.nn import functional as F

from videopose_ros.geometry import quat_to_matrix


def _mean(values: torch.Tensor) -> torch.Tensor:
    """Mean of ``values``; 0 (still part of the graph) when there are none, e.g. a clip without objects."""
    return values.mean() if values.numel() else values.sum() * 0.0


def depth_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error (m) over pixels with known depth; ``pred`` (B, 1, H, W) or (B, H, W)."""
    pred = pred.reshape(target.shape)
    valid = target > 0
    return _mean((pred[valid] - target[valid]).abs())


def label_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Cross entropy of logits (B, C, H, W) against class ids (B, H, W)."""
    return F.cross_entropy(logits, target.long())


def posed_points(quaternion: torch.Tensor, translation: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Model points (R, M, 3) under poses given as quaternions (R, 4) and translations (R, 3)."""
    return points @ quat_to_matrix(quaternion).transpose(-1, -2) + translation[:, None, :]


def pose_loss(
    q_est: torch.Tensor,
    t_est: torch.Tensor,
    q_gt: torch.Tensor,
    t_gt: torch.Tensor,
    points: torch.Tensor,
    symmetric: torch.Tensor,
) -> torch.Tensor:
    """Mean over objects of the mean squared model-point distance (m^2); ``symmetric`` (R,) bool
    selects the closest-point form. ``points`` (R, M, 3) are each object's model points."""
    est = posed_points(q_est, t_est, points)
    gt = posed_points(q_gt, t_gt, points)
    matched = ((est - gt) ** 2).sum(-1).mean(-1)
    if symmetric.any():
        sym = symmetric.bool()
        closest = torch.cdist(gt[sym], est[sym]).pow(2).min(dim=-1).values.mean(-1)
        matched = matched.masked_scatter(sym, closest)
    return _mean(matched)


def quaternion_norm_loss(q_est: torch.Tensor) -> torch.Tensor:
    """L_reg = mean |1 - ||q~|| |."""
    return _mean((1.0 - q_est.norm(dim=-1)).abs())


def inner_product_loss(q_est: torch.Tensor, q_gt: torch.Tensor) -> torch.Tensor:
    """L_inner_prod = mean (1 - |<q~ / ||q~||, q>|)."""
    unit = q_est / q_est.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    return _mean(1.0 - (unit * q_gt).sum(-1).abs())


def translation_loss(t_est: torch.Tensor, t_gt: torch.Tensor) -> torch.Tensor:
    """Mean over objects of the L1 distance of the translations (m)."""
    return _mean((t_est - t_gt).abs().sum(-1))


@dataclass(frozen=True)
class LossWeights:
    depth: float = 1.0
    label: float = 1.0
    pose: float = 1.0
    reg: float = 1.0
    inner_prod: float = 1.0
    translation: float = 0.0  # the paper's loss has no such term


@dataclass
class LossTerms:
    depth: torch.Tensor
    label: torch.Tensor
    pose: torch.Tensor
    reg: torch.Tensor
    inner_prod: torch.Tensor
    translation: torch.Tensor

    def total(self, weights: LossWeights = LossWeights()) -> torch.Tensor:
        return sum(getattr(weights, f.name) * getattr(self, f.name) for f in fields(self))  # type: ignore[return-value]

    def as_floats(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name).detach()) for f in fields(self)}


def videopose_loss(
    depth_pred: torch.Tensor,
    depth_gt: torch.Tensor,
    label_logits: torch.Tensor,
    label_gt: torch.Tensor,
    q_est: torch.Tensor,
    t_est: torch.Tensor,
    q_gt: torch.Tensor,
    t_gt: torch.Tensor,
    points: torch.Tensor,
    symmetric: torch.Tensor,
) -> LossTerms:
    """All five terms; pose arguments are flat over the valid objects (R, ...)."""
    return LossTerms(
        depth=depth_loss(depth_pred, depth_gt),
        label=label_loss(label_logits, label_gt),
        pose=pose_loss(q_est, t_est, q_gt, t_gt, points, symmetric),
        reg=quaternion_norm_loss(q_est),
        inner_prod=inner_product_loss(q_est, q_gt),
        translation=translation_loss(t_est, t_gt),
    )
