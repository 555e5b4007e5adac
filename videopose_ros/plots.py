"""Pictures of training and evaluation: loss curves from a training log, and the accuracy-threshold
curves of ADD and ADD-S (the paper's Figure 3), per class and over all objects."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from videopose_ros.losses import LossTerms
from videopose_ros.metrics import AUC_MAX_THRESHOLD, ResultsTable

LOSS_TERMS = ("loss", *LossTerms.__dataclass_fields__)


def read_log(path: str | Path) -> list[dict]:
    """The records of a JSON-lines training log; a damaged line is an error naming its number."""
    path = Path(path)
    records = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}:{number}: not a JSON record ({exc.msg})") from exc
    return records


def _smooth(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) < window or window < 2:
        return values
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="valid")


def trained_terms(runs: Sequence[Sequence[dict]]) -> list[str]:
    """The loss terms that some run logged with a value other than zero: a term weighted 0 in every
    run (the dense terms of the object-branch stage) gets no panel."""
    return [t for t in LOSS_TERMS if any(r.get(t) for records in runs for r in records if r.get("kind") == "step")]


def plot_training_log(logs: Sequence[str | Path], out: str | Path, labels: Sequence[str] | None = None,
                      window: int = 25, offsets: Sequence[int] | None = None) -> None:
    """One panel per trained loss term (moving average over ``window`` steps) and one with the
    validation AUCs per epoch, for one or several runs (drawn over each other; ``offsets`` shift
    each run's steps, e.g. for a run warm-started from another)."""
    labels = list(labels) if labels else [Path(p).parent.name or str(p) for p in logs]
    offsets = list(offsets) if offsets else [0] * len(logs)
    runs = [read_log(path) for path in logs]
    terms = trained_terms(runs)
    columns = 4
    rows = -(-(len(terms) + 1) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(17, 3.7 * rows), squeeze=False)
    for run, (records, name, offset) in enumerate(zip(runs, labels, offsets, strict=True)):
        steps = [r for r in records if r.get("kind") == "step"]
        vals = [r for r in records if r.get("kind") == "val"]
        colour = f"C{run}"
        for ax, term in zip(axes.flat, terms, strict=False):
            x = np.array([r["step"] + offset for r in steps if term in r])
            y = np.array([r[term] for r in steps if term in r])
            if len(x) == 0:
                continue
            ys = _smooth(y, window)
            ax.plot(x[len(x) - len(ys):], ys, color=colour, label=name)
            ax.set_title(term if term != "loss" else "total loss")
            ax.set_xlabel("step")
            if term in ("pose", "depth", "loss") and np.all(ys > 0):
                ax.set_yscale("log")
        ax = axes.flat[len(terms)]
        if vals:
            x = [r["step"] + offset for r in vals]
            for key, style in (("ALL ADD-S", "-"), ("ALL ADD", "--")):
                if key in vals[0]:
                    ax.plot(x, [r[key] for r in vals], style, color=colour, marker="o", ms=3,
                            label=f"{name} {key.split()[-1]}")
        ax.set_title("validation AUC (ALL, %)")
        ax.set_xlabel("step")
    for ax in axes.flat[: len(terms) + 1]:
        if ax.has_data():
            ax.legend(fontsize=8)
    for ax in axes.flat[len(terms) + 1:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def accuracy_curve(errors: Sequence[float], thresholds: np.ndarray) -> np.ndarray:
    """Share (%) of errors at or below each threshold; misses (inf) never count."""
    d = np.sort(np.asarray(errors, dtype=np.float64))
    if d.size == 0:
        return np.zeros_like(thresholds)
    return 100.0 * np.searchsorted(d, thresholds, side="right") / d.size


def plot_accuracy_curves(tables: dict[str, ResultsTable], out_dir: str | Path) -> list[Path]:
    """``accuracy_ALL.png`` (ADD and ADD-S over all objects) and ``accuracy_per_class.png`` (ADD-S
    per class), one line per model in ``tables``; returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    thresholds = np.linspace(0.0, AUC_MAX_THRESHOLD, 201)
    written = []

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for i, (name, table) in enumerate(tables.items()):
        summary = table.summary()["ALL"]
        for ax, metric in zip(axes, ("ADD", "ADD-S"), strict=True):
            ax.plot(thresholds * 100, accuracy_curve(table.pooled(metric), thresholds), color=f"C{i}",
                    label=f"{name} (AUC {summary[metric]:.1f})")
    for ax, metric in zip(axes, ("ADD", "ADD-S"), strict=True):
        ax.set(title=f"{metric}, all objects", xlabel="threshold (cm)", ylabel="accuracy (%)", ylim=(0, 100),
               xlim=(0, 10))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    written.append(out_dir / "accuracy_ALL.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    names = sorted({c for t in tables.values() for c, pair in t.errors().items() if pair[0]})
    cols = 6
    rows = max(1, math.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.5 * rows), squeeze=False)
    for ax, cls in zip(axes.flat, names, strict=False):
        for i, (name, table) in enumerate(tables.items()):
            add_errors, adds_errors = table.errors().get(cls, ([], []))
            ax.plot(thresholds * 100, accuracy_curve(adds_errors, thresholds), color=f"C{i}", label=f"{name} ADD-S")
            ax.plot(thresholds * 100, accuracy_curve(add_errors, thresholds), "--", color=f"C{i}", label=f"{name} ADD")
        ax.set_title(cls, fontsize=9)
        ax.set(xlim=(0, 10), ylim=(0, 100))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(names):]:
        ax.axis("off")
    if names:
        axes.flat[0].legend(fontsize=6, loc="lower right")
    fig.supxlabel("threshold (cm)")
    fig.supylabel("accuracy (%)")
    fig.tight_layout()
    written.append(out_dir / "accuracy_per_class.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    return written
