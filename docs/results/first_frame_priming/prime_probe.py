"""Probe: does a new track's first frame gain from being stepped twice, its own memory and estimate
as the history of the second pass? Only where every ROI of a frame is new (a clip's start, which is
what the key-frame-position ablation measures).

    .venv/bin/python docs/results/first_frame_priming/prime_probe.py {plain,prime} CHECKPOINT POSITION...

prints one JSON line: the ALL row of each validation set (val15, val35, val16, val36) at each position.
"""

from __future__ import annotations

import json
import sys

import torch

from videopose_ros.backends import open_backend
from videopose_ros.evaluate import evaluate_positions
from videopose_ros.model.heads import PoseOutput
from videopose_ros.model.videopose import FrameMaps, Rois, TemporalState

torch.set_num_threads(1)
mode, checkpoint, positions = sys.argv[1], sys.argv[2], [int(p) for p in sys.argv[3:]]
backend, classes = open_backend(checkpoint, "torch", threads=1)
if mode == "prime":
    once = backend.objects

    def objects_twice(maps: FrameMaps, rois: Rois, K: torch.Tensor, camera_pose: torch.Tensor,
                      state: TemporalState | None) -> tuple[PoseOutput, TemporalState]:
        pose, new_state = once(maps, rois, K, camera_pose, state)
        if state is None and new_state.memory is not None:
            pose, new_state = once(maps, rois, K, camera_pose, TemporalState(
                new_state.memory, new_state.boxes, new_state.camera_pose, new_state.translation, new_state.estimates))
        return pose, new_state

    backend.objects = objects_twice
scores = {}
for name in ("val15", "val35", "val16", "val36"):
    result = evaluate_positions(backend, classes, f"out/data/{name}", positions, progress=False)
    scores[name] = {p: {k: round(v, 2) for k, v in row["ALL"].items()} for p, row in result.items()}
print(json.dumps({mode: scores}))
