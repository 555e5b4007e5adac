"""The paired bootstrap over sequences: the point difference is the pooled AUC difference, the
interval matches the exact bootstrap distribution (all resamples enumerated), and the per-
sequence tables of an evaluation pool back to its table."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from videopose_ros.compare import paired_bootstrap, pooled_errors
from videopose_ros.evaluate import EvalResult, LabelIoU
from videopose_ros.metrics import ResultsTable, auc

CLASSES = ["002_master_chef_can", "024_bowl", "035_power_drill"]


def _scored(errors: dict[str, list[tuple[str, float, float]]]) -> EvalResult:
    result = EvalResult(ResultsTable(CLASSES), LabelIoU())
    for sequence, objects in errors.items():
        result.sequence = sequence
        for name, add_error, adds_error in objects:
            result.record(name, add_error, adds_error)
    return result


def _random_errors(rng: np.random.Generator, sequences: int, scale: float) -> dict[str, list[tuple[str, float, float]]]:
    out = {}
    for s in range(sequences):
        count = int(rng.integers(5, 30))
        add_errors = rng.exponential(scale * rng.uniform(0.5, 2.0), count)
        out[f"{s:04d}"] = [(CLASSES[k % 3], float(e), float(e) * 0.6) for k, e in enumerate(add_errors)]
        if rng.random() < 0.5:
            out[f"{s:04d}"].append((CLASSES[0], math.inf, math.inf))  # a miss
    return out


def test_sequence_tables_pool_back_to_the_whole_table() -> None:
    result = _scored(_random_errors(np.random.default_rng(0), 5, 0.03))
    assert sorted(result.sequence_tables) == [f"{s:04d}" for s in range(5)]
    pooled = np.concatenate([pooled_errors(t, "ADD") for t in result.sequence_tables.values()])
    assert auc(pooled) == pytest.approx(result.table.summary()["ALL"]["ADD"])
    assert len(pooled) == result.table.summary()["ALL"]["count"]


def test_identical_models_differ_by_exactly_nothing() -> None:
    result = _scored(_random_errors(np.random.default_rng(1), 4, 0.03))
    diff = paired_bootstrap(result.sequence_tables, result.sequence_tables, "ADD-S", samples=200)
    assert (diff.difference, diff.low, diff.high) == (0.0, 0.0, 0.0)


def test_interval_matches_the_exact_bootstrap_distribution() -> None:
    """Three sequences have 27 equally likely resamples: the sampled percentiles approach the
    exact ones, and a model better on every sequence has its interval above zero."""
    rng = np.random.default_rng(2)
    worse = _random_errors(rng, 3, 0.04)
    better = {s: [(n, a * 0.5, b * 0.5) for n, a, b in objects] for s, objects in worse.items()}
    first, second = _scored(better).sequence_tables, _scored(worse).sequence_tables
    diff = paired_bootstrap(first, second, "ADD", samples=20000, seed=3)
    names = sorted(first)
    exact = []
    for draw in itertools.product(range(3), repeat=3):
        a = np.concatenate([pooled_errors(first[names[i]], "ADD") for i in draw])
        b = np.concatenate([pooled_errors(second[names[i]], "ADD") for i in draw])
        exact.append(auc(a) - auc(b))
    low, high = np.percentile(exact, [2.5, 97.5], method="inverted_cdf")  # of the 27 equally likely values
    spread = max(exact) - min(exact)
    assert diff.low == pytest.approx(low, abs=0.1 * spread) and diff.high == pytest.approx(high, abs=0.1 * spread)
    whole = auc(np.concatenate([pooled_errors(first[n], "ADD") for n in names])) - auc(
        np.concatenate([pooled_errors(second[n], "ADD") for n in names]))
    assert diff.difference == pytest.approx(whole) and diff.low > 0


def test_models_scored_on_other_sequences_are_refused() -> None:
    a = _scored(_random_errors(np.random.default_rng(4), 3, 0.03)).sequence_tables
    b = _scored(_random_errors(np.random.default_rng(5), 2, 0.03)).sequence_tables
    with pytest.raises(ValueError, match="same sequences"):
        paired_bootstrap(a, b, "ADD")


@pytest.mark.parametrize("seed", [6, 7, 8])
def test_protocol_and_group_errors_pool_as_the_tables_all_and_by_symmetry_rows(seed: int) -> None:
    table = _scored(_random_errors(np.random.default_rng(seed), 4, 0.03)).table
    assert auc(pooled_errors(table, "ADD(-S)")) == pytest.approx(table.summary()["ALL"]["ADD(-S)"])
    rows = table.by_symmetry()
    for group in ("symmetric", "asymmetric"):
        for metric in ("ADD", "ADD-S", "ADD(-S)"):
            assert auc(pooled_errors(table, metric, group)) == pytest.approx(rows[group][metric])
        assert len(pooled_errors(table, "ADD", group)) == rows[group]["count"]


def test_a_lead_on_the_symmetric_classes_alone_is_no_lead_on_the_asymmetric_ones() -> None:
    """The second model is the first with its symmetric class's (024_bowl) ADD errors doubled."""
    errors = _random_errors(np.random.default_rng(9), 5, 0.03)
    worse = {s: [(n, a * 2 if n == "024_bowl" else a, b) for n, a, b in objects] for s, objects in errors.items()}
    first, second = _scored(errors).sequence_tables, _scored(worse).sequence_tables
    asymmetric = paired_bootstrap(first, second, "ADD", samples=300, group="asymmetric")
    assert (asymmetric.difference, asymmetric.low, asymmetric.high, asymmetric.group) == (0.0, 0.0, 0.0, "asymmetric")
    assert paired_bootstrap(first, second, "ADD(-S)", samples=300).difference == 0.0  # the bowl judged by ADD-S
    whole = paired_bootstrap(first, second, "ADD", samples=300)
    expected = _scored(errors).table.summary()["ALL"]["ADD"] - _scored(worse).table.summary()["ALL"]["ADD"]
    assert whole.difference == pytest.approx(expected) and whole.difference > 0


@pytest.mark.parametrize(("metric", "group", "message"), [("ADD-X", "all", "metric 'ADD-X'"),
                                                          ("ADD", "round", "group 'round'")])
def test_an_unknown_metric_or_group_is_refused(metric: str, group: str, message: str) -> None:
    table = _scored(_random_errors(np.random.default_rng(10), 2, 0.03)).table
    with pytest.raises(ValueError, match=message):
        pooled_errors(table, metric, group)
