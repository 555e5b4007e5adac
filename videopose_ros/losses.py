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

Four more terms (not in the paper; weight 0 by default); the first three let rotation and
translation learn without the larger of them swamping the other in the shared layers (measured:
``../shared/notes/training-on-cpu.md``):
- L_rotation_points: mean distance (m, not squared) of model points under the estimated and the
  true rotation alone, closest-point for symmetric classes;
- L_log_tz: mean |log(Tz~ / Tz)|, scale-free depth;
- L_center: mean L1 distance of the predicted centre pixel from the projected true centre, in
  units of the box's longer side;
- L_own_log_tz: L_log_tz of the heads' own Tz, before the track's prior is blended in
  (``model.tz_prior``). Through the blend the own Tz gets only (1 - share) of L_log_tz's gradient,
  a few per cent on a track the gate trusts; this term supervises it in every frame, as the
  single-frame twin's Tz is. Without a prior the own Tz is the Tz, and the term equals L_log_tz.

Every per-object term may weigh its objects (``weights`` (R,)): a weighted mean, so that a clip's
first frame, which has no history behind it, can count more (``LossWeights.first_frame``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from torch.nn import functional as F

from videopose_ros.geometry import quat_to_matrix


def _mean(values: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean of ``values``, weighted by ``weights`` (same shape) if given; 0 (still part of the
    graph) when there are none, e.g. a clip without objects."""
    if not values.numel():
        return values.sum() * 0.0
    if weights is None:
        return values.mean()
    return (values * weights).sum() / weights.sum().clamp(min=1e-12)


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
    weights: torch.Tensor | None = None,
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
    return _mean(matched, weights)


def quaternion_norm_loss(q_est: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """L_reg = mean |1 - ||q~|| |."""
    return _mean((1.0 - q_est.norm(dim=-1)).abs(), weights)


def inner_product_loss(q_est: torch.Tensor, q_gt: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """L_inner_prod = mean (1 - |<q~ / ||q~||, q>|)."""
    unit = q_est / q_est.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    return _mean(1.0 - (unit * q_gt).sum(-1).abs(), weights)


def rotation_points_loss(q_est: torch.Tensor, q_gt: torch.Tensor, points: torch.Tensor,
                         symmetric: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean over objects of the mean distance (m) of model points (R, M, 3) under the estimated and
    the true rotation, translation left out; nearest-point distance for ``symmetric`` (R,) rows."""
    est = points @ quat_to_matrix(q_est).transpose(-1, -2)
    gt = points @ quat_to_matrix(q_gt).transpose(-1, -2)
    matched = (est - gt).norm(dim=-1).mean(-1)
    if symmetric.any():
        sym = symmetric.bool()
        closest = torch.cdist(gt[sym], est[sym]).min(dim=-1).values.mean(-1)
        matched = matched.masked_scatter(sym, closest)
    return _mean(matched, weights)


def log_tz_loss(tz_est: torch.Tensor, tz_gt: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean |log(Tz~ / Tz)| over objects (true depths at or below 1 mm are left out)."""
    valid = tz_gt > 1e-3
    return _mean((torch.log(tz_est[valid].clamp(min=1e-4)) - torch.log(tz_gt[valid])).abs(),
                 None if weights is None else weights[valid])


def center_loss(center_est: torch.Tensor, center_gt: torch.Tensor, box_side: torch.Tensor,
                weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean L1 pixel distance of centres (R, 2), in units of each box's side (R,)."""
    return _mean((center_est - center_gt).abs().sum(-1) / box_side.clamp(min=1.0), weights)


def translation_loss(t_est: torch.Tensor, t_gt: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean over objects of the L1 distance of the translations (m)."""
    return _mean((t_est - t_gt).abs().sum(-1), weights)


@dataclass(frozen=True)
class LossWeights:
    depth: float = 1.0
    label: float = 1.0
    pose: float = 1.0
    reg: float = 1.0
    inner_prod: float = 1.0
    translation: float = 0.0  # the paper's loss has no such term
    rotation_points: float = 0.0  # nor these three
    log_tz: float = 0.0
    center: float = 0.0
    own_log_tz: float = 0.0
    # not a term: how much a clip's first frame (no history behind it) weighs in the per-object
    # terms, against 1 for every later frame
    first_frame: float = 1.0


@dataclass
class LossTerms:
    depth: torch.Tensor
    label: torch.Tensor
    pose: torch.Tensor
    reg: torch.Tensor
    inner_prod: torch.Tensor
    translation: torch.Tensor
    rotation_points: torch.Tensor
    log_tz: torch.Tensor
    center: torch.Tensor
    own_log_tz: torch.Tensor

    def total(self, weights: LossWeights = LossWeights()) -> torch.Tensor:
        return sum(getattr(weights, f.name) * getattr(self, f.name) for f in fields(self))  # type: ignore[return-value]

    def as_floats(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name).detach()) for f in fields(self)}


def videopose_loss(
    depth_pred: torch.Tensor | None,
    depth_gt: torch.Tensor,
    label_logits: torch.Tensor | None,
    label_gt: torch.Tensor,
    q_est: torch.Tensor,
    t_est: torch.Tensor,
    q_gt: torch.Tensor,
    t_gt: torch.Tensor,
    points: torch.Tensor,
    symmetric: torch.Tensor,
    center_est: torch.Tensor,
    center_gt: torch.Tensor,
    box_side: torch.Tensor,
    weights: torch.Tensor | None = None,
    own_tz_est: torch.Tensor | None = None,
) -> LossTerms:
    """All terms; pose arguments are flat over the valid objects (R, ...), ``weights`` (R,) each
    object's weight in the per-object terms (None: all equal), ``own_tz_est`` (R,) the Tz before
    the prior's blend (None: no blend, the Tz of ``t_est``). ``depth_pred`` or ``label_logits``
    None (training the object branch alone): that term is 0."""
    zero = q_est.sum() * 0.0
    return LossTerms(
        depth=zero if depth_pred is None else depth_loss(depth_pred, depth_gt),
        label=zero if label_logits is None else label_loss(label_logits, label_gt),
        pose=pose_loss(q_est, t_est, q_gt, t_gt, points, symmetric, weights),
        reg=quaternion_norm_loss(q_est, weights),
        inner_prod=inner_product_loss(q_est, q_gt, weights),
        translation=translation_loss(t_est, t_gt, weights),
        rotation_points=rotation_points_loss(q_est, q_gt, points, symmetric, weights),
        log_tz=log_tz_loss(t_est[:, 2], t_gt[:, 2], weights),
        center=center_loss(center_est, center_gt, box_side, weights),
        own_log_tz=log_tz_loss(t_est[:, 2] if own_tz_est is None else own_tz_est, t_gt[:, 2], weights),
    )
