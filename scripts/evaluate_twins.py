"""The evidence issue 16 asks for, on held-out sets (seeds never used to train or to choose): a
temporal model against its single-frame twin and the trivial baseline, run as video, with
ground-truth and label-head boxes, per class; the median errors; the temporal minus single-frame
difference with a 95 % paired bootstrap interval over sequences; and the key-frame-position
ablation.

    .venv/bin/python scripts/evaluate_twins.py --temporal out/runs/objB_temporal/last.pt \\
        --single out/runs/objB_single/last.pt --data out/data/test13 out/data/test14 --out docs/results/object

Writes, under ``--out``: ``<set>_<model>_<boxes>.md`` (per class), ``positions_<model>.md``,
``summary.md`` (the tables the README quotes), ``results.json`` (every report) and accuracy curves.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.compare import METRICS, PROTOCOL, PairedDifference, paired_bootstrap
from videopose_ros.data.ycb_video import load_classes, write_every_frame_set
from videopose_ros.evaluate import evaluate_dataset, evaluate_positions, positions_markdown
from videopose_ros.model import CPU, VideoPose
from videopose_ros.model.checkpoint import load_checkpoint
from videopose_ros.plots import plot_accuracy_curves

POSITIONS = (1, 2, 5, 10, 15, 19)
#: Beside ADD and ADD-S over every object, the ground-truth-box differences the protocol judges:
#: ADD(-S), and ADD on the asymmetric classes alone (no model here is trained for a symmetric
#: class's exact rotation: the loss is closest-point for them).
GT_ONLY = ((PROTOCOL, "all"), ("ADD", "asymmetric"))
BASELINE = "box centre, 1 m"


def _cell(report: dict, key: str) -> str:
    return f"{report[key]:.1f}" if key in report else "-"


def summary_row(name: str, report: dict) -> str:
    a = report["ALL"]
    cells = [_cell(report, k) for k in ("rotation_median_deg", "translation_median_cm", "tz_median_cm")]
    boxes = f"{_cell(report, 'label_mIoU')} / {_cell(report, 'proposal_recall@0.5')}"
    return f"| {name} | {a['ADD-S']:.1f} | {a['ADD']:.1f} | " + " | ".join(cells) + f" | {boxes} | {a['count']} |"


def bootstrap_row(label: str, d: PairedDifference) -> str:
    """One row of the summary's bootstrap table."""
    metric = d.metric if d.group == "all" else f"{d.metric}, {d.group} classes"
    return (f"| {label} | {metric} | {d.first:.1f} | {d.second:.1f} | {d.difference:+.1f} | "
            f"[{d.low:+.1f}, {d.high:+.1f}] | {d.sequences} |")


