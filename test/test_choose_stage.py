"""scripts/choose_stage.py: a stage's validation score, the rule's verdict against the shipped
model's figures, and the evaluations it runs (and reuses) for them."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import pytest

from videopose_ros.data.synthetic import SynthConfig, generate_dataset
from videopose_ros.weights import SINGLE_FRAME, WEIGHTS_DIR

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("choose_stage", REPO / "scripts" / "choose_stage.py")
choose_stage = importlib.util.module_from_spec(_spec)
sys.modules["choose_stage"] = choose_stage  # its dataclasses look their module up there
_spec.loader.exec_module(choose_stage)
Figures = choose_stage.Figures

SEQUENCES = {"val15": 8, "val35": 8, "val16": 16, "val36": 16}
REFERENCE = Figures({"val15": (79.0, 53.0), "val35": (86.0, 59.0), "val16": (82.0, 59.0), "val36": (83.0, 55.0)},
                    SEQUENCES, moving=82.0, label_head=73.0)


def _shifted(by: dict[str, tuple[float, float]], **guards: float) -> Figures:
    sets = {k: (v[0] + by.get(k, (0, 0))[0], v[1] + by.get(k, (0, 0))[1]) for k, v in REFERENCE.sets.items()}
    return dataclasses.replace(REFERENCE, sets=sets, **guards)


def test_the_score_weighs_each_set_by_its_sequences() -> None:
    add_s, add = choose_stage.score(REFERENCE)
    assert add_s == pytest.approx((8 * 79 + 8 * 86 + 16 * 82 + 16 * 83) / 48)
    assert add == pytest.approx((8 * 53 + 8 * 59 + 16 * 59 + 16 * 55) / 48)


def test_a_candidate_better_on_both_scores_within_every_tolerance_ships() -> None:
    better = _shifted({"val16": (0.6, 0.6), "val15": (-0.9, -0.9)}, moving=81.1, label_head=72.2)
    assert choose_stage.failures(better, REFERENCE) == []


@pytest.mark.parametrize(("candidate", "reason"), [
    (_shifted({"val16": (1.0, 0.0)}), "S ADD 56.67 is not above 56.67"),
    (_shifted({"val36": (3.0, 3.0), "val35": (-1.2, 0.0)}), "val35 ADD-S 84.80 is more than 1 below 86.00"),
    (_shifted({"val36": (1.0, 1.0)}, moving=80.9), "guard moving ADD-S 80.90 is more than 1 below 82.00"),
    (_shifted({"val36": (1.0, 1.0)}, label_head=None), "guard label_head ADD-S missing is more than 1 below 73.00"),
])
def test_each_way_of_failing_the_rule_is_named(candidate: Figures, reason: str) -> None:
    assert reason in choose_stage.failures(candidate, REFERENCE)


def test_the_single_frame_twin_has_no_guards() -> None:
    reference = dataclasses.replace(REFERENCE, moving=None, label_head=None)
    assert choose_stage.failures(_shifted({"val36": (1.0, 1.0)}, moving=None, label_head=None), reference) == []


def test_the_candidate_with_the_higher_sum_is_chosen_even_where_it_fails() -> None:
    safe = _shifted({"val16": (0.3, 0.3)})
    bold = _shifted({"val36": (4.0, 4.0), "val15": (-2.0, 0.0)})
    chosen, reasons = choose_stage.choose({"safe": safe, "bold": bold}, REFERENCE)
    assert chosen == "bold" and reasons == ["val15 ADD-S 77.00 is more than 1 below 79.00"]


FRESH_SEQUENCES = {**SEQUENCES, "val18": 16, "val38": 4}
FRESH_REFERENCE = dataclasses.replace(REFERENCE, sequences=FRESH_SEQUENCES,
                                      fresh={"val18": (83.0, 64.0), "val38": (79.0, 56.0)})


def test_a_reference_with_fresh_figures_also_judges_the_candidate_on_the_fresh_sets() -> None:
    passes = dataclasses.replace(_shifted({"val16": (0.5, 0.5)}), sequences=FRESH_SEQUENCES,
                                 fresh={"val18": (82.8, 64.0), "val38": (80.0, 56.0)})  # weights 16 : 4
    assert choose_stage.fresh_score(passes) == pytest.approx(((16 * 82.8 + 4 * 80.0) / 20, 62.4))
    assert choose_stage.failures(passes, FRESH_REFERENCE) == []
    assert choose_stage.failures(passes, REFERENCE) == []  # no fresh figures in the reference: no check
    behind = dataclasses.replace(passes, fresh={"val18": (82.8, 64.0), "val38": (79.5, 55.0)})
    assert choose_stage.failures(behind, FRESH_REFERENCE) == ["fresh S ADD-S 82.14 is below 82.20",
                                                              "fresh S ADD 62.20 is below 62.40"]
    unscored = _shifted({"val16": (0.5, 0.5)})
    assert choose_stage.failures(unscored, FRESH_REFERENCE) == ["fresh sets val18 + val38 missing"]


def test_fresh_figures_survive_the_figures_json_round_trip() -> None:
    again = Figures.from_dict(json.loads(json.dumps(dataclasses.asdict(FRESH_REFERENCE))))
    assert again == FRESH_REFERENCE
    assert Figures.from_dict(json.loads(json.dumps(dataclasses.asdict(REFERENCE)))).fresh is None


PROTOCOL_REFERENCE = dataclasses.replace(REFERENCE, metric="ADD(-S)")


def test_with_the_protocol_metric_the_rule_judges_and_names_add_s_and_add_minus_s() -> None:
    behind = dataclasses.replace(_shifted({"val16": (0.6, -1.2)}), metric="ADD(-S)")
    assert choose_stage.failures(behind, PROTOCOL_REFERENCE) == [
        "S ADD(-S) 56.27 is not above 56.67", "val16 ADD(-S) 57.80 is more than 1 below 59.00"]
    assert choose_stage.failures(dataclasses.replace(behind, sets=_shifted({"val16": (0.6, 0.6)}).sets),
                                 PROTOCOL_REFERENCE) == []


def test_figures_in_different_metrics_are_not_compared() -> None:
    with pytest.raises(ValueError, match=r"in ADD\(-S\), the reference's in ADD$"):
        choose_stage.failures(PROTOCOL_REFERENCE, REFERENCE)


def test_the_metric_survives_the_figures_json_round_trip_and_old_figures_are_add() -> None:
    assert Figures.from_dict(json.loads(json.dumps(dataclasses.asdict(PROTOCOL_REFERENCE)))) == PROTOCOL_REFERENCE
    old = {k: v for k, v in dataclasses.asdict(REFERENCE).items() if k != "metric"}
    assert Figures.from_dict(old).metric == "ADD"


CONFIRM = ("val19", "val39")  # sets made after the choice (stage BD)


def test_the_confirmation_judges_both_figures_weighted_by_sequences() -> None:
    reference = {"val19": (80.0, 70.0), "val39": (78.0, 66.0)}
    # 3 : 1 weights: ADD-S (3 * 81 + 77) / 4 = 80.0 holds (not below 79.5), ADD(-S) (3 * 70 + 64) / 4 = 68.5 fails
    candidate = {"val19": (81.0, 70.0), "val39": (77.0, 64.0)}
    reasons = choose_stage.confirmation_failures(candidate, reference, {"val19": 3, "val39": 1}, "ADD(-S)")
    assert reasons == ["confirmation S ADD(-S) 68.50 is below 69.00 on val19 + val39"]
    assert choose_stage.confirmation_failures(reference, reference, {"val19": 3, "val39": 1}, "ADD(-S)") == []


@pytest.fixture(scope="module")
def validation_sets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    data = tmp_path_factory.mktemp("data")
    for seed, name in enumerate((*choose_stage.SETS, choose_stage.MOVING, *choose_stage.FRESH, *CONFIRM)):
        sequences = 2 if name == "val16" else 1
        generate_dataset(data / name, SynthConfig(sequences=sequences, frames=2, seed=seed, width=320, height=240),
                         progress=False, workers=1)
    return data


def test_the_figures_are_the_evaluations_all_rows_and_a_stopped_run_resumes(validation_sets: Path,
                                                                           tmp_path: Path) -> None:
    out = tmp_path / "single"
    out.mkdir()
    made = {"ALL": {"ADD-S": 70.0, "ADD": 40.0}}  # as if an earlier run had written it
    (out / "shipped_val36_gt.json").write_text(json.dumps(made))
    checkpoint = WEIGHTS_DIR / SINGLE_FRAME
    figures = choose_stage.evaluate({"shipped": checkpoint}, validation_sets, out, temporal=False, lanes=2)["shipped"]
    assert figures.sequences == {"val15": 1, "val35": 1, "val16": 2, "val36": 1}
    assert figures.sets["val36"] == (70.0, 40.0)
    for name in ("val15", "val35", "val16"):
        report = json.loads((out / f"shipped_{name}_gt.json").read_text())
        assert figures.sets[name] == (report["ALL"]["ADD-S"], report["ALL"]["ADD"])
        assert report["checkpoint"] == str(checkpoint) and report["frames_run"] == 2 * figures.sequences[name]
        assert report["by_age"]["1-15"]["count"] == report["ALL"]["count"]  # 2 frames a sequence: one bin
    (out / "shipped_val36_gt.json").write_text(json.dumps({"ALL": {**made["ALL"], "ADD(-S)": 55.0}}))
    protocol = choose_stage.evaluate({"shipped": checkpoint}, validation_sets, out, temporal=False, lanes=2,
                                     metric="ADD(-S)")["shipped"]  # the same evaluations, read again
    assert protocol.metric == "ADD(-S)" and protocol.sets["val36"] == (70.0, 55.0)
    for name in ("val15", "val35", "val16"):
        report = json.loads((out / f"shipped_{name}_gt.json").read_text())
        assert protocol.sets[name] == (report["ALL"]["ADD-S"], report["ALL"]["ADD(-S)"])


def test_a_run_writes_the_table_the_verdict_and_the_next_references_figures(validation_sets: Path,
                                                                           tmp_path: Path) -> None:
    reference = json.loads((REPO / "docs/results/stage_an/chosen_temporal.json").read_text())
    out = tmp_path / "temporal"
    out.mkdir()
    gained = {name: (add_s + 0.5, add + 0.5) for name, (add_s, add) in reference["sets"].items()}
    gained[choose_stage.MOVING] = (reference["moving"] - 0.5, 60.0)
    for name, (add_s, add) in gained.items():  # every evaluation done: nothing runs
        (out / f"a_{name}_gt.json").write_text(json.dumps({"ALL": {"ADD-S": add_s, "ADD": add}}))
    label_head = json.dumps({"ALL": {"ADD-S": reference["label_head"], "ADD": 1.0}})
    for name in choose_stage.LABEL_HEAD:
        (out / f"a_{name}_predicted.json").write_text(label_head)
    checkpoint = tmp_path / "a.pt"
    checkpoint.write_bytes(b"")  # present; not read, since its evaluations are there
    assert choose_stage.main(["--twin", "temporal", "--candidate", f"a={checkpoint}", "--data", str(validation_sets),
                              "--reference", str(REPO / "docs/results/stage_an/chosen_temporal.json"),
                              "--out", str(out)]) == 0
    assert (out / "table.md").read_text().strip().endswith("chosen: a; it ships")
    assert json.loads((out / "verdict.json").read_text()) == {"twin": "temporal", "chosen": "a",
                                                              "checkpoint": str(checkpoint), "ships": True,
                                                              "reasons": []}
    again = Figures.from_dict(json.loads((out / "figures.json").read_text())["a"])
    assert again.sets == {name: gained[name] for name in choose_stage.SETS}
    assert again.moving == reference["moving"] - 0.5 and again.label_head == reference["label_head"]
    assert again.sequences == {"val15": 1, "val35": 1, "val16": 2, "val36": 1}


def test_a_reference_with_fresh_figures_makes_the_run_score_the_fresh_sets(validation_sets: Path,
                                                                           tmp_path: Path) -> None:
    reference = json.loads((REPO / "docs/results/stage_ar/chosen_single.json").read_text())
    reference["fresh"] = {"val18": [80.0, 59.0], "val38": [78.0, 57.0]}
    reference["sequences"].update({"val18": 16, "val38": 16})
    reference_path = tmp_path / "reference.json"
    reference_path.write_text(json.dumps(reference))
    out = tmp_path / "single"
    out.mkdir()
    for name, (add_s, add) in reference["sets"].items():
        (out / f"a_{name}_gt.json").write_text(json.dumps({"ALL": {"ADD-S": add_s + 0.5, "ADD": add + 0.5}}))
    (out / "a_val18_gt.json").write_text(json.dumps({"ALL": {"ADD-S": 80.5, "ADD": 59.5}}))
    (out / "a_val38_gt.json").write_text(json.dumps({"ALL": {"ADD-S": 77.0, "ADD": 57.0}}))
    checkpoint = tmp_path / "a.pt"
    checkpoint.write_bytes(b"")
    assert choose_stage.main(["--twin", "single", "--candidate", f"a={checkpoint}", "--data", str(validation_sets),
                              "--reference", str(reference_path), "--out", str(out)]) == 0
    verdict = json.loads((out / "verdict.json").read_text())
    # one sequence each in the generated fresh sets: (80.5 + 77.0) / 2 against the reference's 16 : 16
    assert not verdict["ships"] and verdict["reasons"] == ["fresh S ADD-S 78.75 is below 79.00"]
    figures = Figures.from_dict(json.loads((out / "figures.json").read_text())["a"])
    assert figures.fresh == {"val18": (80.5, 59.5), "val38": (77.0, 57.0)}
    assert "| 78.75 / 58.25 |" in (out / "table.md").read_text()


def test_a_missing_checkpoint_is_one_line_and_a_non_zero_exit(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code = choose_stage.main(["--twin", "single", "--candidate", f"a={tmp_path / 'nope.pt'}",
                              "--reference", str(REPO / "docs/results/stage_an/chosen_single.json"),
                              "--out", str(tmp_path / "out")])
    assert code == 2
    assert capsys.readouterr().err.strip() == f"choose_stage: {tmp_path / 'nope.pt'}: no such checkpoint (candidate a)"


def _all_rows(out: Path, name: str, rows: dict[str, tuple[float, float, float]], *, temporal: bool) -> None:
    """Write ``name``'s evaluations as if a run had made them: per set ADD-S, ADD, ADD(-S)."""
    for set_name, (add_s, add, protocol) in rows.items():
        (out / f"{name}_{set_name}_gt.json").write_text(
            json.dumps({"ALL": {"ADD-S": add_s, "ADD": add, "ADD(-S)": protocol}}))
    if temporal:
        for set_name in choose_stage.LABEL_HEAD:
            (out / f"{name}_{set_name}_predicted.json").write_text(
                json.dumps({"ALL": {"ADD-S": 70.0, "ADD": 40.0, "ADD(-S)": 60.0}}))


