"""metrics.py: ADD / ADD-S against closed forms and brute force, the toolbox's VOCap by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from videopose_ros import metrics as m


def _ring(radius: float, n: int = 3600) -> np.ndarray:
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([radius * np.cos(phi), radius * np.sin(phi), np.zeros(n)])


def test_add_of_a_pure_translation_is_its_length() -> None:
    pts = np.random.default_rng(0).normal(size=(500, 3)) * 0.05
    R = Rotation.random(random_state=1).as_matrix()
    t = np.array([0.1, 0.2, 0.8])
    assert m.add(R, t + np.array([0.003, 0.004, 0.0]), R, t, pts) == pytest.approx(0.005)


def test_add_of_a_rotation_about_the_ring_axis_is_the_chord() -> None:
    radius, angle = 0.05, np.radians(30)
    R = Rotation.from_euler("z", angle).as_matrix()
    expected = 2 * radius * math.sin(angle / 2)
    assert m.add(R, np.zeros(3), np.eye(3), np.zeros(3), _ring(radius)) == pytest.approx(expected, rel=1e-9)
    # the ring maps onto itself: ADD-S sees no error (up to the point spacing)
    assert m.adds(R, np.zeros(3), np.eye(3), np.zeros(3), _ring(radius)) < 2 * np.pi * radius / 3600


def test_adds_matches_brute_force_nearest_neighbours() -> None:
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(300, 3)) * 0.04
    R_est, R_gt = Rotation.random(2, random_state=3).as_matrix()
    t_est, t_gt = rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.01
    est, gt = pts @ R_est.T + t_est, pts @ R_gt.T + t_gt
    brute = np.linalg.norm(gt[:, None, :] - est[None, :, :], axis=2).min(axis=1).mean()
    assert m.adds(R_est, t_est, R_gt, t_gt, pts) == pytest.approx(brute, rel=1e-12)
    assert m.adds(R_est, t_est, R_gt, t_gt, pts) <= m.add(R_est, t_est, R_gt, t_gt, pts)


def test_auc_hand_computed_vocap() -> None:
    # sorted [0.02, 0.06, inf, inf]; accuracy 1/4, 2/4 at 0.02, 0.06; VOCap = 10 (0.02/4 + 0.04/2 + 0.04/2)
    assert m.auc([0.06, math.inf, 0.02, 0.2]) == pytest.approx(45.0)


def test_auc_edge_cases() -> None:
    assert m.auc([math.inf] * 5) == 0.0
    assert m.auc([0.0] * 7) == pytest.approx(100.0)
    assert m.auc([0.11, 0.5, 1.0]) == 0.0
    assert m.auc([]) == 0.0
    assert m.auc([0.1]) == pytest.approx(100.0)  # the toolbox keeps errors equal to the threshold
    assert m.auc([0.1000001]) == 0.0


def test_auc_is_the_area_under_the_empirical_accuracy_curve() -> None:
    # (1/T) * integral_0^T accuracy(t) dt = (1/(n T)) * sum max(0, T - d_i); VOCap's right-endpoint
    # steps overshoot it by at most 1/n.
    errors = np.random.default_rng(0).uniform(0, 0.2, 5000)
    exact = 100.0 * np.mean(np.maximum(0.0, 0.1 - errors)) / 0.1
    assert exact <= m.auc(errors) <= exact + 100.0 / len(errors)


def test_share_below_two_centimetres() -> None:
    assert m.share_below([0.01, 0.019999, 0.02, math.inf]) == pytest.approx(50.0)


_CLASSES = ["002_master_chef_can", "011_banana", "024_bowl", "061_foam_brick"]
_ERRORS = st.lists(st.one_of(st.floats(0.0, 0.2), st.just(math.inf)), min_size=0, max_size=12)


@settings(max_examples=40, deadline=None)
@given(st.fixed_dictionaries({name: st.tuples(_ERRORS, _ERRORS) for name in _CLASSES}))
def test_by_symmetry_rows_are_the_auc_of_each_groups_pooled_errors(errors) -> None:
    """Each group's row is what the toolbox AUC gives on the group's errors pooled (ADD(-S): ADD-S
    for the symmetric group, ADD for the other), not a mean of the classes' AUCs."""
    table = m.ResultsTable(classes=_CLASSES)
    for name, (add_errors, adds_errors) in errors.items():
        for add_error, adds_error in zip(add_errors, adds_errors, strict=False):
            table.add_result(name, add_error, adds_error)
    rows = table.by_symmetry()
    for group, symmetric in (("symmetric", True), ("asymmetric", False)):
        pairs = [pair for name, (a, s) in errors.items() if (name in m.SYMMETRIC_CLASSES) == symmetric
                 for pair in zip(a, s, strict=False)]
        add_errors, adds_errors = [a for a, _ in pairs], [s for _, s in pairs]
        row = rows[group]
        assert row["count"] == len(pairs)
        assert row["ADD"] == pytest.approx(m.auc(add_errors))
        assert row["ADD-S"] == pytest.approx(m.auc(adds_errors))
        assert row["ADD(-S)"] == pytest.approx(m.auc(adds_errors if symmetric else add_errors))
    assert rows["symmetric"]["count"] + rows["asymmetric"]["count"] == table.summary()["ALL"]["count"]


