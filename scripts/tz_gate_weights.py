"""What a checkpoint's Tz-prior gate has learned, read from its weights alone (no data): its bias,
its weights on the log gap d and on |d|, on the prior's age 1 / n where it reads it
(``model.tz_prior_age``), the mean absolute weight on the hidden features, and the prior's share
for a prior behind which 1, 2, 5 and 15 estimates lie, every other input at zero (stage AP's rule
asks for these). ``.venv/bin/python scripts/tz_gate_weights.py CHECKPOINT [...] [--json OUT]``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.errors import CheckpointError
from videopose_ros.model.checkpoint import load_tz_prior_checkpoint

AGES = (1, 2, 5, 15)  # estimates behind the prior


def gate_weights(checkpoint: Path) -> dict:
    """The gate's parameters of ``checkpoint`` and the shares at ``AGES`` (module docstring)."""
    gate = load_tz_prior_checkpoint(checkpoint)[0].heads.tz_gate
    weight = gate.gate.weight.detach().float()[0]
    hidden = weight.numel() - 2 - int(gate.reads_age)
    report = {"checkpoint": str(checkpoint), "bias": float(gate.gate.bias.detach()[0]),
              "gap": float(weight[hidden]), "abs_gap": float(weight[hidden + 1]),
              "hidden_mean_abs": float(weight[:hidden].abs().mean())}
    if gate.reads_age:
        report["age"] = float(weight[hidden + 2])
    with torch.no_grad():  # the module's own path, with the network's Tz equal to the prior (d = 0)
        ones = torch.ones(len(AGES))
        shares, _ = gate.float().share_and_gap(ones, ones, torch.zeros(len(AGES), hidden),
                                               torch.tensor(AGES, dtype=torch.float32) if gate.reads_age else None)
    report["shares"] = {str(n): round(float(s), 4) for n, s in zip(AGES, shares, strict=True)}
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", type=Path, help="checkpoints with model.tz_prior")
    parser.add_argument("--json", type=Path, help="write the reports as a JSON list")
    args = parser.parse_args(argv)
    try:
        reports = [gate_weights(path) for path in args.checkpoints]
    except CheckpointError as exc:
        print(f"tz_gate_weights: {exc}", file=sys.stderr)
        return 2
    for report in reports:
        age = f", age {report['age']:+.3f}" if "age" in report else ""
        shares = ", ".join(f"n={n}: {s:.3f}" for n, s in report["shares"].items())
        print(f"{report['checkpoint']}: bias {report['bias']:+.3f}, gap {report['gap']:+.3f}, |gap| "
              f"{report['abs_gap']:+.3f}{age}, hidden mean |w| {report['hidden_mean_abs']:.4f}; shares {shares}")
    if args.json:
        args.json.write_text(json.dumps(reports, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