def test_a_measured_reference_judges_in_add_minus_s_where_add_alone_would_refuse(validation_sets: Path,
                                                                                tmp_path: Path) -> None:
    out = tmp_path / "temporal"
    out.mkdir()
    sets = (*choose_stage.SETS, choose_stage.MOVING, *choose_stage.FRESH)
    _all_rows(out, "shipped", {s: (80.0, 55.0, 70.0) for s in sets}, temporal=True)
    # ahead in ADD-S and ADD(-S) everywhere, 2 behind in ADD (as the grafted twin was, on symmetric classes)
    _all_rows(out, "g", {s: (80.5, 53.0, 70.5) for s in sets}, temporal=True)
    shipped, candidate = tmp_path / "shipped.pt", tmp_path / "g.pt"
    for path in (shipped, candidate):
        path.write_bytes(b"")  # present; not read, since their evaluations are there
    common = ["--twin", "temporal", "--candidate", f"g={candidate}", "--data", str(validation_sets),
              "--reference-checkpoint", str(shipped)]
    assert choose_stage.main([*common, "--metric", "ADD(-S)", "--out", str(out)]) == 0
    assert json.loads((out / "verdict.json").read_text())["ships"] is True
    written = json.loads((out / "figures.json").read_text())
    assert Figures.from_dict(written["shipped"]).sets["val15"] == (80.0, 70.0)
    assert Figures.from_dict(written["shipped"]).fresh == {"val18": (80.0, 70.0), "val38": (80.0, 70.0)}
    assert (out / "table.md").read_text().startswith("ADD-S / ADD(-S), ground-truth boxes")
    assert choose_stage.main([*common, "--out", str(out)]) == 0  # the default metric, ADD: refused
    verdict = json.loads((out / "verdict.json").read_text())
    assert not verdict["ships"] and "S ADD 53.00 is not above 55.00" in verdict["reasons"]


