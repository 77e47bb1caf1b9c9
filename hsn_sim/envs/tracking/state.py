"""What the reward, observation and termination terms read: the simulated character and its reference
frame, each as arrays over a batch of n environments; and one environment's state as its next step
depends on it (for rewinding, in Track-v0 and Track-v1 alike)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

PHYSICS_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # all that mj_step reads: positions, velocities, controls, warm start


@dataclass(frozen=True)
class EnvState:
    """One environment's state as the next step depends on it; the reference it tracks is not part of it."""

    physics: np.ndarray
    clip: int
    frame: int
    warnings: np.ndarray  # MuJoCo's own counters (data.warning.number), restored with the state
    ended: str | None = None  # why the episode ended, for the gymnasium envs


@dataclass
class SimState:
    """The simulated humanoids, (n, ...) arrays; hinges in qpos order (qpos[7:], qvel[6:])."""

    joint_pos: np.ndarray  # (n, 35) rad
    joint_vel: np.ndarray  # (n, 35) rad/s
    root_lin_vel: np.ndarray  # (n, 3) pelvis linear velocity, world frame (qvel[0:3])
    root_ang_vel: np.ndarray  # (n, 3) pelvis angular velocity, pelvis frame (qvel[3:6])
    body_pos: np.ndarray  # (n, 21, 3) canonical bodies' origins (joint centres), m
    body_rot: np.ndarray  # (n, 21, 3, 3) their orientations
    body_vel: np.ndarray  # (n, 21, 3) their origins' linear velocities, m/s
    body_angvel: np.ndarray  # (n, 21, 3) rad/s
    com_vel: np.ndarray  # (n, 3) centre-of-mass velocity
    foot_vel: np.ndarray  # (n, 2, 3) velocity of the left and right foot boxes' centres
    foot_contact: np.ndarray  # (n, 2) bool, foot box touching the floor


@dataclass
class RefFrame:
    """Reference frames, one per environment, (n, ...) arrays in the same layout as :class:`SimState`."""

    joint_pos: np.ndarray
    joint_vel: np.ndarray
    root_lin_vel: np.ndarray
    root_ang_vel: np.ndarray
    body_pos: np.ndarray
    body_rot: np.ndarray
    body_vel: np.ndarray
    com_vel: np.ndarray


@functools.cache
def end_effectors() -> np.ndarray:
    """Canonical indices of the wrists and ankles."""
    from hsn_sim.skeleton import canonical

    return np.array(canonical().indices(["left_wrist", "right_wrist", "left_ankle", "right_ankle"]))


def squared_norm(x: np.ndarray, axes: int) -> np.ndarray:
    """Sum of squares over the last ``axes`` axes."""
    return (x * x).reshape(x.shape[: x.ndim - axes] + (-1,)).sum(-1)
