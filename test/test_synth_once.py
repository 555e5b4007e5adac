"""scripts/synth_once.sh: the training scripts generate each scene set once, keep what is there and
merge each batch of new scenes after the ones before (that a stopped `videopose synth` leaves no set
is test_synthetic's)."""

import os
import stat
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# A stand-in for `videopose synth OUT ARGS...`: records its arguments and exits with $STUB_RC, having
# written one file into OUT where it succeeds (as synth, which leaves no OUT where it fails).
STUB = """#!/usr/bin/env bash
echo "$@" >> "$STUB_CALLS"
[ "${STUB_RC:-0}" = 0 ] || exit "$STUB_RC"
mkdir -p "$2" && echo frame > "$2/000001-color.png"
"""


def _bash(tmp_path: Path, script: str, rc: int = 0) -> subprocess.CompletedProcess:
    """Run `source scripts/synth_once.sh; SCRIPT` with the stub as `videopose`."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    stub = bin_dir / "videopose"
    stub.write_text(STUB)
    stub.chmod(stub.stat().st_mode | stat.S_IXUSR)
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", STUB_RC=str(rc),
               STUB_CALLS=str(tmp_path / "calls.txt"))
    return subprocess.run(["bash", "-c", f"set -euo pipefail; source scripts/synth_once.sh; {script}"], cwd=REPO,
                          env=env, capture_output=True, text=True)


def _run(tmp_path: Path, target: Path, rc: int) -> subprocess.CompletedProcess:
    return _bash(tmp_path, f"synth_once {target} --seed 7 --frames 3", rc)


def _calls(tmp_path: Path) -> list[str]:
    path = tmp_path / "calls.txt"
    return path.read_text().splitlines() if path.exists() else []


def test_an_absent_set_is_generated_with_the_arguments_and_a_failure_stops_the_script(tmp_path: Path) -> None:
    target = tmp_path / "data" / "train_more"
    target.parent.mkdir()
    failed = _run(tmp_path, target, rc=1)
    assert failed.returncode != 0 and not target.exists()
    done = _run(tmp_path, target, rc=0)
    assert done.returncode == 0, done.stderr
    assert (target / "000001-color.png").read_text() == "frame\n"
    assert _calls(tmp_path) == [f"synth {target} --seed 7 --frames 3"] * 2


def test_an_existing_set_is_kept_and_not_generated_again(tmp_path: Path) -> None:
    target = tmp_path / "val15"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    done = _run(tmp_path, target, rc=1)
    assert done.returncode == 0, done.stderr
    assert (target / "keep.txt").read_text() == "mine"
    assert _calls(tmp_path) == []


@pytest.mark.parametrize("bases", [(), ("train_mix5",), ("train_new9", "train_new10")])
def test_a_scene_batch_generates_both_kinds_once_and_merges_them_after_the_bases(
        tmp_path: Path, bases: tuple[str, ...]) -> None:
    data = tmp_path / "data"
    for _ in range(2):
        done = _bash(tmp_path, f"scene_batch {data} 121 131 train_mix6 {' '.join(bases)}")
        assert done.returncode == 0, done.stderr
    merged = " ".join([f"{data}/train_mix6", *(f"{data}/{b}" for b in bases), f"{data}/train_more121",
                       f"{data}/train_hard131"])
    assert _calls(tmp_path) == [
        f"synth {data}/train_more121 --sequences 400 --frames 30 --seed 121 --width 320 --height 240",
        f"synth {data}/train_hard131 --sequences 400 --frames 30 --seed 131 --width 320 --height 240 "
        "--occluders --motion-blur --exposure-changes --noise 4",
        f"merge {merged}",
    ]
