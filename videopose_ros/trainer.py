"""``videopose train``: the training loop, on one process or many under ``torchrun``.

- Clips come from ``YCBVideoClips`` through a ``DistributedSampler`` (one replica when not
  distributed), in loader processes that each run one thread, so that they do not take the cores
  from the training process.
- Training checkpoints (model, optimiser, scheduler, epoch, step and RNG state) are written
  atomically every ``checkpoint_every`` steps, at each epoch end and on Ctrl-C / SIGTERM; a run
  resumed from one reaches the same weights as an uninterrupted run, because every random draw
  (clip steps, augmentation, sampling order) is a function of (seed, epoch, index).
- Rank 0 alone writes checkpoints, the JSON-lines log and the progress bar.
"""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.distributed as dist
import yaml
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, DistributedSampler
from tqdm import tqdm

from videopose_ros.data.clips import YCBVideoClips
from videopose_ros.model import VideoPose
from videopose_ros.model.checkpoint import (
    DENSE_MODULES,
    CheckpointError,
    atomic_save,
    checkpoint_payload,
    read_payload,
    save_checkpoint,
    warm_start,
)
from videopose_ros.size_prior import apparent_sizes, set_box_scale_prior
from videopose_ros.train import (
    class_points,
    clip_loss,
    feature_dropout_mask,
    make_optimizer,
    make_scheduler,
    symmetric_mask,
)
from videopose_ros.train_config import TrainConfig

LAST = "last.pt"
LOG = "log.jsonl"
#: Loader processes start from a clean server process, not by forking the trainer: a fork after the
#: validation pass (threads of OpenCV and torch alive in the parent) left the new loader hung in a
#: lock the fork copied, and training stopped at the first epoch end (seen with one loader worker).
LOADER_START = "forkserver"


class EpochClips(Dataset):
    """``clips_per_epoch`` clips of a ``YCBVideoClips`` per epoch, a different seeded selection of
    key frames each epoch (all of them, in order, when ``clips_per_epoch`` is None)."""

    def __init__(self, clips: YCBVideoClips, clips_per_epoch: int | None, seed: int) -> None:
        self.clips, self.seed = clips, seed
        self.size = len(clips) if clips_per_epoch is None else clips_per_epoch
        self.order = np.arange(len(clips))

    def set_epoch(self, epoch: int) -> None:
        self.clips.set_epoch(epoch)
        if self.size != len(self.clips):
            rng = np.random.default_rng([self.seed, epoch, 7])
            self.order = np.resize(rng.permutation(len(self.clips)), self.size)

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return self.clips[int(self.order[index])]


class ResumableSampler(DistributedSampler):
    """A ``DistributedSampler`` that can skip the first ``start`` indices of its epoch (resume)."""

    start = 0

    def __iter__(self) -> Iterator[int]:
        return iter(list(super().__iter__())[self.start:])

    def __len__(self) -> int:
        return super().__len__() - self.start


