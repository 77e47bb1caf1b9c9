"""References made for tracking: a pose held still (standing), the packaged clips that need no
download, and the checks a reference must pass before training on it."""

from __future__ import annotations

import functools

import numpy as np

from hsn_sim.envs.library import Clip, MotionLibrary, make_clip
from hsn_sim.sim.model import load_humanoid
from hsn_sim.sim.reference import ReferenceTrajectory


def held(qpos: np.ndarray, seconds: float, fps: float = 30.0, name: str = "standing") -> Clip:
    """One pose (nq,) held still for ``seconds``: velocities zero."""
    frames = max(int(round(seconds * fps)), 2)
    qpos = np.repeat(np.asarray(qpos, dtype=np.float64)[None], frames, axis=0)
    ref = ReferenceTrajectory.from_qpos(qpos, fps, np.ones((frames, 4), bool), np.zeros((frames, 21)), {"source": name})
    return make_clip(ref, name)


def standing_pose() -> np.ndarray:
    """The model's standing keyframe."""
    return load_humanoid().model.key("stand").qpos.copy()


@functools.cache
def packaged_library(seconds: float = 10.0) -> MotionLibrary:
    """Track-v0's packaged clips (:meth:`MotionLibrary.packaged`: the ``pybullet`` package's DeepMimic
    walk and run, straight and curved) and the standing keyframe held ``seconds``: trackable right
    after the install."""
    clips = MotionLibrary.packaged().clips
    return MotionLibrary([*clips, held(standing_pose(), seconds)])


VELOCITY_MISMATCH = 0.5  # m/s, mean: real clips reach 0.45 where fast rotations curve the finite differences


def check_reference(clip: Clip, max_velocity_jump: float, fps: float = 30.0) -> list[str]:
    """Problems of a reference: body velocities that are not the finite differences of its body
    positions (beyond ``VELOCITY_MISMATCH`` on average: velocities from another source, frame rate or
    frame), and a frame-to-frame body velocity change beyond ``max_velocity_jump`` (m/s; see
    :func:`velocity_jump_percentile`: a join between clips that jumps)."""
    problems = []
    if len(clip) >= 3:
        central = (clip.body_pos[2:] - clip.body_pos[:-2]) * (fps / 2.0)
        mismatch = np.linalg.norm(central - clip.body_vel[1:-1], axis=-1).mean()
        if mismatch > VELOCITY_MISMATCH:
            problems.append(f"{clip.name}: body velocities differ from the positions' finite differences by {mismatch:.3f} m/s")
    if len(clip) >= 2:
        jump = np.linalg.norm(np.diff(clip.body_vel, axis=0), axis=-1).max(axis=1)
        t = int(np.argmax(jump))
        if jump[t] > max_velocity_jump:
            problems.append(
                f"{clip.name}: frame {t + 1} changes a body's velocity by {jump[t]:.2f} m/s (limit {max_velocity_jump:.2f})"
            )
    return problems


def velocity_jump_percentile(clips: list[Clip], q: float = 99.0) -> float:
    """The ``q``th percentile over clips of each clip's largest frame-to-frame body velocity change
    (m/s): a generated sequence whose largest change exceeds it jumps more than 99 % of real clips."""
    jumps = [np.linalg.norm(np.diff(c.body_vel, axis=0), axis=-1).max() for c in clips if len(c) >= 2]
    return float(np.percentile(jumps, q))
