"""Write a checkpoint whose Tz-prior gate leans further towards the track's previous depth: its bias
raised by D (stage AJ, docs/results/stage_aj/: training's 4-frame clips leave the gate nearly shut,
and the shift that a 60-frame video wants is set on validation):
``.venv/bin/python scripts/shift_tz_gate.py IN OUT --by D [--half]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.errors import CheckpointError
from videopose_ros.model.checkpoint import load_tz_prior_checkpoint, save_checkpoint


def shift_gate(source: Path, target: Path, by: float, half: bool) -> float:
    """Raise the gate's bias of ``source`` by ``by`` into ``target``; returns the new bias."""
    model, classes, _ = load_tz_prior_checkpoint(source)
    with torch.no_grad():
        model.heads.tz_gate.gate.bias += by
    save_checkpoint(target, model, classes, half=half)
    return float(model.heads.tz_gate.gate.bias.detach())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, help="checkpoint with model.tz_prior")
    parser.add_argument("target", type=Path, help="where to write the shifted checkpoint")
    parser.add_argument("--by", type=float, required=True, help="added to the gate's bias (logit units)")
    parser.add_argument("--half", action="store_true", help="store float16 weights")
    args = parser.parse_args(argv)
    try:
        bias = shift_gate(args.source, args.target, args.by, args.half)
    except CheckpointError as exc:
        print(f"shift_tz_gate: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.target}: gate bias {bias:.3f} (base share {torch.sigmoid(torch.tensor(bias)):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
