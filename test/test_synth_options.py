"""The generator's options for what single frames get wrong (occluders, motion blur, exposure
changes, sensor noise, the object count): each does what it says and leaves everything else of
the seed's data as it was."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from videopose_ros.data.synthetic import SynthConfig, SyntheticSequence, blur_along

BASE = SynthConfig(sequences=1, frames=40, seed=7, width=320, height=240)


def _pair(**option: object) -> tuple[SyntheticSequence, SyntheticSequence]:
    return SyntheticSequence(BASE, 0), SyntheticSequence(dataclasses.replace(BASE, **option), 0)


def test_an_occluder_hides_objects_in_front_of_them_and_is_never_listed() -> None:
    plain, occluded = _pair(occluders=True)
    start, length = occluded.occluder.passes[0][:2]
    hidden_any = False
    for frame in range(start, start + length + 1):
        a, b = plain.frame(frame), occluded.frame(frame)
        assert set(b.class_ids) <= set(a.class_ids)  # the occluder (class 0) is background, not an object
        np.testing.assert_array_equal(b.camera_pose, a.camera_pose)
        hidden = (a.label > 0) & (b.label == 0)
        if hidden.any():
            hidden_any = True
            front = b.depth_raw[hidden] / 1e4
            assert np.all(front < a.depth_raw[hidden] / 1e4)  # in front of what it hides
            assert 0.2 < np.median(front) < 0.8  # at arm's length, the objects at about 1 m
    assert hidden_any
    assert occluded.frame(start + length // 2).occluded_pixels > plain.frame(start + length // 2).occluded_pixels
    outside = next(f for f in range(BASE.frames) if occluded.occluder.at(f, occluded.camera_pose(f), 1.0) is None)
    np.testing.assert_array_equal(occluded.frame(outside).rgb, plain.frame(outside).rgb)


def test_motion_blur_and_exposure_change_only_the_colour() -> None:
    plain, changed = _pair(motion_blur=True, exposure_changes=True)
    start, factor = changed.exposure.steps[0]
    for frame in (start, min(start + 1, BASE.frames - 1)):
        a, b = plain.frame(frame), changed.frame(frame)
        np.testing.assert_array_equal(b.depth_raw, a.depth_raw)
        np.testing.assert_array_equal(b.label, a.label)
        np.testing.assert_array_equal(b.poses, a.poses)
    a, b = plain.frame(start), changed.frame(start)
    unclipped = (a.rgb > 20) & (a.rgb < 150)
    ratio = b.rgb[unclipped].astype(float).mean() / a.rgb[unclipped].astype(float).mean()
    assert ratio == pytest.approx(changed.exposure.gain(start), rel=0.08)
    assert changed.exposure.gain(start) == pytest.approx(factor)
    assert changed.exposure.gain(start + 40) == pytest.approx(1.0, abs=1e-3)  # recovered


@settings(max_examples=30, deadline=None)
@given(du=st.floats(-12, 12), dv=st.floats(-12, 12))
@example(du=1.0, dv=3.0)  # a 3.2 px streak, where a fixed 0.95 cosine failed on the grid
def test_blur_draws_a_streak_as_long_as_the_motion_along_it(du: float, dv: float) -> None:
    """A point of light becomes a line: its intensity-weighted spread lies along the motion, about
    as long as it; under a pixel of motion the image is unchanged."""
    image = np.zeros((41, 41, 3), np.uint8)
    image[20, 20] = 255
    out = blur_along(image, np.array([du, dv])).astype(float)[..., 0]
    length = np.hypot(du, dv)
    if length < 1.0:
        np.testing.assert_array_equal(out, image[..., 0])
        return
    assert out.sum() == pytest.approx(255.0, rel=0.05)  # light is kept
    v, u = np.nonzero(out)
    w = out[v, u]
    offsets = np.stack([u - 20.0, v - 20.0], axis=1)
    cov = (offsets * w[:, None]).T @ offsets / w.sum()
    evals, evecs = np.linalg.eigh(cov)
    axis = evecs[:, -1]
    direction = np.array([du, dv]) / length
    if length >= 3.0:
        # The kernel's end pixels sit up to half a pixel off the true line on either side, so on the
        # pixel grid the streak's axis can tilt by up to atan(1 / L) (18 degrees at 3 px, 5 at 12).
        tilt = np.degrees(np.arccos(min(1.0, abs(axis @ direction))))
        assert tilt <= np.degrees(np.arctan(1.0 / length)) + 1.5
    assert np.sqrt(12.0 * evals[-1]) == pytest.approx(length, abs=1.5)  # a uniform line of length L: var L^2/12


def test_noise_option_sets_the_sensor_noise() -> None:
    quiet = SyntheticSequence(dataclasses.replace(BASE, noise_sigma=0.0), 0).frame(3).rgb.astype(float)
    noisy = SyntheticSequence(dataclasses.replace(BASE, noise_sigma=8.0 / 255.0), 0).frame(3).rgb.astype(float)
    inside = (quiet > 30) & (quiet < 220)
    assert np.std((noisy - quiet)[inside]) == pytest.approx(8.0, rel=0.1)


def test_object_count_is_as_asked_and_bad_counts_are_refused(tmp_path: Path) -> None:
    for seed in range(3):
        sequence = SyntheticSequence(dataclasses.replace(BASE, seed=seed, min_objects=5, max_objects=5), 0)
        assert len(sequence.objects) == 5
    with pytest.raises(ValueError, match="objects per scene"):
        SynthConfig(min_objects=6, max_objects=2)
    out = subprocess.run([sys.executable, "-m", "videopose_ros.cli", "synth", str(tmp_path / "d"), "--objects", "9",
                          "3", "--quiet"], capture_output=True, text=True)
    assert out.returncode != 0 and "objects per scene" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "d").exists()
