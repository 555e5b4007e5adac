"""Join several datasets in YCB-Video's layout into one, without copying frames.

Used to train on scenes of several kinds at once (``videopose merge``), e.g. the default synthetic
scenes with the harder ones (occluders, blur, exposure, noise). The sequences are renumbered in the
order of the sources and linked, not copied; ``image_sets/<name>.txt`` lists, renumbered, the frames
of every source's set of that name. A set that some sources lack is left out rather than written
part-filled, except ``all`` (every frame), which the merged dataset always has, listed from the
frames on disk where a source has no ``all.txt``. The sources must share their classes and their objects, since a
class id and its points mean one object in a training run: the model points may be other samples of
the same surface (synthetic datasets of other seeds), so their bounding boxes must agree within
``EXTENT_TOLERANCE_M``; the merged dataset links the first source's models.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from videopose_ros.data.ycb_video import (
    DatasetError,
    every_frame,
    fresh_partial,
    list_sequences,
    load_classes,
    load_model_points,
    read_image_set,
)

EXTENT_TOLERANCE_M = 0.002  # bounding-box corners of one class's model points in two sources
EVERY_FRAME_SET = "all"


@dataclass(frozen=True)
class MergedSets:
    """What a merge wrote: frames per image set, and the sets left out (not in every source)."""

    counts: dict[str, int]
    left_out: list[str]


def merge_datasets(out: str | Path, sources: list[str | Path]) -> MergedSets:
    """Write the merged dataset at ``out`` (which must not exist yet; it is written at
    ``<out>.partial`` and moved into place when whole) and say which image sets it wrote, with their
    frame counts. Raises ``DatasetError`` naming the source that does not fit."""
    out = Path(out)
    roots = [Path(s).resolve() for s in sources]
    if len(roots) < 2:
        raise DatasetError(f"{out}: merging needs at least two datasets, got {len(roots)}")
    if out.exists():
        raise DatasetError(f"{out}: already exists; merge writes a new dataset")
    classes = load_classes(roots[0])
    first_points = {name: load_model_points(roots[0], name) for name in classes}
    for root in roots[1:]:
        if load_classes(root) != classes:
            raise DatasetError(f"{root / 'classes.txt'}: other classes than {roots[0] / 'classes.txt'}")
        for name, first in first_points.items():
            other = load_model_points(root, name)
            gap = max(np.abs(first.min(0) - other.min(0)).max(), np.abs(first.max(0) - other.max(0)).max())
            if gap > EXTENT_TOLERANCE_M:
                raise DatasetError(f"{root / 'models' / name / 'points.xyz'}: another object than in {roots[0]} "
                                   f"(bounding boxes {gap * 1000:.1f} mm apart)")
    per_source = [{p.stem for p in (root / "image_sets").glob("*.txt")} for root in roots]
    set_names = sorted(set.intersection(*per_source) | {EVERY_FRAME_SET})
    left_out = sorted(set.union(*per_source) - set(set_names))
    renamed: list[dict[str, str]] = []
    number = 0
    for root in roots:
        sequences = list_sequences(root)
        renamed.append({s: f"{number + i:04d}" for i, s in enumerate(sequences)})
        number += len(sequences)
    if number > 10000:
        raise DatasetError(f"{out}: {number} sequences do not fit four-digit sequence names")
    sets = {set_name: _renumbered_set(roots, renamed, set_name) for set_name in set_names}
    partial = fresh_partial(out)
    (partial / "data").mkdir(parents=True)
    (partial / "image_sets").mkdir()
    (partial / "classes.txt").write_text("".join(f"{name}\n" for name in classes))
    os.symlink(roots[0] / "models", partial / "models", target_is_directory=True)
    for root, names in zip(roots, renamed, strict=True):
        for old, new in names.items():
            os.symlink(root / "data" / old, partial / "data" / new, target_is_directory=True)
    for set_name, lines in sets.items():
        (partial / "image_sets" / f"{set_name}.txt").write_text("".join(f"{line}\n" for line in lines))
    partial.rename(out)
    return MergedSets({set_name: len(lines) for set_name, lines in sets.items()}, left_out)


def _renumbered_set(roots: list[Path], renamed: list[dict[str, str]], set_name: str) -> list[str]:
    """The frame ids of every source's ``image_sets/<set_name>.txt`` (for ``all`` without one: its
    frames on disk), with the merged sequence names."""
    lines = []
    for root, names in zip(roots, renamed, strict=True):
        path = root / "image_sets" / f"{set_name}.txt"
        # only ``all`` can lack its file here: the other sets written are in every source
        frame_ids = read_image_set(root, set_name) if path.is_file() else every_frame(root)
        for frame_id in frame_ids:
            sequence, index = frame_id.split("/")
            if sequence not in names:
                raise DatasetError(f"{path}: {frame_id} is not on disk")
            lines.append(f"{names[sequence]}/{index}")
    return lines
