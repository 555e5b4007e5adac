"""The Tz prior's provenance (``model.tz_prior_age``): the gate reads 1 / n for a prior behind
which the track has made n estimates, the count is carried by the model's state and by the track
memory, and a gate without it warm-starts into one with it unchanged."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from videopose_ros.data.shapes import YCB_CLASSES
from videopose_ros.inference.tracks import TrackMemory
from videopose_ros.model import ModelConfig, Rois, TemporalState, VideoPose
from videopose_ros.model.checkpoint import CheckpointError, load_checkpoint, save_checkpoint, warm_start
from videopose_ros.model.tz_prior import TzPriorGate

REPO = Path(__file__).resolve().parents[1]
TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32, tz="box_scale", tz_prior=True)
AGED = dataclasses.replace(TINY, tz_prior_age=True)


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + np.exp(-x))


@settings(max_examples=40, deadline=None)
@given(estimates=st.integers(0, 200), bias=st.floats(-4, 4), weight=st.floats(-6, 6))
def test_the_gate_reads_the_newest_estimates_weight(estimates: int, bias: float, weight: float) -> None:
    gate = TzPriorGate(4, reads_age=True)
    with torch.no_grad():
        gate.gate.bias.fill_(bias)
        gate.gate.weight[:, -1] = weight  # every other input weighs 0
    tz, prior = torch.tensor([0.8, 0.8]), torch.tensor([1.2, 0.0])
    shares, _ = gate.share_and_gap(tz, prior, torch.randn(2, 4), torch.full((2,), float(estimates)))
    expected = _sigmoid(bias + weight / max(estimates, 1))
    np.testing.assert_allclose(shares.detach().numpy(), [expected, 0.0], rtol=1e-5, atol=1e-7)


def test_a_gate_that_reads_the_age_refuses_to_run_without_it() -> None:
    gate = TzPriorGate(4, reads_age=True)
    with pytest.raises(ValueError, match="tz_prior_age"):
        gate(torch.ones(1), torch.ones(1), torch.zeros(1, 4))


def _clip(T: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(2)
    frames = torch.rand(1, T, 3, 96, 128, generator=g)
    K = torch.tensor([[[150.0, 0, 63.5], [0, 150.0, 47.5], [0, 0, 1]]])
    poses = torch.eye(4).expand(1, T, 4, 4).clone()
    poses[0, :, 2, 3] = -0.02 * torch.arange(T)  # the camera moves towards the objects
    boxes = torch.tensor([[20.0, 20.0, 60.0, 60.0], [70.0, 30.0, 110.0, 80.0]]).expand(1, T, 2, 4).clone()
    return frames, K, poses, boxes, torch.tensor([[4, 9]])


def test_the_state_counts_the_estimates_of_each_track_step_by_step() -> None:
    torch.manual_seed(0)
    model = VideoPose(AGED).eval()
    frames, K, poses, boxes, class_ids = _clip(4)
    state = None
    with torch.no_grad():
        for t in range(4):
            rois = Rois(boxes[0, t], torch.zeros(2, dtype=torch.long), class_ids[0])
            state = model.step(frames[:, t], K, poses[:, t], rois, state).state
            torch.testing.assert_close(state.estimates, torch.full((2,), float(t + 1)))


def test_the_age_changes_the_later_frames_only_through_the_gate() -> None:
    """Over a clip, a weight on the age input moves Tz where a prior exists (frames after the
    first) and leaves the first frame and the rotations alone."""
    torch.manual_seed(0)
    model = VideoPose(AGED).eval()
    torch.nn.init.constant_(model.heads.tz_gate.gate.bias, 0.0)
    clip = _clip(4)
    with torch.no_grad():
        ageless = model.forward_clip(*clip)
        model.heads.tz_gate.gate.weight[:, -1] = -3.0  # young priors count for less
        aged = model.forward_clip(*clip)
    torch.testing.assert_close(aged.translation[:, 0], ageless.translation[:, 0])
    torch.testing.assert_close(aged.quaternion, ageless.quaternion)
    assert (aged.translation[:, 1:, :, 2] - ageless.translation[:, 1:, :, 2]).abs().min() > 1e-6


def test_tracks_carry_the_count_and_give_new_tracks_none() -> None:
    tracks = TrackMemory()
    boxes = torch.tensor([[0.0, 0.0, 10.0, 10.0]])
    ids = tracks.associate(np.array([3]), boxes.numpy())
    translation = torch.tensor([[0.1, 0.2, 0.9]])
    tracks.update(ids, np.array([3]), TemporalState(torch.ones(1, 2, 3, 3), boxes, torch.eye(4)[None], translation,
                                                    torch.tensor([5.0])))
    both = torch.tensor([[0.0, 0.0, 10.0, 10.0], [50.0, 50.0, 60.0, 60.0]])
    next_ids = tracks.associate(np.array([3, 7]), both.numpy())
    state = tracks.state(next_ids, both, torch.eye(4), (2, 3, 3))
    torch.testing.assert_close(state.estimates, torch.tensor([5.0, 0.0]))


def test_a_gate_without_the_age_warm_starts_into_one_with_it_unchanged(tmp_path: Path) -> None:
    torch.manual_seed(0)
    source = VideoPose(TINY).eval()
    with torch.no_grad():
        source.heads.tz_gate.gate.bias.fill_(0.5)
        source.heads.tz_gate.gate.weight.normal_(std=0.1)
    path = tmp_path / "ageless.pt"
    save_checkpoint(path, source, YCB_CLASSES)
    target = VideoPose(AGED).eval()
    assert warm_start(target, path, YCB_CLASSES) == []
    weight = target.heads.tz_gate.gate.weight.detach()
    torch.testing.assert_close(weight[:, :-1], source.heads.tz_gate.gate.weight)
    assert float(weight[0, -1]) == 0.0
    clip = _clip(3)
    with torch.no_grad():
        torch.testing.assert_close(target.forward_clip(*clip).translation, source.forward_clip(*clip).translation)


def test_the_age_needs_the_prior_and_an_aged_checkpoint_needs_an_aged_model(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="needs tz_prior"):
        dataclasses.replace(TINY, tz_prior=False, tz_prior_age=True)
    path = tmp_path / "aged.pt"
    save_checkpoint(path, VideoPose(AGED), YCB_CLASSES)
    with pytest.raises(CheckpointError, match=r"set model\.tz_prior_age=true"):
        warm_start(VideoPose(TINY), path, YCB_CLASSES)


def test_the_conversion_script_adds_the_age_without_changing_the_outputs(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("add_prior_age", REPO / "scripts" / "add_prior_age.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    torch.manual_seed(0)
    source = VideoPose(TINY).eval()
    torch.nn.init.constant_(source.heads.tz_gate.gate.bias, 0.5)
    save_checkpoint(tmp_path / "in.pt", source, YCB_CLASSES)
    assert script.main([str(tmp_path / "in.pt"), str(tmp_path / "out.pt")]) == 0
    aged, classes, _ = load_checkpoint(tmp_path / "out.pt")
    assert aged.config.tz_prior_age and classes == list(YCB_CLASSES)
    clip = _clip(3)
    with torch.no_grad():
        torch.testing.assert_close(aged.forward_clip(*clip).translation, source.forward_clip(*clip).translation)
    assert script.main([str(tmp_path / "out.pt"), str(tmp_path / "again.pt")]) == 2  # already has it


def test_the_gate_report_reads_the_weights_and_the_shares_by_age(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    spec = importlib.util.spec_from_file_location("tz_gate_weights", REPO / "scripts" / "tz_gate_weights.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    model = VideoPose(AGED).eval()
    with torch.no_grad():
        weight = model.heads.tz_gate.gate.weight
        weight.normal_(std=0.1)
        weight[0, -3:] = torch.tensor([-0.9, -0.4, 1.5])  # gap, |gap|, age
        model.heads.tz_gate.gate.bias.fill_(0.3)
    save_checkpoint(tmp_path / "aged.pt", model, YCB_CLASSES)
    save_checkpoint(tmp_path / "ageless.pt", VideoPose(TINY), YCB_CLASSES)
    paths = [str(tmp_path / "aged.pt"), str(tmp_path / "ageless.pt")]
    assert script.main([*paths, "--json", str(tmp_path / "g.json")]) == 0
    aged, ageless = json.loads((tmp_path / "g.json").read_text())
    assert (aged["gap"], aged["abs_gap"], aged["age"]) == pytest.approx((-0.9, -0.4, 1.5))
    assert aged["hidden_mean_abs"] == pytest.approx(float(weight.detach()[0, :-3].abs().mean()))
    for n, share in aged["shares"].items():  # d = 0 and h = 0 leave the bias and the age
        assert share == pytest.approx(_sigmoid(0.3 + 1.5 / int(n)), abs=1e-4)
    assert "age" not in ageless  # a fresh gate: the same share at every age, its starting one
    assert list(ageless["shares"].values()) == pytest.approx([_sigmoid(-3.0)] * 4, abs=1e-4)
    assert "n=15" in capsys.readouterr().out
    no_prior = VideoPose(dataclasses.replace(TINY, tz_prior=False))
    save_checkpoint(tmp_path / "none.pt", no_prior, YCB_CLASSES)
    assert script.main([str(tmp_path / "none.pt")]) == 2
    assert "model.tz_prior is off" in capsys.readouterr().err
