"""DeepMimic clips on their character: the skeleton file and pybullet's URDF copy agree."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hsn_sim.io.deepmimic import read_character, read_deepmimic
from hsn_sim.io.source import MotionFileError


def test_walk_clip(mocap):
    m = read_deepmimic(mocap / "deepmimic" / "motions" / "humanoid3d_walk.txt")
    assert m.loop and m.num_frames == 39
    assert abs(m.fps - 1 / 0.033332) < 1e-6
    # frame 0: root at (0, 0.847532, 0); the chest joint is 0.236151 above the root along the root's turned y axis
    np.testing.assert_allclose(m.positions[0, 0], [0, 0.847532, 0])
    np.testing.assert_allclose(np.linalg.norm(m.positions[0, 1] - m.positions[0, 0]), 0.236151, atol=1e-9)
    assert m.meta["times"][-1] == pytest.approx(38 * 0.033332)


def test_pybullet_urdf_character_matches_the_skeleton_file(mocap):
    pybullet_data = pytest.importorskip("pybullet_data")
    from pathlib import Path

    root = Path(pybullet_data.getDataPath())
    urdf = read_character(root / "humanoid" / "humanoid.urdf")
    txt = read_character(mocap / "deepmimic" / "humanoid3d.txt")
    assert urdf.names == txt.names and urdf.types == txt.types
    np.testing.assert_allclose(urdf.offsets, txt.offsets, atol=1e-6)
    a = read_deepmimic(root / "data" / "motions" / "humanoid3d_walk.txt")  # character found in the package
    b = read_deepmimic(mocap / "deepmimic" / "motions" / "humanoid3d_walk.txt")
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-6)


def test_bad_row_names_frame(mocap, tmp_path):
    clip = json.loads((mocap / "deepmimic" / "motions" / "humanoid3d_walk.txt").read_text())
    clip["Frames"][5] = clip["Frames"][5][:-1]
    path = tmp_path / "clip.txt"
    path.write_text(json.dumps(clip))
    with pytest.raises(MotionFileError, match=r"clip.txt: row has 43 values, character humanoid3d.txt needs 44 \(frame 5\)"):
        read_deepmimic(path, mocap / "deepmimic" / "humanoid3d.txt")
    clip["Frames"][5] = [float("nan")] * 44
    path.write_text(json.dumps(clip))
    with pytest.raises(MotionFileError, match=r"NaN or infinite value \(frame 5\)"):
        read_deepmimic(path, mocap / "deepmimic" / "humanoid3d.txt")
