"""The assembled network: clip and streaming forwards agree, memory carries information,
heads select by class, configs load, the encoder loads VGG weights and freezes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from videopose_ros.geometry import make_pose
from videopose_ros.model import CPU, PAPER, ModelConfig, Rois, VideoPose
from videopose_ros.train import feature_dropout_mask

REPO = Path(__file__).resolve().parents[1]
TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32)


def _clip(B: int = 2, T: int = 4, N: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    frames = torch.rand(B, T, 3, 96, 128, generator=g)
    K = torch.tensor([[150.0, 0, 63.5], [0, 150.0, 47.5], [0, 0, 1]]).expand(B, 3, 3)
    angles = torch.linspace(0, 0.2, T)
    poses = torch.stack([make_pose(torch.tensor([[torch.cos(a), 0, torch.sin(a)], [0, 1, 0],
                                                 [-torch.sin(a), 0, torch.cos(a)]]),
                                   torch.tensor([0.02 * i, 0.0, 0.0])) for i, a in enumerate(angles)])
    poses = poses.expand(B, T, 4, 4)
    base = torch.tensor([[10.0, 12.0, 50.0, 60.0], [40.0, 30.0, 90.0, 80.0], [70.0, 5.0, 120.0, 40.0]])[:N]
    boxes = base.expand(B, T, N, 4) + torch.arange(T).view(1, T, 1, 1) * 2.0
    class_ids = torch.tensor([[3, 7, 21][:N], [1, 2, 5][:N]])[:B]
    return frames, K, poses, boxes, class_ids


@pytest.mark.parametrize(("temporal", "object_crop", "tz_prior", "tz_prior_age"),
                         [("rnn", 0, False, False), ("convgru", 0, False, False), ("none", 0, False, False),
                          ("rnn", 56, False, False), ("none", 56, False, False), ("rnn", 56, True, False),
                          ("convgru", 0, True, False), ("rnn", 56, True, True)])
def test_clip_forward_equals_streaming_steps(temporal: str, object_crop: int, tz_prior: bool,
                                             tz_prior_age: bool) -> None:
    torch.manual_seed(0)
    model = VideoPose(dataclasses.replace(TINY, temporal=temporal, object_crop=object_crop, object_channels=16,
                                          rotation_form="6d" if object_crop else "quaternion", tz_prior=tz_prior,
                                          tz_prior_age=tz_prior_age))
    if tz_prior:  # a gate half open, so that the carried translations decide the later frames' Tz
        torch.nn.init.constant_(model.heads.tz_gate.gate.bias, 0.0)
    if tz_prior_age:  # and one whose share depends on the carried count of estimates
        with torch.no_grad():
            model.heads.tz_gate.gate.weight[:, -1] = 2.0
    model.eval()
    frames, K, poses, boxes, class_ids = _clip()
    B, T, N = boxes.shape[:3]
    with torch.no_grad():
        clip = model.forward_clip(frames, K, poses, boxes, class_ids)
        state = None
        for t in range(T):
            rois = Rois(boxes[:, t].reshape(-1, 4), torch.arange(B).repeat_interleave(N), class_ids.reshape(-1))
            out = model.step(frames[:, t], K, poses[:, t], rois, state)
            state = out.state
            torch.testing.assert_close(out.pose.translation.view(B, N, 3), clip.translation[:, t], atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(out.pose.quaternion.view(B, N, 4), clip.quaternion[:, t], atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(out.maps.depth, clip.depth[:, t], atol=1e-5, rtol=1e-5)
    assert clip.label_logits.shape == (B, T, 22, 96, 128)
    assert (clip.depth > 0).all()


@pytest.mark.parametrize(("temporal", "remembers"), [("rnn", True), ("convgru", True), ("none", False)])
def test_memory_carries_the_past_into_later_frames(temporal: str, remembers: bool) -> None:
    torch.manual_seed(0)
    model = VideoPose(dataclasses.replace(TINY, temporal=temporal)).eval()
    torch.nn.init.normal_(model.heads.rot_out.weight, std=0.5)  # make outputs sensitive to the features
    frames, K, poses, boxes, class_ids = _clip(B=1)
    with torch.no_grad():
        base = model.forward_clip(frames, K, poses, boxes, class_ids)
        changed = frames.clone()
        changed[:, 0] = torch.rand_like(changed[:, 0])
        other = model.forward_clip(changed, K, poses, boxes, class_ids)
    torch.testing.assert_close(base.depth[:, 1:], other.depth[:, 1:])  # dense maps are per frame
    differs = not torch.allclose(base.quaternion[:, -1], other.quaternion[:, -1], atol=1e-6)
    assert differs == remembers


def test_translation_follows_from_center_and_tz() -> None:
    model = VideoPose(TINY).eval()
    frames, K, poses, boxes, class_ids = _clip(B=1)
    rois = Rois(boxes[0, 0], torch.zeros(3, dtype=torch.long), class_ids[0])
    with torch.no_grad():
        pose = model.step(frames[:, 0], K, poses[:, 0], rois).pose
    fx, fy, px, py = K[0, 0, 0], K[0, 1, 1], K[0, 0, 2], K[0, 1, 2]
    expected = torch.stack([(pose.center[:, 0] - px) / fx * pose.tz, (pose.center[:, 1] - py) / fy * pose.tz,
                            pose.tz], dim=1)
    torch.testing.assert_close(pose.translation, expected)
    # untrained heads start at the box centre, 1 m away, identity rotation
    torch.testing.assert_close(pose.center, 0.5 * (rois.boxes[:, :2] + rois.boxes[:, 2:]))
    torch.testing.assert_close(pose.tz, torch.ones(3), atol=0.05, rtol=0)


def test_heads_select_the_objects_own_class() -> None:
    torch.manual_seed(0)
    model = VideoPose(TINY).eval()
    with torch.no_grad():
        model.heads.rot_out.bias.copy_(torch.arange(4 * 21, dtype=torch.float32))
        model.heads.rot_out.weight.zero_()
    frames, K, poses, boxes, _ = _clip(B=1, N=2)
    rois = Rois(boxes[0, 0], torch.zeros(2, dtype=torch.long), torch.tensor([1, 21]))
    with torch.no_grad():
        q = model.step(frames[:, 0], K, poses[:, 0], rois).pose.quaternion
    torch.testing.assert_close(q, torch.tensor([[0.0, 1, 2, 3], [80, 81, 82, 83]]))


def test_config_files_are_the_named_configurations() -> None:
    assert ModelConfig.from_yaml(REPO / "config" / "model_paper.yaml") == PAPER
    assert ModelConfig.from_yaml(REPO / "config" / "model_cpu.yaml") == CPU
    assert PAPER.vgg_channels() == (64, 128, 256, 512, 512)
    with pytest.raises(ValueError, match="temporal"):
        ModelConfig(temporal="lstm")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown model config keys"):
        ModelConfig.from_dict({"widht": 1.0})


def test_wrong_input_size_is_a_clear_error() -> None:
    model = VideoPose(TINY)
    with pytest.raises(ValueError, match="the model expects 128x96"):
        model.encode(torch.rand(1, 3, 100, 128))


def test_encoder_loads_vgg_weights_in_torchvision_numbering() -> None:
    model = VideoPose(TINY)
    reference = VideoPose(TINY)  # independent random weights to copy from
    convs = list(reference.encoder.convs.values())
    torchvision_indices = [0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28]  # VGG-16 'features' conv layers
    state = {}
    for index, conv in zip(torchvision_indices, convs, strict=True):
        state[f"features.{index}.weight"] = conv.weight.detach().clone()
        state[f"features.{index}.bias"] = conv.bias.detach().clone()
    model.encoder.load_vgg_state_dict(state)
    for mine, theirs in zip(model.encoder.convs.values(), convs, strict=True):
        torch.testing.assert_close(mine.weight, theirs.weight)
    with pytest.raises(ValueError, match="does not fit"):
        model.encoder.load_vgg_state_dict({"convs.conv1_1.weight": torch.zeros(1)})


def test_frozen_encoder_does_not_train() -> None:
    model = VideoPose(dataclasses.replace(TINY, freeze_encoder=True))
    assert not any(p.requires_grad for p in model.encoder.parameters())
    assert all(p.requires_grad for p in model.heads.parameters())
    frames, K, poses, boxes, class_ids = _clip(B=1, T=2)
    out = model.forward_clip(frames, K, poses, boxes, class_ids)
    (out.translation.sum() + out.depth.mean()).backward()
    assert all(p.grad is None for p in model.encoder.parameters())
    assert model.depth_decoder.conv1.weight.grad is not None


def test_box_scale_depth_follows_the_pinhole_size_relation() -> None:
    from videopose_ros.model.heads import BOX_SCALE_SIZE, PoseHeads

    heads = PoseHeads(8, 4, 3, tz="box_scale")
    torch.nn.init.zeros_(heads.trans_z.weight)
    K = torch.tensor([[[500.0, 0, 160], [0, 500.0, 120], [0, 0, 1]]]).expand(3, 3, 3)
    # an object of size s0 seen at 0.5 m and 1.25 m spans f s0 / Z pixels; a sliver is clamped
    side = torch.tensor([500.0 * BOX_SCALE_SIZE / 0.5, 500.0 * BOX_SCALE_SIZE / 1.25, 2.0])
    boxes = torch.stack([100 - side / 2, 100 - side / 2, 100 + side / 2, 100 + side / 2], dim=1)
    out = heads(torch.randn(3, 8), torch.tensor([1, 2, 3]), boxes, K)
    torch.testing.assert_close(out.tz[:2], torch.tensor([0.5, 1.25]))
    torch.testing.assert_close(out.tz[2], torch.tensor(500.0 * BOX_SCALE_SIZE / 16.0))


def test_allocentric_rotation_is_egocentric_on_the_optical_axis_and_turns_with_the_ray() -> None:
    from scipy.spatial.transform import Rotation

    from videopose_ros.geometry import quat_to_matrix, ray_rotation

    K = torch.tensor([[500.0, 0, 160], [0, 500.0, 120], [0, 0, 1]], dtype=torch.float64)
    q = ray_rotation(torch.tensor([[160.0, 120.0], [660.0, 120.0]], dtype=torch.float64), K)
    torch.testing.assert_close(q[0], torch.tensor([1.0, 0, 0, 0], dtype=torch.float64))
    R = quat_to_matrix(q[1]).numpy()
    ray = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)  # 500 px right of the centre at f = 500: 45 degrees
    np.testing.assert_allclose(R @ [0, 0, 1], ray, atol=1e-12)
    np.testing.assert_allclose(Rotation.from_matrix(R).magnitude(), np.pi / 4, atol=1e-12)


def test_batchnorm_folded_into_the_convolutions_gives_the_same_features() -> None:
    torch.manual_seed(0)
    model = VideoPose(dataclasses.replace(TINY, encoder_norm="batch"))
    model.train()
    with torch.no_grad():
        for _ in range(3):  # running statistics away from their initial values
            model.encoder(torch.rand(2, 3, 96, 128))
    model.eval()
    images = torch.rand(1, 3, 96, 128)
    with torch.no_grad():
        before = model.encoder(images)
        model.encoder.fuse_batchnorm()
        after = model.encoder(images)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
    for a, b in zip(before, after, strict=True):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def test_object_branch_crops_the_square_around_each_box_from_the_image() -> None:
    """The crop of a box is the image resampled on the square grid around it (longer side x 1.2):
    checked against a direct bilinear read of a linear-ramp image, where bilinear sampling is exact."""
    model = VideoPose(dataclasses.replace(TINY, object_crop=56, object_channels=16))
    yy, xx = torch.meshgrid(torch.arange(96.0), torch.arange(128.0), indexing="ij")
    image = torch.stack([xx / 128, yy / 96, (xx + yy) / 224])[None]
    box = torch.tensor([[30.0, 20.0, 70.0, 40.0]])  # 40 x 20: the square is 48 x 48 around (50, 30)
    crops = model.object_branch.crops(image, box, torch.zeros(1, dtype=torch.long))
    side = 48.0
    centres = 50.0 - side / 2 + (torch.arange(56.0) + 0.5) * side / 56  # pixel coordinates of the samples
    expected_x = (centres - 0.0)[None, :].expand(56, 56) / 128
    expected_y = (30.0 - side / 2 + (torch.arange(56.0) + 0.5) * side / 56)[:, None].expand(56, 56) / 96
    torch.testing.assert_close(crops[0, 0], expected_x, atol=1e-5, rtol=0)
    torch.testing.assert_close(crops[0, 1], expected_y, atol=1e-5, rtol=0)


def test_object_crop_must_match_the_roi_grid() -> None:
    with pytest.raises(ValueError, match="object_crop must be 0 or 8 x roi_size = 56"):
        dataclasses.replace(TINY, object_crop=64)


def test_6d_rotation_gives_the_rotation_of_its_two_columns() -> None:
    """Gram-Schmidt of two columns of a known rotation, scaled and skewed, returns that rotation."""
    from videopose_ros.geometry import quat_to_matrix
    from videopose_ros.model.heads import rotation_from_6d

    g = torch.Generator().manual_seed(3)
    q = torch.nn.functional.normalize(torch.randn(8, 4, generator=g, dtype=torch.float64), dim=-1)
    R = quat_to_matrix(q)
    a = R[..., 0] * 2.5
    b = R[..., 1] * 0.7 + 0.3 * R[..., 0]  # a component along the first column is removed
    got = rotation_from_6d(torch.cat([a, b], dim=-1))
    torch.testing.assert_close(got, R, atol=1e-10, rtol=0)
    assert torch.allclose(torch.linalg.det(got), torch.ones(8, dtype=torch.float64))


def test_the_object_branch_stage_sees_only_the_branch() -> None:
    """With the dense-feature weights zeroed, the object-branch stage (true depth, no encoder) and a
    full forward give the same poses, whatever the encoder computes: the joint stage starts from
    exactly the model the branch stage trained. Only the first frame is compared: later ones warp
    the memory with the true depth in the one and the decoder's depth in the other."""
    torch.manual_seed(0)
    model = VideoPose(dataclasses.replace(TINY, object_crop=56, object_channels=16, rotation_form="6d")).eval()
    with torch.no_grad():
        for weight in model.dense_input_weights():
            weight.zero_()
    frames, K, poses, boxes, class_ids = _clip()
    depth = torch.full((2, 4, 96, 128), 0.8)
    with torch.no_grad():
        staged = model.forward_clip(frames, K, poses, boxes, class_ids, depth)
        full = model.forward_clip(frames, K, poses, boxes, class_ids)
    assert staged.depth is None and staged.label_logits is None
    torch.testing.assert_close(staged.quaternion[:, 0], full.quaternion[:, 0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(staged.translation[:, 0], full.translation[:, 0], atol=1e-5, rtol=1e-5)


def test_a_dropped_object_is_estimated_from_memory_alone() -> None:
    """Feature dropout (training's memory objective): where an object's features are dropped, its
    pose at that frame no longer depends on that frame's image, only on the memory; where kept, it
    does. In the object-branch stage, as it trains: there the memory warp reads the true depth, not
    the decoder's depth of the changed image."""
    torch.manual_seed(0)
    model = VideoPose(dataclasses.replace(TINY, object_crop=56, object_channels=16, rotation_form="6d")).eval()
    torch.nn.init.normal_(model.heads.rot_out.weight, std=0.5)  # make outputs sensitive to the features
    frames, K, poses, boxes, class_ids = _clip(B=1)
    depth = torch.full((1, 4, 96, 128), 0.8)
    keep = torch.ones(1, 4, 3)
    keep[0, 2, 1] = 0.0  # object 1 at frame 2
    changed = frames.clone()
    changed[:, 2] = torch.rand_like(changed[:, 2])
    with torch.no_grad():
        base = model.forward_clip(frames, K, poses, boxes, class_ids, depth, roi_keep=keep)
        other = model.forward_clip(changed, K, poses, boxes, class_ids, depth, roi_keep=keep)
        all_kept = model.forward_clip(frames, K, poses, boxes, class_ids, depth, roi_keep=torch.ones(1, 4, 3))
        plain = model.forward_clip(frames, K, poses, boxes, class_ids, depth)
    torch.testing.assert_close(base.quaternion[0, 2, 1], other.quaternion[0, 2, 1])  # image unseen
    assert not torch.allclose(base.quaternion[0, 2, 0], other.quaternion[0, 2, 0], atol=1e-6)  # seen
    assert not torch.allclose(base.quaternion[0, 2, 1], plain.quaternion[0, 2, 1], atol=1e-6)
    torch.testing.assert_close(all_kept.quaternion, plain.quaternion)


def test_feature_dropout_keeps_the_first_frame_and_drops_at_its_rate() -> None:
    keep = feature_dropout_mask((64, 6, 8), 0.3, seed=1)
    assert set(keep.unique().tolist()) <= {0.0, 1.0}
    assert (keep[:, 0] == 1).all()
    dropped = 1 - keep[:, 1:].mean().item()
    assert abs(dropped - 0.3) < 3 * (0.3 * 0.7 / keep[:, 1:].numel()) ** 0.5  # binomial, 3 sigma
