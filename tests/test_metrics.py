"""Feasibility metrics against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from hsn_sim.metrics import actuator_saturation, feasibility, foot_skating, ground_metrics, jerk
from hsn_sim.motion import Motion
from hsn_sim.sim.reference import ReferenceTrajectory
from hsn_sim.skeleton import canonical


def standing(frames: int = 30) -> np.ndarray:
    return np.broadcast_to(canonical().rest_positions, (frames, 21, 3)).copy()


def test_static_pose_has_no_skating_jerk_or_penetration():
    m = Motion(standing())
    f = feasibility(m)
    assert f["skate_speed"] == 0 and f["skate_ratio"] == 0 and f["contact_fraction"] == 1
    assert f["jerk"] == pytest.approx(0, abs=1e-9)
    assert f["penetration"] == pytest.approx(0, abs=1e-12) and f["floating"] == 0
    assert f["bone_length_error"] < 1e-12


def test_sliding_foot_gives_its_speed():
    p = standing()
    p[:, :, 0] += np.arange(30)[:, None] * (0.3 / 30)  # everything slides at 0.3 m/s
    f = feasibility(Motion(p))
    assert f["skate_speed"] == pytest.approx(0.3)
    assert f["skate_ratio"] == 0  # below the 0.5 m/s skid threshold
    p[:, :, 0] *= 3  # 0.9 m/s
    assert feasibility(Motion(p))["skate_ratio"] == 1


def test_lowered_pose_penetrates_by_the_offset():
    p = standing()
    p[..., 2] -= 0.03
    f = feasibility(Motion(p))
    assert f["penetration"] == pytest.approx(0.03) and f["penetration_max"] == pytest.approx(0.03)
    p[..., 2] += 0.13  # 10 cm up: floating by 10 cm less the 5 mm tolerance
    assert feasibility(Motion(p))["floating"] == pytest.approx(0.095)


def test_jerk_of_a_cubic():
    t = np.arange(40) / 30.0
    x = np.zeros((40, 21, 3))
    x[..., 0] = (t**3)[:, None]  # third derivative 6 m/s^3 everywhere
    assert jerk(x, 30.0) == pytest.approx(6.0)


def test_reference_trajectory_metrics_on_the_foot_boxes():
    m = Motion(standing())
    ref = ReferenceTrajectory.from_motion(m)
    f = feasibility(ref)
    assert f["penetration"] == pytest.approx(0, abs=1e-9) and f["floating"] == pytest.approx(0, abs=1e-9)
    assert f["self_intersection"] == 0 and f["joint_limit_violation"] == 0
    lowered = Motion(standing() - [0, 0, 0.03])
    assert feasibility(ReferenceTrajectory.from_motion(lowered))["penetration"] == pytest.approx(0.03, abs=1e-9)


def test_helpers_directly():
    sole = np.zeros((3, 2, 3))
    sole[:, 0, 0] = [0.0, 0.1, 0.2]  # one point slides 0.1 m per frame at 10 fps = 1 m/s, the other stays
    out = foot_skating(sole, 10.0)
    assert out["skate_speed"] == pytest.approx(0.5) and out["skate_ratio"] == pytest.approx(0.5)
    assert ground_metrics(sole - [0, 0, 0.02])["penetration"] == pytest.approx(0.02)


def test_crossed_arms_intersect():
    from hsn_sim.metrics import SelfIntersection
    from hsn_sim.sim.model import load_humanoid

    h = load_humanoid()
    q = h.model.qpos0.copy()
    q[h.model.joint("left_shoulder_abd").qposadr[0]] = -0.5  # arm swung across the body...
    q[h.model.joint("left_shoulder_flex").qposadr[0]] = 0.0
    q[h.model.joint("left_hip_abd").qposadr[0]] = -0.5  # ...and legs crossed
    q[h.model.joint("right_hip_abd").qposadr[0]] = -0.5
    depths = SelfIntersection().depths(np.stack([h.model.qpos0, q]))
    assert depths[0] == 0 and depths[1] > 0.05


def test_actuator_saturation_counts_forces_at_98_percent_of_their_limits():
    limits = np.array([250.0, 100.0])  # at the limit from 245 and 98 N m, either sign
    forces = np.array([[250.0, 0.0], [-245.0, 100.0], [10.0, 97.0]])
    out = actuator_saturation(forces, limits, ["ankle", "elbow"])
    assert out["at_limit_fraction"] == pytest.approx(3 / 6)
    assert out["steps_with_one_at_limit"] == pytest.approx(2 / 3)
    assert out["per_actuator"] == pytest.approx({"ankle": 2 / 3, "elbow": 1 / 3})
    assert actuator_saturation(np.zeros((0, 2)), limits, ["ankle", "elbow"])["per_actuator"] == {"ankle": 0.0, "elbow": 0.0}