def reference_rows(path: str, roots: list[str], temporal: dict, report: dict, samples: int) -> list[str]:
    """Score the reference single-frame model on every set with ground-truth boxes; the table
    rows of the temporal model minus it (paired bootstrap over the same sequences)."""
    model = load_checkpoint(path)[0]
    sequences: dict = {}
    for root in map(Path, roots):
        result = evaluate_dataset(model, load_classes(root), root, split="all", boxes="gt", progress=False)
        report["sets"][f"{root.name} / reference / gt"] = result.to_dict()
        sequences.update({f"{root.name}/{s}": t for s, t in result.sequence_tables.items()})
    report["reference"] = path
    report["bootstrap_reference"] = []
    rows = []
    for metric in METRICS:
        d = paired_bootstrap(temporal, sequences, metric, samples=samples)
        report["bootstrap_reference"].append({"boxes": "gt", **d.to_dict()})
        rows.append(bootstrap_row(f"gt, against `{path}`", d))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--temporal", required=True, help="the temporal model's checkpoint")
    parser.add_argument("--single", required=True, help="its single-frame twin's checkpoint")
    parser.add_argument("--reference", help="another single-frame checkpoint (say, the shipped one where the twin "
                        "is not shipped): scored with ground-truth boxes and compared with the temporal model too")
    parser.add_argument("--data", nargs="+", required=True, help="held-out dataset roots")
    parser.add_argument("--out", required=True)
    parser.add_argument("--max-keyframes", type=int, default=40, help="key frames per set in the ablation")
    parser.add_argument("--samples", type=int, default=2000, help="bootstrap resamples")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    models = {"temporal": load_checkpoint(args.temporal)[0], "single-frame": load_checkpoint(args.single)[0],
              BASELINE: VideoPose(dataclasses.replace(CPU, tz="absolute", rotation="egocentric"))}
    report: dict = {"temporal": args.temporal, "single": args.single, "sets": {}}
    lines = ["# Held-out evaluation of the twins", "",
             f"temporal `{args.temporal}`, single-frame `{args.single}`; every frame of every sequence run as video.",
             ""]
    by_sequence: dict[tuple[str, str], dict] = {}
    for root in map(Path, args.data):
        write_every_frame_set(root)
        classes = load_classes(root)
        for boxes in ("gt", "predicted"):
            lines += [f"## {root.name}, {'ground-truth' if boxes == 'gt' else 'label-head'} boxes", "",
                      "| model | ADD-S | ADD | rotation median (deg, asymmetric) | translation median (cm) | "
                      "Tz median (cm) | label mIoU / recall@0.5 | objects |", "|---|---|---|---|---|---|---|---|"]
            tables = {}
            for name, model in models.items():
                result = evaluate_dataset(model, classes, root, split="all", boxes=boxes, progress=False)
                row = result.to_dict()
                report["sets"][f"{root.name} / {name} / {boxes}"] = row
                tables[name] = result.table
                stem = f"{root.name}_{name.split()[0].split('-')[0]}_{boxes}"
                (out / f"{stem}.md").write_text(result.table.to_markdown())
                lines.append(summary_row(name, row))
                print(f"{root.name} {boxes:9} {name:16} ADD-S {row['ALL']['ADD-S']:5.1f} ADD {row['ALL']['ADD']:5.1f}",
                      flush=True)
                for sequence, table in result.sequence_tables.items():
                    by_sequence.setdefault((name, boxes), {})[f"{root.name}/{sequence}"] = table
            lines.append("")
            plot_accuracy_curves(tables, out / f"curves_{root.name}_{boxes}")
    lines += ["## Temporal minus single-frame, 95 % paired bootstrap over sequences", "",
              "| boxes | metric | temporal | single-frame | difference | 95 % interval | sequences |",
              "|---|---|---|---|---|---|---|"]
    report["bootstrap"] = []
    for boxes in ("gt", "predicted"):
        for metric, group in [(m, "all") for m in METRICS] + (list(GT_ONLY) if boxes == "gt" else []):
            d = paired_bootstrap(by_sequence[("temporal", boxes)], by_sequence[("single-frame", boxes)], metric,
                                 samples=args.samples, group=group)
            report["bootstrap"].append({"boxes": boxes, **d.to_dict()})
            lines.append(bootstrap_row(boxes, d))
    if args.reference:
        lines += reference_rows(args.reference, args.data, by_sequence[("temporal", "gt")], report, args.samples)
    lines.append("")
    for name in ("temporal", "single-frame"):
        merged: dict[int, dict] = {}
        for root in map(Path, args.data):
            positions = evaluate_positions(models[name], load_classes(root), root, POSITIONS, split="all",
                                           max_keyframes=args.max_keyframes, progress=False)
            report["sets"][f"{root.name} / {name} / positions"] = positions
            for p, row in positions.items():
                merged.setdefault(p, {"ALL": {"ADD": 0.0, "ADD-S": 0.0, "ADD(-S)": 0.0, "<2cm": 0.0, "count": 0}})
                total = merged[p]["ALL"]
                for k in ("ADD", "ADD-S", "ADD(-S)", "<2cm"):  # weighted by objects across the sets
                    total[k] += row["ALL"][k] * row["ALL"]["count"]
                total["count"] += row["ALL"]["count"]
        for row in merged.values():
            for k in ("ADD", "ADD-S", "ADD(-S)", "<2cm"):
                row["ALL"][k] /= max(row["ALL"]["count"], 1)
        table = positions_markdown(merged)
        (out / f"positions_{name.split('-')[0]}.md").write_text(table)
        lines += [f"## Key-frame position, {name} (ground-truth boxes, all sets, objects-weighted)", "", table]
        print(name, "key-frame positions\n" + table, flush=True)
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out / 'summary.md'}")


if __name__ == "__main__":
    main()
