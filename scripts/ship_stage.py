"""Ship what a training stage's validation decision chose, then write its records on the test seeds.

    .venv/bin/python scripts/ship_stage.py --stage ao out/scratch/aocand/temporal out/scratch/aocand/single

Each positional folder is one twin's ``scripts/choose_stage.py --out``. Its ``verdict.json`` says
which candidate the rule chose and whether it ships; only a twin whose verdict ships is replaced,
the other keeps its shipped weights. For each replaced twin the weights shipped before are kept in
``--keep`` (once: a second run keeps the first run's copy), the chosen checkpoint goes into the
package's weights and its validation figures become ``docs/results/stage_<stage>/chosen_<twin>.json``,
the next stage's reference. Then, with both twins as they now ship, in the order stage AN's
``test_record.md`` names: the regression baselines (``update_baselines.py``), and in two lanes of
one thread ``evaluate_twins.py`` on test13 / test14 (``docs/results/object``), ``videopose eval`` on
test_hard33 / 34 (``--keep``), ``evaluate_stages.py --models trained`` (the README's
``docs/results/stages/stages_shipped.*``) and ``tz_gate_shares.py`` on val15 with both box sources
(``docs/results/stage_<stage>``). Test seeds see the new models only here, after the decision.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.data.ycb_video import DatasetError, write_every_frame_set
from videopose_ros.weights import SINGLE_FRAME, TEMPORAL, WEIGHTS_DIR

REPO = Path(__file__).resolve().parents[1]
WEIGHT_FILES = {"temporal": TEMPORAL, "single": SINGLE_FRAME}
TWIN_SETS = ("test13", "test14")  # evaluate_twins.py and evaluate_stages.py
HARD_SETS = ("test_hard33", "test_hard34")
GATE_SET = "val15"  # the Tz prior gate's shares (a validation seed, as the stages before)


class ShipError(Exception):
    """A decision folder that cannot be shipped from, or a record that failed."""


def read_verdict(folder: Path) -> dict:
    """A choose_stage.py verdict, with the chosen candidate's figures under ``figures``."""
    try:
        verdict = json.loads((folder / "verdict.json").read_text())
        verdict["figures"] = json.loads((folder / "figures.json").read_text())[verdict["chosen"]]
    except (OSError, ValueError, KeyError) as exc:
        raise ShipError(f"{folder}: not a choose_stage.py decision ({exc})") from exc
    if verdict.get("twin") not in WEIGHT_FILES:
        raise ShipError(f"{folder}/verdict.json: twin {verdict.get('twin')!r} is neither temporal nor single")
    return verdict


def install(verdict: dict, weights: Path, keep: Path, results: Path) -> Path:
    """Put a shipping verdict's checkpoint in place of its twin's weights; returns the weights file."""
    twin, source = verdict["twin"], Path(verdict["checkpoint"])
    target = weights / WEIGHT_FILES[twin]
    kept = keep / f"shipped_before_{twin}.pt"
    if not kept.exists():
        shutil.copy2(target, kept)
    shutil.copy2(source, target)
    (results / f"chosen_{twin}.json").write_text(json.dumps(verdict["figures"], indent=2) + "\n")
    return target


def _in_repo(path: Path) -> Path:
    """A path inside the repository relative to it (the records run there and print the paths they read)."""
    resolved = path.resolve()
    return resolved.relative_to(REPO) if resolved.is_relative_to(REPO) else path


