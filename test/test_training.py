"""Training signal: gradients reach every trainable part, a tiny model overfits one clip, and
the optimiser and schedule follow the paper."""

from __future__ import annotations

import pytest
import torch
from torch.utils.data import default_collate

from videopose_ros.data.clips import ClipConfig, YCBVideoClips
from videopose_ros.data.synthetic import SynthConfig, generate_dataset
from videopose_ros.model import CPU, ModelConfig, VideoPose
from videopose_ros.train import class_points, clip_loss, make_optimizer, make_scheduler, symmetric_mask
from videopose_ros.train_config import ScheduleConfig, TrainConfig

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=64)


@pytest.fixture(scope="module")
def one_clip(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("overfit")
    generate_dataset(root, SynthConfig(sequences=1, frames=8, seed=1, width=320, height=240), progress=False,
                     workers=1)
    data = YCBVideoClips(root, "train", ClipConfig(clip_length=3, max_step=2, input_height=96, input_width=128,
                                                   augment=False))
    batch = default_collate([data[len(data) - 1]])
    assert batch["valid"].sum() >= 3
    return batch, class_points(root, data.classes, 200), symmetric_mask(data.classes)


@pytest.mark.parametrize("temporal", ["rnn", "convgru"])
def test_gradients_reach_every_trainable_parameter(one_clip, temporal: str) -> None:
    batch, points, symmetric = one_clip
    torch.manual_seed(0)
    model = VideoPose(ModelConfig(**{**TINY.to_dict(), "temporal": temporal}))
    clip_loss(model, batch, points, symmetric).total().backward()
    silent = [name for name, p in model.named_parameters() if p.grad is None or p.grad.abs().sum() == 0]
    assert not silent, f"no gradient reaches {silent}"


@pytest.mark.slow
def test_tiny_model_overfits_one_clip(one_clip) -> None:
    batch, points, symmetric = one_clip
    torch.manual_seed(0)
    model = VideoPose(TINY)
    optimizer = make_optimizer(model, lr=1e-3)
    history = []
    for _ in range(260):
        terms = clip_loss(model, batch, points, symmetric)
        optimizer.zero_grad()
        terms.total().backward()
        optimizer.step()
        history.append(terms.as_floats())
    first = history[0]["pose"]
    last = min(h["pose"] for h in history[-20:])
    assert last < first / 10, (first, last)
    assert history[-1]["depth"] < history[0]["depth"] and history[-1]["label"] < history[0]["label"]


def test_paper_optimiser_and_schedule() -> None:
    model = VideoPose(TINY)
    optimizer = make_optimizer(model)
    group = optimizer.param_groups[0]
    assert isinstance(optimizer, torch.optim.Adam) and group["lr"] == 5e-4 and group["weight_decay"] == 1e-5
    scheduler = make_scheduler(optimizer)
    rates = []
    for _ in range(200):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()  # no gradients: changes nothing, keeps the documented call order
        scheduler.step()
    assert rates[4] == 5e-4 and rates[5] == pytest.approx(4e-4) and rates[10] == pytest.approx(3.2e-4)
    assert min(rates) == pytest.approx(1e-6) and rates[-1] == pytest.approx(1e-6)


def test_the_temporal_block_trains_at_its_own_rate_through_the_schedule() -> None:
    """``schedule.temporal_lr``: Adam's first step moves every weight by its group's rate (the
    normalised step is the gradient's sign), the temporal block's at its own, the rest at lr; the
    annealed schedule keeps the ratio."""
    model = VideoPose(TINY)
    optimizer = make_optimizer(model, lr=1e-4, weight_decay=0.0, temporal_lr=1e-3)
    temporal = {id(p) for p in model.temporal.parameters()}
    assert [g["lr"] for g in optimizer.param_groups] == [1e-4, 1e-3]
    assert {id(p) for p in optimizer.param_groups[1]["params"]} == temporal
    assert sum(len(g["params"]) for g in optimizer.param_groups) == len(list(model.parameters()))
    scheduler = make_scheduler(optimizer, decay=0.6, every=1, floor=1e-6)
    before = {name: p.detach().clone() for name, p in model.named_parameters()}
    sum(((p + 0.37) ** 2).sum() for p in model.parameters()).backward()  # no weight at its minimum
    optimizer.step()
    for name, p in model.named_parameters():
        rate = 1e-3 if id(p) in temporal else 1e-4
        torch.testing.assert_close((p - before[name]).abs(), torch.full_like(p, rate), rtol=1e-3, atol=0)
    for _ in range(3):
        scheduler.step()
    assert optimizer.param_groups[0]["lr"] == pytest.approx(1e-4 * 0.6 ** 3)
    assert optimizer.param_groups[1]["lr"] == pytest.approx(1e-3 * 0.6 ** 3)


def test_a_temporal_rate_needs_a_temporal_block() -> None:
    single = ModelConfig(**{**CPU.to_dict(), "temporal": "none", "tz_prior": False})
    with pytest.raises(ValueError, match=r"temporal_lr sets the rate of the temporal block"):
        TrainConfig(model=single, schedule=ScheduleConfig(temporal_lr=1e-3))
    with pytest.raises(ValueError, match=r"temporal_lr is a learning rate"):
        TrainConfig(model=CPU, schedule=ScheduleConfig(temporal_lr=-1e-3))
    assert TrainConfig(model=CPU, schedule=ScheduleConfig(temporal_lr=1e-3)).schedule.temporal_lr == 1e-3


def test_frozen_encoder_parameters_are_left_out_of_the_optimiser() -> None:
    model = VideoPose(ModelConfig(**{**TINY.to_dict(), "freeze_encoder": True}))
    optimised = {id(p) for g in make_optimizer(model).param_groups for p in g["params"]}
    assert not any(id(p) in optimised for p in model.encoder.parameters())
    assert all(id(p) in optimised for p in model.heads.parameters())


def _rotation_errors_degrees(q_est: torch.Tensor, q_gt: torch.Tensor) -> torch.Tensor:
    """Angles (degrees) of the rotations between unit quaternions, sign-free."""
    dot = (torch.nn.functional.normalize(q_est, dim=-1) * q_gt).sum(-1).abs().clamp(max=1.0)
    return torch.rad2deg(2 * torch.acos(dot))


@pytest.mark.slow
def test_object_branch_model_learns_rotation_and_depth_of_one_scene(tmp_path) -> None:
    """The rotation and depth paths can learn: the CPU model's object branch, 6D rotation and
    disentangled loss fit one short scene (its asymmetric objects' rotations under 10 degrees and
    every Tz under 1 cm, medians over its frames) within a fixed number of steps. A broken rotation
    or depth path fails here instead of after hours of training."""
    from dataclasses import replace

    from videopose_ros.losses import LossWeights
    from videopose_ros.metrics import SYMMETRIC_CLASSES
    from videopose_ros.model import CPU
    from videopose_ros.size_prior import apparent_sizes, set_box_scale_prior

    generate_dataset(tmp_path, SynthConfig(sequences=1, frames=12, seed=5, width=320, height=240), progress=False,
                     workers=1)
    data = YCBVideoClips(tmp_path, "train", ClipConfig(clip_length=3, max_step=1, augment=False, max_objects=8))
    batch = default_collate([data[i] for i in range(len(data))])
    points = class_points(tmp_path, data.classes, 200)
    symmetric = symmetric_mask(data.classes)
    torch.manual_seed(0)
    model = VideoPose(replace(CPU, object_crop=56, rotation_form="6d"))
    set_box_scale_prior(model, apparent_sizes(tmp_path, "train", data.classes))
    with torch.no_grad():
        for weight in model.dense_input_weights():
            weight.zero_()
    weights = LossWeights(pose=0.0, reg=0.0, inner_prod=0.0, rotation_points=1.0, log_tz=0.2, center=0.1)
    optimizer = make_optimizer(model, lr=1e-3)
    for _ in range(300):
        loss = clip_loss(model, batch, points, symmetric, dense=False).total(weights)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        out = model(batch["frames"], batch["K"].float(), batch["camera_poses"].float(), batch["boxes"].float(),
                    batch["class_ids"], batch["depth"])
    B, T, N = batch["boxes"].shape[:3]
    valid = batch["valid"][:, None, :].expand(B, T, N)
    names = [data.classes[i - 1] for i in batch["class_ids"][:, None, :].expand(B, T, N)[valid].tolist()]
    asymmetric = torch.tensor([name not in SYMMETRIC_CLASSES for name in names])
    rotation = _rotation_errors_degrees(out.quaternion[valid], batch["quaternions"].float()[valid])
    tz = (out.translation[valid][:, 2] - batch["poses"][..., 2, 3].float()[valid]).abs()
    assert asymmetric.sum() >= 10
    assert rotation[asymmetric].median() < 10.0, rotation[asymmetric].median()
    assert tz.median() < 0.01, tz.median()


def _first_frame_clip(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The one-frame clip of ``batch``'s first frame (the per-object data stays)."""
    per_frame = ("frames", "depth", "label", "camera_poses", "boxes", "poses", "quaternions")
    return {k: v[:, :1] if k in per_frame else v for k, v in batch.items()}


def test_first_frame_weight_moves_the_object_terms_towards_the_first_frame_alone(one_clip) -> None:
    """The clip's first frame has no history, so its outputs are those of a one-frame clip: with a
    very large first-frame weight the per-object terms become that clip's; the per-pixel terms and
    a weight of 1 stay as they are."""
    batch, points, symmetric = one_clip
    torch.manual_seed(0)
    model = VideoPose(TINY).eval()
    first = _first_frame_clip(batch)
    with torch.no_grad():
        plain = clip_loss(model, batch, points, symmetric).as_floats()
        same = clip_loss(model, batch, points, symmetric, first_frame_weight=1.0).as_floats()
        heavy = clip_loss(model, batch, points, symmetric, first_frame_weight=1e6).as_floats()
        alone = clip_loss(model, first, points, symmetric).as_floats()
    assert same == plain
    for name in ("depth", "label"):
        assert heavy[name] == pytest.approx(plain[name])
    for name in ("pose", "reg", "inner_prod", "translation", "rotation_points", "log_tz", "center"):
        assert heavy[name] == pytest.approx(alone[name], rel=1e-4, abs=1e-8), name
        assert heavy[name] != pytest.approx(plain[name], rel=1e-6, abs=0), name


def test_own_tz_term_is_log_tz_where_no_prior_is_blended_in(one_clip) -> None:
    """With the Tz prior and an open gate the clip's later frames blend their Tz with the track's
    previous one, so L_own_log_tz (the heads' own Tz) differs from L_log_tz; a one-frame clip has no
    prior and a model without the prior no blend: there the two terms agree."""
    batch, points, symmetric = one_clip
    torch.manual_seed(0)
    prior_model = VideoPose(ModelConfig(**{**TINY.to_dict(), "tz": "box_scale", "tz_prior": True})).eval()
    torch.nn.init.constant_(prior_model.heads.tz_gate.gate.bias, 2.0)
    first = _first_frame_clip(batch)
    with torch.no_grad():
        clip = clip_loss(prior_model, batch, points, symmetric)
        alone = clip_loss(prior_model, first, points, symmetric)
        plain = clip_loss(VideoPose(TINY).eval(), batch, points, symmetric)
    assert clip.own_log_tz.item() != pytest.approx(clip.log_tz.item(), rel=1e-4)
    assert alone.own_log_tz.item() == pytest.approx(alone.log_tz.item())
    assert plain.own_log_tz.item() == pytest.approx(plain.log_tz.item())
