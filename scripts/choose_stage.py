"""A training stage's candidates on the validation seeds, scored and judged by the rule that stages
AL to AO use (`docs/results/stage_al/decision_rule.md`), against the shipped model's figures.

    .venv/bin/python scripts/choose_stage.py --twin temporal --data out/data \\
        --candidate a=out/scratch/aocand/a_temporal.pt --candidate m2=out/scratch/aocand/m2_temporal.pt \\
        --reference docs/results/stage_an/chosen_temporal.json --out out/scratch/aocand/temporal

Every set is run as video (`videopose eval --split all --threads 1`, ground-truth boxes), in
``--lanes`` processes at once; an evaluation whose JSON is already in ``--out`` is not run again,
so a run that was stopped resumes. The score S is the mean over val15, val35, val16 and val36
weighted by their sequences, of ADD-S and of ADD. The candidate with the highest S of ADD-S + ADD
ships if its S is higher than the reference's in both, no set is worse by more than 1 point in
either, and, for the temporal twin, its ADD-S on val17m (a pushed object) and its mean ADD-S with
label-head boxes on val15 and val35 are each within 1 point of the reference's. The reference was
itself chosen on those sets, among many candidates, so it is favoured there
(`docs/results/stage_av/selection_bias.md`): where ``--reference`` also holds figures on two sets
that no choice has used (``fresh``: val18 and val38), every candidate is scored there too, and
the chosen one ships only if its S over those (weighted by sequences) is not below the
reference's in ADD-S or in ADD (stage AW's rule on). ``--metric "ADD(-S)"`` puts the protocol's
ADD(-S) (ADD-S for the symmetric classes) wherever the rule says ADD (stage BC's rule on,
`docs/results/stage_bc/decision_rule.md`); the reference's figures must be in the same metric, so
``--reference-checkpoint`` measures the shipped model in the same run instead of reading them.
``--confirm SET ...`` names sets made after the choice (stage BD's rule,
`docs/results/stage_bd/decision_rule.md`): only the chosen candidate and the measured reference are
scored there, after the choice, and the candidate ships only if its S over them is not below the
reference's in ADD-S or in the metric. Writes
``figures.json`` (each candidate's figures, in the form ``--reference`` reads: the chosen one is
the next stage's reference; a measured reference is there too, as ``shipped``), ``table.md`` and
``verdict.json`` (what scripts/ship_stage.py reads).
Each evaluation's JSON also holds its scores by frame index in the sequence (``by_age``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.data.ycb_video import DatasetError, list_sequences, write_every_frame_set

SETS = ("val15", "val35", "val16", "val36")  # scored with ground-truth boxes
MOVING = "val17m"  # the temporal twin's guard: a pushed object
LABEL_HEAD = ("val15", "val35")  # the temporal twin's guard: label-head boxes
TOLERANCE = 1.0  # AUC points a set or a guard may lose
FRESH = ("val18", "val38")  # never used to choose: the check against a favoured reference
METRICS = ("ADD", "ADD(-S)")  # the figure judged beside ADD-S
REFERENCE_NAME = "shipped"  # the evaluations' name for a reference measured with --reference-checkpoint
AGE_EDGES = ("15", "35")  # each evaluation also scores frames 1-15, 16-35 and 36 on apart (stage AS's report)


@dataclass
class Figures:
    """One model's validation figures: ADD-S and ADD per set (GT boxes), the sets' sequences, for
    a temporal model the guards (None for the single-frame twin), and where scored, ADD-S and ADD on
    the ``FRESH`` sets (their sequences in ``sequences`` too)."""

    sets: dict[str, tuple[float, float]]
    sequences: dict[str, int]
    moving: float | None = None
    label_head: float | None = None
    fresh: dict[str, tuple[float, float]] | None = None
    metric: str = "ADD"  # the second figure of each pair: ADD, or ADD(-S)

    @classmethod
    def from_dict(cls, values: dict) -> Figures:
        fresh = values.get("fresh")
        return cls({k: tuple(v) for k, v in values["sets"].items()}, dict(values["sequences"]),
                   values.get("moving"), values.get("label_head"),
                   None if fresh is None else {k: tuple(v) for k, v in fresh.items()}, values.get("metric", "ADD"))


def weighted(rows: dict[str, tuple[float, float]], sequences: dict[str, int]) -> tuple[float, float]:
    """The mean of per-set (ADD-S, second figure) pairs over ``sequences``' sets, weighted by sequences."""
    total = sum(sequences.values())
    return tuple(sum(sequences[s] * rows[s][i] for s in sequences) / total for i in (0, 1))


