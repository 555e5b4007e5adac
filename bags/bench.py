"""Conversion speed against the time to merely read the same files, measured in one run."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from bags.convert import convert_sequence
from videopose_ros.data.ycb_video import list_frames, load_classes, load_frame


def bench_convert(root: str | Path, sequence: str | None = None, repeats: int = 3) -> dict:
    """Median seconds of reading every frame of a sequence (``load_frame``: the PNG, MAT and box
    files that the converter reads) and of converting it to a zstd MCAP bag, alternated."""
    root = Path(root)
    sequence = sequence or sorted(p.name for p in (root / "data").iterdir() if p.is_dir())[0]
    classes = load_classes(root)
    frame_ids = list_frames(root, sequence)
    read_s, convert_s = [], []
    with tempfile.TemporaryDirectory() as out:
        for _ in range(repeats):
            start = time.perf_counter()
            for frame_id in frame_ids:
                load_frame(root, frame_id, classes)
            read_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            bag = convert_sequence(root, sequence, out)
            convert_s.append(time.perf_counter() - start)
        size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    first = load_frame(root, frame_ids[0], classes)
    read, convert = statistics.median(read_s), statistics.median(convert_s)
    return {
        "sequence": sequence, "frames": len(frame_ids), "size": f"{first.rgb.shape[1]}x{first.rgb.shape[0]}",
        "read_s": round(read, 3), "convert_s": round(convert, 3), "ratio": round(convert / read, 3),
        "read_frames_per_s": round(len(frame_ids) / read, 1),
        "convert_frames_per_s": round(len(frame_ids) / convert, 1),
        "bag_mb": round(size / 1e6, 2), "repeats": repeats,
    }
