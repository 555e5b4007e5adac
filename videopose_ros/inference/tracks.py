"""Per-object memory for streaming: which ROI of this frame continues which track, and the
temporal state rows that the model warps into this frame.

A track is a class and its box; an ROI continues the track of its class whose last box overlaps
it most (IoU at least ``min_iou``), each track taken once per frame, best-scoring ROI first. A
track unseen for more than ``max_absent`` frames is dropped; a new track starts with zero memory,
which is what the temporal blocks assume when there is no history (and zero translation: no
previous depth for a model with ``tz_prior``; no estimates behind it for one with ``tz_prior_age``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from videopose_ros.inference.proposals import box_iou
from videopose_ros.model import TemporalState


@dataclass
class Track:
    track_id: int
    class_id: int
    box: np.ndarray  # (4,) last box, model-input pixel edges
    memory: torch.Tensor | None  # (M, P, P) after the last step it was seen in
    camera_pose: torch.Tensor  # (4, 4) world->camera of that step
    translation: torch.Tensor | None = None  # (3,) the estimate of that step, for tz_prior models
    estimates: torch.Tensor | None = None  # () the estimates it has made, for tz_prior_age models
    absent: int = 0  # frames since it was last seen


class TrackMemory:
    def __init__(self, min_iou: float = 0.1, max_absent: int = 5) -> None:
        self.min_iou, self.max_absent = min_iou, max_absent
        self.tracks: dict[int, Track] = {}
        self._next_id = 1

    def reset(self) -> None:
        """Forget every track (memory and ids restart)."""
        self.tracks.clear()
        self._next_id = 1

    def associate(self, class_ids: np.ndarray, boxes: np.ndarray, scores: np.ndarray | None = None) -> list[int]:
        """Track ids for this frame's ROIs (existing ones continued, new ones numbered on)."""
        class_ids = np.asarray(class_ids, dtype=np.int64)
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        order = np.argsort(-np.asarray(scores)) if scores is not None else np.arange(len(class_ids))
        live = list(self.tracks.values())
        iou = box_iou(boxes, np.stack([t.box for t in live])) if live else np.zeros((len(boxes), 0))
        taken: set[int] = set()
        ids = [0] * len(class_ids)
        for r in order:
            best, best_iou = None, self.min_iou
            for j, track in enumerate(live):
                if track.class_id == class_ids[r] and track.track_id not in taken and iou[r, j] >= best_iou:
                    best, best_iou = track.track_id, iou[r, j]
            if best is None:
                best = self._next_id
                self._next_id += 1
            taken.add(best)
            ids[r] = best
        return ids

    def state(self, track_ids: list[int], boxes: torch.Tensor, camera_pose: torch.Tensor,
              memory_shape: tuple[int, int, int] | None) -> TemporalState | None:
        """The previous state row of each ROI (zero memory for new tracks); None when no ROI has
        history or the model keeps no memory (``memory_shape`` None)."""
        known = [self.tracks.get(t) for t in track_ids]
        if memory_shape is None or not any(k is not None and k.memory is not None for k in known):
            return None
        rows, prev_boxes, prev_poses, translations, estimates = [], [], [], [], []
        for i, track in enumerate(known):
            if track is None or track.memory is None:
                rows.append(boxes.new_zeros(memory_shape))
                prev_boxes.append(boxes[i])
                prev_poses.append(camera_pose)
                translations.append(boxes.new_zeros(3))
                estimates.append(boxes.new_zeros(()))
            else:
                rows.append(track.memory)
                prev_boxes.append(torch.as_tensor(track.box, dtype=boxes.dtype, device=boxes.device))
                prev_poses.append(track.camera_pose)
                translations.append(boxes.new_zeros(3) if track.translation is None else track.translation)
                estimates.append(boxes.new_zeros(()) if track.estimates is None else track.estimates)
        return TemporalState(torch.stack(rows), torch.stack(prev_boxes), torch.stack(prev_poses),
                             torch.stack(translations), torch.stack(estimates))

    def update(self, track_ids: list[int], class_ids: np.ndarray, state: TemporalState) -> None:
        """Store this frame's state rows; age the tracks not seen and drop the stale ones."""
        seen = set(track_ids)
        for track in list(self.tracks.values()):
            if track.track_id not in seen:
                track.absent += 1
                if track.absent > self.max_absent:
                    del self.tracks[track.track_id]
        boxes = state.boxes.detach().cpu().numpy()
        for i, track_id in enumerate(track_ids):
            memory = None if state.memory is None else state.memory[i].detach()
            translation = None if state.translation is None else state.translation[i].detach()
            estimates = None if state.estimates is None else state.estimates[i].detach()
            self.tracks[track_id] = Track(track_id, int(class_ids[i]), boxes[i], memory,
                                          state.camera_pose[i].detach(), translation, estimates)

    def age(self) -> None:
        """A frame with no ROI at all."""
        self.update([], np.zeros(0, dtype=np.int64), TemporalState(None, torch.zeros(0, 4), torch.zeros(0, 4, 4)))