def test_a_reference_file_in_another_metric_is_one_line_and_a_non_zero_exit(tmp_path: Path,
                                                                            capsys: pytest.CaptureFixture) -> None:
    checkpoint = tmp_path / "a.pt"
    checkpoint.write_bytes(b"")
    reference = REPO / "docs/results/stage_an/chosen_single.json"
    code = choose_stage.main(["--twin", "single", "--candidate", f"a={checkpoint}", "--reference", str(reference),
                              "--metric", "ADD(-S)", "--out", str(tmp_path / "out")])
    assert code == 1
    assert capsys.readouterr().err.strip() == (f"choose_stage: {reference}: its figures are in ADD, not ADD(-S) "
                                               "(--reference-checkpoint measures the shipped model)")


def test_an_evaluation_without_the_metric_is_one_line_and_a_non_zero_exit(validation_sets: Path, tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "single"
    out.mkdir()
    for name in (*choose_stage.SETS, *choose_stage.FRESH):
        (out / f"shipped_{name}_gt.json").write_text(json.dumps({"ALL": {"ADD-S": 80.0, "ADD": 55.0}}))
    checkpoint = tmp_path / "shipped.pt"
    checkpoint.write_bytes(b"")
    code = choose_stage.main(["--twin", "single", "--candidate", f"a={checkpoint}", "--data", str(validation_sets),
                              "--reference-checkpoint", str(checkpoint), "--metric", "ADD(-S)", "--out", str(out)])
    assert code == 1
    missing = out / "shipped_val15_gt.json"
    assert capsys.readouterr().err.strip() == f"choose_stage: {missing}: its ALL row has no ADD(-S)"


def test_only_the_chosen_candidate_meets_the_confirmation_sets_and_they_can_refuse_it(validation_sets: Path,
                                                                                      tmp_path: Path) -> None:
    out = tmp_path / "temporal"
    out.mkdir()
    sets = (*choose_stage.SETS, choose_stage.MOVING, *choose_stage.FRESH)
    _all_rows(out, "shipped", {s: (80.0, 55.0, 70.0) for s in (*sets, *CONFIRM)}, temporal=True)
    _all_rows(out, "g", {**{s: (81.0, 56.0, 71.0) for s in sets}, "val19": (80.5, 60.0, 69.0),
                         "val39": (80.5, 60.0, 70.5)}, temporal=True)
    _all_rows(out, "h", {s: (80.5, 55.5, 70.5) for s in sets}, temporal=True)  # not chosen: never confirmed
    for name in ("shipped", "g", "h"):
        (tmp_path / f"{name}.pt").write_bytes(b"")  # present; not read, since their evaluations are there
    assert choose_stage.main(["--twin", "temporal", "--candidate", f"g={tmp_path / 'g.pt'}",
                              "--candidate", f"h={tmp_path / 'h.pt'}", "--data", str(validation_sets),
                              "--reference-checkpoint", str(tmp_path / "shipped.pt"), "--metric", "ADD(-S)",
                              "--confirm", *CONFIRM, "--out", str(out)]) == 0
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["chosen"] == "g" and not verdict["ships"]
    assert verdict["reasons"] == ["confirmation S ADD(-S) 69.75 is below 70.00 on val19 + val39"]
    assert verdict["confirmation"] == {"sequences": {"val19": 1, "val39": 1},
                                       "g": {"val19": [80.5, 69.0], "val39": [80.5, 70.5]},
                                       "shipped": {"val19": [80.0, 70.0], "val39": [80.0, 70.0]}}
    assert not (out / "h_val19_gt.json").exists()
    assert "| g | 80.50 / 69.00 | 80.50 / 70.50 | 80.50 / 69.75 |" in (out / "table.md").read_text()


def test_a_confirmation_without_a_measured_reference_is_one_line_and_exit_2(tmp_path: Path,
                                                                            capsys: pytest.CaptureFixture) -> None:
    checkpoint = tmp_path / "a.pt"
    checkpoint.write_bytes(b"")
    code = choose_stage.main(["--twin", "single", "--candidate", f"a={checkpoint}",
                              "--reference", str(REPO / "docs/results/stage_an/chosen_single.json"),
                              "--confirm", "val19", "--out", str(tmp_path / "out")])
    assert code == 2
    assert capsys.readouterr().err.strip() == ("choose_stage: --confirm needs --reference-checkpoint "
                                               "(the reference is measured there too)")
