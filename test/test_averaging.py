"""``videopose average``: the mean of checkpoints of one model, refused across models or classes."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from videopose_ros.data.shapes import YCB_CLASSES
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.model.averaging import average_checkpoints
from videopose_ros.model.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

from .test_checkpoint import TINY

CONFIG = dataclasses.replace(TINY, object_crop=56, object_channels=8)  # with the object branch's BatchNorms


def _saved(tmp_path: Path, seed: int, config: ModelConfig = CONFIG, classes: tuple[str, ...] = YCB_CLASSES) -> Path:
    torch.manual_seed(seed)
    model = VideoPose(config)
    with torch.no_grad():  # BatchNorm statistics and counters as training leaves them: not all equal
        for name, buffer in model.named_buffers():
            if name.endswith("running_mean"):
                buffer.normal_()
            elif name.endswith("running_var"):
                buffer.uniform_(0.5, 2.0)
            elif name.endswith("num_batches_tracked"):
                buffer.fill_(100 * seed)
    path = tmp_path / f"m{seed}.pt"
    save_checkpoint(path, model, classes, step=seed)
    return path


def test_the_average_is_the_tensorwise_mean_and_keeps_the_last_counters(tmp_path: Path) -> None:
    paths = [_saved(tmp_path, seed) for seed in (1, 2, 3)]
    states = [torch.load(p, weights_only=True)["state_dict"] for p in paths]
    model, classes = average_checkpoints(paths)
    assert classes == list(YCB_CLASSES) and not model.training
    averaged = model.state_dict()
    assert averaged.keys() == states[0].keys()
    assert any(name.endswith("running_var") for name in averaged)
    for name, value in averaged.items():
        if value.is_floating_point():
            expected = sum(s[name].double() for s in states) / 3
            torch.testing.assert_close(value, expected.float(), rtol=0, atol=1e-7)
        else:
            assert torch.equal(value, states[-1][name])


def test_a_checkpoint_averaged_with_itself_computes_what_it_computed(tmp_path: Path) -> None:
    path = _saved(tmp_path, 4)
    model, _ = average_checkpoints([path, path])
    original, _, _ = load_checkpoint(path)
    for name, value in original.state_dict().items():
        torch.testing.assert_close(model.state_dict()[name], value, rtol=0, atol=1e-7)


def test_other_models_other_classes_and_a_single_checkpoint_are_refused(tmp_path: Path) -> None:
    base = _saved(tmp_path, 1)
    wider = _saved(tmp_path, 2, config=dataclasses.replace(CONFIG, head_width=32))
    reordered = _saved(tmp_path, 3, classes=YCB_CLASSES[::-1])
    with pytest.raises(CheckpointError, match=r"another model than .*\(config differs in head_width\)"):
        average_checkpoints([base, wider])
    with pytest.raises(CheckpointError, match="other classes"):
        average_checkpoints([base, reordered])
    with pytest.raises(CheckpointError, match="at least two"):
        average_checkpoints([base])


def test_a_checkpoint_from_before_a_config_option_averages_with_one_at_its_default(tmp_path: Path) -> None:
    older, newer = _saved(tmp_path, 1), _saved(tmp_path, 2)
    payload = torch.load(older, weights_only=True)
    del payload["config"]["tz_prior"]  # written before the option existed
    torch.save(payload, older)
    model, _ = average_checkpoints([older, newer])
    assert model.config == CONFIG
    prior = _saved(tmp_path, 3, config=dataclasses.replace(CONFIG, tz_prior=True))
    with pytest.raises(CheckpointError, match=r"config differs in tz_prior"):
        average_checkpoints([older, prior])


def test_cli_average_writes_a_loadable_half_checkpoint_and_fails_with_one_line(tmp_path: Path) -> None:
    a, b = _saved(tmp_path, 1), _saved(tmp_path, 2)
    out = tmp_path / "mean.pt"
    cli = [sys.executable, "-m", "videopose_ros.cli", "average"]
    done = subprocess.run([*cli, str(out), str(a), str(b), "--half"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "the mean of 2 checkpoints" in done.stdout
    loaded, _, extra = load_checkpoint(out, expected_classes=YCB_CLASSES)
    assert extra == {"averaged_checkpoints": 2}
    expected, _ = average_checkpoints([a, b])
    for name, value in expected.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[name], value, atol=2e-3, rtol=1e-3)
    wider = _saved(tmp_path, 3, config=dataclasses.replace(CONFIG, head_width=32))
    failed = subprocess.run([*cli, str(tmp_path / "x.pt"), str(a), str(wider)], capture_output=True, text=True,
                            timeout=120)
    assert failed.returncode != 0 and len(failed.stderr.strip().splitlines()) == 1
    assert "config differs in head_width" in failed.stderr and not (tmp_path / "x.pt").exists()
