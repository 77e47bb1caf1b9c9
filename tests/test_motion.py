"""Motion: validation, derived route and contacts, frames, save/load."""

from __future__ import annotations

import numpy as np
import pytest

from hsn_sim.motion import Motion, MotionError, sole_points
from hsn_sim.skeleton import canonical


def standing(frames: int = 10) -> np.ndarray:
    return np.broadcast_to(canonical().rest_positions, (frames, 21, 3)).copy()


def test_nan_names_frame_and_joint():
    p = standing()
    p[7, canonical().index("left_knee"), 1] = np.nan
    with pytest.raises(MotionError, match=r"frame 7, joint 'left_knee'"):
        Motion(p)


def test_shape_checked():
    with pytest.raises(MotionError, match=r"\(T, 21, 3\)"):
        Motion(np.zeros((5, 20, 3)))


def test_rest_soles_on_the_ground_and_static_contacts():
    m = Motion(standing())
    np.testing.assert_allclose(m.foot_positions[..., 2], 0.0, atol=1e-12)
    assert m.contacts.all()
    np.testing.assert_allclose(m.root_velocities, 0.0)
    assert m.route().shape == (10, 30)


def test_sliding_foot_speed_and_lifted_foot():
    p = standing(30)
    p[:, :, 0] += np.arange(30)[:, None] * (1.0 / 30)  # the whole body slides at 1 m/s along x
    m = Motion(p)
    np.testing.assert_allclose(m.foot_velocities[..., 0], 1.0, atol=1e-9)
    assert not m.contacts.any()  # faster than the contact speed
    p = standing()
    p[:, 13:17, 2] += 0.1  # left leg lifted 10 cm
    assert Motion(p).contacts.tolist()[0] == [False, False, True, True]


def test_sole_points_follow_a_pitched_foot():
    p = standing(1)
    sk = canonical()
    ankle, toe = sk.index("left_ankle"), sk.index("left_toe")
    # lift the toe so the ankle-to-toe bone is horizontal: the foot turns up by atan(0.046 / 0.145),
    # and the sole under the toe (0.020 straight below it at rest) turns with it
    p[0, toe] = p[0, ankle] + [sk.bone_lengths[toe], 0, 0]
    sole = sole_points(p)
    theta = np.arctan2(0.046, 0.145)
    h = sk.rest_positions[toe, 2]
    np.testing.assert_allclose(p[0, toe] - sole[0, 1], [-h * np.sin(theta), 0, h * np.cos(theta)], atol=1e-12)


def test_canonical_frame():
    m = Motion(standing()).transformed(yaw=2.0, translation=(3.0, -1.0, 0.0))
    c = m.canonicalized()
    np.testing.assert_allclose(c.root_positions[0, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(c.facing[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(c.positions, standing(), atol=1e-12)


def test_slice_keeps_provenance_and_save_load(tmp_path):
    m = Motion(standing(20), provenance={"source": "x.bvh", "style": "old"})
    s = m.slice(5, 15)
    assert len(s) == 10 and s.provenance["frame_start"] == 5 and s.provenance["style"] == "old"
    s.save(tmp_path / "m.npz")
    back = Motion.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.positions, s.positions)
    assert back.provenance == s.provenance and back.fps == 30.0
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionError, match="bad.npz: not a hsn_sim motion file"):
        Motion.load(tmp_path / "bad.npz")


def test_unroll_continues_the_cycle():
    p = standing(11)
    p[:, :, 0] += np.linspace(0, 1, 11)[:, None]  # a 1 m "cycle" whose last frame is the first moved by 1 m
    u = Motion(p, provenance={"loop": True}).unrolled(25)
    assert len(u) == 31
    np.testing.assert_allclose(u.root_positions[:, 0], np.linspace(0, 3, 31), atol=1e-12)
