"""The rewinder: a snapshot of the controller at every step of the last ``history_seconds``, and the
way back to any of them.

A fall (a body other than the feet touching the ground) is undone: the controller rewinds
``rewind_seconds`` (1.5 s), cuts the reference there as for a goal change and replans with another
seed; a fall that comes back within a second is a retry of the same one, rewound 0.5 s further each
time, and after ``rewind_tries`` (4) it is kept; so is a fall after the last goal (a replan would
stand the same way again). A snapshot holds the environment's state with MuJoCo's warning counters
(:meth:`hsn_sim.envs.track.TrackingEnv.save_state`: else every later step would report the warning of
the step undone again), the observation, the goals, the planner's random state and staged leg, and the log's
lengths. The reference buffer is not copied: frames appended later are cut off, and the recentring
of the frames ahead is undone.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from hsn_sim.controller.buffer import Staged
from hsn_sim.envs.track import CONTROL_HZ
from hsn_sim.envs.tracking.state import EnvState

SAME_FALL_SECONDS = 1.0  # a fall this soon after the last one (or before it) is a retry of that one


@dataclass
class Snapshot:
    """The controller at the start of a step."""

    env: EnvState
    obs: np.ndarray
    buffer_frames: int
    goals: tuple[list, list, int]  # GoalQueue.state()
    rng: dict
    staged: Staged | None  # the planner's leg generated but not yet on the buffer
    logged: tuple[int, int, int, int, int]  # ControllerLog.lengths()
    shift: tuple[int, float, float] | None = None  # the recentring this step made: first frame, dx, dy


class Rewinder:
    def __init__(self, rewind_seconds: float, rewind_growth: float, rewind_tries: int, history_seconds: float):
        self.rewind_seconds, self.rewind_growth, self.rewind_tries = rewind_seconds, rewind_growth, rewind_tries
        self.history: deque[Snapshot] = deque(maxlen=int(round(history_seconds * CONTROL_HZ)))
        self._last_fall: int | None = None  # log length at the last fall, for telling a retry from a new fall
        self._fall_retries = 0

    def __len__(self) -> int:
        return len(self.history)

    @property
    def span(self) -> int:
        """The most steps it keeps."""
        return self.history.maxlen or 0

    def capture(self, c) -> None:
        """A snapshot of controller ``c`` at the start of its step."""
        self.history.append(
            Snapshot(
                env=c.env.save_state(),
                obs=c.obs,  # replaced, never changed in place
                buffer_frames=len(c.buffer),
                goals=c.queue.state(),
                rng=c.planner.rng.bit_generator.state,
                staged=c.planner.staged,  # frozen: kept by reference
                logged=c.log.lengths(),
            )
        )

    def restore(self, c, steps_back: int) -> None:
        """Put controller ``c`` back exactly as it was ``steps_back`` steps ago (at most ``len(self)``; the
        log drops those steps, the planning latencies stay)."""
        if not 1 <= steps_back <= len(self.history):
            raise ValueError(f"can rewind 1 to {len(self.history)} steps, not {steps_back}")
        undone = [self.history.pop() for _ in range(steps_back)]  # newest first
        snap = undone[-1]
        c.env.restore_state(snap.env)
        c.buffer.truncate(snap.buffer_frames)
        for s in undone:
            if s.shift is not None:
                first, sx, sy = s.shift
                c.buffer.shift_from(first, -sx, -sy)
        c.frame, c.obs = snap.env.frame, snap.obs
        c.queue.restore(snap.goals)
        c.planner.rng.bit_generator.state = snap.rng
        c.planner.staged = snap.staged
        c.log.cut(snap.logged)

    def steps_for_fall(self, logged: int) -> int:
        """How many steps to rewind for a fall at log length ``logged``; 0: keep it (this fall has had its
        tries, or every goal was reached by then)."""
        same = self._last_fall is not None and logged < self._last_fall + SAME_FALL_SECONDS * CONTROL_HZ
        self._fall_retries = self._fall_retries + 1 if same else 0
        self._last_fall = max(logged, self._last_fall) if same else logged
        seconds = self.rewind_seconds + self._fall_retries * self.rewind_growth
        back = min(int(round(seconds * CONTROL_HZ)), len(self.history))
        if self._fall_retries >= self.rewind_tries or back == 0:
            return 0
        if all(t is not None for t in self.history[-back].goals[0]):
            return 0  # every goal reached by then: the replan would stand the same way again
        return back

    def undo_fall(self, c) -> bool:
        """Rewind controller ``c`` past the fall it just made and replan with another seed; False when the
        fall is to be kept."""
        back = self.steps_for_fall(len(c.log.qpos))
        if not back:
            return False
        c.restore(back)
        c.log.rewinds += 1
        c.planner.rng = np.random.default_rng([c.seed, c.log.rewinds])  # another plan than the one that fell
        c.replan()
        return True

    def oldest_frame(self, now: int) -> int:
        """The oldest reference frame a rewind may return to (``now`` with an empty history)."""
        return min([s.env.frame for s in self.history] + [now])

    def drop_front(self, cut: int) -> None:
        """The reference buffer dropped ``cut`` frames from its front: the snapshots count from there."""
        for s in self.history:
            s.env = replace(s.env, frame=s.env.frame - cut)
            s.buffer_frames -= cut
            if s.shift is not None:
                s.shift = (s.shift[0] - cut, *s.shift[1:])

    def clear(self) -> None:
        self.history.clear()