def score(figures: Figures) -> tuple[float, float]:
    """S: the sequence-weighted mean of ADD-S and of ADD over ``SETS``."""
    return weighted(figures.sets, {s: figures.sequences[s] for s in SETS})


def fresh_score(figures: Figures) -> tuple[float, float]:
    """The same mean over the ``FRESH`` sets (``figures.fresh`` must hold them)."""
    return weighted(figures.fresh, {s: figures.sequences[s] for s in FRESH})


def failures(candidate: Figures, reference: Figures, tolerance: float = TOLERANCE) -> list[str]:
    """Why ``candidate`` may not replace ``reference`` (empty: it may); both must be in one metric."""
    if candidate.metric != reference.metric:
        raise ValueError(f"the candidate's figures are in {candidate.metric}, the reference's in {reference.metric}")
    metrics = ("ADD-S", candidate.metric)
    reasons = []
    for metric, mine, theirs in zip(metrics, score(candidate), score(reference), strict=True):
        if mine <= theirs:
            reasons.append(f"S {metric} {mine:.2f} is not above {theirs:.2f}")
    for name in SETS:
        for metric, mine, theirs in zip(metrics, candidate.sets[name], reference.sets[name], strict=True):
            if mine < theirs - tolerance:
                reasons.append(f"{name} {metric} {mine:.2f} is more than {tolerance:g} below {theirs:.2f}")
    for guard in ("moving", "label_head"):
        theirs = getattr(reference, guard)
        if theirs is None:
            continue
        mine = getattr(candidate, guard)
        if mine is None or mine < theirs - tolerance:
            shown = "missing" if mine is None else f"{mine:.2f}"
            reasons.append(f"guard {guard} ADD-S {shown} is more than {tolerance:g} below {theirs:.2f}")
    if reference.fresh is not None:
        if candidate.fresh is None:
            reasons.append(f"fresh sets {' + '.join(FRESH)} missing")
        else:
            for metric, mine, theirs in zip(metrics, fresh_score(candidate), fresh_score(reference), strict=True):
                if mine < theirs:
                    reasons.append(f"fresh S {metric} {mine:.2f} is below {theirs:.2f}")
    return reasons


def confirmation_failures(candidate: dict[str, tuple[float, float]], reference: dict[str, tuple[float, float]],
                          sequences: dict[str, int], metric: str) -> list[str]:
    """Why the chosen candidate fails the confirmation sets: its S over them (ADD-S, ``metric``;
    weighted by ``sequences``) below the reference's in either (empty: it holds)."""
    reasons = []
    for name, mine, theirs in zip(("ADD-S", metric), weighted(candidate, sequences), weighted(reference, sequences),
                                  strict=True):
        if mine < theirs:
            reasons.append(f"confirmation S {name} {mine:.2f} is below {theirs:.2f} on {' + '.join(sequences)}")
    return reasons


def choose(candidates: dict[str, Figures], reference: Figures) -> tuple[str, list[str]]:
    """The candidate with the highest S of ADD-S + ADD (or ADD(-S)) and why it may not ship (empty: it ships)."""
    best = max(candidates, key=lambda name: sum(score(candidates[name])))
    return best, failures(candidates[best], reference)


def _evaluate(job: tuple[Path, Path, Path, str]) -> None:
    checkpoint, root, out, boxes = job
    command = [sys.executable, "-m", "videopose_ros.cli", "eval", "--data", str(root), "--checkpoint", str(checkpoint),
               "--split", "all", "--threads", "1", "--quiet", "--boxes", boxes, "--json", str(out),
               "--by-age", *AGE_EDGES]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"{' '.join(command)}: {(done.stderr.strip().splitlines() or ['failed'])[-1]}")


def _all_row(path: Path, metric: str) -> tuple[float, float]:
    row = json.loads(path.read_text())["ALL"]
    if metric not in row:
        raise ValueError(f"{path}: its ALL row has no {metric}")
    return row["ADD-S"], row[metric]


def _prepare(data: Path, sets: tuple[str, ...]) -> dict[str, int]:
    """Each set's sequences, its every-frame split written (what `--split all` reads)."""
    sequences = {}
    for name in sets:
        sequences[name] = len(list_sequences(data / name))
        write_every_frame_set(data / name)
    return sequences