def record_lanes(weights: Path, data: Path, keep: Path, results: Path, docs: Path) -> list[list[list[str]]]:
    """The test-seed records, as two lanes of commands each run in order."""
    weights, data, keep, results, docs = map(_in_repo, (weights, data, keep, results, docs))
    py, scripts = sys.executable, REPO / "scripts"
    temporal, single = weights / TEMPORAL, weights / SINGLE_FRAME
    twins = [py, str(scripts / "evaluate_twins.py"), "--temporal", str(temporal), "--single", str(single),
             "--data", *(str(data / s) for s in TWIN_SETS), "--out", str(docs / "object")]
    hard = [[py, "-m", "videopose_ros.cli", "eval", "--data", str(data / name), "--checkpoint", str(checkpoint),
             "--split", "all", "--threads", "1", "--quiet", "--json", str(keep / f"{name}_{twin}.json")]
            for name in HARD_SETS for twin, checkpoint in (("temporal", temporal), ("single", single))]
    stages = [py, str(scripts / "evaluate_stages.py"), *(str(data / s) for s in TWIN_SETS), "--checkpoint",
              str(temporal), "--models", "trained", "--out", str(docs / "stages"), "--name", "stages_shipped"]
    shares = [[py, str(scripts / "tz_gate_shares.py"), "--data", str(data / GATE_SET), "--checkpoint", str(temporal),
               "--boxes", boxes, "--quiet", "--json", str(results / f"gate_shares_{GATE_SET}_{boxes}.json")]
              for boxes in ("gt", "predicted")]
    return [[twins], [*hard, stages, *shares]]


def run_command(command: list[str]) -> None:
    """Run one record with one thread; a failure names the command and its last line of stderr."""
    done = subprocess.run(command, capture_output=True, text=True, cwd=REPO, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if done.returncode:
        raise ShipError(f"{' '.join(command)}: {(done.stderr.strip().splitlines() or ['failed'])[-1]}")
    print(f"done: {' '.join(Path(part).name if '/' in part else part for part in command[1:4])}", flush=True)


def _run_lane(lane: list[list[str]]) -> None:
    for command in lane:
        run_command(command)


def hard_table(keep: Path) -> str:
    """ADD-S / ADD of both twins on the hard test seeds, from the evaluations just written."""
    lines = ["| set | temporal | single-frame |", "|---|---|---|"]
    for name in HARD_SETS:
        cells = []
        for twin in ("temporal", "single"):
            row = json.loads((keep / f"{name}_{twin}.json").read_text())["ALL"]
            cells.append(f"{row['ADD-S']:.2f} / {row['ADD']:.2f}")
        lines.append(f"| {name} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("decisions", nargs="+", type=Path, help="choose_stage.py --out folders, one a twin")
    parser.add_argument("--stage", required=True, help="the stage's name as in docs/results/stage_<stage>, say ao")
    parser.add_argument("--data", type=Path, default=REPO / "out/data", help="folder holding the test sets")
    parser.add_argument("--docs", type=Path, default=REPO / "docs/results", help="the results folder")
    parser.add_argument("--keep", type=Path, help="the weights shipped before and the hard seeds' evaluations "
                        "(default out/ship_<stage>)")
    args = parser.parse_args(argv)
    keep = args.keep or REPO / "out" / f"ship_{args.stage}"
    results = args.docs / f"stage_{args.stage}"
    try:
        verdicts = [read_verdict(folder) for folder in args.decisions]
        twins = [v["twin"] for v in verdicts]
        if len(set(twins)) != len(twins):
            raise ShipError(f"two decisions for one twin: {', '.join(twins)}")
        shipping = [v for v in verdicts if v["ships"]]
        if not shipping:
            raise ShipError("no twin's verdict ships: the shipped weights stay as they are")
        for v in shipping:
            if not Path(v["checkpoint"]).is_file():
                raise ShipError(f"{v['checkpoint']}: no such checkpoint (the {v['twin']} twin's choice, {v['chosen']})")
        if not results.is_dir():
            raise ShipError(f"{results}: no such stage folder (its decision rule belongs there)")
        keep.mkdir(parents=True, exist_ok=True)
        for verdict in shipping:
            print(f"{verdict['twin']}: {verdict['chosen']} -> {install(verdict, WEIGHTS_DIR, keep, results)}")
        for v in verdicts:
            if not v["ships"]:
                print(f"{v['twin']}: keeps the shipped weights ({'; '.join(v['reasons'])})")
        for name in (*HARD_SETS, GATE_SET):
            write_every_frame_set(args.data / name)
        run_command([sys.executable, str(REPO / "scripts/update_baselines.py")])
        with ThreadPoolExecutor(max_workers=2) as pool:
            list(pool.map(_run_lane, record_lanes(WEIGHTS_DIR, args.data, keep, results, args.docs)))
        print(hard_table(keep))
    except (OSError, DatasetError, ShipError) as exc:
        print(f"ship_stage: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
