"""The track's previous depth as a Tz input: moved with the camera as a static point is, blended
in log depth by the gate, absent for new tracks, carried by the track memory, and at its own rate
in the optimiser."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from videopose_ros.data.shapes import YCB_CLASSES
from videopose_ros.inference.tracks import TrackMemory
from videopose_ros.model import CPU, ModelConfig, Rois, TemporalState, VideoPose
from videopose_ros.model.checkpoint import load_checkpoint, save_checkpoint
from videopose_ros.model.tz_prior import TzPriorGate, prior_depth, propagate_translation
from videopose_ros.train import make_optimizer, make_scheduler
from videopose_ros.train_config import ScheduleConfig, TrainConfig

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32, tz="box_scale", tz_prior=True)


def _world_to_camera(rotvec: list[float], t: list[float]) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    pose[:3, 3] = t
    return pose


vectors = st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3)


@settings(max_examples=40, deadline=None)
@given(rot_a=vectors, rot_b=vectors, t_a=vectors, t_b=vectors, point=vectors)
def test_a_static_point_is_moved_into_the_new_camera(rot_a, rot_b, t_a, t_b, point) -> None:
    pose_a, pose_b = _world_to_camera(rot_a, t_a), _world_to_camera(rot_b, t_b)
    world = np.array([*point[:2], point[2] + 2.0, 1.0])  # a point in front of both cameras
    seen_a, seen_b = (pose_a @ world)[:3], (pose_b @ world)[:3]
    moved = propagate_translation(torch.tensor(seen_a[None]), torch.tensor(pose_a[None]), torch.tensor(pose_b[None]))
    np.testing.assert_allclose(moved[0].numpy(), seen_b, atol=1e-9)


def test_no_previous_estimate_or_one_behind_the_camera_is_no_prior() -> None:
    eye = torch.eye(4, dtype=torch.float64).repeat(3, 1, 1)
    previous = torch.tensor([[0.1, 0.0, 0.9], [0.0, 0.0, 0.0], [0.0, 0.0, -0.5]], dtype=torch.float64)
    torch.testing.assert_close(prior_depth(previous, eye, eye), torch.tensor([0.9, 0.0, 0.0], dtype=torch.float64))


@pytest.mark.parametrize("bias", [-3.0, 0.0, 2.0])
def test_the_gate_interpolates_log_depth_and_leaves_rows_without_a_prior(bias: float) -> None:
    gate = TzPriorGate(4)
    torch.nn.init.constant_(gate.gate.bias, bias)  # zero weights: the share is sigmoid(bias) everywhere
    tz, prior = torch.tensor([0.8, 0.8, 1.5]), torch.tensor([1.2, 0.0, 0.6])
    share = 1.0 / (1.0 + np.exp(-bias))
    expected = [0.8 ** (1 - share) * 1.2 ** share, 0.8, 1.5 ** (1 - share) * 0.6 ** share]
    hidden = torch.randn(3, 4)
    out = gate(tz, prior, hidden)
    np.testing.assert_allclose(out.detach().numpy(), expected, rtol=1e-6)
    shares, gaps = gate.share_and_gap(tz, prior, hidden)  # what scripts/tz_gate_shares.py reads
    np.testing.assert_allclose(shares.detach().numpy(), [share, 0.0, share], rtol=1e-6)
    np.testing.assert_allclose(gaps[[0, 2]].detach().numpy(), np.log([1.2 / 0.8, 0.6 / 1.5]), rtol=1e-6)


def _one_object_step(model: VideoPose, translation: torch.Tensor, camera_pose: torch.Tensor) -> torch.Tensor:
    """Tz of one object in a frame after a step whose estimate was ``translation`` (camera at
    the origin then, at ``camera_pose`` now)."""
    g = torch.Generator().manual_seed(1)
    image = torch.rand(1, 3, 96, 128, generator=g)
    K = torch.tensor([[[150.0, 0, 63.5], [0, 150.0, 47.5], [0, 0, 1]]])
    rois = Rois(torch.tensor([[30.0, 20.0, 70.0, 60.0]]), torch.zeros(1, dtype=torch.long), torch.tensor([4]))
    memory = torch.zeros(1, TINY.memory_channels, TINY.roi_size, TINY.roi_size)
    state = TemporalState(memory, rois.boxes.clone(), torch.eye(4)[None], translation)
    with torch.no_grad():
        return model.step(image, K, camera_pose[None], rois, state).pose.tz


def test_the_models_tz_follows_the_moved_previous_estimate() -> None:
    torch.manual_seed(0)
    model = VideoPose(TINY).eval()
    torch.nn.init.constant_(model.heads.tz_gate.gate.bias, 1.0)
    share = 1.0 / (1.0 + np.exp(-1.0))
    camera = torch.eye(4)
    camera[2, 3] = -0.3  # the camera moved 0.3 m towards the objects
    alone = _one_object_step(model, torch.zeros(1, 3), camera)  # a new track: the network's own Tz
    with_prior = _one_object_step(model, torch.tensor([[0.05, 0.0, 1.5]]), camera)
    expected = float(alone) ** (1 - share) * 1.2**share  # the prior: 1.5 m - 0.3 m
    assert float(with_prior) == pytest.approx(expected, rel=1e-5)


def test_tracks_carry_each_estimate_and_give_new_tracks_none() -> None:
    tracks = TrackMemory()
    boxes = torch.tensor([[0.0, 0.0, 10.0, 10.0]])
    ids = tracks.associate(np.array([3]), boxes.numpy())
    translation = torch.tensor([[0.1, 0.2, 0.9]])
    tracks.update(ids, np.array([3]), TemporalState(torch.ones(1, 2, 3, 3), boxes, torch.eye(4)[None], translation))
    both = torch.tensor([[0.0, 0.0, 10.0, 10.0], [50.0, 50.0, 60.0, 60.0]])
    next_ids = tracks.associate(np.array([3, 7]), both.numpy())
    state = tracks.state(next_ids, both, torch.eye(4), (2, 3, 3))
    torch.testing.assert_close(state.translation, torch.tensor([[0.1, 0.2, 0.9], [0.0, 0.0, 0.0]]))


def test_the_gate_trains_at_its_own_rate() -> None:
    model = VideoPose(TINY)
    groups = make_optimizer(model, lr=5e-5, gate_lr=2e-3).param_groups
    gate = {id(p) for p in model.heads.tz_gate.parameters()}
    assert [g["lr"] for g in groups] == [5e-5, 2e-3]
    assert {id(p) for p in groups[1]["params"]} == gate and not gate & {id(p) for p in groups[0]["params"]}
    assert sum(len(g["params"]) for g in groups) == len([p for p in model.parameters() if p.requires_grad])


def test_a_gate_rate_of_zero_holds_the_gate_while_the_rest_trains() -> None:
    """``schedule.gate_lr=0`` keeps a warm-started gate as it was (stage AO), through Adam's weight
    decay and the annealed schedule, while every other weight moves."""
    model = VideoPose(TINY)
    optimizer = make_optimizer(model, lr=1e-2, gate_lr=0.0)
    scheduler = make_scheduler(optimizer, decay=0.6, every=1, floor=1e-6)
    gate = dict(model.heads.tz_gate.named_parameters())
    gate_before = {name: param.detach().clone() for name, param in gate.items()}
    rest_before = [param.detach().clone() for param in optimizer.param_groups[0]["params"]]
    for _ in range(3):
        optimizer.zero_grad()
        # every weight has a gradient (none sits at the minimum -0.37)
        sum(((param.float() + 0.37) ** 2).sum() for param in model.parameters()).backward()
        assert all(param.grad.abs().min() > 0 for param in gate.values())
        optimizer.step()
        scheduler.step()
    for name, param in gate.items():
        torch.testing.assert_close(param, gate_before[name], rtol=0, atol=0)
    assert all(not torch.equal(param, before)
               for param, before in zip(optimizer.param_groups[0]["params"], rest_before, strict=True))

def test_prior_options_need_a_temporal_model_and_each_other() -> None:
    with pytest.raises(ValueError, match="tz_prior needs a temporal model"):
        dataclasses.replace(TINY, temporal="none")
    untouched = dataclasses.replace(CPU, tz_prior=False)
    with pytest.raises(ValueError, match=r"needs model\.tz_prior"):
        TrainConfig(model=untouched, schedule=ScheduleConfig(gate_lr=1e-3))
    with pytest.raises(ValueError, match=r"gate_lr is a learning rate"):
        TrainConfig(model=dataclasses.replace(CPU, tz_prior=True), schedule=ScheduleConfig(gate_lr=-1e-3))
    TrainConfig(model=dataclasses.replace(CPU, tz_prior=True), schedule=ScheduleConfig(gate_lr=1e-3))
    TrainConfig(model=dataclasses.replace(CPU, tz_prior=True), schedule=ScheduleConfig(gate_lr=0.0))


def test_the_gate_shift_script_raises_the_bias_and_refuses_a_model_without_the_prior(tmp_path: Path) -> None:
    script = Path(__file__).resolve().parents[1] / "scripts" / "shift_tz_gate.py"
    model = VideoPose(dataclasses.replace(TINY, num_classes=len(YCB_CLASSES)))
    save_checkpoint(tmp_path / "prior.pt", model, YCB_CLASSES)
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "prior.pt"), str(tmp_path / "shifted.pt"),
                           "--by", "3"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    shifted, _, _ = load_checkpoint(tmp_path / "shifted.pt")
    assert float(shifted.heads.tz_gate.gate.bias.detach()) == pytest.approx(-3.0 + 3.0)
    for name, value in model.state_dict().items():  # nothing else changes
        if name != "heads.tz_gate.gate.bias":
            torch.testing.assert_close(shifted.state_dict()[name], value)
    save_checkpoint(tmp_path / "plain.pt", VideoPose(dataclasses.replace(TINY, tz_prior=False,
                                                                         num_classes=len(YCB_CLASSES))), YCB_CLASSES)
    refused = subprocess.run([sys.executable, str(script), str(tmp_path / "plain.pt"), str(tmp_path / "x.pt"),
                              "--by", "3"], capture_output=True, text=True)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1 and "no Tz prior" in refused.stderr


def test_the_heads_own_tz_is_their_tz_before_the_prior_is_blended_in() -> None:
    """``PoseOutput.own_tz`` (what ``loss.own_log_tz`` trains) is the Tz the same heads give with
    no prior, and stays so while the gate moves ``tz`` towards the prior."""
    torch.manual_seed(0)
    heads = VideoPose(TINY).eval().heads
    torch.nn.init.constant_(heads.tz_gate.gate.bias, 2.0)
    fused = torch.randn(2, TINY.fused_channels, TINY.roi_size, TINY.roi_size)
    class_ids, boxes = torch.tensor([3, 7]), torch.tensor([[30.0, 20.0, 70.0, 60.0], [10.0, 10.0, 40.0, 50.0]])
    K = torch.tensor([[150.0, 0, 63.5], [0, 150.0, 47.5], [0, 0, 1]]).expand(2, 3, 3)
    with torch.no_grad():
        alone = heads(fused, class_ids, boxes, K)
        blended = heads(fused, class_ids, boxes, K, prior_tz=torch.tensor([1.7, 0.0]))
    torch.testing.assert_close(blended.own_tz, alone.tz)
    torch.testing.assert_close(alone.own_tz, alone.tz)
    assert blended.tz[1] == alone.tz[1] and abs(float(blended.tz[0] - alone.tz[0])) > 1e-3
