"""The canonical skeleton read from assets/humanoid.xml."""

from __future__ import annotations

import re

import numpy as np
import pytest

from hsn_sim.skeleton import JOINT_NAMES, canonical, load_skeleton

H = 1.70


def test_tree_and_proportions():
    sk = canonical()
    assert sk.num_joints == 21 and sk.names == JOINT_NAMES
    length = dict(zip(sk.names, sk.bone_lengths, strict=True))
    # Drillis & Contini fractions of height (Winter, Fig. 4.1), to the millimetre
    assert length["left_knee"] == pytest.approx(0.245 * H, abs=2e-3)  # thigh
    assert length["left_ankle"] == pytest.approx(0.246 * H, abs=2e-3)  # shank
    assert length["left_elbow"] == pytest.approx(0.186 * H, abs=2e-3)  # upper arm
    assert length["left_wrist"] == pytest.approx(0.146 * H, abs=2e-3)  # forearm
    rest = sk.rest_positions
    assert rest[sk.index("left_ankle"), 2] == pytest.approx(0.039 * H, abs=2e-3)
    assert rest[sk.index("left_hip"), 2] == pytest.approx(0.530 * H, abs=2e-3)
    assert rest[sk.index("left_shoulder"), 2] == pytest.approx(0.818 * H, abs=2e-3)
    np.testing.assert_allclose(rest[sk.mirror] * [1, -1, 1], rest)  # left-right symmetric
    assert sk.leg_length == pytest.approx(0.835)


def test_mujoco_compiles_the_same_tree():
    import mujoco

    sk = canonical()
    model = mujoco.MjModel.from_xml_path(str(sk.source))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for j, name in enumerate(sk.names):
        body = model.body(name)
        np.testing.assert_allclose(data.xpos[body.id], sk.rest_positions[j], atol=1e-12)
        parent = model.body(int(body.parentid[0])).name
        assert parent == (sk.names[sk.parents[j]] if sk.parents[j] >= 0 else "world")


def test_rotated_or_incomplete_trees_are_refused(tmp_path):
    text = canonical().source.read_text()
    (tmp_path / "rot.xml").write_text(
        text.replace('<body name="spine" pos="0 0 0.11">', '<body name="spine" pos="0 0 0.11" euler="0 0 1">')
    )
    with pytest.raises(ValueError, match="body 'spine' has euler"):
        load_skeleton(tmp_path / "rot.xml")
    without_head = re.sub(r'<body name="head".*?</body>', "", text, count=1, flags=re.S)
    assert without_head != text
    (tmp_path / "cut.xml").write_text(without_head)
    with pytest.raises(ValueError, match=r"missing \['head'\]"):
        load_skeleton(tmp_path / "cut.xml")