def test_results_table_layout_and_symmetric_choice() -> None:
    table = m.ResultsTable(classes=["002_master_chef_can", "024_bowl", "011_banana"])
    table.add_result("002_master_chef_can", 0.01, 0.005)
    table.add_result("002_master_chef_can", 0.03, 0.01)
    table.add_result("024_bowl", 0.5, 0.01)  # symmetric: ADD(-S) uses ADD-S
    table.add_miss("024_bowl")
    summary = json.loads(table.to_json())
    can, bowl = summary["classes"]["002_master_chef_can"], summary["classes"]["024_bowl"]
    assert can["ADD(-S)"] == pytest.approx(m.auc([0.01, 0.03])) and can["ADD"] == can["ADD(-S)"]
    assert bowl["ADD(-S)"] == pytest.approx(m.auc([0.01, math.inf])) == bowl["ADD-S"]
    assert bowl["ADD"] == 0.0 and bowl["count"] == 2
    assert summary["classes"]["011_banana"]["count"] == 0
    everything = summary["ALL"]
    assert everything["count"] == 4
    assert everything["ADD"] == pytest.approx(m.auc([0.01, 0.03, 0.5, math.inf]))
    assert everything["ADD(-S)"] == pytest.approx(m.auc([0.01, 0.03, 0.01, math.inf]))
    assert everything["<2cm"] == pytest.approx(50.0)
    assert table.pooled("ADD(-S)") == [0.01, 0.03, 0.01, math.inf]
    assert table.pooled("ADD", ["024_bowl"]) == [0.5, math.inf]
    with pytest.raises(ValueError, match="metric '<2cm'"):
        table.pooled("<2cm")
    markdown = table.to_markdown().splitlines()
    assert markdown[0].startswith("| object | ADD | ADD-S | ADD(-S) | <2cm |")
    # the classes that occur, then ALL; every class with all_classes
    assert [line.split("|")[1].strip() for line in markdown[2:]] == ["002_master_chef_can", "024_bowl", "ALL"]
    every = table.to_markdown(all_classes=True).splitlines()
    assert [line.split("|")[1].strip() for line in every[2:]] == [
        "002_master_chef_can", "024_bowl", "011_banana", "ALL"
    ]
    rows = table.to_csv().splitlines()
    assert rows[0] == "class,ADD,ADD-S,ADD(-S),<2cm,count" and rows[-1].startswith("ALL,")


def test_results_table_writes_by_suffix(tmp_path) -> None:
    table = m.ResultsTable()
    table.add_result("061_foam_brick", 0.01, 0.01)
    for suffix in (".md", ".csv", ".json"):
        table.write(tmp_path / f"t{suffix}")
        assert (tmp_path / f"t{suffix}").read_text()
    with pytest.raises(ValueError, match="unknown table format"):
        table.write(tmp_path / "t.txt")
