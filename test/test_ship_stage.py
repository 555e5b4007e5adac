"""scripts/ship_stage.py: only a twin whose validation verdict ships is replaced, the weights shipped
before are kept once, the chosen figures become the next stage's reference, and the test-seed
records run on the weights as they now ship; a decision it cannot ship from changes nothing."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from videopose_ros.data.synthetic import SynthConfig, generate_dataset

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("ship_stage", REPO / "scripts" / "ship_stage.py")
ship_stage = importlib.util.module_from_spec(_spec)
sys.modules["ship_stage"] = ship_stage
_spec.loader.exec_module(ship_stage)

FIGURES = {"sets": {"val15": [80.0, 54.0]}, "sequences": {"val15": 8}, "moving": 82.0, "label_head": 74.0}


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("data")
    for seed, name in enumerate((*ship_stage.HARD_SETS, ship_stage.GATE_SET)):
        generate_dataset(root / name, SynthConfig(sequences=1, frames=2, seed=seed, width=320, height=240),
                         progress=False, workers=1)
    return root


@pytest.fixture
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Path]:
    """Shipped weights, a stage folder and a recording runner in place of the records' processes."""
    weights = tmp_path / "weights"
    weights.mkdir()
    (weights / ship_stage.TEMPORAL).write_bytes(b"temporal shipped")
    (weights / ship_stage.SINGLE_FRAME).write_bytes(b"single shipped")
    docs = tmp_path / "docs"
    (docs / "stage_xx").mkdir(parents=True)
    commands: list[list[str]] = []

    def record(command: list[str]) -> None:
        commands.append(command)
        if "--json" in command and "eval" in command:  # the hard seeds' evaluations are read back
            Path(command[command.index("--json") + 1]).write_text(json.dumps({"ALL": {"ADD-S": 70.0, "ADD": 50.0}}))

    monkeypatch.setattr(ship_stage, "WEIGHTS_DIR", weights)
    monkeypatch.setattr(ship_stage, "run_command", record)
    return {"weights": weights, "docs": docs, "keep": tmp_path / "keep", "root": tmp_path, "commands": commands}


def _decision(tree: dict, twin: str, ships: bool, checkpoint_bytes: bytes | None = b"candidate") -> Path:
    folder = tree["root"] / f"decide_{twin}"
    folder.mkdir()
    checkpoint = tree["root"] / f"m2_{twin}.pt"
    if checkpoint_bytes is not None:
        checkpoint.write_bytes(checkpoint_bytes + twin.encode())
    (folder / "verdict.json").write_text(json.dumps({"twin": twin, "chosen": "m2", "checkpoint": str(checkpoint),
                                                     "ships": ships, "reasons": [] if ships else ["S ADD lower"]}))
    (folder / "figures.json").write_text(json.dumps({"a": {}, "m2": FIGURES}))
    return folder


def _main(tree: dict, data: Path, *folders: Path) -> int:
    return ship_stage.main([*map(str, folders), "--stage", "xx", "--data", str(data), "--docs", str(tree["docs"]),
                            "--keep", str(tree["keep"])])


def test_only_the_shipping_twin_is_replaced_and_the_records_run_on_the_new_weights(tree: dict, data: Path) -> None:
    temporal, single = _decision(tree, "temporal", True), _decision(tree, "single", False)
    assert _main(tree, data, temporal, single) == 0
    weights, keep = tree["weights"], tree["keep"]
    assert (weights / ship_stage.TEMPORAL).read_bytes() == b"candidatetemporal"
    assert (weights / ship_stage.SINGLE_FRAME).read_bytes() == b"single shipped"
    assert (keep / "shipped_before_temporal.pt").read_bytes() == b"temporal shipped"
    assert not (keep / "shipped_before_single.pt").exists()
    assert json.loads((tree["docs"] / "stage_xx/chosen_temporal.json").read_text()) == FIGURES
    assert not (tree["docs"] / "stage_xx/chosen_single.json").exists()
    commands = tree["commands"]
    assert Path(commands[0][1]).name == "update_baselines.py"  # before anything reads the baselines' weights
    twins = next(c for c in commands if c[1].endswith("evaluate_twins.py"))
    assert twins[twins.index("--temporal") + 1] == str(weights / ship_stage.TEMPORAL)
    assert twins[twins.index("--single") + 1] == str(weights / ship_stage.SINGLE_FRAME)
    evaluated = {(Path(c[c.index("--data") + 1]).name, Path(c[c.index("--checkpoint") + 1]).name)
                 for c in commands if "eval" in c}
    assert evaluated == {(s, w) for s in ship_stage.HARD_SETS for w in (ship_stage.TEMPORAL, ship_stage.SINGLE_FRAME)}
    stages = next(c for c in commands if c[1].endswith("evaluate_stages.py"))
    assert stages[stages.index("--checkpoint") + 1] == str(weights / ship_stage.TEMPORAL)
    assert (stages[stages.index("--out") + 1], stages[stages.index("--name") + 1]) == (
        str(tree["docs"] / "stages"), "stages_shipped")  # the record the README cites
    shares = [c for c in commands if c[1].endswith("tz_gate_shares.py")]
    assert sorted(c[c.index("--boxes") + 1] for c in shares) == ["gt", "predicted"]
    for name in (*ship_stage.HARD_SETS, ship_stage.GATE_SET):  # the sets are run whole
        assert (data / name / "image_sets/all.txt").read_text().count("\n") == 2


def test_a_second_run_keeps_the_first_runs_copy_of_the_weights_shipped_before(tree: dict, data: Path) -> None:
    temporal = _decision(tree, "temporal", True)
    assert _main(tree, data, temporal) == 0
    assert _main(tree, data, temporal) == 0
    assert (tree["keep"] / "shipped_before_temporal.pt").read_bytes() == b"temporal shipped"


@pytest.mark.parametrize(("decisions", "message"), [
    ((("temporal", False, b"c"), ("single", False, b"c")), "no twin's verdict ships"),
    ((("temporal", True, b"c"), ("single", True, None)), "no such checkpoint (the single twin's choice, m2)"),
])
def test_a_decision_it_cannot_ship_from_changes_nothing(tree: dict, data: Path, capsys: pytest.CaptureFixture,
                                                        decisions: tuple, message: str) -> None:
    folders = [_decision(tree, twin, ships, content) for twin, ships, content in decisions]
    assert _main(tree, data, *folders) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("ship_stage: ") and message in err and "\n" not in err
    assert (tree["weights"] / ship_stage.TEMPORAL).read_bytes() == b"temporal shipped"
    assert (tree["weights"] / ship_stage.SINGLE_FRAME).read_bytes() == b"single shipped"
    assert tree["commands"] == []


def test_a_folder_that_is_not_a_decision_is_named(tree: dict, data: Path, capsys: pytest.CaptureFixture) -> None:
    assert _main(tree, data, tree["root"]) == 1
    assert f"{tree['root']}: not a choose_stage.py decision" in capsys.readouterr().err


def test_the_records_name_the_repositorys_files_by_their_repository_paths(tmp_path: Path) -> None:
    lanes = ship_stage.record_lanes(REPO / "videopose_ros/weights", REPO / "out/data", tmp_path / "keep",
                                    REPO / "docs/results/stage_xx", REPO / "docs/results")
    twins = lanes[0][0]
    assert twins[twins.index("--temporal") + 1] == f"videopose_ros/weights/{ship_stage.TEMPORAL}"
    assert twins[twins.index("--out") + 1] == "docs/results/object"
    hard = lanes[1][0]
    assert hard[hard.index("--json") + 1].startswith(str(tmp_path))  # outside the repository: unchanged
