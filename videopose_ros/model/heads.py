"""Pose regressors: two disconnected 2-layer FC heads of width 512 (configurable), class-specific.

Translation: a shared hidden layer, then separate last layers for (Δcx, Δcy) (2n outputs) and Tz
(n outputs). Rotation: a hidden layer, then a quaternion per class (4n outputs). The outputs of
each ROI's own class are selected. Δc is predicted in units of the box size.

Four choices are configurable (``ModelConfig``), each with the paper's form as the default:
- ``rotation``: ``egocentric`` regresses the camera-frame quaternion (the paper); ``allocentric``
  regresses the rotation relative to the viewing ray through the predicted centre and converts
  it, so that the same crop appearance maps to the same output wherever the object lies in the
  image (as 3D-RCNN, CDPN and GDR-Net do);
- ``tz``: ``absolute`` gives Tz = softplus(raw) (the paper); ``roi_depth`` gives
  Tz = d_roi · exp(raw), anchored at the depth decoder's estimate inside the ROI (the median of
  the central cells); ``box_scale`` gives Tz = exp(raw) · f · s0 / sqrt(w h), the pinhole relation
  between a known object's size and its box (scale-invariant depth, as CDPN and GDR-Net), so that
  the class-specific head learns each object's apparent size instead of an absolute depth;
- ``rotation_form``: ``quaternion`` (the paper) or ``6d``, two matrix columns made orthonormal,
  returned as a unit quaternion so that everything downstream is unchanged;
- ``tz_prior``: off (the paper), or Tz blended with the track's previous depth (``tz_prior.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from videopose_ros.geometry import matrix_to_quat, quat_multiply, ray_rotation, translation_from_center
from videopose_ros.model.tz_prior import TzPriorGate

SOFTPLUS_ONE_METRE = 0.5413  # softplus(0.5413) = 1.0
BOX_SCALE_SIZE = 0.1  # metres: the object size s0 that box_scale starts from
BOX_SCALE_MIN_SIDE = 16.0  # pixels: smaller boxes (nearly hidden objects) count as this big
TZ_RANGE = (0.05, 5.0)  # metres: box_scale depths are kept inside (a guard against degenerate boxes)


@dataclass
class PoseOutput:
    quaternion: torch.Tensor  # (R, 4) raw (w, x, y, z), camera frame; normalise for the rotation
    translation: torch.Tensor  # (R, 3) metres, camera frame
    center: torch.Tensor  # (R, 2) predicted object-centre pixel
    tz: torch.Tensor  # (R,)
    own_tz: torch.Tensor | None = None  # (R,) the heads' Tz before the prior's blend (tz_prior); None: tz


def _select(out: torch.Tensor, class_ids: torch.Tensor, size: int) -> torch.Tensor:
    """Rows of per-class outputs (R, n * size) for each ROI's 1-based class -> (R, size)."""
    per_class = out.view(out.shape[0], -1, size)
    return per_class[torch.arange(out.shape[0], device=out.device), class_ids.long() - 1]


