"""Pose accuracy as the YCB-Video toolbox measures it: ADD, ADD-S, their AUC and the <2 cm share.

The AUC is the toolbox's VOCap over errors up to 0.1 m, reported as a percentage; a missed object
counts as an infinite error. ``ResultsTable`` accumulates per-class errors and writes the layout
of the paper's Table 1 (ADD, ADD-S, ADD(-S), <2 cm per class and ALL) as Markdown, CSV or JSON.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

#: Classes evaluated with ADD-S in the ADD(-S) column (DESIGN.md).
SYMMETRIC_CLASSES: frozenset[str] = frozenset(
    {"024_bowl", "036_wood_block", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick"}
)
AUC_MAX_THRESHOLD = 0.1
TWO_CM = 0.02
COLUMNS = ("ADD", "ADD-S", "ADD(-S)", "<2cm")


def _posed(R: np.ndarray, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    return np.asarray(points, np.float64) @ np.asarray(R, np.float64).T + np.asarray(t, np.float64).reshape(1, 3)


def add(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, points: np.ndarray) -> float:
    """Mean distance (m) between model points under the estimated and the true pose."""
    diff = _posed(R_est, t_est, points) - _posed(R_gt, t_gt, points)
    return float(np.linalg.norm(diff, axis=1).mean())


def adds(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, points: np.ndarray) -> float:
    """Mean distance (m) from each true-posed point to its nearest estimated-posed point (KD-tree)."""
    distances, _ = cKDTree(_posed(R_est, t_est, points)).query(_posed(R_gt, t_gt, points), k=1)
    return float(np.mean(distances))


def auc(errors: Iterable[float], max_threshold: float = AUC_MAX_THRESHOLD) -> float:
    """Area under the accuracy-threshold curve up to ``max_threshold``, in percent (toolbox VOCap).

    Errors above the threshold, and misses (``inf``), count in the denominator but never as correct.
    """
    d = np.sort(np.asarray(list(errors), dtype=np.float64))
    n = d.size
    if n == 0:
        return 0.0
    d[d > max_threshold] = np.inf
    accuracy = np.arange(1, n + 1, dtype=np.float64) / n
    finite = np.isfinite(d)
    if not finite.any():
        return 0.0
    rec, prec = d[finite], accuracy[finite]
    mrec = np.concatenate([[0.0], rec, [max_threshold]])
    mpre = np.maximum.accumulate(np.concatenate([[0.0], prec, [prec[-1]]]))
    steps = np.flatnonzero(mrec[1:] != mrec[:-1]) + 1
    vocap = np.sum((mrec[steps] - mrec[steps - 1]) * mpre[steps]) / max_threshold
    return float(100.0 * vocap)


def share_below(errors: Iterable[float], threshold: float = TWO_CM) -> float:
    """Percentage of errors strictly below ``threshold`` (misses count as failures)."""
    d = np.asarray(list(errors), dtype=np.float64)
    return float(100.0 * np.mean(d < threshold)) if d.size else 0.0


@dataclass
class _ClassErrors:
    add: list[float] = field(default_factory=list)
    adds: list[float] = field(default_factory=list)


@dataclass
class ResultsTable:
    """Per-class ADD / ADD-S errors and the paper's Table 1 computed from them.

    ``classes`` fixes the row order (all rows are printed, also empty ones); classes added that
    are not in it are appended in the order first seen.
    """

    classes: Sequence[str] = ()
    symmetric: frozenset[str] = SYMMETRIC_CLASSES
    _errors: dict[str, _ClassErrors] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        for name in self.classes:
            self._errors[name] = _ClassErrors()

    def add_result(self, class_name: str, add_error: float, adds_error: float) -> None:
        """Record one object instance in one frame (errors in metres)."""
        errs = self._errors.setdefault(class_name, _ClassErrors())
        errs.add.append(float(add_error))
        errs.adds.append(float(adds_error))

    def add_miss(self, class_name: str) -> None:
        """Record an object that was not estimated: an infinite error for both metrics."""
        self.add_result(class_name, math.inf, math.inf)

    def errors(self) -> dict[str, tuple[list[float], list[float]]]:
        """Per class, the recorded (ADD errors, ADD-S errors) in metres, misses as inf."""
        return {name: (list(e.add), list(e.adds)) for name, e in self._errors.items()}

    def _row(self, add_errors: list[float], adds_errors: list[float], chosen: list[float]) -> dict[str, float]:
        return {
            "ADD": auc(add_errors),
            "ADD-S": auc(adds_errors),
            "ADD(-S)": auc(chosen),
            "<2cm": share_below(chosen),
            "count": len(add_errors),
        }

    def pooled(self, metric: str, names: Iterable[str] | None = None) -> list[float]:
        """The errors (m, misses inf) of ``metric`` (ADD, ADD-S or ADD(-S): ADD-S for a symmetric
        class, ADD for the others) of ``names``' objects (every class's by default), pooled."""
        if metric not in COLUMNS[:3]:
            raise ValueError(f"metric {metric!r} is not one of {COLUMNS[:3]}")
        pooled: list[float] = []
        for name in self._errors if names is None else names:
            errs = self._errors[name]
            symmetric_choice = metric == "ADD(-S)" and name in self.symmetric
            pooled += errs.adds if metric == "ADD-S" or symmetric_choice else errs.add
        return pooled

    def _pooled_row(self, names: Iterable[str]) -> dict[str, float]:
        """One row from the errors of ``names``' objects pooled (ADD-S chosen for the symmetric ones)."""
        names = list(names)
        return self._row(self.pooled("ADD", names), self.pooled("ADD-S", names), self.pooled("ADD(-S)", names))

    def summary(self) -> dict:
        """``{"classes": {name: {ADD, ADD-S, ADD(-S), <2cm, count}}, "ALL": {...}}``, AUCs in percent."""
        rows = {name: self._pooled_row([name]) for name in self._errors}
        return {"classes": rows, "ALL": self._pooled_row(self._errors)}

    def by_symmetry(self) -> dict[str, dict[str, float]]:
        """The ALL row of the symmetric classes' objects and of the others', each pooled from their
        errors (an AUC of pooled errors is not the count-weighted mean of the classes' AUCs):
        ``{"symmetric": {...}, "asymmetric": {...}}``."""
        return {group: self._pooled_row([name for name in self._errors if (name in self.symmetric) == symmetric])
                for group, symmetric in (("symmetric", True), ("asymmetric", False))}

    def to_json(self) -> str:
        return json.dumps(self.summary(), indent=2)

    def to_csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(["class", *COLUMNS, "count"])
        for name, row in self._iter_rows():
            writer.writerow([name, *(f"{row[c]:.2f}" for c in COLUMNS), row["count"]])
        return buffer.getvalue()

    def to_markdown(self, all_classes: bool = False) -> str:
        """The table as Markdown: the classes that occur (every class with ``all_classes``), then ALL."""
        lines = ["| object | " + " | ".join(COLUMNS) + " | count |", "|---" * (len(COLUMNS) + 2) + "|"]
        for name, row in self._iter_rows():
            if not (all_classes or row["count"] or name == "ALL"):
                continue
            cells = " | ".join(f"{row[c]:.1f}" for c in COLUMNS)
            lines.append(f"| {name} | {cells} | {row['count']} |")
        return "\n".join(lines) + "\n"

    def write(self, path: str | Path) -> None:
        """Write the table in the format the suffix names: .md, .csv or .json."""
        path = Path(path)
        writers = {".md": self.to_markdown, ".csv": self.to_csv, ".json": self.to_json}
        if path.suffix not in writers:
            raise ValueError(f"{path}: unknown table format {path.suffix!r} (use .md, .csv or .json)")
        path.write_text(writers[path.suffix]())

    def _iter_rows(self) -> Iterable[tuple[str, dict[str, float]]]:
        summary = self.summary()
        yield from summary["classes"].items()
        yield "ALL", summary["ALL"]
