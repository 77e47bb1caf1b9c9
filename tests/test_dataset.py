"""Import of the whole shared data folder: counts, labels, windows, split, bad files."""

from __future__ import annotations

import io
import tarfile

import numpy as np
import pytest

from hsn_sim.data.dataset import MIN_WINDOW, WINDOW, Dataset
from hsn_sim.data.importer import clip_group, import_motions, split_of
from hsn_sim.io.source import MotionFileError


def test_everything_imports(imported):
    _, report = imported
    assert report.failed == []
    groups = {}
    for c in report.clips:
        groups[c.group] = groups.get(c.group, 0) + 1
    assert groups == {"bandai-namco-1": 174, "bandai-namco-2": 2346, "cmu-bvh": 4, "cmu-humanoid3d": 67, "deepmimic": 20}
    reasons = dict(report.ignored)
    assert "CMU trial list" in reasons["mocap/cmu-bvh/cmu_trials.csv"]
    assert reasons["mocap/bandai-namco-1/data/dataset-1_walk_normal_001.json"] == "Bandai-Namco labels (used)"


def test_labels_are_namespaced_names_from_cfg(dataset):
    styles = {c.style for c in dataset.clips if c.style}
    assert "dataset-1_masculinity" in styles and "dataset-2_masculine" in styles
    assert len({s for s in styles if s.startswith("dataset-1_")}) == 15
    assert len({s for s in styles if s.startswith("dataset-2_")}) == 7
    walk = dataset.clips[dataset.clip_index("mocap/bandai-namco-1/data/dataset-1_walk_normal_001.bvh")]
    assert (walk.content, walk.style) == ("dataset-1_walk", "dataset-1_normal")


def test_split_is_by_file_and_deterministic(dataset):
    train = {c.id for c in dataset.clips if c.split == "train"}
    held = {c.id for c in dataset.clips if c.split == "held_out"}
    assert train and held and not train & held
    assert 0.1 < len(held) / len(dataset) < 0.3
    assert split_of("a/b/02_01.bvh") == split_of("x/02_01.txt")  # the same CMU take in two formats


def test_windows_short_and_looping_clips(dataset):
    windows = dataset.windows()
    for w in windows:
        c = dataset.clips[w.clip]
        assert w.length == WINDOW or (not c.loop and w.length == c.frames >= MIN_WINDOW)
    walk = dataset.clip_index("mocap/deepmimic/motions/humanoid3d_walk.txt")
    (w,) = [w for w in windows if w.clip == walk]
    m = dataset.window_motion(w)
    assert len(m) == WINDOW and dataset.clips[walk].frames < WINDOW
    steps = np.linalg.norm(np.diff(m.positions, axis=0), axis=-1).max()
    assert steps < 0.15  # the unrolled cycle joins without a jump
    ids = {dataset.window_id(w) for w in windows}
    assert len(ids) == len(windows)
    assert dataset.parse_window_id(dataset.window_id(windows[3])) == windows[3]


def test_summary_counts_every_frame(dataset):
    rows = dataset.summary()
    assert sum(r["frames"] for r in rows.values()) == sum(c.frames for c in dataset.clips)
    assert sum(r.get("too_short_files", 0) for r in rows.values()) == sum(
        1 for c in dataset.clips if c.frames < MIN_WINDOW and not c.loop
    )


def test_clip_group():
    assert clip_group("mocap/bandai-namco-2.tar.xz/bandai-namco-2/data/x.bvh") == "bandai-namco-2"
    assert clip_group("cmu-bvh/02_01.bvh") == "cmu-bvh"


def _bvh(rows: int) -> bytes:
    from tests.test_bvh import bvh_text

    return bvh_text(["0 0 0 0 0 0 0 0 0"] * rows).encode()


def test_bad_file_is_skipped_and_nothing_else_lost(tmp_path, mocap):
    folder = tmp_path / "mixed"
    folder.mkdir()
    for name in ("dataset-1_walk_normal_001.bvh", "dataset-1_run_normal_001.bvh"):
        (folder / name).write_bytes((mocap / "bandai-namco-1" / "data" / name).read_bytes())
    (folder / "broken.bvh").write_bytes(b"HIERARCHY\nROOT x\n{\n")
    (folder / "notes.md").write_text("hello")
    report = import_motions(folder, tmp_path / "cache")
    assert len(report.clips) == 2
    assert [p for p, _ in report.failed] == ["mixed/broken.bvh"]
    assert "truncated" in report.failed[0][1]
    assert ("mixed/notes.md", "not motion data") in report.ignored
    assert len(Dataset.load(tmp_path / "cache")) == 2


def test_archive_import_and_bad_archives(tmp_path, mocap):
    buf = io.BytesIO()
    src = (mocap / "bandai-namco-1" / "data" / "dataset-1_walk_normal_001.bvh").read_bytes()
    with tarfile.open(fileobj=buf, mode="w:xz") as tf:
        info = tarfile.TarInfo("set/data/walk.bvh")
        info.size = len(src)
        tf.addfile(info, io.BytesIO(src))
    archive = tmp_path / "set.tar.xz"
    archive.write_bytes(buf.getvalue())
    report = import_motions(archive, tmp_path / "cache")
    assert [c.path for c in report.clips] == [f"{tmp_path.name}/set.tar.xz/set/data/walk.bvh"]
    assert report.name == "set"
    truncated = tmp_path / "cut.tar.xz"
    truncated.write_bytes(buf.getvalue()[: len(buf.getvalue()) // 2])
    with pytest.raises(MotionFileError, match=r"cut.tar.xz: truncated or corrupt archive"):
        import_motions(truncated, tmp_path / "cache")
    fake = tmp_path / "fake.zip"
    fake.write_bytes(b"this is no archive")
    with pytest.raises(MotionFileError, match=r"fake.zip: neither a motion file"):
        import_motions(fake, tmp_path / "cache")


def test_bandai2_archive_imports_directly(mocap, tmp_path):
    report = import_motions(mocap / "bandai-namco-2.tar.xz", tmp_path / "cache")
    assert len(report.clips) == 2346 and not report.failed
    assert all(c.style and c.content for c in report.clips)


def test_cmu_trial_list_sets_the_true_frame_rate_and_amc_imports(tmp_path, mocap):
    from tests.test_asfamc import ASF, amc_text

    folder = tmp_path / "cmu"
    folder.mkdir()
    # a real CMU file whose header claims 120 fps, listed by the trial list as captured at 60
    (folder / "33_01.bvh").write_bytes((mocap / "cmu-bvh" / "02_01.bvh").read_bytes())
    (folder / "cmu_trials.csv").write_text(
        '"Subject","Trial #","Motion Description","framerate","Frames 60fps","Status","Worked on by"\n33,1,"football - throw",60,,,\n'
    )
    (folder / "33.asf").write_text(ASF)
    (folder / "33_02.amc").write_text(amc_text())
    report = import_motions(folder, tmp_path / "cache", workers=1)
    (clip,) = report.clips
    assert clip.source_fps == 60.0 and clip.description == "football - throw"
    assert clip.frames == 343 // 2 + 1  # 343 frames after the T-pose, at 60 fps, every other one
    (failed,) = report.failed  # the toy ASF skeleton was found and read, and maps to no human skeleton
    assert failed[0] == "cmu/33_02.amc" and "no built-in joint map fits" in failed[1]
