"""The early encoder: each image's dense stage on its own thread, the newest image first, handed
to the frame that holds that very image; checked with an encode function that the test holds
back and lets go, so that every interleaving asked about happens."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from videopose_ros.inference.early_encoder import EarlyEncoder

WAIT_S = 5.0


class GatedEncode:
    """An encode function that records what it was given and, while ``hold`` is set, waits to be
    released before it returns."""

    def __init__(self, hold: bool = False) -> None:
        self.calls: list[np.ndarray] = []
        self.started = threading.Event()
        self.release = threading.Event()
        if not hold:
            self.release.set()

    def __call__(self, rgb: np.ndarray) -> SimpleNamespace:
        self.calls.append(rgb)
        self.started.set()
        assert self.release.wait(WAIT_S)
        if rgb.size == 0:
            raise ValueError("empty image")
        return SimpleNamespace(rgb=rgb, mean=float(rgb.mean()))


def _image(value: int) -> np.ndarray:
    return np.full((4, 6, 3), value, dtype=np.uint8)


def _until(condition, timeout: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.001)
    return True


@pytest.fixture
def encoder_of():
    made: list[EarlyEncoder] = []

    def make(encode: GatedEncode) -> EarlyEncoder:
        made.append(EarlyEncoder(encode))
        return made[-1]

    yield make
    for encoder in made:
        encoder.stop()


def test_an_offered_image_is_encoded_and_handed_to_its_own_frame_only(encoder_of) -> None:
    encode = GatedEncode()
    encoder = encoder_of(encode)
    image = _image(7)
    encoder.offer(image)
    assert _until(lambda: encode.calls)
    time.sleep(0.01)
    assert encoder.take(_image(7)) is None  # equal pixels, another frame's array
    done = encoder.take(image)
    assert done is not None and done.encoded.rgb is image and done.encoded.mean == 7.0
    assert done.started <= done.ended
    assert encoder.take(image) is None  # handed over once


def test_take_waits_for_the_encoding_in_progress(encoder_of) -> None:
    encode = GatedEncode(hold=True)
    encoder = encoder_of(encode)
    image = _image(3)
    encoder.offer(image)
    assert encode.started.wait(WAIT_S)
    threading.Timer(0.05, encode.release.set).start()
    begun = time.monotonic()
    done = encoder.take(image)
    assert done is not None and done.encoded.rgb is image
    assert time.monotonic() - begun >= 0.04  # it waited for the release


def test_the_newest_image_wins_and_one_taken_before_its_turn_is_withdrawn(encoder_of) -> None:
    encode = GatedEncode(hold=True)
    encoder = encoder_of(encode)
    first, second, third, fourth = _image(1), _image(2), _image(3), _image(4)
    encoder.offer(first)
    assert encode.started.wait(WAIT_S)  # first runs; the next offers wait behind it
    encoder.offer(second)
    encoder.offer(third)  # replaces second
    assert encoder.take(second) is None
    assert encoder.take(third) is None  # waiting, not started: withdrawn, the caller encodes it
    encoder.offer(fourth)
    encode.release.set()
    assert encoder.take(first).encoded.rgb is first
    assert _until(lambda: len(encode.calls) == 2)
    assert encoder.take(fourth).encoded.rgb is fourth
    assert [c.flat[0] for c in encode.calls] == [1, 4]  # second and third never encoded


def test_a_failed_encoding_is_left_to_the_frames_own_step(encoder_of) -> None:
    encode = GatedEncode()
    encoder = encoder_of(encode)
    bad = np.zeros((0, 0, 3), dtype=np.uint8)
    encoder.offer(bad)
    assert _until(lambda: encode.calls)
    assert encoder.take(bad) is None
    good = _image(9)
    encoder.offer(good)  # the thread carries on
    assert _until(lambda: len(encode.calls) == 2)
    assert encoder.take(good).encoded.mean == 9.0


def test_stop_ends_the_thread() -> None:
    encoder = EarlyEncoder(GatedEncode())
    encoder.stop()
    assert not encoder._thread.is_alive()


def test_the_two_newest_encodings_wait_to_be_taken_older_ones_are_dropped(encoder_of) -> None:
    """A frame in the slot and the next one both find their encodings; one three images back,
    which the inference thread has skipped, is not kept."""
    encode = GatedEncode()
    encoder = encoder_of(encode)
    images = [_image(i) for i in range(4)]
    for count, image in enumerate(images, start=1):
        encoder.offer(image)
        assert _until(lambda n=count: len(encode.calls) == n)
    assert encoder.take(images[3]).encoded.rgb is images[3]  # waits for it, if it still runs
    assert encoder.take(images[2]).encoded.rgb is images[2]
    assert encoder.take(images[0]) is None and encoder.take(images[1]) is None
