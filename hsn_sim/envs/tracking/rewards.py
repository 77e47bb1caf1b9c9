"""Reward terms: pure functions of the batched simulation and reference, each returning an error
(n,) that the reward turns into ``weight * exp(-scale * error)`` (:mod:`hsn_sim.envs.tracking.config`).

The first five are DeepMimic's (Peng et al. 2018, with its code's weights and scales); ``foot_slip``
penalises a foot that slides while it touches the floor (skating is what trackers' users measure);
``body_position`` is PHC's main term (Luo et al. 2023: weight 0.5, scale 100), every body's position in
the world, so that drifting off the reference's path costs as much as a wrong pose.
"""

from __future__ import annotations

import numpy as np

from hsn_sim.envs.tracking.state import RefFrame, SimState, end_effectors, squared_norm


def pose(sim: SimState, ref: RefFrame) -> np.ndarray:
    """Sum over hinges of (q_ref - q)^2, rad^2."""
    return squared_norm(ref.joint_pos - sim.joint_pos, 1)


def velocity(sim: SimState, ref: RefFrame) -> np.ndarray:
    """Sum over hinges of (dq_ref - dq)^2, (rad/s)^2."""
    return squared_norm(ref.joint_vel - sim.joint_vel, 1)


def end_effector(sim: SimState, ref: RefFrame) -> np.ndarray:
    """Sum over wrists and ankles of |p_ref - p|^2, m^2."""
    ee = end_effectors()
    return squared_norm(ref.body_pos[:, ee] - sim.body_pos[:, ee], 2)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (n,) of the rotation between (n, 3, 3) orientations a and b."""
    trace = (a * b).reshape(len(a), -1).sum(-1)  # trace(a b^T)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def root(sim: SimState, ref: RefFrame) -> np.ndarray:
    """Pelvis: |p_ref - p|^2 + 0.1 angle^2 + 0.01 |v_ref - v|^2 + 0.001 |w_ref - w|^2."""
    angle = rotation_angle(ref.body_rot[:, 0], sim.body_rot[:, 0])
    return (
        squared_norm(ref.body_pos[:, 0] - sim.body_pos[:, 0], 1)
        + 0.1 * angle**2
        + 0.01 * squared_norm(ref.root_lin_vel - sim.root_lin_vel, 1)
        + 0.001 * squared_norm(ref.root_ang_vel - sim.root_ang_vel, 1)
    )


def com(sim: SimState, ref: RefFrame) -> np.ndarray:
    """|v_com,ref - v_com|^2, (m/s)^2."""
    return squared_norm(ref.com_vel - sim.com_vel, 1)


def body_position(sim: SimState, ref: RefFrame) -> np.ndarray:
    """Mean over bodies of |p_ref - p|^2 in the world frame, m^2."""
    return squared_norm(ref.body_pos - sim.body_pos, 2) / sim.body_pos.shape[1]


def foot_slip(sim: SimState, ref: RefFrame) -> np.ndarray:
    """Sum over feet touching the floor of their horizontal speed squared, (m/s)^2."""
    horizontal = sim.foot_vel[:, :, :2]
    return (squared_norm(horizontal, 1) * sim.foot_contact).sum(-1)


REWARDS = {f.__name__: f for f in (pose, velocity, end_effector, root, com, foot_slip, body_position)}


def check_names(names) -> None:
    unknown = [n for n in names if n not in REWARDS]
    if unknown:
        raise ValueError(f"unknown reward term(s) {unknown}; known: {sorted(REWARDS)}")


def reward_terms(terms, sim: SimState, ref: RefFrame) -> np.ndarray:
    """(n, len(terms)) of exp(-scale * error), one column per term (unweighted)."""
    return np.stack([np.exp(-t.scale * REWARDS[t.name](sim, ref)) for t in terms], axis=1)


def total_reward(terms, values: np.ndarray) -> np.ndarray:
    return values @ np.array([t.weight for t in terms])
