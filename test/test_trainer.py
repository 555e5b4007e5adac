"""``videopose train``: configuration and overrides, exact resume, the checkpoint written on a
signal, and DistributedDataParallel over two gloo processes."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import default_collate

from videopose_ros.data.clips import ClipConfig, YCBVideoClips
from videopose_ros.model.checkpoint import load_checkpoint
from videopose_ros.train import class_points, clip_loss, make_optimizer, symmetric_mask
from videopose_ros.train_config import TrainConfig, apply_overrides
from videopose_ros.trainer import LAST, LOG, train

REPO = Path(__file__).resolve().parents[1]
TINY_MODEL = dict(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                  memory_channels=8, fused_channels=16, head_width=32)


def tiny_config(root: Path, **schedule: object) -> TrainConfig:
    values = {
        "model": TINY_MODEL,
        "data": {"root": str(root), "split": "train", "workers": 0, "model_points": 100},
        "clip": {"clip_length": 3, "max_step": 2, "input_height": 96, "input_width": 128, "max_objects": 4},
        "schedule": {"epochs": 2, "clips_per_epoch": 4, "batch_size": 1, "checkpoint_every": 2, "threads": 1,
                     **schedule},
    }
    return TrainConfig.from_dict(values)


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


def test_shipped_training_configs_load_and_follow_the_paper() -> None:
    for name in ("train_cpu.yaml", "train_paper.yaml"):
        config = TrainConfig.from_yaml(REPO / "config" / name)
        sched = config.schedule
        assert (sched.lr, sched.weight_decay, sched.lr_decay, sched.lr_decay_every, sched.lr_floor) == (
            5e-4, 1e-5, 0.8, 5, 1e-6)
        assert config.clip.augment and config.clip.box_growth == 0.1
    paper = TrainConfig.from_yaml(REPO / "config" / "train_paper.yaml")
    assert paper.clip.clip_length == 10 and paper.clip.max_step == 10
    assert (paper.model.rotation, paper.model.tz) == ("egocentric", "absolute")
    from videopose_ros.model import CPU_OBJECT

    assert TrainConfig.from_yaml(REPO / "config" / "train_cpu_object.yaml").model == CPU_OBJECT  # what bench times


def test_overrides_reach_their_section_and_bad_ones_are_refused() -> None:
    base = TrainConfig.from_yaml(REPO / "config" / "train_cpu.yaml")
    changed = apply_overrides(base, ["temporal=none", "schedule.max_steps=12", "lr=1e-3", "data.workers=0"])
    assert changed.model.temporal == "none" and changed.schedule.max_steps == 12
    assert changed.schedule.lr == 1e-3 and changed.data.workers == 0
    resized = apply_overrides(base, ["input_height=96", "input_width=128"])
    assert (resized.clip.input_height, resized.clip.input_width) == (96, 128)  # clips follow the model
    with pytest.raises(ValueError, match="unknown setting"):
        apply_overrides(base, ["schedule.nope=1"])
    assert apply_overrides(base, ["depth=2"]).loss.depth == 2.0
    with pytest.raises(ValueError, match="temporal must be"):
        apply_overrides(base, ["temporal=lstm"])
    with pytest.raises(ValueError, match="not key=value"):
        apply_overrides(base, ["temporal"])
    assert apply_overrides(base, ["feature_dropout=0.3"]).schedule.feature_dropout == 0.3
    with pytest.raises(ValueError, match="needs a temporal block with memory"):
        apply_overrides(base, ["feature_dropout=0.3", "temporal=none"])
    with pytest.raises(ValueError, match=r"must be in \[0, 1\)"):
        apply_overrides(base, ["feature_dropout=1"])
    assert apply_overrides(base, ["loss.first_frame=4"]).loss.first_frame == 4.0
    assert apply_overrides(base, ["loss.own_log_tz=0.2"]).loss.own_log_tz == 0.2
    with pytest.raises(ValueError, match="first frame: it must be > 0"):
        apply_overrides(base, ["first_frame=0"])


def test_first_frame_weight_reaches_the_training(synthetic_root: Path, tmp_path: Path) -> None:
    """``loss.first_frame`` changes what the steps learn; the log's terms are the weighted ones."""
    train(tiny_config(synthetic_root, max_steps=2), tmp_path / "plain", progress=False)
    heavy = apply_overrides(tiny_config(synthetic_root, max_steps=2), ["loss.first_frame=4"])
    train(heavy, tmp_path / "heavy", progress=False)
    plain_weights, heavy_weights = _weights(tmp_path / "plain" / LAST), _weights(tmp_path / "heavy" / LAST)
    assert any(not torch.equal(plain_weights[k], heavy_weights[k]) for k in plain_weights)
    first = [json.loads((tmp_path / run / LOG).read_text().splitlines()[0]) for run in ("plain", "heavy")]
    assert first[0]["depth"] == pytest.approx(first[1]["depth"])  # same clip, same start: per-pixel terms agree
    assert first[0]["pose"] != pytest.approx(first[1]["pose"], rel=1e-6, abs=0)


