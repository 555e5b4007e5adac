"""Write a checkpoint whose Tz-prior gate leans further towards the track's previous depth: its bias
raised by D (stage AJ, docs/results/stage_aj/: training's 4-frame clips leave the gate nearly shut,
and the shift that a 60-frame video wants is set on validation), or by the D that brings the
gate's median share over a validation split to a target (stages AV and AX: a continuation moves
the share, and the one a shipped model applies is put back; the shift is set by the share, never
by a score):

    .venv/bin/python scripts/shift_tz_gate.py IN OUT --by D [--half]
    .venv/bin/python scripts/shift_tz_gate.py IN OUT --to-share 0.880 --data out/data/val15 [--half]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.backends import open_backend
from videopose_ros.errors import CheckpointError
from videopose_ros.gate_shares import collect_gate_shares
from videopose_ros.model.checkpoint import load_tz_prior_checkpoint, save_checkpoint

#: how close the median share must come to the target, and how many shifts are tried
TOLERANCE = 0.005
TRIES = 6


class ShiftNotFoundError(ValueError):
    """No shift within the tries brought the median share within the tolerance of the target."""


def shift_gate(source: Path, target: Path, by: float, half: bool) -> float:
    """Raise the gate's bias of ``source`` by ``by`` into ``target``; returns the new bias."""
    model, classes, _ = load_tz_prior_checkpoint(source)
    with torch.no_grad():
        model.heads.tz_gate.gate.bias += by
    save_checkpoint(target, model, classes, half=half)
    return float(model.heads.tz_gate.gate.bias.detach())


def _logit(p: float) -> float:
    p = min(max(p, 1e-6), 1 - 1e-6)
    return math.log(p / (1 - p))


def find_shift(median_share_at: Callable[[float], float], target: float, tolerance: float = TOLERANCE,
               tries: int = TRIES) -> tuple[float, float]:
    """The shift D (and the median share it gives) for which ``median_share_at(D)`` is within
    ``tolerance`` of ``target``. The median share rises with D. Secant steps on the logit of the
    median share, which a shift of every ROI's logit moves linearly: the first step assumes a slope
    of one (each ROI's logit moves by D), later ones the slope of the last two points; a step that
    would leave the bracket found so far halves it instead."""
    if not 0 < target < 1:
        raise ValueError(f"a target share is in (0, 1), got {target}")
    low, high = -math.inf, math.inf  # shifts known to give a median below / above the target
    shift, share = 0.0, median_share_at(0.0)
    slope = 1.0
    for attempt in range(tries + 1):
        if abs(share - target) <= tolerance:
            return shift, share
        if attempt == tries:
            break
        if share < target:
            low = shift
        else:
            high = shift
        step = shift + (_logit(target) - _logit(share)) / slope
        if not low < step < high:
            step = 0.5 * (low + high)
        next_share = median_share_at(step)
        rise = (_logit(next_share) - _logit(share)) / (step - shift)
        slope = rise if rise > 0 else slope
        shift, share = step, next_share
    raise ShiftNotFoundError(f"no shift within {tries} tries brought the median share within {tolerance} of "
                        f"{target} (last: D {shift:.4f}, median {share:.4f})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, help="checkpoint with model.tz_prior")
    parser.add_argument("target", type=Path, help="where to write the shifted checkpoint")
    how = parser.add_mutually_exclusive_group(required=True)
    how.add_argument("--by", type=float, help="added to the gate's bias (logit units)")
    how.add_argument("--to-share", type=float, help="the median share over --data that the shift must give")
    parser.add_argument("--data", type=Path, help="with --to-share: the dataset root whose split is run as video")
    parser.add_argument("--split", default="all", help="with --to-share: the image set (default all)")
    parser.add_argument("--half", action="store_true", help="store float16 weights")
    args = parser.parse_args(argv)
    if args.to_share is not None and args.data is None:
        parser.error("--to-share needs --data (the validation set whose shares it matches)")
    try:
        if args.by is not None:
            bias = shift_gate(args.source, args.target, args.by, args.half)
        else:
            biases: dict[float, float] = {}

            def median_share_at(by: float) -> float:
                """The median share of the written checkpoint (float16 where it is stored so)."""
                biases[by] = shift_gate(args.source, args.target, by, args.half)
                backend, classes = open_backend(args.target, "torch", "cpu", "float32", 1)
                share = float(np.median(collect_gate_shares(backend, classes, args.data, args.split)[0]))
                print(f"D {by:.4f}: median share {share:.4f}", flush=True)
                return share

            by, share = find_shift(median_share_at, args.to_share)  # the last shift tried: the one written
            bias = biases[by]
            print(f"chosen D {by:.4f}: median share {share:.4f} over {args.data}")
    except (CheckpointError, ValueError, OSError) as exc:
        print(f"shift_tz_gate: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.target}: gate bias {bias:.3f} (base share {torch.sigmoid(torch.tensor(bias)):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
