"""The reference buffer: the kinematic reference the character tracks, as world joint positions and as
the retargeted clip the tracking environment reads, kept a few seconds ahead of the playhead.

Plans are appended (IK over the new frames with the last two buffered ones as context, the old
frames' solution kept); a goal change cuts the buffer just ahead of the playhead; what lies more than
a second behind the oldest step a rewind may return to is dropped from the front (:meth:`drop_front`),
so memory stays flat however long a run lasts. Frames are counted from the run's first frame
(``trimmed`` of them dropped so far).

The environment gets every new version of the clip through one method, ``set_reference(clip,
dropped)`` (:class:`ReferenceTarget`), also after the frames ahead were moved in place; the buffer
never writes into the environment's library. Track-v0 (:class:`hsn_sim.envs.track.TrackingEnv`) and
Track-v1 (:class:`hsn_sim.envs.tracking.TrackingEnv`) have that method.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hsn_sim.envs.library import CLIP_FIELDS, Clip, make_clip
from hsn_sim.envs.track import CONTROL_HZ
from hsn_sim.motion import Motion
from hsn_sim.sim.ik import Retargeter
from hsn_sim.sim.model import Humanoid
from hsn_sim.sim.reference import ReferenceTrajectory

IK_CONTEXT = 2  # buffered frames the IK of appended frames starts from
TRIM_FRAMES = 900  # frames are dropped from the front 30 s at a time (one copy per 30 s)


class ReferenceTarget(Protocol):
    def set_reference(self, clip: Clip, dropped: int = 0) -> None:
        """Track ``clip`` from now on; ``dropped`` frames were cut from its front since the last call (the
        frame tracked moves back by as many)."""


class ReferenceBuffer:
    def __init__(self, start: np.ndarray, humanoid: Humanoid, refine_ik: bool = False):
        self.humanoid = humanoid
        self.retargeter = Retargeter(humanoid)
        self.refine_ik = refine_ik
        self.positions = np.array(start[-2:], dtype=float)  # (T, 21, 3) world joint positions
        self.trimmed = 0  # frames dropped from the front
        self.clip = self._make_clip(self.positions)
        self.target: ReferenceTarget | None = None

    def attach(self, target: ReferenceTarget) -> None:
        """The environment that tracks this buffer from now on."""
        self.target = target
        target.set_reference(self.clip)

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def at_rest(self) -> bool:
        """Whether the buffer ends holding a pose (its last two frames equal): a plan then starts from rest."""
        return bool(np.array_equal(self.positions[-1], self.positions[-2]))

    def _make_clip(self, positions: np.ndarray, previous: np.ndarray | None = None) -> Clip:
        motion = Motion(positions, CONTROL_HZ)
        ref = ReferenceTrajectory.from_motion(motion, self.retargeter, refine=self.refine_ik, previous=previous)
        return make_clip(ref, "controller", self.humanoid)

    def _set_clip(self, clip: Clip, dropped: int = 0) -> None:
        self.clip = clip
        if self.target is not None:
            self.target.set_reference(clip, dropped)

    def append(self, new_positions: np.ndarray) -> None:
        """Extend the reference: IK over the last two buffered frames and the new ones, keeping the old frames' solution
        (and continuing from the solution before them)."""
        old = self.clip
        previous = old.qpos[-IK_CONTEXT - 1] if len(old) > IK_CONTEXT else None
        ext = self._make_clip(np.concatenate([self.positions[-IK_CONTEXT:], new_positions]), previous)
        self.positions = np.concatenate([self.positions, new_positions])
        fields = {f: np.concatenate([getattr(old, f), getattr(ext, f)[IK_CONTEXT:]]) for f in CLIP_FIELDS}
        self._set_clip(Clip(name=old.name, **fields, fps=old.fps))

    def hold(self, frames: int) -> None:
        """The last pose, held ``frames`` more frames: its retargeted frame repeated, at rest (no IK to run)."""
        c = self.clip
        held = {f: np.repeat(getattr(c, f)[-1:], frames, axis=0) for f in CLIP_FIELDS}
        for f in ("qvel", "body_vel", "com_vel"):
            held[f][:] = 0.0
        self.positions = np.concatenate([self.positions, np.repeat(self.positions[-1:], frames, axis=0)])
        fields = {f: np.concatenate([getattr(c, f), held[f]]) for f in CLIP_FIELDS}
        self._set_clip(Clip(name=c.name, **fields, fps=c.fps))

    def truncate(self, keep_until: int) -> None:
        """Keep the frames before ``keep_until`` (at least two)."""
        keep_until = max(keep_until, 2)
        self.positions = self.positions[:keep_until]
        c = self.clip
        self._set_clip(Clip(name=c.name, **{f: getattr(c, f)[:keep_until] for f in CLIP_FIELDS}, fps=c.fps))

    def drop_front(self, cut: int) -> None:
        """Drop the first ``cut`` frames (copies: a view would keep the whole old array alive)."""
        self.positions = self.positions[cut:].copy()
        c = self.clip
        self.trimmed += cut
        self._set_clip(Clip(name=c.name, **{f: getattr(c, f)[cut:].copy() for f in CLIP_FIELDS}, fps=c.fps), dropped=cut)

    def drop_behind(self, oldest: int) -> int:
        """Drop the frames more than a second before frame ``oldest`` (the oldest a rewind or a live display
        behind the simulation may return to), once there are TRIM_FRAMES of them; returns how many."""
        cut = oldest - CONTROL_HZ
        if cut < TRIM_FRAMES:
            return 0
        self.drop_front(cut)
        return cut

    def shift_from(self, first: int, sx: float, sy: float) -> None:
        """Move the frames from ``first`` on horizontally (the arrays in place, handed over again)."""
        ahead = slice(first, None)
        # one scalar per axis: numpy adds a length-2 vector over a strided last axis several times slower
        for axis, shift in ((0, sx), (1, sy)):
            self.clip.qpos[ahead, axis] += shift
            self.clip.body_pos[ahead, :, axis] += shift
            self.positions[ahead, :, axis] += shift
        self._set_clip(self.clip)

    def recentre(self, qpos: np.ndarray, frame: int, rate: float, dead_zone: float) -> tuple[int, float, float] | None:
        """Carry the reference ahead of ``frame`` towards the character's horizontal position, so that a
        drifting character is not pulled back by targets it has fallen behind (the goals stay where they are:
        the next plan starts from the moved reference): ``rate`` of the drift beyond ``dead_zone`` (m).
        Returns the shift made, if any."""
        drift = qpos[:2] - self.clip.qpos[frame, :2]
        size = np.linalg.norm(drift)
        if size <= dead_zone:
            return None
        sx, sy = rate * drift * (1.0 - dead_zone / size)
        self.shift_from(frame + 1, float(sx), float(sy))
        return frame + 1, float(sx), float(sy)

    def index(self, frame: int) -> int:
        """Where frame ``frame`` (counted from the run's first) lies in the buffer; past the end, its last frame."""
        k = frame - self.trimmed
        if k < 0:
            raise ValueError(f"frame {frame} was dropped from the buffer (it keeps what a display still shows)")
        return min(k, len(self.positions) - 1)


@dataclass(frozen=True)
class Staged:
    """A leg generated but not yet on the buffer: its frames (the first after the buffer's end on), the
    buffer's last frame they were planned from and its frame count then (counted from the run's first),
    and the goal it arrives at (None: a leg towards it)."""

    positions: np.ndarray
    planned_from: np.ndarray
    buffer_end: int
    goal: int | None

    def onto(self, buffer: ReferenceBuffer) -> np.ndarray | None:
        """Its frames carried along with the buffer's recentring since, or None when the buffer's end changed
        otherwise (cut or held: the leg no longer follows on)."""
        if buffer.trimmed + len(buffer) != self.buffer_end:
            return None
        shift = buffer.positions[-1] - self.planned_from
        if not np.allclose(shift, shift[0], atol=1e-9) or abs(shift[0, 2]) > 1e-9:
            return None
        return self.positions + shift[0]