@pytest.mark.parametrize("dropout", [0.0, 0.5])
def test_resumed_run_reaches_the_weights_of_an_uninterrupted_one(synthetic_root: Path, tmp_path: Path,
                                                                 dropout: float) -> None:
    """Also with feature dropout, whose masks are seeded per step."""
    whole = tmp_path / "whole"
    train(tiny_config(synthetic_root, max_steps=6, feature_dropout=dropout), whole, progress=False)
    part = tmp_path / "part"
    train(tiny_config(synthetic_root, max_steps=3, feature_dropout=dropout), part, progress=False)  # mid-epoch
    first = _weights(part / LAST)
    if dropout:  # the option reaches the training
        train(tiny_config(synthetic_root, max_steps=3), tmp_path / "plain", progress=False)
        plain = _weights(tmp_path / "plain" / LAST)
        assert any(not torch.equal(first[k], plain[k]) for k in first)
    train(tiny_config(synthetic_root, max_steps=6, feature_dropout=dropout), part, resume=part / LAST,
          progress=False)
    resumed, straight = _weights(part / LAST), _weights(whole / LAST)
    assert any(not torch.equal(first[k], resumed[k]) for k in first)  # it did train on
    for key, value in straight.items():
        assert torch.equal(value, resumed[key]), key
    steps = [json.loads(line)["step"] for line in (part / LOG).read_text().splitlines()]
    assert steps == [1, 2, 3, 4, 5, 6]  # one record per step, none repeated
    saved = torch.load(part / LAST, weights_only=True)["training"]
    assert (saved["epoch"], saved["epoch_step"], saved["step"]) == (1, 2, 6)
    assert not list(part.glob(".*.tmp"))  # written atomically
    _, classes, extra = load_checkpoint(part / LAST)  # a training checkpoint is also a model checkpoint
    assert extra["step"] == 6 and len(classes) == 21


