"""The observation over a batch, in each character's heading frame (pelvis yaw removed, origin at
the pelvis). The table is in :class:`hsn_sim.envs.tracking.env.TrackingEnv`'s docstring."""

from __future__ import annotations

import numpy as np

from hsn_sim.envs.tracking.config import ObservationConfig
from hsn_sim.envs.tracking.state import SimState

OBS_LAYOUT_VERSION = 2
PROPRIOCEPTION = 1 + 60 + 126 + 63 + 63  # root height, body positions, orientations, velocities
FRAME_BLOCK = 315  # inputs per reference frame observed


def observation_size(config: ObservationConfig) -> int:
    return PROPRIOCEPTION + FRAME_BLOCK * len(config.offsets) + (1 if config.phase else 0)


def heading(body_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin (n, 1) of each pelvis's yaw (its forward axis, the first column, on the ground)."""
    fx, fy = body_rot[:, 0, 0, 0], body_rot[:, 0, 1, 0]
    norm = np.hypot(fx, fy)
    flat = norm < 1e-9
    safe = np.where(flat, 1.0, norm)
    c = np.where(flat, 1.0, fx / safe)
    s = np.where(flat, 0.0, fy / safe)
    return c[:, None], s[:, None]


def to_heading(c: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World vectors (n, b, 3) into the heading frame (rotated by -yaw)."""
    out = np.empty_like(v)
    out[..., 0] = c * v[..., 0] + s * v[..., 1]
    out[..., 1] = c * v[..., 1] - s * v[..., 0]
    out[..., 2] = v[..., 2]
    return out


def rotations_to_heading(c: np.ndarray, s: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The first two columns (n, b*6) of world orientations (n, b, 3, 3) seen in the heading frame."""
    out = np.empty(r.shape[:2] + (3, 2))
    c3, s3 = c[:, :, None], s[:, :, None]
    out[:, :, 0] = c3 * r[:, :, 0, :2] + s3 * r[:, :, 1, :2]
    out[:, :, 1] = c3 * r[:, :, 1, :2] - s3 * r[:, :, 0, :2]
    out[:, :, 2] = r[:, :, 2, :2]
    return out.reshape(len(r), -1)


def observe(config: ObservationConfig, sim: SimState, refs: list, phase: np.ndarray | None = None) -> np.ndarray:
    """(n, observation_size) float32. ``refs``: for each offset of ``config.offsets`` the reference
    frames' body positions, orientations and velocities ``(pos, rot, vel)``; ``phase`` (n,) when observed."""
    n = len(sim.body_pos)
    c, s = heading(sim.body_rot)
    root = sim.body_pos[:, :1]
    # every vector group and every orientation group rotated in one call each (one call per group cost
    # more than the arithmetic: some 15 calls a step), then laid out in the table's order
    vectors = [sim.body_pos[:, 1:] - root, sim.body_vel, sim.body_angvel]
    for pos, _, vel in refs:
        vectors += [pos - root, pos - sim.body_pos, vel - sim.body_vel]
    ends = np.cumsum([v.shape[1] for v in vectors])[:-1]
    v = np.split(to_heading(c, s, np.concatenate(vectors, axis=1)).reshape(n, -1, 3), ends, axis=1)
    rots = np.concatenate([sim.body_rot, *(rot for _, rot, _ in refs)], axis=1)
    r = np.split(rotations_to_heading(c, s, rots), len(refs) + 1, axis=1)
    flat = [x.reshape(n, -1) for x in v]
    parts = [sim.body_pos[:, 0, 2:3], flat[0], r[0], flat[1], flat[2]]
    for k in range(len(refs)):
        parts += [flat[3 + 3 * k], flat[4 + 3 * k], r[1 + k], flat[5 + 3 * k]]
    if config.phase:
        parts.append(phase[:, None])
    return np.concatenate(parts, axis=1).astype(np.float32)
