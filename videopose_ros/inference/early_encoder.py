"""An image's dense stage on a thread of its own, started as soon as the image arrives.

The dense stage (backbone and decoders) needs only the pixels, and carries no memory from frame
to frame; the per-object stage needs the previous frame's memory. So while the inference thread
runs one frame's per-object stage, fusion and publishing, the next image's dense stage can
already run here: the two stages overlap, and a frame costs the longer of them instead of their
sum. The newest image wins: one offered while another waits replaces it. ROS-free.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from videopose_ros.inference.engine import EncodedImage

STOP_WAIT_S = 5.0  # how long ``stop`` waits for an encoding in progress
#: finished encodings kept until taken: the frame in the inference thread's slot and the next one
KEPT = 2


@dataclass(frozen=True)
class EarlyEncoding:
    """An image's dense stage, run before its frame's step."""

    encoded: EncodedImage
    started: float  # time.monotonic()
    ended: float


class EarlyEncoder:
    """Runs ``encode`` on the images ``offer`` hands it, one at a time, on its own thread."""

    def __init__(self, encode: Callable[[np.ndarray], EncodedImage], name: str = "videopose-encode") -> None:
        self._encode = encode
        self._lock = threading.Condition()
        self._waiting: np.ndarray | None = None  # the newest image offered, not started yet
        self._running: np.ndarray | None = None  # the image being encoded
        self._done: deque[EarlyEncoding] = deque(maxlen=KEPT)  # the newest finished, until taken
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def offer(self, rgb: np.ndarray) -> None:
        """Encode ``rgb`` when the thread is free (an image still waiting is passed over)."""
        with self._lock:
            self._waiting = rgb
            self._lock.notify_all()

    def take(self, rgb: np.ndarray) -> EarlyEncoding | None:
        """The encoding of this very image (the same array): waited for while it runs; None when
        it was not encoded (or failed: the frame's own step then reports why). An offer of it
        not started yet is withdrawn, since the caller is about to encode it itself."""
        with self._lock:
            if self._waiting is rgb:
                self._waiting = None
                return None
            while self._running is rgb:
                self._lock.wait()
            for i, done in enumerate(self._done):
                if done.encoded.rgb is rgb:
                    del self._done[i]  # by position: == on its arrays would compare pixels
                    return done
            return None

    def stop(self) -> None:
        """End the thread (after the encoding in progress, if any)."""
        with self._lock:
            self._stop = True
            self._lock.notify_all()
        self._thread.join(timeout=STOP_WAIT_S)

    def _run(self) -> None:
        while True:
            with self._lock:
                while self._waiting is None and not self._stop:
                    self._lock.wait()
                if self._stop:
                    return
                rgb, self._waiting = self._waiting, None
                self._running = rgb
            started = time.monotonic()
            try:
                done: EarlyEncoding | None = EarlyEncoding(self._encode(rgb), started, time.monotonic())
            except Exception:  # a bad image: its frame's own step fails on it and says why
                done = None
            with self._lock:
                self._running = None
                if done is not None:
                    self._done.append(done)
                self._lock.notify_all()