def test_resuming_at_an_epoch_end_matches_the_uninterrupted_run_without_warnings(synthetic_root: Path,
                                                                                 tmp_path: Path) -> None:
    """Stopped after exactly one epoch (4 steps): the epoch's end (learning-rate step, validation)
    happened before the checkpoint, and the resumed run neither repeats it nor warns."""
    whole, part = tmp_path / "whole", tmp_path / "part"
    train(tiny_config(synthetic_root, max_steps=6), whole, progress=False)
    train(tiny_config(synthetic_root, max_steps=4), part, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        train(tiny_config(synthetic_root, max_steps=6), part, resume=part / LAST, progress=False)
    resumed, straight = _weights(part / LAST), _weights(whole / LAST)
    for key, value in straight.items():
        assert torch.equal(value, resumed[key]), key


def test_signal_writes_a_checkpoint_that_resumes(synthetic_root: Path, tmp_path: Path) -> None:
    config = tmp_path / "tiny.yaml"
    values = tiny_config(synthetic_root, epochs=1000, checkpoint_every=10_000).to_dict()
    values["data"]["workers"] = 1
    config.write_text(json.dumps(values))
    out = tmp_path / "run"
    command = [sys.executable, "-m", "videopose_ros.cli", "train", "--config", str(config), "--out", str(out),
               "--quiet"]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    while not ((out / LOG).exists() and (out / LOG).read_text().count("\n") >= 2):
        assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
        assert time.monotonic() < deadline
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, output
    assert "checkpoint at step" in output
    step = torch.load(out / LAST, weights_only=True)["training"]["step"]
    assert step >= 2
    train(dataclasses.replace(tiny_config(synthetic_root, max_steps=step + 1)), out, resume=out / LAST,
          progress=False)
    assert torch.load(out / LAST, weights_only=True)["training"]["step"] == step + 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_env(rank: int, world: int, port: int) -> None:
    os.environ.update({"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port), "RANK": str(rank),
                       "WORLD_SIZE": str(world), "LOCAL_RANK": str(rank), "LOCAL_WORLD_SIZE": str(world)})


def _ddp_train(rank: int, world: int, port: int, root: str, out: str) -> None:
    _ddp_env(rank, world, port)
    torch.set_num_threads(1)
    model = train(tiny_config(Path(root), max_steps=3), Path(out) / "run", device="cpu", progress=False)
    torch.save(model.state_dict(), Path(out) / f"rank{rank}.pt")
    dist.destroy_process_group()


def test_two_gloo_processes_end_with_identical_weights(synthetic_root: Path, tmp_path: Path) -> None:
    mp.spawn(_ddp_train, args=(2, _free_port(), str(synthetic_root), str(tmp_path)), nprocs=2, join=True)
    a, b = (torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in (0, 1))
    assert all(torch.equal(a[k], b[k]) for k in a)
    shipped = _weights(tmp_path / "run" / LAST)  # written by rank 0 alone
    assert all(torch.equal(a[k], shipped[k]) for k in a)
    assert torch.load(tmp_path / "run" / LAST, weights_only=True)["training"]["step"] == 3


def _equal_object_clips(root: Path) -> list[dict[str, torch.Tensor]]:
    """Two clips with the same number of objects and depth known at every pixel: the loss means
    over objects and valid pixels then agree between one batch of two and the average of two
    batches of one (what DDP computes)."""
    data = YCBVideoClips(root, "train", ClipConfig(clip_length=3, max_step=2, input_height=96, input_width=128,
                                                   max_objects=4))
    items = [data[i] for i in range(len(data))]
    for item in items:
        item["depth"] = torch.where(item["depth"] > 0, item["depth"], torch.ones_like(item["depth"]))
    for i, a in enumerate(items):
        for b in items[i + 1:]:
            if int(a["valid"].sum()) == int(b["valid"].sum()):
                return [a, b]
    raise AssertionError("no two clips with equal object counts")


def _model_and_loss_inputs(root: Path):
    torch.manual_seed(0)
    from videopose_ros.model import ModelConfig, VideoPose

    model = VideoPose(ModelConfig(**TINY_MODEL))
    classes = YCBVideoClips(root, "train", ClipConfig(clip_length=3, max_step=2, input_height=96,
                                                      input_width=128)).classes
    return model, class_points(root, classes, 100), symmetric_mask(classes)


def _ddp_one_step(rank: int, world: int, port: int, root: str, out: str) -> None:
    _ddp_env(rank, world, port)
    torch.set_num_threads(1)
    dist.init_process_group("gloo")
    model, points, symmetric = _model_and_loss_inputs(Path(root))
    ddp = DistributedDataParallel(model)
    optimizer = make_optimizer(model)
    batch = default_collate([_equal_object_clips(Path(root))[rank]])
    optimizer.zero_grad()
    clip_loss(ddp, batch, points, symmetric).total().backward()
    optimizer.step()
    torch.save(model.state_dict(), Path(out) / f"step{rank}.pt")
    dist.destroy_process_group()


def test_one_ddp_step_equals_one_step_over_the_combined_batch(synthetic_root: Path, tmp_path: Path) -> None:
    mp.spawn(_ddp_one_step, args=(2, _free_port(), str(synthetic_root), str(tmp_path)), nprocs=2, join=True)
    model, points, symmetric = _model_and_loss_inputs(synthetic_root)
    optimizer = make_optimizer(model)
    batch = default_collate(_equal_object_clips(synthetic_root))
    optimizer.zero_grad()
    clip_loss(model, batch, points, symmetric).total().backward()
    optimizer.step()
    ddp_weights = torch.load(tmp_path / "step0.pt", weights_only=True)
    for key, value in model.state_dict().items():
        torch.testing.assert_close(ddp_weights[key], value, atol=1e-6, rtol=1e-5, msg=key)
