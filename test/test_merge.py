"""``videopose merge``: datasets joined by links, every frame kept, the image sets every source has renumbered."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from videopose_ros.cli import main
from videopose_ros.data import merge
from videopose_ros.data.merge import merge_datasets
from videopose_ros.data.synthetic import SynthConfig, generate_dataset
from videopose_ros.data.ycb_video import (
    DatasetError,
    list_frames,
    list_sequences,
    load_frame,
    read_image_set,
)


@pytest.fixture(scope="module")
def second_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three sequences of another seed and harder scenes, so their frames differ from the first's."""
    root = tmp_path_factory.mktemp("second")
    config = SynthConfig(sequences=3, frames=4, seed=31, width=320, height=240, occluders=True)
    generate_dataset(root, config, progress=False, workers=1)
    return root


def test_merged_sets_are_the_sources_sets_renumbered(synthetic_root: Path, second_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "mixed"
    counts = merge_datasets(out, [synthetic_root, second_root]).counts
    first_sequences = list_sequences(synthetic_root)
    assert list_sequences(out) == [f"{i:04d}" for i in range(len(first_sequences) + 3)]
    for name in ("train", "val", "keyframe", "all"):
        shifted = [f"{int(s) + len(first_sequences):04d}/{i}" for s, i in
                   (f.split("/") for f in read_image_set(second_root, name))]
        expected = read_image_set(synthetic_root, name) + shifted
        assert read_image_set(out, name) == expected
        assert counts[name] == len(expected)


def _copy_without(root: Path, tmp_path: Path, set_name: str) -> Path:
    """A copy of ``root`` (frames linked) without ``image_sets/<set_name>.txt``, as sets written before
    ``synth`` wrote that set are."""
    copy = tmp_path / f"{root.name}_without_{set_name}"
    shutil.copytree(root, copy, symlinks=True)
    (copy / "image_sets" / f"{set_name}.txt").unlink()
    return copy


def test_every_frame_set_covers_a_source_without_one(synthetic_root: Path, second_root: Path,
                                                     tmp_path: Path) -> None:
    older = _copy_without(synthetic_root, tmp_path, "all")
    merged = merge_datasets(tmp_path / "mixed", [older, second_root])
    on_disk = [f for s in list_sequences(tmp_path / "mixed") for f in list_frames(tmp_path / "mixed", s)]
    assert read_image_set(tmp_path / "mixed", "all") == on_disk
    assert merged.counts["all"] == len(on_disk) == (len(read_image_set(synthetic_root, "all"))
                                                     + len(read_image_set(second_root, "all")))
    assert merged.left_out == []


def test_a_set_that_one_source_lacks_is_left_out_and_named(synthetic_root: Path, second_root: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    without_val = _copy_without(second_root, tmp_path, "val")
    merged = merge_datasets(tmp_path / "mixed", [synthetic_root, without_val])
    assert merged.left_out == ["val"] and "val" not in merged.counts
    assert not (tmp_path / "mixed" / "image_sets" / "val.txt").exists()
    main(["merge", str(tmp_path / "mixed2"), str(synthetic_root), str(without_val)])
    assert "left out image sets that not every source has: val" in capsys.readouterr().out


@pytest.mark.parametrize("source_index", [0, 1])
def test_a_merged_frame_is_the_source_frame(synthetic_root: Path, second_root: Path, tmp_path: Path,
                                            source_index: int) -> None:
    out = tmp_path / "mixed"
    merge_datasets(out, [synthetic_root, second_root])
    source = [synthetic_root, second_root][source_index]
    offset = 0 if source_index == 0 else len(list_sequences(synthetic_root))
    original = load_frame(source, "0001/000002")
    merged = load_frame(out, f"{1 + offset:04d}/000002")
    for field in ("rgb", "depth", "label", "class_ids", "poses", "K", "boxes"):
        np.testing.assert_array_equal(getattr(merged, field), getattr(original, field))


def test_a_stopped_merge_leaves_no_dataset_and_the_next_one_is_whole(synthetic_root: Path, second_root: Path,
                                                                     tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    link, links = os.symlink, []

    def stopped_after_three_links(*args, **kwargs) -> None:
        if len(links) == 3:
            raise KeyboardInterrupt
        links.append(args)
        link(*args, **kwargs)

    monkeypatch.setattr(merge.os, "symlink", stopped_after_three_links)
    with pytest.raises(KeyboardInterrupt):
        merge_datasets(tmp_path / "mixed", [synthetic_root, second_root])
    assert not (tmp_path / "mixed").exists()
    monkeypatch.setattr(merge.os, "symlink", link)
    written = merge_datasets(tmp_path / "mixed", [synthetic_root, second_root])
    assert not (tmp_path / "mixed.partial").exists()
    assert len(list_sequences(tmp_path / "mixed")) == 5
    assert written.counts["all"] == len(read_image_set(tmp_path / "mixed", "all")) == sum(
        len(list_frames(root, s)) for root in (synthetic_root, second_root) for s in list_sequences(root))


def test_merge_refuses_other_classes_other_objects_and_an_existing_output(synthetic_root: Path, second_root: Path,
                                                                         tmp_path: Path) -> None:
    renamed = tmp_path / "renamed"
    shutil.copytree(second_root, renamed, symlinks=True)
    classes = (renamed / "classes.txt").read_text().splitlines()
    (renamed / "classes.txt").write_text("\n".join(classes[::-1]) + "\n")
    with pytest.raises(DatasetError, match="other classes"):
        merge_datasets(tmp_path / "a", [synthetic_root, renamed])
    assert not (tmp_path / "a").exists()

    grown = tmp_path / "grown"
    shutil.copytree(second_root, grown, symlinks=True)
    name = classes[4]
    points = np.loadtxt(grown / "models" / name / "points.xyz") * 1.1
    np.savetxt(grown / "models" / name / "points.xyz", points, fmt="%.6f")
    with pytest.raises(DatasetError, match=f"{name}.*another object"):
        merge_datasets(tmp_path / "b", [synthetic_root, grown])
    assert not (tmp_path / "b").exists()

    (tmp_path / "c").mkdir()
    with pytest.raises(DatasetError, match="already exists"):
        merge_datasets(tmp_path / "c", [synthetic_root, second_root])
    with pytest.raises(DatasetError, match="at least two"):
        merge_datasets(tmp_path / "d", [synthetic_root])


def test_cli_merge_prints_the_sets_and_fails_with_one_line(synthetic_root: Path, second_root: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    main(["merge", str(tmp_path / "mixed"), str(synthetic_root), str(second_root)])
    assert f"train {len(read_image_set(tmp_path / 'mixed', 'train'))} frames" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main(["merge", str(tmp_path / "mixed2"), str(synthetic_root), str(tmp_path / "missing")])
    assert exit_info.value.code != 0
    error = capsys.readouterr().err.strip()
    assert error.startswith("videopose merge: error:") and "missing" in error and len(error.splitlines()) == 1
