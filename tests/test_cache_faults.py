"""Faults around the import cache: a crash between its writes, two imports at once, a reader during a
re-import, a broken cache seen by 'data info', links and FIFOs in a folder."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hsn_sim.cli import main
from hsn_sim.data import cache as cache_mod
from hsn_sim.data.cache import ImportBusyError, read_import
from hsn_sim.data.dataset import Dataset
from hsn_sim.data.importer import import_motions

CLIPS = ["bandai-namco-1/data/dataset-1_bow_active_001.bvh", "bandai-namco-1/data/dataset-1_walk_sad_001.bvh"]


@pytest.fixture
def two_folders(mocap, tmp_path):
    """Folder a/ with one clip, folder b/ with another."""
    for name, clip in zip("ab", CLIPS, strict=True):
        (tmp_path / name).mkdir()
        (tmp_path / name / Path(clip).name).write_bytes((mocap / clip).read_bytes())
    return tmp_path / "a", tmp_path / "b"


def test_a_crash_between_the_writes_leaves_the_previous_import(two_folders, tmp_path, monkeypatch):
    a, b = two_folders
    cache = tmp_path / "cache"
    import_motions(a, cache, name="x")
    before = Dataset.load(cache).clips

    real_save = np.save

    def save_then_crash(path, array):
        real_save(path, array)
        raise KeyboardInterrupt  # the process dies after positions.npy, before index.json

    monkeypatch.setattr(cache_mod.np, "save", save_then_crash)
    with pytest.raises(KeyboardInterrupt):
        import_motions(b, cache, name="x")
    monkeypatch.undo()
    assert Dataset.load(cache).clips == before  # readable, and still the first import
    assert any(p.name.endswith(".tmp") for p in (cache / ".store").iterdir())
    import_motions(b, cache, name="x")  # the next import cleans up the half-written folder
    assert [c.id for c in Dataset.load(cache).clips] == [f"b/{Path(CLIPS[1]).name}"]
    assert [p.name.startswith("x.") and not p.name.endswith(".tmp") for p in (cache / ".store").iterdir()] == [True]


def test_a_second_import_while_one_runs_is_refused(two_folders, tmp_path):
    a, b = two_folders
    cache = tmp_path / "cache"
    started, release = threading.Event(), threading.Event()

    def slow_progress(_):
        started.set()
        release.wait(30)

    result = {}
    first = threading.Thread(target=lambda: result.setdefault("r", import_motions(a, cache, name="x", progress=slow_progress)))
    first.start()
    assert started.wait(30)
    with pytest.raises(ImportBusyError, match=r"another import is running into this cache \(process \d+\)"):
        import_motions(b, cache, name="x")
    release.set()
    first.join(60)
    assert [c.id for c in Dataset.load(cache).clips] == [f"a/{Path(CLIPS[0]).name}"]


READER = """
import sys, numpy as np
from hsn_sim.data.dataset import Dataset
ds = Dataset.load(sys.argv[1])
total = float(np.abs(ds.motion(0).positions).sum())
open(sys.argv[2], "w").write("ready")
while open(sys.argv[2]).read() != "stop":  # keeps reading every frame of the mapped array until told to stop
    for i in range(len(ds)):
        total += float(np.abs(ds.motion(i).positions).sum())
print("ok", total > 0)
"""


def test_a_reader_during_a_reimport_is_not_killed(two_folders, tmp_path):
    a, b = two_folders
    cache = tmp_path / "cache"
    import_motions(a, cache, name="x")
    stop = tmp_path / "stop"
    stop.write_text("")
    reader = subprocess.Popen(
        [sys.executable, "-c", READER, str(cache), str(stop)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    for _ in range(600):
        if stop.read_text() == "ready":
            break
        time.sleep(0.1)
    assert stop.read_text() == "ready"
    for folder in (b, a, b):
        import_motions(folder, cache, name="x")
    stop.write_text("stop")
    out, err = reader.communicate(timeout=120)
    assert reader.returncode == 0, err  # SIGBUS would be -7
    assert out.strip() == "ok True"
    assert [c.id for c in Dataset.load(cache).clips] == [f"b/{Path(CLIPS[1]).name}"]


def test_data_info_checks_every_array_against_its_index(two_folders, tmp_path, capsys):
    a, _ = two_folders
    cache = tmp_path / "cache"
    import_motions(a, cache, name="x")
    assert main(["data", "info", "--cache", str(cache)]) == 0
    _, positions, folder = read_import(cache, "x")
    n, half = len(positions), np.array(positions[: len(positions) // 2])
    del positions  # unmapped before the file is replaced

    def replace(write) -> None:  # a new file renamed over the old one, as a stray tool might
        write(folder / "new.npy")
        os.replace(folder / "new.npy", folder / "positions.npy")

    replace(lambda p: np.save(p, half))  # half the frames
    capsys.readouterr()
    assert main(["data", "info", "--cache", str(cache)]) == 1
    assert f"the index lists {n} frames, positions.npy holds {n // 2}" in capsys.readouterr().err
    data = (folder / "positions.npy").read_bytes()
    replace(lambda p: p.write_bytes(data[:200]))  # a truncated file
    assert main(["data", "info", "--cache", str(cache)]) == 1
    assert "unreadable positions" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unreadable positions"):
        Dataset.load(cache)


def test_links_fifos_and_loops_are_listed(two_folders, tmp_path):
    a, b = two_folders
    root = tmp_path / "root"
    root.mkdir()
    (root / "linked").symlink_to(a, target_is_directory=True)  # followed
    (root / "loop").symlink_to(root, target_is_directory=True)  # a loop: not followed, listed
    (root / "broken.bvh").symlink_to(tmp_path / "nowhere.bvh")
    (root / "self.bvh").symlink_to(root / "self.bvh")
    os.mkfifo(root / "pipe.bvh")
    report = import_motions(root, tmp_path / "cache", name="r")
    assert [c.id for c in report.clips] == [f"root/linked/{Path(CLIPS[0]).name}"]
    failed, ignored = dict(report.failed), dict(report.ignored)
    assert "broken symbolic link" in failed["root/broken.bvh"] and "link loop" in failed["root/self.bvh"]
    assert "FIFO" in ignored["root/pipe.bvh"] and "a loop" in ignored["root/loop"]


def test_an_interrupt_ends_in_one_line(monkeypatch, capsys):
    import hsn_sim.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_data_info", interrupted)
    assert cli.main(["data", "info"]) == 130
    assert capsys.readouterr().err == "hsn-sim: interrupted\n"