def _quiet_worker(_: int) -> None:
    """Loader processes run one thread each (the training process owns the cores) and leave
    Ctrl-C and SIGTERM to the training process, which saves a checkpoint and stops them."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    torch.set_num_threads(1)
    cv2.setNumThreads(1)


@dataclass
class Distributed:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str) -> Distributed:
    """Join the process group that ``torchrun`` describes in the environment (gloo on the CPU,
    nccl on CUDA); a plain run is one process of rank 0."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Distributed()
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.startswith("cuda") else "gloo")
    return Distributed(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


@dataclass
class Progress:
    epoch: int = 0  # the epoch in progress
    epoch_step: int = 0  # optimiser steps done in that epoch
    step: int = 0  # optimiser steps done in all


class _StopSignalError(Exception):
    """Raised by the signal handler so that the loop writes a checkpoint before leaving."""


def training_checkpoint(model: VideoPose, classes: list[str], config: TrainConfig, optimizer: torch.optim.Optimizer,
                        scheduler: torch.optim.lr_scheduler.LRScheduler, progress: Progress) -> dict[str, Any]:
    """A checkpoint that ``load_checkpoint`` reads as a model and ``--resume`` continues from."""
    payload = checkpoint_payload(model, classes, epoch=progress.epoch, step=progress.step)
    payload["training"] = {
        "config": config.to_dict(), "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
        "epoch": progress.epoch, "epoch_step": progress.epoch_step, "step": progress.step,
        "torch_rng": torch.get_rng_state(),
    }
    return payload


def load_training_state(path: str | Path) -> dict[str, Any]:
    payload = read_payload(path)
    if "training" not in payload:
        raise CheckpointError(f"{path}: a model checkpoint without training state (nothing to resume)")
    return payload


class JsonLog:
    """Appends one JSON object per line; a no-op off rank 0."""

    def __init__(self, path: Path | None) -> None:
        self.path = path

    def truncate_after(self, step: int) -> None:
        """Drop the records past ``step`` (written after the checkpoint a run resumes from)."""
        if self.path is None or not self.path.exists():
            return
        lines = self.path.read_text().splitlines()
        self.path.write_text("".join(line + "\n" for line in lines if line and json.loads(line)["step"] <= step))

    def write(self, record: dict[str, Any]) -> None:
        if self.path is not None:
            with self.path.open("a") as handle:
                handle.write(json.dumps(record) + "\n")


def _validate(model: VideoPose, config: TrainConfig, classes: list[str]) -> dict[str, Any]:
    from videopose_ros.evaluate import evaluate_dataset

    assert config.data.val_root is not None
    result = evaluate_dataset(model, classes, config.data.val_root, split=config.data.val_split,
                              boxes=config.data.val_boxes, progress=False)
    return result.summary()


def train(config: TrainConfig, out_dir: str | Path, resume: str | Path | None = None, device: str | None = None,
          progress: bool = True) -> VideoPose:
    """Train ``config`` into ``out_dir`` (``last.pt``, ``log.jsonl``, ``config.yaml``); returns the
    trained model (on every rank)."""
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    ddp = init_distributed(device)
    if device == "cuda":
        device = f"cuda:{ddp.local_rank}"
        torch.cuda.set_device(device)
    out = Path(out_dir)
    sched = config.schedule
    threads = sched.threads or max(1, (os.cpu_count() or 1) // int(os.environ.get("LOCAL_WORLD_SIZE", "1")))
    torch.set_num_threads(threads)

    state = None
    if resume is not None:
        state = load_training_state(resume)
    torch.manual_seed(sched.seed)
    clips = YCBVideoClips(config.data.root, config.data.split, config.clip, seed=sched.seed)
    classes = clips.classes
    if len(classes) != config.model.num_classes:
        raise ValueError(f"{config.data.root}: {len(classes)} classes, the model has {config.model.num_classes}")
    model = VideoPose(config.model)
    optimizer = make_optimizer(model, sched.lr, sched.weight_decay, sched.gate_lr, sched.temporal_lr)
    scheduler = make_scheduler(optimizer, sched.lr_decay, sched.lr_decay_every, sched.lr_floor)
    run = Progress()
    if state is None and sched.init_from:
        warm_start(model, sched.init_from, classes)
    if state is None and sched.init_dense_from:
        warm_start(model, sched.init_dense_from, classes, only=DENSE_MODULES)
    if state is None and sched.size_prior:
        set_box_scale_prior(model, apparent_sizes(config.data.root, config.data.split, classes))
    if state is None and not sched.dense:
        with torch.no_grad():  # the dense features read zeros in this stage; a joint stage starts at 0
            for weight in model.dense_input_weights():
                weight.zero_()
    if state is not None:
        if list(state["classes"]) != classes:
            raise CheckpointError(f"{resume}: trained for other classes than {config.data.root}")
        model.load_state_dict(state["state_dict"])
        optimizer.load_state_dict(state["training"]["optimizer"])
        scheduler.load_state_dict(state["training"]["scheduler"])
        torch.set_rng_state(state["training"]["torch_rng"])
        run = Progress(state["training"]["epoch"], state["training"]["epoch_step"], state["training"]["step"])
    model.to(device)
    for group in optimizer.state.values():
        for key, value in group.items():
            if isinstance(value, torch.Tensor) and key != "step":
                group[key] = value.to(device)
    points = class_points(config.data.root, classes, config.data.model_points).to(device)
    symmetric = symmetric_mask(classes).to(device)
    trained = DistributedDataParallel(model) if ddp.world > 1 else model

    view = EpochClips(clips, sched.clips_per_epoch, sched.seed)
    sampler = ResumableSampler(view, num_replicas=ddp.world, rank=ddp.rank, shuffle=True, seed=sched.seed,
                               drop_last=True)
    steps_per_epoch = len(sampler) // sched.batch_size
    if steps_per_epoch < 1:
        raise ValueError(f"{config.data.root}: {len(view)} clips per epoch make no batch of {sched.batch_size} "
                         f"on {ddp.world} process(es)")
    total = sched.epochs * steps_per_epoch if sched.max_steps is None else min(sched.max_steps,
                                                                               sched.epochs * steps_per_epoch)
    log = JsonLog(None)
    if ddp.main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.yaml").write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
        log = JsonLog(out / LOG)
        if state is not None:
            log.truncate_after(run.step)

    def save() -> None:
        if ddp.main:
            atomic_save(training_checkpoint(model, classes, config, optimizer, scheduler, run), out / LAST)

    def on_signal(signum: int, _frame: object) -> None:
        raise _StopSignalError(signal.Signals(signum).name)

    # Ctrl-C and SIGTERM both end with a checkpoint; SIGINT is set explicitly because a shell
    # starts background jobs with it ignored.
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    bar = tqdm(total=total, initial=run.step, disable=not (progress and ddp.main), unit="step", dynamic_ncols=True)
    frames_per_step = sched.batch_size * ddp.world * config.clip.clip_length
    try:
        while run.epoch < sched.epochs and run.step < total:
            view.set_epoch(run.epoch)
            sampler.set_epoch(run.epoch)
            sampler.start = run.epoch_step * sched.batch_size
            loader = DataLoader(view, batch_size=sched.batch_size, sampler=sampler, drop_last=True,
                                num_workers=config.data.workers, worker_init_fn=_quiet_worker,
                                persistent_workers=False, prefetch_factor=2 if config.data.workers else None,
                                multiprocessing_context=LOADER_START if config.data.workers else None)
            model.train()
            tick = time.perf_counter()
            for batch in loader:
                batch = {k: v.to(device) for k, v in batch.items()}
                keep = None
                if sched.feature_dropout:
                    keep = feature_dropout_mask(batch["boxes"].shape[:3], sched.feature_dropout,
                                                seed=sched.seed * 2**32 + run.step).to(device)
                terms = clip_loss(trained, batch, points, symmetric, dense=sched.dense, bf16=sched.bf16,
                                  roi_keep=keep, first_frame_weight=config.loss.first_frame)
                loss = terms.total(config.loss)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                run.step += 1
                run.epoch_step += 1
                now = time.perf_counter()
                if run.step % sched.log_every == 0:
                    log.write({"kind": "step", "epoch": run.epoch, "step": run.step,
                               "lr": optimizer.param_groups[0]["lr"], "loss": float(loss.detach()), **terms.as_floats(),
                               "clip_frames_per_s": frames_per_step / max(now - tick, 1e-9)})
                tick = now
                bar.update(1)
                bar.set_postfix(epoch=run.epoch, loss=f"{float(loss.detach()):.3f}")
                if run.step % sched.checkpoint_every == 0:
                    save()
                if sched.keep_every and run.step % sched.keep_every == 0 and ddp.main:
                    save_checkpoint(out / f"step_{run.step:06d}.pt", model, classes, epoch=run.epoch, step=run.step)
                if run.step >= total:
                    break
            if run.epoch_step >= steps_per_epoch:
                scheduler.step()
                run.epoch, run.epoch_step = run.epoch + 1, 0
                if ddp.main and config.data.val_root:
                    record = _validate(model, config, classes)
                    log.write({"kind": "val", "epoch": run.epoch, "step": run.step, **record})
                    bar.write(f"epoch {run.epoch}: " + ", ".join(f"{k} {v:.1f}" for k, v in record.items()
                                                                  if isinstance(v, float)))
                save()
        save()
    except (KeyboardInterrupt, _StopSignalError) as exc:
        save()
        bar.close()
        if ddp.main:
            print(f"videopose train: interrupted ({exc.__class__.__name__} {exc}); checkpoint at step {run.step} "
                  f"in {out / LAST}", flush=True)
        raise SystemExit(130) from None
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        bar.close()
    if ddp.world > 1:
        dist.barrier()
    return model