def _run(jobs: list[tuple[Path, Path, Path, str]], lanes: int) -> None:
    with ThreadPoolExecutor(max_workers=lanes) as pool:
        list(pool.map(_evaluate, jobs))


def confirm(models: dict[str, Path], data: Path, out: Path, sets: tuple[str, ...], lanes: int,
            metric: str) -> tuple[dict[str, dict[str, tuple[float, float]]], dict[str, int]]:
    """Run (or reuse) ``models``' evaluations on the confirmation ``sets`` (ground-truth boxes):
    per model and set ADD-S and ``metric``, and each set's sequences."""
    sequences = _prepare(data, sets)
    paths = {(model, s): out / f"{model}_{s}_gt.json" for model in models for s in sets}
    _run([(models[model], data / s, path, "gt") for (model, s), path in paths.items() if not path.exists()], lanes)
    return {model: {s: _all_row(paths[model, s], metric) for s in sets} for model in models}, sequences


def evaluate(candidates: dict[str, Path], data: Path, out: Path, temporal: bool, lanes: int,
             fresh: bool = False, metric: str = "ADD") -> dict[str, Figures]:
    """Run (or reuse) every evaluation the rule needs and collect each candidate's figures, ADD-S and
    ``metric`` (``fresh``: on the ``FRESH`` sets too)."""
    fresh_sets = FRESH if fresh else ()
    sets = SETS + ((MOVING,) if temporal else ()) + fresh_sets
    sequences = _prepare(data, sets)
    jobs, paths = [], {}
    for name, checkpoint in candidates.items():
        wanted = [(s, "gt") for s in sets] + ([(s, "predicted") for s in LABEL_HEAD] if temporal else [])
        for set_name, boxes in wanted:
            path = out / f"{name}_{set_name}_{boxes}.json"
            paths[name, set_name, boxes] = path
            if not path.exists():
                jobs.append((checkpoint, data / set_name, path, boxes))
    _run(jobs, lanes)
    figures = {}
    for name in candidates:
        moving = label_head = None
        if temporal:
            moving = _all_row(paths[name, MOVING, "gt"], metric)[0]
            label_head = sum(_all_row(paths[name, s, "predicted"], metric)[0] for s in LABEL_HEAD) / len(LABEL_HEAD)
        figures[name] = Figures({s: _all_row(paths[name, s, "gt"], metric) for s in SETS},
                                {s: sequences[s] for s in SETS + fresh_sets}, moving, label_head,
                                {s: _all_row(paths[name, s, "gt"], metric) for s in fresh_sets} if fresh else None,
                                metric)
    return figures


def table(figures: dict[str, Figures]) -> str:
    """The validation table, one row a model, under a line naming its figures."""
    with_fresh = any(f.fresh is not None for f in figures.values())
    fresh_head = f" | S on {' + '.join(FRESH)}" if with_fresh else ""
    metric = next(iter(figures.values())).metric
    lines = [f"ADD-S / {metric}, ground-truth boxes; guards: ADD-S", "",
             f"| model | {' | '.join(SETS)} | S | val17m ADD-S | label head, mean ADD-S{fresh_head} |",
             "|---" * (len(SETS) + 4 + with_fresh) + "|"]
    for name, f in figures.items():
        cells = [f"{f.sets[s][0]:.2f} / {f.sets[s][1]:.2f}" for s in SETS]
        s_add_s, s_add = score(f)
        guards = [f"{g:.2f}" if g is not None else "" for g in (f.moving, f.label_head)]
        if with_fresh:
            guards.append("{:.2f} / {:.2f}".format(*fresh_score(f)) if f.fresh is not None else "")
        lines.append(f"| {name} | {' | '.join(cells)} | {s_add_s:.2f} / {s_add:.2f} | {' | '.join(guards)} |")
    return "\n".join(lines) + "\n"


