"""Write a checkpoint whose Tz-prior gate also reads the prior's age (``model.tz_prior_age``), with
that input's weight at zero, so that it computes exactly what the source computes. Stage AP's
mean with the model shipped before it needs this: `videopose average` wants one model config.
``.venv/bin/python scripts/add_prior_age.py IN OUT [--half]``."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.errors import CheckpointError
from videopose_ros.model import VideoPose
from videopose_ros.model.checkpoint import load_tz_prior_checkpoint, save_checkpoint, warm_start


def add_prior_age(source: Path, target: Path, half: bool) -> None:
    """``source`` (a model with ``tz_prior``) into ``target`` with ``tz_prior_age`` on."""
    model, classes, _ = load_tz_prior_checkpoint(source)
    if model.config.tz_prior_age:
        raise CheckpointError(f"{source}: its gate reads the prior's age already")
    aged = VideoPose(dataclasses.replace(model.config, tz_prior_age=True))
    left = warm_start(aged, source, classes)
    if left:  # every tensor has its counterpart; the age's weight column starts at zero
        raise CheckpointError(f"{source}: tensors without a counterpart: {', '.join(left)}")
    save_checkpoint(target, aged.eval(), classes, half=half)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, help="checkpoint with model.tz_prior")
    parser.add_argument("target", type=Path, help="where to write the checkpoint with model.tz_prior_age")
    parser.add_argument("--half", action="store_true", help="store float16 weights")
    args = parser.parse_args(argv)
    try:
        add_prior_age(args.source, args.target, args.half)
    except CheckpointError as exc:
        print(f"add_prior_age: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.target}: the gate reads the prior's age, its weight 0")
    return 0


if __name__ == "__main__":
    sys.exit(main())
