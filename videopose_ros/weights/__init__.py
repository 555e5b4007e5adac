"""Trained checkpoints shipped with the package (installed with it; see README, "Training")."""

from __future__ import annotations

from pathlib import Path

WEIGHTS_DIR = Path(__file__).resolve().parent
TEMPORAL = "videopose_cpu.pt"  # the CPU-sized model with the recurrent temporal block
SINGLE_FRAME = "videopose_cpu_single.pt"  # its single-frame twin (temporal: none)


def default_checkpoint(single_frame: bool = False) -> Path:
    """Path of the shipped temporal checkpoint (or of the single-frame twin); an error says how
    to make one when the package ships none."""
    path = WEIGHTS_DIR / (SINGLE_FRAME if single_frame else TEMPORAL)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no shipped checkpoint; pass --checkpoint or train one (README, 'Training')")
    return path
