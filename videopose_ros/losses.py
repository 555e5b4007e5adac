"""VideoPose's training loss: L_depth + L_label + L_pose + L_reg + L_inner_prod (weights configurable).

- L_depth: L1 between predicted and true depth where the true depth is valid (> 0);
- L_label: cross entropy of the per-pixel class logits (background = 0);
- L_pose: mean squared distance of model points under the estimated and the true pose; for
  symmetric classes the closest-point form (each true-posed point to its nearest estimated-posed
  point), as PoseCNN's ShapeMatch loss;
- L_reg = |1 - ||q~|| | keeps the raw quaternion near unit norm;
- L_inner_prod = 1 - |<q~/||q~||, q>|, a cosine loss indifferent to the sign of q.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.nn import functional as F

from videopose_ros.geometry import quat_to_matrix


def depth_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error (m) over pixels with known depth; ``pred`` (B, 1, H, W) or (B, H, W)."""
    pred = pred.reshape(target.shape)
    valid = target > 0
    if not valid.any():
        return pred.sum() * 0.0
    return (pred[valid] - target[valid]).abs().mean()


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
    if q_est.shape[0] == 0:
        return q_est.sum() * 0.0
    est = posed_points(q_est, t_est, points)
    gt = posed_points(q_gt, t_gt, points)
    matched = ((est - gt) ** 2).sum(-1).mean(-1)
    if symmetric.any():
        sym = symmetric.bool()
        closest = torch.cdist(gt[sym], est[sym]).pow(2).min(dim=-1).values.mean(-1)
        matched = matched.masked_scatter(sym, closest)
    return matched.mean()


def quaternion_norm_loss(q_est: torch.Tensor) -> torch.Tensor:
    """L_reg = mean |1 - ||q~|| |."""
    if q_est.shape[0] == 0:
        return q_est.sum() * 0.0
    return (1.0 - q_est.norm(dim=-1)).abs().mean()


def inner_product_loss(q_est: torch.Tensor, q_gt: torch.Tensor) -> torch.Tensor:
    """L_inner_prod = mean (1 - |<q~ / ||q~||, q>|)."""
    if q_est.shape[0] == 0:
        return q_est.sum() * 0.0
    unit = q_est / q_est.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    return (1.0 - (unit * q_gt).sum(-1).abs()).mean()


@dataclass(frozen=True)
class LossWeights:
    depth: float = 1.0
    label: float = 1.0
    pose: float = 1.0
    reg: float = 1.0
    inner_prod: float = 1.0


@dataclass
class LossTerms:
    depth: torch.Tensor
    label: torch.Tensor
    pose: torch.Tensor
    reg: torch.Tensor
    inner_prod: torch.Tensor

    def total(self, weights: LossWeights = LossWeights()) -> torch.Tensor:
        return (
            weights.depth * self.depth
            + weights.label * self.label
            + weights.pose * self.pose
            + weights.reg * self.reg
            + weights.inner_prod * self.inner_prod
        )

    def as_floats(self) -> dict[str, float]:
        return {name: float(getattr(self, name).detach()) for name in ("depth", "label", "pose", "reg", "inner_prod")}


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
    )