def confirmation_table(models: dict[str, dict[str, tuple[float, float]]], sequences: dict[str, int],
                       metric: str) -> str:
    """The confirmation sets' table: the chosen candidate's and the reference's rows and S."""
    lines = [f"Confirmation, made after the choice: ADD-S / {metric}, ground-truth boxes", "",
             f"| model | {' | '.join(sequences)} | S |", "|---" * (len(sequences) + 2) + "|"]
    for model, rows in models.items():
        cells = [f"{rows[s][0]:.2f} / {rows[s][1]:.2f}" for s in sequences]
        lines.append(f"| {model} | {' | '.join(cells)} | " + "{:.2f} / {:.2f} |".format(*weighted(rows, sequences)))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--twin", choices=("temporal", "single"), required=True,
                        help="temporal: the guards (val17m, label head) apply too")
    parser.add_argument("--candidate", action="append", required=True, metavar="NAME=CHECKPOINT")
    references = parser.add_mutually_exclusive_group(required=True)
    references.add_argument("--reference",
                            help="the shipped model's figures (a figures.json entry; where it holds 'fresh': "
                                 "the check on val18 + val38 too)")
    references.add_argument("--reference-checkpoint",
                            help="the shipped model itself: measured here like a candidate (named 'shipped'), "
                                 "on val18 + val38 too")
    parser.add_argument("--metric", choices=METRICS, default="ADD",
                        help="the figure judged beside ADD-S (default ADD; ADD(-S) from stage BC on)")
    parser.add_argument("--confirm", nargs="+", default=(), metavar="SET",
                        help="sets made after the choice: the chosen candidate ships only if its S there is "
                             "not below the reference's (needs --reference-checkpoint)")
    parser.add_argument("--data", default="out/data", help="folder holding the validation sets")
    parser.add_argument("--out", required=True, help="folder for the evaluations, figures.json and table.md")
    parser.add_argument("--lanes", type=int, default=2, help="evaluations at once, one thread each")
    args = parser.parse_args(argv)
    try:
        candidates = dict(item.split("=", 1) for item in args.candidate)
    except ValueError:
        print(f"choose_stage: --candidate wants NAME=CHECKPOINT, got {args.candidate}", file=sys.stderr)
        return 2
    if args.confirm and args.reference_checkpoint is None:
        print("choose_stage: --confirm needs --reference-checkpoint (the reference is measured there too)",
              file=sys.stderr)
        return 2
    if REFERENCE_NAME in candidates:
        print(f"choose_stage: the candidate name {REFERENCE_NAME!r} is the reference's", file=sys.stderr)
        return 2
    measured = {} if args.reference_checkpoint is None else {REFERENCE_NAME: args.reference_checkpoint}
    for name, checkpoint in {**candidates, **measured}.items():
        if not Path(checkpoint).is_file():
            print(f"choose_stage: {checkpoint}: no such checkpoint (candidate {name})", file=sys.stderr)
            return 2
    temporal, out = args.twin == "temporal", Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        if args.reference is None:
            reference = evaluate({REFERENCE_NAME: Path(args.reference_checkpoint)}, Path(args.data), out, temporal,
                                 args.lanes, fresh=True, metric=args.metric)[REFERENCE_NAME]
        else:
            reference = Figures.from_dict(json.loads(Path(args.reference).read_text()))
            if reference.metric != args.metric:
                raise ValueError(f"{args.reference}: its figures are in {reference.metric}, not {args.metric} "
                                 "(--reference-checkpoint measures the shipped model)")
        figures = evaluate({n: Path(c) for n, c in candidates.items()}, Path(args.data), out,
                           temporal, args.lanes, fresh=reference.fresh is not None, metric=args.metric)
        best, reasons = choose(figures, reference)
        confirmation = {}
        if args.confirm:
            rows, sequences = confirm({best: Path(candidates[best]), **{n: Path(c) for n, c in measured.items()}},
                                      Path(args.data), out, tuple(args.confirm), args.lanes, args.metric)
            reasons += confirmation_failures(rows[best], rows[REFERENCE_NAME], sequences, args.metric)
            confirmation = {"confirmation": {"sequences": sequences, **rows}}
    except (OSError, KeyError, ValueError, DatasetError, RuntimeError) as exc:
        print(f"choose_stage: {exc}", file=sys.stderr)
        return 1
    written = {**figures, **({REFERENCE_NAME: reference} if measured else {})}
    (out / "figures.json").write_text(json.dumps({n: asdict(f) for n, f in written.items()}, indent=2) + "\n")
    text = table({"reference": reference, **figures})
    if confirmation:
        text += "\n" + confirmation_table(rows, sequences, args.metric)
    verdict = f"chosen: {best}; " + ("it ships" if not reasons else "it does not ship: " + "; ".join(reasons))
    (out / "table.md").write_text(text + "\n" + verdict + "\n")
    (out / "verdict.json").write_text(json.dumps({"twin": args.twin, "chosen": best, "checkpoint": candidates[best],
                                                  "ships": not reasons, "reasons": reasons, **confirmation},
                                                 indent=2) + "\n")
    print(text + "\n" + verdict)
    return 0


if __name__ == "__main__":
    sys.exit(main())
