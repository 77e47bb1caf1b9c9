"""Retargeting onto the canonical skeleton, measured on every real clip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hsn_sim.io.bvh import read_bvh
from hsn_sim.io.export import write_motion_bvh
from hsn_sim.io.load import load_motion
from hsn_sim.io.source import MotionFileError
from hsn_sim.retarget import detect_joint_map, load_joint_map, resample, retarget
from hsn_sim.skeleton import canonical


def bone_errors(positions: np.ndarray) -> np.ndarray:
    sk = canonical()
    lengths = np.linalg.norm(positions[:, 1:] - positions[:, sk.parents[1:]], axis=-1)
    return np.abs(lengths - sk.bone_lengths[1:])


def test_every_imported_clip_keeps_bone_lengths_exact(dataset):
    worst = max(bone_errors(dataset.motion(i).positions).max() for i in range(len(dataset)))
    assert worst < 1e-4  # 0.1 mm (stored as float32)


def test_bandai_walks_stand_on_the_ground(dataset):
    walks = [i for i, c in enumerate(dataset.clips) if c.content and c.content.endswith("_walk")]
    assert len(walks) > 100
    lowest = np.array([dataset.motion(i).foot_positions[..., 2].min() for i in walks])
    assert np.all(np.abs(lowest) < 0.02), lowest[np.abs(lowest) >= 0.02]


def test_facing_agrees_with_walking_direction(dataset):
    for i, c in enumerate(dataset.clips):
        if c.content in ("dataset-1_walk", "dataset-2_walk"):
            m = dataset.motion(i)
            v = m.root_positions[-1, :2] - m.root_positions[0, :2]
            if np.linalg.norm(v) > 1.0:
                assert (m.facing.mean(0) @ v) / np.linalg.norm(v) > 0.7, c.id


def test_every_window_goes_to_the_canonical_frame(dataset):
    for w in dataset.windows()[::7]:
        m = dataset.window_motion(w)
        np.testing.assert_allclose(m.root_positions[0, :2], 0.0, atol=1e-9)
        np.testing.assert_allclose(m.facing[0], [1.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("name", ["cmu-bvh/01_01.bvh", "bandai-namco-1/data/dataset-1_walk_normal_001.bvh"])
def test_bvh_write_read_round_trip(mocap, tmp_path, name):
    motion = load_motion(mocap / name)
    out = write_motion_bvh(motion, tmp_path / "out.bvh")
    back = load_motion(out)
    assert back.provenance["joint_map"] == "hsn_sim"
    assert np.abs(back.positions - motion.positions).max() < 1e-4


def test_cmu_drops_the_t_pose_and_resamples_to_30(mocap):
    src = read_bvh(mocap / "cmu-bvh" / "02_01.bvh")
    m = retarget(src, detect_joint_map(src))
    assert m.fps == 30 and len(m) == (344 - 2) // 4 + 1  # frames 1..343 at 120 fps, every 4th
    assert m.provenance["joint_map"] == "cmu"


def test_resample_is_linear():
    x = np.arange(5.0)[:, None] * 2.0  # value 2t at t = 0..4 s
    out = resample(x, np.arange(5.0), fps=2.0)
    np.testing.assert_allclose(out[:, 0], np.arange(9) * 1.0)


def test_unmappable_skeleton_lists_missing_and_found(tmp_path):
    from tests.test_bvh import bvh_text

    path = tmp_path / "odd.bvh"
    path.write_text(bvh_text(["0 0 0 0 0 0 0 0 0"]))
    src = read_bvh(path)
    with pytest.raises(MotionFileError) as info:
        detect_joint_map(src)
    message = str(info.value)
    assert "odd.bvh" in message and "Source joints found: A, B, B_end" in message and "no left knee" in message


def test_user_joint_map_file(tmp_path, mocap):
    builtin = json.loads(json.dumps(load_joint_map("bandai").joints))
    (tmp_path / "map.json").write_text(json.dumps({"name": "mine", "joints": builtin}))
    m = load_motion(mocap / "bandai-namco-1/data/dataset-1_walk_normal_001.bvh", joint_map=tmp_path / "map.json")
    assert m.provenance["joint_map"] == "mine"
    bad = dict(builtin, elbow_thing="Hips")
    (tmp_path / "bad.json").write_text(json.dumps({"joints": bad}))
    with pytest.raises(
        ValueError, match=r"bad.json: unknown canonical joint\(s\) \['elbow_thing'\]; valid canonical joints: pelvis"
    ):
        load_joint_map(tmp_path / "bad.json")
    wrong = dict(builtin, left_knee="LeftKneeJoint")
    (tmp_path / "wrong.json").write_text(json.dumps({"joints": wrong}))
    with pytest.raises(MotionFileError, match=r"source joints \['LeftKneeJoint'\] not in the file"):
        load_motion(mocap / "bandai-namco-1/data/dataset-1_walk_normal_001.bvh", joint_map=tmp_path / "wrong.json")
