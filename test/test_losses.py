"""Each loss term on cases with known values."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from videopose_ros import losses as L


def _quat(rot: Rotation) -> torch.Tensor:
    x, y, z, w = rot.as_quat()
    return torch.tensor([[w, x, y, z]], dtype=torch.float64)


def _ring(radius: float, n: int = 2000, height: float = 0.0) -> torch.Tensor:
    phi = torch.linspace(0, 2 * math.pi, n + 1, dtype=torch.float64)[:-1]
    return torch.stack([radius * torch.cos(phi), radius * torch.sin(phi), torch.full_like(phi, height)], 1)


IDENTITY = torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
ZERO_T = torch.zeros(1, 3, dtype=torch.float64)


def test_depth_loss_is_l1_over_valid_pixels_only() -> None:
    target = torch.tensor([[[1.0, 0.0], [2.0, 0.0]]])
    pred = torch.tensor([[[[1.5, 9.0], [1.0, -4.0]]]])
    assert L.depth_loss(pred, target).item() == (0.5 + 1.0) / 2
    assert L.depth_loss(pred, torch.zeros_like(target)).item() == 0.0


def test_label_loss_is_cross_entropy() -> None:
    logits = torch.tensor([[[[2.0]], [[0.0]], [[-1.0]]]])  # (1, 3, 1, 1)
    expected = -torch.log_softmax(torch.tensor([2.0, 0.0, -1.0]), 0)[1]
    torch.testing.assert_close(L.label_loss(logits, torch.tensor([[[1]]])), expected)


def test_pose_loss_zero_for_identical_poses_and_known_for_a_rotation_and_a_shift() -> None:
    pts = _ring(0.05)[None]
    no = torch.tensor([False])
    q = _quat(Rotation.random(random_state=0))
    t = torch.tensor([[0.1, 0.0, 0.9]], dtype=torch.float64)
    assert L.pose_loss(q, t, q, t, pts, no).item() < 1e-20
    angle = math.radians(40)
    rotated = _quat(Rotation.from_euler("z", angle))
    chord = 2 * 0.05 * math.sin(angle / 2)
    torch.testing.assert_close(L.pose_loss(rotated, ZERO_T, IDENTITY, ZERO_T, pts, no),
                               torch.tensor(chord**2, dtype=torch.float64))
    shifted = ZERO_T + torch.tensor([[0.0, 0.03, 0.04]], dtype=torch.float64)
    torch.testing.assert_close(L.pose_loss(IDENTITY, shifted, IDENTITY, ZERO_T, pts, no),
                               torch.tensor(0.05**2, dtype=torch.float64))


def test_closest_point_form_ignores_rotation_about_a_symmetry_axis() -> None:
    pts = torch.cat([_ring(0.04, height=h) for h in (-0.05, 0.0, 0.05)])[None]  # a cylinder-like ring stack
    spun = _quat(Rotation.from_euler("z", 73, degrees=True))
    matched = L.pose_loss(spun, ZERO_T, IDENTITY, ZERO_T, pts, torch.tensor([False]))
    closest = L.pose_loss(spun, ZERO_T, IDENTITY, ZERO_T, pts, torch.tensor([True]))
    assert matched.item() > 1e-3
    assert closest.item() < (2 * math.pi * 0.04 / 2000) ** 2  # below one point spacing squared
    tilted = _quat(Rotation.from_euler("x", 30, degrees=True))  # not a symmetry: still penalised
    assert L.pose_loss(tilted, ZERO_T, IDENTITY, ZERO_T, pts, torch.tensor([True])).item() > 1e-4


def test_mixed_batch_uses_each_objects_own_form() -> None:
    pts = torch.stack([_ring(0.05), _ring(0.05)])
    spun = _quat(Rotation.from_euler("z", 90, degrees=True)).repeat(2, 1)
    terms = L.pose_loss(spun, ZERO_T.repeat(2, 1), IDENTITY.repeat(2, 1), ZERO_T.repeat(2, 1), pts,
                        torch.tensor([False, True]))
    matched_only = (2 * 0.05 * math.sin(math.pi / 4)) ** 2
    torch.testing.assert_close(terms, torch.tensor(matched_only / 2, dtype=torch.float64), atol=1e-8, rtol=1e-6)


def test_quaternion_regulariser_and_inner_product() -> None:
    q = torch.tensor([[2.0, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0]])
    torch.testing.assert_close(L.quaternion_norm_loss(q), torch.tensor((1.0 + 0.5) / 2))
    gt = torch.tensor([[-1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    # the first is the same rotation with the opposite sign (loss 0), the second is orthogonal (loss 1)
    torch.testing.assert_close(L.inner_product_loss(q, gt), torch.tensor(0.5))


def test_total_is_the_weighted_sum() -> None:
    terms = L.LossTerms(*(torch.tensor(v) for v in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)))
    assert terms.total().item() == 15.0  # the paper's five terms; the others weigh 0 by default
    assert terms.total(L.LossWeights(depth=0.0, pose=10.0, translation=0.5)).item() == 2 + 30 + 4 + 5 + 3
    weights = L.LossWeights(depth=0.0, label=0.0, pose=0.0, reg=0.0, inner_prod=0.0, rotation_points=1.0,
                            log_tz=0.2, center=0.1)
    assert terms.total(weights).item() == pytest.approx(7 + 0.2 * 8 + 0.1 * 9)
    assert terms.total(L.LossWeights(depth=0.0, label=0.0, pose=0.0, reg=0.0, inner_prod=0.0,
                                     own_log_tz=0.5)).item() == 5.0
    assert terms.as_floats()["inner_prod"] == 5.0 and terms.as_floats()["translation"] == 6.0


def test_rotation_points_loss_is_the_mean_point_distance_under_the_rotations_alone() -> None:
    """A quarter turn about z moves a point at radius r by r * sqrt(2); translation is left out."""
    from videopose_ros.geometry import matrix_to_quat

    quarter = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    q_est = matrix_to_quat(quarter)[None]
    q_gt = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    points = torch.tensor([[[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]]])
    got = L.rotation_points_loss(q_est, q_gt, points, torch.tensor([False]))
    torch.testing.assert_close(got, torch.tensor((0.1 + 0.2) * 2**0.5 / 2))


def test_log_tz_and_centre_losses_are_scale_free() -> None:
    tz_gt = torch.tensor([0.5, 2.0])
    torch.testing.assert_close(L.log_tz_loss(tz_gt * 1.1, tz_gt), torch.log(torch.tensor(1.1)).expand(1)[0])
    centre = torch.tensor([[100.0, 50.0]])
    torch.testing.assert_close(L.center_loss(centre + torch.tensor([[3.0, 4.0]]), centre, torch.tensor([70.0])),
                               torch.tensor(0.1))


def test_translation_loss_is_the_mean_l1_distance() -> None:
    est = torch.tensor([[0.1, 0.0, 1.0], [0.0, 0.0, 0.5]])
    gt = torch.tensor([[0.0, 0.0, 1.2], [0.0, -0.1, 0.5]])
    torch.testing.assert_close(L.translation_loss(est, gt), torch.tensor((0.1 + 0.2 + 0.1) / 2))
    assert L.translation_loss(est[:0], gt[:0]).item() == 0.0


@settings(max_examples=25, deadline=None)
@given(counts=st.lists(st.integers(0, 3), min_size=1, max_size=6), seed=st.integers(0, 2**16))
def test_object_weights_count_each_object_as_if_it_were_repeated(counts: list[int], seed: int) -> None:
    """Integer weights w: every per-object term equals the unweighted term over a batch in which
    each object appears w times (a second computation, not the weighted formula)."""
    if not any(counts):
        counts[0] = 1
    g = torch.Generator().manual_seed(seed)
    R = len(counts)
    q_est, q_gt = torch.randn(R, 4, generator=g), torch.nn.functional.normalize(torch.randn(R, 4, generator=g), dim=1)
    t_gt = torch.rand(R, 3, generator=g) + torch.tensor([0.0, 0.0, 0.3])
    t_est = t_gt + 0.05 * torch.randn(R, 3, generator=g)
    points = torch.randn(R, 20, 3, generator=g) * 0.05
    symmetric = torch.rand(R, generator=g) < 0.5
    center_est, center_gt = torch.rand(R, 2, generator=g) * 100, torch.rand(R, 2, generator=g) * 100
    side = torch.rand(R, generator=g) * 50 + 10
    args = (q_est, t_est, q_gt, t_gt, points, symmetric, center_est, center_gt, side)
    repeat = torch.repeat_interleave(torch.arange(R), torch.tensor(counts))

    def terms(values: tuple[torch.Tensor, ...], weights: torch.Tensor | None) -> L.LossTerms:
        q_e, t_e, q_g, t_g, pts, sym, c_e, c_g, s = values
        return L.videopose_loss(None, torch.zeros(1, 2, 2), None, torch.zeros(1, 2, 2), q_e, t_e, q_g, t_g, pts, sym,
                                c_e, c_g, s, weights=weights)

    weighted = terms(args, torch.tensor(counts, dtype=torch.float32)).as_floats()
    repeated = terms(tuple(a[repeat] for a in args), None).as_floats()
    assert weighted == pytest.approx(repeated, rel=1e-5, abs=1e-7)


def test_equal_object_weights_change_nothing() -> None:
    est = torch.tensor([[0.1, 0.0, 1.0], [0.0, 0.0, 0.5], [0.2, 0.1, 0.7]])
    gt = torch.tensor([[0.0, 0.0, 1.2], [0.0, -0.1, 0.5], [0.0, 0.0, 0.7]])
    plain = L.translation_loss(est, gt).item()
    assert L.translation_loss(est, gt, torch.full((3,), 4.0)).item() == pytest.approx(plain)
    assert L.translation_loss(est[:0], gt[:0], torch.ones(0)).item() == 0.0


def test_own_tz_term_scores_the_tz_before_the_blend_and_is_log_tz_without_one() -> None:
    """``own_tz_est`` given: L_own_log_tz is mean |log(own / Tz)| whatever the blended Tz; not
    given (no prior blended in): it is L_log_tz of the translation's Tz."""
    t_gt = torch.tensor([[0.0, 0.0, 1.0], [0.1, 0.0, 0.5]])
    t_est = t_gt * torch.tensor([1.0, 1.0, 1.2])
    own = torch.tensor([0.8, 0.5])
    args = (None, torch.zeros(1, 2, 2), None, torch.zeros(1, 2, 2), torch.tensor([[1.0, 0, 0, 0]] * 2), t_est,
            torch.tensor([[1.0, 0, 0, 0]] * 2), t_gt, torch.zeros(2, 4, 3), torch.zeros(2, dtype=torch.bool),
            torch.zeros(2, 2), torch.zeros(2, 2), torch.ones(2))
    given_own = L.videopose_loss(*args, own_tz_est=own)
    assert given_own.own_log_tz.item() == pytest.approx(abs(math.log(0.8)) / 2)
    assert given_own.log_tz.item() == pytest.approx(math.log(1.2))
    assert L.videopose_loss(*args).own_log_tz.item() == pytest.approx(math.log(1.2))
