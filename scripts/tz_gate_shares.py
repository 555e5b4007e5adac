"""How much of each Tz the prior decides: a split run as video (`videopose eval`'s path), the Tz
prior gate's share g of every ROI that has a prior (model/tz_prior.py), as quantiles and by the
size of the log gap between the prior and the network's own estimate.

    .venv/bin/python scripts/tz_gate_shares.py --data out/data/val15 [--boxes predicted] [--checkpoint C] [--json F]

The gate's bias alone says little: its weights on the translation head's hidden features move the
share of every ROI, so this is the share the model actually uses. A share s keeps a past error for
about 1 / (1 - s) frames.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.backends import open_backend
from videopose_ros.errors import CheckpointError
from videopose_ros.gate_shares import collect_gate_shares
from videopose_ros.weights import default_checkpoint

QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9, 0.99)
#: lower edges of the |log gap| bins
GAP_BINS = (0.0, 0.02, 0.05, 0.1, 0.2, 0.5)


def summary(shares: np.ndarray, gaps: np.ndarray) -> dict:
    """Quantiles of the shares and the median share per |log gap| bin."""
    quantiles = np.quantile(shares, QUANTILES)
    out = {"rois_with_prior": len(shares),
           "share_quantiles": {str(q): float(v) for q, v in zip(QUANTILES, quantiles, strict=True)},
           "by_gap": []}
    for lo, hi in itertools.pairwise((*GAP_BINS, np.inf)):
        inside = (np.abs(gaps) >= lo) & (np.abs(gaps) < hi)
        if inside.any():
            out["by_gap"].append({"abs_log_gap": [lo, hi], "rois": int(inside.sum()),
                                  "median_share": float(np.median(shares[inside]))})
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="dataset root (YCB-Video layout)")
    parser.add_argument("--checkpoint", help="model checkpoint (default: the shipped temporal model)")
    parser.add_argument("--boxes", choices=("gt", "predicted"), default="gt")
    parser.add_argument("--split", default="all", help="image set to run (default all)")
    parser.add_argument("--json", help="write the summary as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    checkpoint = args.checkpoint or default_checkpoint()
    backend, classes = open_backend(checkpoint, "torch", "cpu", "float32", 1)
    try:
        shares, gaps = collect_gate_shares(backend, classes, args.data, args.split, args.boxes, not args.quiet)
    except (CheckpointError, ValueError) as exc:
        print(f"tz_gate_shares: {checkpoint}: {exc}", file=sys.stderr)
        return 2
    report = summary(shares, gaps)
    q = report["share_quantiles"]
    print(f"{report['rois_with_prior']} ROIs with a prior; share quantiles "
          + ", ".join(f"{float(k):g}: {v:.3f}" for k, v in q.items()))
    for b in report["by_gap"]:
        lo, hi = b["abs_log_gap"]
        print(f"|log gap| {lo:g}-{hi:g}: {b['rois']} ROIs, median share {b['median_share']:.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
