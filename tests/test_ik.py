"""Inverse kinematics onto the humanoid and ReferenceTrajectory."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hsn_sim.io.load import load_motion
from hsn_sim.motion import Motion
from hsn_sim.sim.ik import Retargeter
from hsn_sim.sim.reference import ReferenceTrajectory
from hsn_sim.skeleton import canonical


@pytest.fixture(scope="module")
def walk(mocap):
    return load_motion(mocap / "bandai-namco-1/data/dataset-1_walk_normal_001.bvh")


def test_rest_pose_is_qpos_zero():
    ik = Retargeter()
    q = ik.geometric(canonical().rest_positions[None])
    np.testing.assert_allclose(q[0], ik.humanoid.model.qpos0, atol=1e-9)


def test_known_pose_is_recovered_exactly():
    ik = Retargeter()
    m = ik.humanoid.model
    q = m.qpos0.copy()
    for name, value in {
        "left_knee_flex": 1.0,
        "right_hip_flex": 0.6,
        "left_shoulder_abd": 0.8,
        "right_elbow_flex": 1.2,
        "spine_twist": 0.3,
        "left_ankle_plantar": 0.4,
    }.items():
        q[m.joint(name).qposadr[0]] = value
    positions = ik.joint_positions(q[None])
    solved = ik.geometric(positions)
    np.testing.assert_allclose(ik.joint_positions(solved), positions, atol=1e-9)
    np.testing.assert_allclose(solved[0, m.joint("left_knee_flex").qposadr[0]], 1.0, atol=1e-9)


def test_euler_branches_are_chosen_for_least_clipping_and_travel_over_the_sequence():
    from hsn_sim.sim.ik import _least_travel

    angles = np.array([[[0.0]] * 6, [[3.0]] * 6])  # (branches, T, 1): the same rotation, a half turn apart
    brief = np.array([[0, 0.1, 0, 0, 0, 0], [1, 0, 1, 1, 1, 1.0]])  # branch 0 clipped by 0.1 rad in one frame: clip it
    np.testing.assert_array_equal(_least_travel(angles, brief, None), [0, 0, 0, 0, 0, 0])
    lasting = np.array([[0, 0, 5, 5, 5, 5], [4, 4, 0, 0, 0, 0.0]])  # 20 or 8 rad of clipping against 3 of travel: one switch
    np.testing.assert_array_equal(_least_travel(angles, lasting, None), [0, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(_least_travel(angles, np.zeros((2, 6)), np.array([3.0])), [1] * 6)  # continues


def test_a_shoulder_just_past_its_twist_limit_is_clipped_not_flipped():
    """Per frame, the other Euler solution (flex + pi, pi - abduction, twist + pi) fits the ranges where the
    twist passes its limit: taking it there turned the arm by half a turn and back within two frames."""
    ik = Retargeter()
    m = ik.humanoid.model
    flex, abd, rot = (m.joint(f"right_shoulder_{k}").qposadr[0] for k in ("flex", "abd", "rot"))
    q = np.repeat(m.qpos0[None], 7, axis=0)
    q[:, flex], q[:, abd] = -0.37, 0.3
    q[:, m.joint("right_elbow_flex").qposadr[0]] = 1.0  # a bent elbow: the twist is seen
    q[:, rot] = [-1.50, -1.55, -1.58, -1.62, -1.64, -1.58, -1.52]  # the range ends at -1.6
    solved = ik.geometric(ik.joint_positions(q))
    lowest = m.jnt_range[m.joint("right_shoulder_rot").id][0]
    # within the 0.02 rad that the elbow axis's blend towards the least-twisted one (STRAIGHT_BLEND) costs; the
    # twist is averaged over TWIST_SMOOTHING (5) frames, its ends held
    clipped = np.maximum(q[:, rot], lowest)
    smoothed = np.convolve(np.r_[clipped[:1], clipped[:1], clipped, clipped[-1:], clipped[-1:]], np.ones(5) / 5, "valid")
    np.testing.assert_allclose(solved[:, [flex, abd]], q[:, [flex, abd]], atol=0.03)
    np.testing.assert_allclose(solved[:, rot], smoothed, atol=0.03)


def test_a_twist_asked_past_its_range_stays_at_the_end_it_reached():
    from hsn_sim.sim.ik import _least_clipped_turns

    asked = np.array([1.5, 1.8, 2.2, 2.8, 3.4, 3.0, 2.0, 1.5])  # a twist whose range ends at 1.9
    wrapped = 0.15 + (asked - 0.15 + np.pi) % (2 * np.pi) - np.pi  # within pi of the range's centre: 3.4 -> -2.88
    lo, hi = np.array([-1.6]), np.array([1.9])
    np.testing.assert_allclose(_least_clipped_turns(wrapped[:, None], lo, hi, None)[:, 0], np.minimum(asked, 1.9))
    # asked on round to 5.0 = -1.28 + 2 pi, inside the range from the other end: one jump, where it clips least
    # (at 3.4: 1.28 from the other end against 1.5 from this one)
    far = np.r_[asked[:5], [4.4, 5.0, 5.0, 5.0, 5.0]]
    out = _least_clipped_turns((0.15 + (far - 0.15 + np.pi) % (2 * np.pi) - np.pi)[:, None], lo, hi, None)[:, 0]
    np.testing.assert_allclose(out, [1.5, 1.8, 1.9, 1.9, -1.6, -1.6] + [5.0 - 2 * np.pi] * 4)


def test_real_walk_residuals_limits_and_smoothness(walk):
    ik = Retargeter()
    result = ik.solve(walk.positions)
    assert result.residuals.mean() < 0.01 and np.percentile(result.residuals, 95) < 0.03
    h = ik.humanoid
    q = result.qpos[:, h.hinge_qpos]
    assert np.all(q >= h.hinge_ranges[:, 0] - 1e-9) and np.all(q <= h.hinge_ranges[:, 1] + 1e-9)
    assert np.abs(np.diff(q, axis=0)).max() < 1.0  # no 2 pi jumps at 30 fps


def test_reference_velocities_follow_mujoco_conventions(walk, tmp_path):
    ref = ReferenceTrajectory.from_motion(walk.slice(0, 60))
    m = Retargeter().humanoid.model
    dt = 1 / ref.fps
    for t in (10, 30):  # central differences: integrating the mean of two velocities spans two frames
        q = ref.qpos[t - 1].copy()
        mujoco.mj_integratePos(m, q, ref.qvel[t], 2 * dt)
        np.testing.assert_allclose(q, ref.qpos[t + 1], atol=1e-9)
    ref.save(tmp_path / "ref.npz")
    back = ReferenceTrajectory.load(tmp_path / "ref.npz")
    np.testing.assert_array_equal(back.qpos, ref.qpos)
    np.testing.assert_array_equal(back.contacts, ref.contacts)
    assert back.provenance == ref.provenance


def test_reference_of_another_model_is_refused(walk, tmp_path):
    ref = ReferenceTrajectory.from_motion(walk.slice(0, 10))
    ref.model_sha256 = "0" * 64
    ref.save(tmp_path / "old.npz")
    with pytest.raises(ValueError, match="another version of humanoid.xml"):
        ReferenceTrajectory.load(tmp_path / "old.npz")
    Motion(walk.positions[:5]).save(tmp_path / "motion.npz")
    with pytest.raises(ValueError, match="not a reference trajectory"):
        ReferenceTrajectory.load(tmp_path / "motion.npz")


def test_a_knee_whose_bend_sweeps_round_does_not_flip_the_hip():
    """A slightly bent knee whose plane turns by half a turn about the thigh (the noise of generated legs, beyond
    the hip's 0.8 rad twist): frame by frame, the knee's side flipped and the hip's twist jumped end to end."""
    from scipy.spatial.transform import Rotation

    ik = Retargeter()
    m = ik.humanoid.model
    sk = ik.humanoid.skeleton
    q = m.qpos0.copy()
    q[m.joint("left_knee_flex").qposadr[0]] = 0.15
    pose = ik.joint_positions(q[None])[0]
    hip, knee = sk.index("left_hip"), sk.index("left_knee")
    thigh = (pose[knee] - pose[hip]) / np.linalg.norm(pose[knee] - pose[hip])
    below = [sk.index("left_ankle"), sk.index("left_toe")]
    frames = []
    for angle in np.linspace(0.0, np.pi, 16):
        p = pose.copy()
        p[below] = pose[knee] + Rotation.from_rotvec(angle * thigh).apply(pose[below] - pose[knee])
        frames.append(p)
    solved = ik.geometric(np.array(frames))
    twist = solved[:, m.joint("left_hip_rot").qposadr[0]]
    assert np.abs(np.diff(twist)).max() < 0.4  # rad per frame: no end-to-end jump (1.6 rad)


def test_a_joint_that_would_jump_moves_there_over_a_few_frames():
    from hsn_sim.sim.ik import JUMP_EASE, _eased_jumps

    angles = np.zeros((30, 3))
    angles[15:] = [2.0, 1.0, -0.5]  # a change of Euler branch between frames 14 and 15: 3.5 rad at once
    eased = _eased_jumps(angles)
    first, last = 14 - JUMP_EASE, 15 + JUMP_EASE  # held at both ends, linear between
    np.testing.assert_array_equal(eased[: first + 1], 0.0)
    np.testing.assert_array_equal(eased[last:], angles[last:])
    w = (np.arange(first, last + 1) - first) / (last - first)
    np.testing.assert_allclose(eased[first : last + 1], w[:, None] * angles[-1], atol=1e-12)
    assert np.abs(np.diff(eased, axis=0)).sum(axis=1).max() < 0.3
    small = np.cumsum(np.full((30, 3), 0.1), axis=0)  # 0.3 rad a frame summed: no jump, left alone
    np.testing.assert_array_equal(_eased_jumps(small), small)
