"""scripts/synth_once.sh: the training scripts' guard that a stopped generation is never taken as a
complete scene set (a session can end in the middle of `videopose synth`)."""

import os
import stat
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# A stand-in for `videopose synth OUT ARGS...`: records its arguments, writes one file into OUT and
# exits with $STUB_RC, as a generation that was stopped (non-zero) or finished (zero).
STUB = """#!/usr/bin/env bash
echo "$@" >> "$STUB_CALLS"
mkdir -p "$2" && echo frame > "$2/000001-color.png"
exit "${STUB_RC:-0}"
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


def test_a_stopped_generation_leaves_no_set_and_the_next_run_regenerates(tmp_path: Path) -> None:
    target = tmp_path / "data" / "train_more"
    target.parent.mkdir()
    stopped = _run(tmp_path, target, rc=1)
    assert stopped.returncode != 0
    assert not target.exists()
    assert (target.parent / "train_more.partial" / "000001-color.png").exists()

    finished = _run(tmp_path, target, rc=0)
    assert finished.returncode == 0, finished.stderr
    assert (target / "000001-color.png").read_text() == "frame\n"
    assert not (target.parent / "train_more.partial").exists()
    partial = f"{target}.partial"
    assert _calls(tmp_path) == [f"synth {partial} --seed 7 --frames 3"] * 2


def test_an_existing_set_is_kept_and_not_generated_again(tmp_path: Path) -> None:
    target = tmp_path / "val15"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    done = _run(tmp_path, target, rc=1)
    assert done.returncode == 0, done.stderr
    assert (target / "keep.txt").read_text() == "mine"
    assert _calls(tmp_path) == []
