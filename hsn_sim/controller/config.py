"""The controller's settings, and the policy that needs no training."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ControllerConfig:
    lookahead: float = 2.0  # s of reference kept ahead of the playhead
    goal_radius: float = 0.5  # m: a goal counts as reached when the pelvis passes this close
    missed_goal_seconds: float = 1.0  # s after the reference arrived at a goal not reached: planned again (inf: never)
    reset_on_fall: bool = False
    keep_after_replan: int = 3  # frames after the playhead kept when goals change
    hold_frames: int = 45  # frames of standing appended after the stop, and whenever the reference runs out
    recentre_rate: float = 0.1  # share of the pelvis's horizontal drift from the reference taken out per step
    recentre_dead_zone: float = 0.05  # m of drift left alone
    refine_ik: bool = False  # mink refinement of limit-clipped frames: 1.7 vs 2.7 mm mean residual, but ~5x slower
    rewind_seconds: float = 1.5  # how far a fall rewinds the simulation before replanning (0: falls are not undone)
    rewind_growth: float = 0.5  # s further back for each retry of the same fall
    rewind_tries: int = 4  # rewinds of one fall before it is kept

    @property
    def history_seconds(self) -> float:
        """How far back the controller can rewind: how far behind the simulation a live display must be."""
        return self.rewind_seconds + (self.rewind_tries - 1) * self.rewind_growth if self.rewind_seconds > 0 else 0.0


class ZeroPolicy:
    """Zero actions: the PD servos follow the reference as it is (a baseline and for tests)."""

    future_frames = 2
    far_frames = ()
    task = None  # tracks in Track-v0's environment

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.zeros(35, dtype=np.float32)