def rotation_from_6d(raw: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (R, 3, 3) from two predicted columns (R, 6) by Gram-Schmidt (Zhou et al.,
    CVPR 2019): continuous, unlike quaternions, whose double cover makes a jump somewhere."""
    a, b = raw[:, :3], raw[:, 3:]
    x = F.normalize(a, dim=-1, eps=1e-6)
    y = F.normalize(b - (x * b).sum(-1, keepdim=True) * x, dim=-1, eps=1e-6)
    return torch.stack([x, y, torch.cross(x, y, dim=-1)], dim=-1)


def roi_reference_depth(cell_depth: torch.Tensor) -> torch.Tensor:
    """Median predicted depth (R,) of the central cells of each ROI grid (R, P, P) (the middle
    third, at least one cell), where the object, not the background, is most likely."""
    size = cell_depth.shape[-1]
    lo = size // 3
    hi = max(lo + 1, size - size // 3)
    return cell_depth[:, lo:hi, lo:hi].flatten(1).median(dim=1).values


class PoseHeads(nn.Module):
    def __init__(self, in_features: int, width: int, num_classes: int, rotation: str = "egocentric",
                 tz: str = "absolute", rotation_form: str = "quaternion", tz_prior: bool = False,
                 tz_prior_age: bool = False) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.rotation, self.tz_mode, self.rotation_form = rotation, tz, rotation_form
        self.rotation_size = 6 if rotation_form == "6d" else 4
        self.trans_hidden = nn.Linear(in_features, width)
        self.trans_xy = nn.Linear(width, 2 * num_classes)
        self.trans_z = nn.Linear(width, num_classes)
        self.rot_hidden = nn.Linear(in_features, width)
        self.rot_out = nn.Linear(width, self.rotation_size * num_classes)
        self.tz_gate = TzPriorGate(width, reads_age=tz_prior_age) if tz_prior else None
        nn.init.zeros_(self.trans_xy.weight)
        nn.init.zeros_(self.trans_xy.bias)
        nn.init.normal_(self.trans_z.weight, std=1e-3)
        # absolute: softplus -> 1 m; roi_depth: exp(0) -> the ROI's own depth estimate
        nn.init.constant_(self.trans_z.bias, SOFTPLUS_ONE_METRE if tz == "absolute" else 0.0)
        nn.init.normal_(self.rot_out.weight, std=1e-3)
        with torch.no_grad():
            identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0] if rotation_form == "6d" else [1.0, 0.0, 0.0, 0.0]
            self.rot_out.bias.copy_(torch.tensor(identity).repeat(num_classes))

    def forward(
        self,
        fused: torch.Tensor,
        class_ids: torch.Tensor,
        boxes: torch.Tensor,
        K: torch.Tensor,
        reference_depth: torch.Tensor | None = None,
        prior_tz: torch.Tensor | None = None,
        prior_estimates: torch.Tensor | None = None,
    ) -> PoseOutput:
        """``reference_depth`` (R,) is required with ``tz: roi_depth`` (see ``roi_reference_depth``);
        ``prior_tz`` (R,), 0 where a ROI has none, is read by heads built with ``tz_prior``, and
        ``prior_estimates`` (R,), the track's estimates behind it, by those with ``tz_prior_age``."""
        flat = fused.flatten(1)
        hidden_t = torch.relu(self.trans_hidden(flat))
        hidden_r = torch.relu(self.rot_hidden(flat))
        offset = _select(self.trans_xy(hidden_t), class_ids, 2)
        raw_z = _select(self.trans_z(hidden_t), class_ids, 1)[:, 0]
        size = boxes[:, 2:] - boxes[:, :2]
        if self.tz_mode == "absolute":
            tz = F.softplus(raw_z)
        elif self.tz_mode == "box_scale":
            focal = torch.sqrt(K[:, 0, 0] * K[:, 1, 1])
            side = size.prod(-1).clamp(min=BOX_SCALE_MIN_SIDE**2).sqrt()  # a sliver of a box says little
            tz = (torch.exp(raw_z.clamp(-4.0, 4.0)) * focal * BOX_SCALE_SIZE / side).clamp(TZ_RANGE[0], TZ_RANGE[1])
        else:
            if reference_depth is None:
                raise ValueError("tz: roi_depth needs the ROI's reference depth")
            tz = reference_depth * torch.exp(raw_z.clamp(-3.0, 3.0))
        own_tz = tz
        if self.tz_gate is not None and prior_tz is not None:
            tz = self.tz_gate(tz, prior_tz.to(tz.dtype), hidden_t, prior_estimates)
        quaternion = _select(self.rot_out(hidden_r), class_ids, self.rotation_size)
        if self.rotation_form == "6d":
            quaternion = matrix_to_quat(rotation_from_6d(quaternion))
        center = 0.5 * (boxes[:, :2] + boxes[:, 2:]) + offset * size
        if self.rotation == "allocentric":
            quaternion = quat_multiply(ray_rotation(center.detach(), K), quaternion)
        return PoseOutput(quaternion, translation_from_center(center, tz, K), center, tz, own_tz)
