"""scripts/synth_once.sh: the training scripts generate each scene set once and keep what is there
(that a stopped `videopose synth` leaves no set is test_synthetic's)."""

import os
import stat
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# A stand-in for `videopose synth OUT ARGS...`: records its arguments and exits with $STUB_RC, having
# written one file into OUT where it succeeds (as synth, which leaves no OUT where it fails).
STUB = """#!/usr/bin/env bash
echo "$@" >> "$STUB_CALLS"
[ "${STUB_RC:-0}" = 0 ] || exit "$STUB_RC"
mkdir -p "$2" && echo frame > "$2/000001-color.png"
"""


def _run(tmp_path: Path, target: Path, rc: int) -> subprocess.CompletedProcess:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    stub = bin_dir / "videopose"
    stub.write_text(STUB)
    stub.chmod(stub.stat().st_mode | stat.S_IXUSR)
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", STUB_RC=str(rc),
               STUB_CALLS=str(tmp_path / "calls.txt"))
    script = f"set -euo pipefail; source scripts/synth_once.sh; synth_once {target} --seed 7 --frames 3"
    return subprocess.run(["bash", "-c", script], cwd=REPO, env=env, capture_output=True, text=True)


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
