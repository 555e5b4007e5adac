"""scripts/train_object.sh and scripts/train_shipped.sh: every stage a user can name has its own
recipe, and each recipe starts from a run that an earlier stage of the same chain writes, so that
the shipped weights' recipe stays one chain, and each recipe's overrides make a valid training
config (read from the scripts' text, or expanded by their own bash functions: running them takes hours)."""

import re
import subprocess
from pathlib import Path

from videopose_ros.train_config import TrainConfig

REPO = Path(__file__).resolve().parents[1]
CASE_LINE = re.compile(r"^\s+([A-Z][A-Z0-9]*)\) (.*)$", re.MULTILINE)


def _case_block(text: str, start: str) -> dict[str, str]:
    """The labels of the `case` block that follows ``start`` and each label's text up to `;;`."""
    block = text[text.index(start):]
    block = block[: re.search(r"\n\s*esac\b", block).start()]
    recipes: dict[str, str] = {}
    for match in CASE_LINE.finditer(block):
        rest = block[match.start(2):]
        recipes[match.group(1)] = rest[: rest.index(";;")]
    return recipes


def test_every_stage_of_train_object_has_one_recipe() -> None:
    text = (REPO / "scripts/train_object.sh").read_text()
    declared = re.search(r"declare -A scenes=\((.*?)\)\n", text, re.DOTALL)
    assert declared is not None
    stages = set(re.findall(r"\[([A-Z0-9]+)\]=\d+", declared.group(1)))
    recipes = _case_block(text, "case $STAGE in")
    # A and B have their own branches after the continuations, D its own exec before them
    assert set(recipes) == stages - {"A", "B", "D"}
    outs = {stage: re.search(r"out=(\w+)", recipe).group(1) for stage, recipe in recipes.items()}
    for stage, recipe in recipes.items():
        for start in re.findall(r"from (\w+)", recipe):
            assert start in outs.values(), f"STAGE={stage} starts from {start}, which no stage writes"


def test_train_shipped_is_one_chain() -> None:
    text = (REPO / "scripts/train_shipped.sh").read_text()
    order = re.search(r"for stage in ([A-Z0-9 ]+); do", text).group(1).split()
    recipes = _case_block(text, "case $stage in")
    assert order == list(recipes), "the loop runs the stages in the order their recipes are written"
    # means made after one stage's runs end (`if [ $stage = X ]; then videopose average $runs/NAME_...`)
    made_after = {stage: set(re.findall(r"videopose average \$runs/(\w+?)_(?:temporal|single)\.pt", body))
                  for stage, body in re.findall(r"if \[ \$stage = (\w+) \]; then(.*?)\n  fi\n", text, re.DOTALL)}
    written = {"graft"}  # the grafted twins are made before the loop
    for stage in order:
        recipe = " ".join(recipes[stage].split())
        start = re.search(r"init=\$runs/(\w+?)_\$kind", recipe).group(1)
        assert start in written, f"stage {stage} starts from {start} before any stage wrote it"
        written.add(re.search(r"out=(\w+)", recipe).group(1))
        written |= made_after.get(stage, set())
    shipped = re.findall(r"\$runs/(\w+?)_(temporal|single)(?:/last)?\.pt", text[text.rindex("\ndone\n"):])
    assert {kind for _, kind in shipped} == {"temporal", "single"}
    assert {run for run, _ in shipped} <= written


def _expanded_continuations(script: Path) -> list[tuple[str, str, list[str]]]:
    """(stage, twin, the overrides `videopose train` gets) of every continuation in ``script``, as
    its own `continuation` function expands them in bash."""
    text = script.read_text()
    stages = list(_case_block(text, "case $STAGE in"))
    program = f"""
        set -euo pipefail
        data=out/data runs=/nonexistent bf16=false
        eval "$(sed -n '/^shipped_twin() {{/,/^}}/p' {script})"
        eval "$(sed -n '/^continuation() {{/,/^}}/p' {script})"
        for STAGE in {' '.join(stages)}; do
          for kind in temporal single; do
            temporal=rnn; [ $kind = single ] && temporal=none
            continuation $kind
            echo "$STAGE $kind model.temporal=$temporal schedule.threads=1 schedule.bf16=$bf16" \\
              "schedule.clips_per_epoch=1600 schedule.init_from=$init schedule.size_prior=false" \\
              "schedule.lr=$lr schedule.feature_dropout=$dropout data.root=$train data.val_root=$data/val_hard $extra"
          done
        done
    """
    lines = subprocess.run(["bash", "-c", program], check=True, capture_output=True, text=True).stdout.splitlines()
    return [(fields[0], fields[1], fields[2:]) for fields in map(str.split, lines)]


def test_every_continuation_is_a_valid_training_config() -> None:
    """A misspelt override in a stage's recipe fails here, not after the hour of data it generates first."""
    script = REPO / "scripts/train_object.sh"
    expanded = _expanded_continuations(script)
    assert len(expanded) == 2 * len(_case_block(script.read_text(), "case $STAGE in"))
    for stage, twin, overrides in expanded:
        config = TrainConfig.from_yaml(REPO / "config/train_cpu_object.yaml", overrides)
        assert config.model.temporal == ("rnn" if twin == "temporal" else "none"), stage
        # the Tz prior is the temporal twin's alone (a single-frame model has no previous estimate)
        assert not (twin == "single" and config.model.tz_prior), stage
