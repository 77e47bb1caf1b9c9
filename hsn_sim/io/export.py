"""Writing canonical Motions as BVH, so animators can open results in Blender.

Joint centres fix every bone's direction but not its twist; the rotations written take the
twist that turns each bone least relative to its parent (the pelvis and chest, with three
children each, get their full orientation). Reading the file back with the ``hsn_sim`` joint map
gives the same joint positions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsn_sim.io.bvh import write_bvh
from hsn_sim.motion import Motion
from hsn_sim.retarget import frame_body_rotations
from hsn_sim.skeleton import Skeleton

# Z-up (project) from Y-up (BVH): v_z = Y_TO_Z @ v_y, the rotation used by retarget.to_z_up.
Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) smallest rotations taking unit vectors a to b (T, 3); a half turn about a perpendicular axis when opposite."""
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    s = np.linalg.norm(v, axis=-1)
    axis = np.where(s[:, None] > 1e-9, v / np.maximum(s, 1e-12)[:, None], _perpendicular(a))
    angle = np.arctan2(s, c)
    K = np.zeros(a.shape[:-1] + (3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K -= np.swapaxes(K, 1, 2)
    sin, cos = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + sin * K + (1 - cos) * (K @ K)


def _perpendicular(a: np.ndarray) -> np.ndarray:
    helper = np.where(np.abs(a[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    p = np.cross(a, helper)
    return p / np.linalg.norm(p, axis=-1, keepdims=True)


def body_rotations(positions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """(T, J, 3, 3) world rotations of the canonical bodies that reproduce ``positions`` from the rest offsets."""
    T, J = positions.shape[:2]
    rot = np.empty((T, J, 3, 3))
    frames = frame_body_rotations(positions, skeleton, canonical_pose=True)
    for j in range(J):
        if j in frames:
            rot[:, j] = frames[j]
            continue
        kids = skeleton.children[j]
        base = rot[:, skeleton.parents[j]] if skeleton.parents[j] >= 0 else np.broadcast_to(np.eye(3), (T, 3, 3))
        if not kids:
            rot[:, j] = base
            continue
        (c,) = kids  # only the pelvis and the chest have several children
        rest = base @ (skeleton.offsets[c] / np.linalg.norm(skeleton.offsets[c]))
        now = positions[:, c] - positions[:, j]
        now /= np.linalg.norm(now, axis=-1, keepdims=True)
        rot[:, j] = _min_rotation(rest, now) @ base
    return rot


def write_motion_bvh(motion: Motion, path: str | Path) -> Path:
    """Write a Motion as a Y-up BVH in metres on the canonical skeleton."""
    sk = motion.skeleton
    world = body_rotations(motion.positions, sk)
    local = world.copy()
    for j in range(1, sk.num_joints):
        local[:, j] = np.swapaxes(world[:, sk.parents[j]], 1, 2) @ world[:, j]
    to_y = Y_TO_Z.T
    local_y = to_y @ local @ Y_TO_Z
    offsets_y = sk.offsets @ to_y.T
    offsets_y[0] = 0.0  # the root's place is in its position channels
    root_y = motion.root_positions @ to_y.T
    write_bvh(path, list(sk.names), sk.parents, offsets_y, root_y, local_y, motion.fps)
    return Path(path)
