"""Is one model better than another on held-out sequences, or is the difference noise? A paired
bootstrap over sequences: the sequences (the independent units: objects within one share a
scene and a camera path) are resampled with replacement, both models' errors on the chosen
sequences pooled, and the ALL-row AUC difference taken, as many times as asked; the 2.5th and
97.5th percentiles bound the 95 % interval."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from videopose_ros.metrics import ResultsTable, auc

METRICS = ("ADD", "ADD-S")
PROTOCOL = "ADD(-S)"  # ADD-S for the table's symmetric classes, ADD for the others
GROUPS = ("all", "symmetric", "asymmetric")  # whose objects are pooled


def pooled_errors(table: ResultsTable, metric: str, group: str = "all") -> np.ndarray:
    """The errors of ``metric`` (ADD, ADD-S or ADD(-S)) of the objects of ``group``'s classes,
    pooled as the ALL and ``by_symmetry`` rows pool them (misses are inf)."""
    if group not in GROUPS:
        raise ValueError(f"group {group!r} is not one of {GROUPS}")
    names = [name for name in table.errors()
             if group == "all" or (name in table.symmetric) == (group == "symmetric")]
    return np.array(table.pooled(metric, names), dtype=np.float64)


@dataclass(frozen=True)
class PairedDifference:
    metric: str
    first: float  # the first model's ALL-row AUC over all sequences
    second: float
    difference: float  # first - second
    low: float  # the 95 % bootstrap interval of the difference
    high: float
    sequences: int
    samples: int
    group: str = "all"  # whose objects: all, or the symmetric or the asymmetric classes'

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def paired_bootstrap(first: Mapping[str, ResultsTable], second: Mapping[str, ResultsTable], metric: str,
                     samples: int = 2000, seed: int = 0, group: str = "all") -> PairedDifference:
    """The AUC difference first - second of ``metric`` over ``group``'s objects and its 95 % interval,
    resampling the sequences both were scored on (each model's ``EvalResult.sequence_tables``)."""
    names = sorted(first)
    if sorted(second) != names or not names:
        raise ValueError(f"both models must be scored on the same sequences, got {sorted(first)} and {sorted(second)}")
    a = [pooled_errors(first[n], metric, group) for n in names]
    b = [pooled_errors(second[n], metric, group) for n in names]
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(names), size=(samples, len(names)))
    differences = np.array([auc(np.concatenate([a[i] for i in draw])) - auc(np.concatenate([b[i] for i in draw]))
                            for draw in draws])
    whole_a, whole_b = auc(np.concatenate(a)), auc(np.concatenate(b))
    low, high = np.percentile(differences, [2.5, 97.5])
    return PairedDifference(metric, whole_a, whole_b, whole_a - whole_b, float(low), float(high), len(names), samples,
                            group)
