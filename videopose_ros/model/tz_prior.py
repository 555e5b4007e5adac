"""The track's previous depth as an input to this frame's Tz (``ModelConfig.tz_prior``).

Box-scale Tz reads the depth from how big the box is, so a box that no longer shows its whole
object (partly hidden, cut by the image edge) gives a wrong depth however good the memory's
features are. The previous frame's estimate of the same object, moved into this camera by the
camera motion, does not depend on this frame's box. A learned gate blends the two in log depth:

    log Tz = log Tz_net + g · (log Tz_prior - log Tz_net),  g = sigmoid(w · [h, d, |d|] + b)

with h the translation head's hidden features and d the log gap between the prior and the
network's own estimate. g is 0 where there is no prior (a new track); the gate starts nearly
closed (``GATE_START``), so a model warm-started from one without the prior begins close to it.

With ``ModelConfig.tz_prior_age`` the gate also reads the prior's provenance: 1 / n, n the number
of estimates the track has made before this frame (the weight its newest estimate would have in
a running mean). A gap against a prior made from one estimate (a track that started on a bad box)
then looks different from a gap against one that many frames have averaged (this frame's box
is the bad one), which the crop and the gap alone cannot tell apart.
"""

from __future__ import annotations

import torch
from torch import nn

from videopose_ros.geometry import relative_motion, transform_points

GATE_START = -3.0  # sigmoid(-3) = 0.047: the prior's initial share of log Tz
MIN_PRIOR_TZ = 1e-3  # metres: a propagated depth below this (behind or at the camera) is no prior


def propagate_translation(prev_translation: torch.Tensor, prev_camera_pose: torch.Tensor,
                          camera_pose: torch.Tensor) -> torch.Tensor:
    """Object centres (R, 3) estimated in the previous camera frame, moved into the current one
    (``*_camera_pose`` (R, 4, 4) world->camera): where a static object now is."""
    motion = relative_motion(prev_camera_pose.to(torch.float64), camera_pose.to(torch.float64))
    moved = transform_points(motion, prev_translation.to(torch.float64)[:, None, :])[:, 0]
    return moved.to(prev_translation.dtype)


def prior_depth(prev_translation: torch.Tensor, prev_camera_pose: torch.Tensor,
                camera_pose: torch.Tensor) -> torch.Tensor:
    """The prior Tz (R,) of each ROI: its previous centre's depth in this camera, 0 where there is
    none (a previous translation of zeros marks a new track, as zero memory does)."""
    known = prev_translation.abs().sum(-1) > 0
    tz = propagate_translation(prev_translation, prev_camera_pose, camera_pose)[:, 2]
    return torch.where(known & (tz > MIN_PRIOR_TZ), tz, torch.zeros_like(tz))


def newest_weight(estimates: torch.Tensor) -> torch.Tensor:
    """1 / n for a track with n (R,) estimates behind its prior, 1 where it has none (the gate's
    provenance input; rows without a prior are masked anyway)."""
    return 1.0 / estimates.clamp(min=1.0)


class TzPriorGate(nn.Module):
    """The blend of the network's Tz with the prior (module docstring)."""

    def __init__(self, hidden_features: int, reads_age: bool = False) -> None:
        super().__init__()
        self.reads_age = reads_age
        self.gate = nn.Linear(hidden_features + 2 + int(reads_age), 1)
        nn.init.zeros_(self.gate.weight)
        nn.init.constant_(self.gate.bias, GATE_START)

    def share_and_gap(self, tz: torch.Tensor, prior: torch.Tensor, hidden: torch.Tensor,
                      estimates: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The prior's share g (R,), 0 where there is no prior, and the log gap d (R,).
        ``estimates`` (R,): how many estimates of the track lie behind the prior, for a gate that
        ``reads_age`` (required there)."""
        gap = torch.log(prior.clamp(min=MIN_PRIOR_TZ)) - torch.log(tz)
        inputs = [hidden, gap[:, None], gap.abs()[:, None]]
        if self.reads_age:
            if estimates is None:
                raise ValueError("this gate reads the prior's age (model.tz_prior_age): pass the track's estimates")
            inputs.append(newest_weight(estimates.to(tz.dtype))[:, None])
        share = torch.sigmoid(self.gate(torch.cat(inputs, dim=1)))[:, 0]
        return share * (prior > 0).to(share.dtype), gap

    def forward(self, tz: torch.Tensor, prior: torch.Tensor, hidden: torch.Tensor,
                estimates: torch.Tensor | None = None) -> torch.Tensor:
        """Tz (R,) after the blend; rows whose ``prior`` is 0 keep ``tz``."""
        share, gap = self.share_and_gap(tz, prior, hidden, estimates)
        return torch.exp(torch.log(tz) + share * gap)
