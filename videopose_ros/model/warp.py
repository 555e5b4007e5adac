"""Geometric warping of per-object memory from the previous frame into the current one.

For every cell of the current ROI grid: take the cell centre pixel, back-project it with the
current depth estimate, move it into the previous camera with T_prev<-curr, project it, and read
the previous memory there, inside the previous ROI (bilinear ``grid_sample``; cells that land
outside the previous ROI, or behind the previous camera, read zeros).
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from videopose_ros.geometry import backproject, project, relative_motion, transform_points


def roi_cell_centres(boxes: torch.Tensor, size: int) -> torch.Tensor:
    """Pixel centres (R, size, size, 2) of the cells of a ``size`` x ``size`` grid over each box."""
    steps = (torch.arange(size, device=boxes.device, dtype=boxes.dtype) + 0.5) / size
    x1, y1, x2, y2 = boxes.unbind(1)
    u = x1[:, None] + steps[None, :] * (x2 - x1)[:, None]  # (R, size)
    v = y1[:, None] + steps[None, :] * (y2 - y1)[:, None]
    return torch.stack(torch.broadcast_tensors(u[:, None, :], v[:, :, None]), dim=-1)


def warp_memory(
    memory: torch.Tensor,
    prev_boxes: torch.Tensor,
    boxes: torch.Tensor,
    cell_depth: torch.Tensor,
    K: torch.Tensor,
    prev_camera_pose: torch.Tensor,
    camera_pose: torch.Tensor,
) -> torch.Tensor:
    """Warp ``memory`` (R, C, P, P), pooled over ``prev_boxes`` (R, 4) in the previous frame, onto
    the grid over ``boxes`` (R, 4) in the current frame.

    ``cell_depth`` (R, P, P) is the current depth at each cell, ``K`` (R, 3, 3) the intrinsics of
    the model input, ``prev_camera_pose`` / ``camera_pose`` (R, 4, 4) world->camera poses.
    """
    R, _, P, _ = memory.shape
    if R == 0:
        return memory
    dtype = memory.dtype
    motion = relative_motion(camera_pose.to(torch.float64), prev_camera_pose.to(torch.float64)).to(dtype)
    uv = roi_cell_centres(boxes.to(dtype), P).reshape(R, P * P, 2)
    points = backproject(uv, cell_depth.reshape(R, P * P).to(dtype), K.to(dtype))
    in_prev = transform_points(motion, points)
    uv_prev = project(in_prev, K.to(dtype))
    x1, y1, x2, y2 = prev_boxes.to(dtype)[:, None, :].unbind(-1)
    gx = 2.0 * (uv_prev[..., 0] - x1) / (x2 - x1).clamp(min=1e-6) - 1.0
    gy = 2.0 * (uv_prev[..., 1] - y1) / (y2 - y1).clamp(min=1e-6) - 1.0
    grid = torch.stack([gx, gy], dim=-1)
    behind = (in_prev[..., 2] <= 1e-6) | (points[..., 2] <= 1e-6)
    grid = torch.where(behind[..., None], torch.full_like(grid, 2.0), grid)  # outside -> zeros
    return F.grid_sample(memory, grid.reshape(R, P, P, 2), mode="bilinear", padding_mode="zeros", align_corners=False)
