"""The real-time character controller: goals in, a simulated humanoid walking there.

Each 30 Hz step the controller keeps the reference buffer (:mod:`~hsn_sim.controller.buffer`)
``lookahead`` seconds ahead of the playhead with the planner's plans (:mod:`~hsn_sim.controller.planner`:
towards the next goal of the queue, :mod:`~hsn_sim.controller.goals`, or into standing when none is
left), asks the policy for an action on the tracker's observation and advances the physics by one
control step through the tracking environment its policy was trained in
(:mod:`~hsn_sim.controller.tracker`), which reads the buffer through its one ``set_reference``. New
goals may arrive at any time (:meth:`Controller.set_goals`): the buffer is cut a few frames after the
playhead (the frames the policy already looks at stay) and replanned from there; so is it when the
character passes a goal without reaching it (the reference went through it, but recentring follows the
character's drift), ``missed_goal_seconds`` after the reference arrived there.
A fall is undone by the rewinder (:mod:`~hsn_sim.controller.rewinder`) when the controller has a
policy of its own; in training (:mod:`hsn_sim.controller.env`) the falls are what the policy learns
from. A fall kept is counted; with ``reset_on_fall`` the character is put back onto the reference.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hsn_sim.controller.buffer import ReferenceBuffer
from hsn_sim.controller.config import ControllerConfig
from hsn_sim.controller.goals import GoalQueue, scenario_goals, scenario_time_limit
from hsn_sim.controller.log import ControllerLog, fixed_mmap_threshold, loaded_objects_frozen
from hsn_sim.controller.planner import Planner
from hsn_sim.controller.rewinder import Rewinder
from hsn_sim.controller.run import run
from hsn_sim.controller.tracker import observed_frames, tracking_env
from hsn_sim.envs.track import CONTROL_HZ
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.motion import Motion, facing_directions
from hsn_sim.sim.model import load_humanoid


class Controller:
    """``policy``: the tracker (``act(obs)``, ``future_frames``, ``far_frames``), or None when the caller passes
    each step's action to :meth:`step` (training in the loop: Track-v1 in ``task``, or Track-v0; see
    :func:`~hsn_sim.controller.tracker.observed_frames`). ``start``: a Motion whose last two frames the
    reference starts from (default: standing at the origin, facing the first goal)."""

    def __init__(
        self,
        generator: HierarchicalGenerator,
        policy,
        goals=(),
        style=None,
        seed: int = 0,
        start: Motion | None = None,
        duration: float | None = None,
        config: ControllerConfig | None = None,
        future_frames: int | None = None,
        far_frames: tuple[int, ...] = (),
        goal_feed: Callable[[np.ndarray, float], np.ndarray] | None = None,
        task=None,
    ):
        fixed_mmap_threshold()
        loaded_objects_frozen()
        if duration is not None and not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration {duration} s: give a positive number of seconds")
        self.policy, self.seed, self.duration = policy, seed, duration
        self.config = cfg = config or ControllerConfig()
        self.future_frames, far_frames = observed_frames(policy, task, future_frames, far_frames)
        self.horizon = max((self.future_frames, *far_frames))  # the farthest reference frame the policy observes
        self.rewinding = policy is not None and cfg.rewind_seconds > 0
        self.rewinder = Rewinder(cfg.rewind_seconds, cfg.rewind_growth, cfg.rewind_tries, cfg.history_seconds)
        self.humanoid = load_humanoid()
        self.planner = Planner(generator, style, seed, self.humanoid)
        positions = start.positions[-2:] if start is not None else self.planner.start_pose(goals)
        fx, fy = facing_directions(positions[-1:])[0]
        self.queue = GoalQueue(positions[-1, 0, :2], goals, duration, float(np.arctan2(fy, fx)), goal_feed)
        self.buffer = ReferenceBuffer(positions, self.humanoid, cfg.refine_ik)
        self.log = ControllerLog()
        self.ended = "time_out"  # why the last run ended (see the summary)
        self.env = tracking_env(policy, self.buffer.clip, self.future_frames, far_frames, task)
        self.buffer.attach(self.env)
        self.frame = 0
        _ = generator.bank.entry_features, generator.bank.root_tracks  # built once, before planning is timed
        self._fill()
        self.obs, _ = self.env.reset(seed=seed, options={"clip": 0, "frame": 0})

    @classmethod
    def scenario(cls, generator: HierarchicalGenerator, policy, seed: int, **kwargs) -> Controller:
        """Random scenario ``seed`` (:func:`scenario_goals`) from standing, with its time limit as the duration."""
        start = Planner(generator, None, seed, load_humanoid()).start_pose(())[-1]  # as a controller without goals starts
        fx, fy = facing_directions(start[None])[0]
        goals = scenario_goals(start[0, :2], float(np.arctan2(fy, fx)), seed)
        return cls(generator, policy, goals=goals, seed=seed, duration=scenario_time_limit(start[0, :2], goals), **kwargs)

    # --- what the parts hold ---
    goals = property(lambda self: self.queue.points)
    reached = property(lambda self: self.queue.reached)
    planned_goals = property(lambda self: self.queue.planned)
    positions = property(lambda self: self.buffer.positions)
    clip = property(lambda self: self.buffer.clip)
    history = property(lambda self: self.rewinder.history)
    done = property(lambda self: self.queue.done)

    @property
    def settled_steps(self) -> int:
        """Steps of the log no rewind can take back any more."""
        return len(self.log.qpos) - len(self.rewinder)

    def reference_at(self, step: int) -> np.ndarray:
        """(bodies, 3) reference body positions the character tracked at log step ``step`` (a step more than a
        second older than the rewind history: its frames were dropped)."""
        return self.buffer.clip.body_pos[self.buffer.index(int(self.log.reference_frame[step]))]

    def pending_goals_at(self, step: int) -> list[np.ndarray]:
        """The goals not reached yet after log step ``step``."""
        return self.queue.pending_at((step + 1) / CONTROL_HZ)

    # --- goals ---
    def set_goals(self, goals) -> None:
        """Replace the goals that are not reached yet; the reference is replanned from just ahead of the playhead."""
        self.queue.replace_pending(self.env.data.qpos[:2].copy(), goals)
        self.rewinder.clear()  # the steps before are kept: a rewind would bring the old goals back
        self.replan()

    def add_goal(self, xy) -> None:
        pending = self.queue.pending()
        xy = np.asarray(xy, dtype=float)[None]
        self.set_goals(np.vstack([*pending, xy]) if pending else xy)

    def replan(self) -> None:
        """Cut the buffer a few frames after the playhead (the policy's frames stay); plan on from there."""
        self.queue.unplan_pending()
        self.planner.staged = None  # planned towards the old goals
        self.buffer.truncate(self.frame + self.horizon + self.config.keep_after_replan)
        self._fill()

    def _fill(self) -> None:
        need, urgent = self.frame + self.horizon + int(self.config.lookahead * CONTROL_HZ), self.frame + self.horizon + 2
        self.planner.fill(self.buffer, self.queue, need, self.config.hold_frames, self.log.plan_seconds, urgent)

    # --- rewinding ---
    def restore(self, steps_back: int) -> None:
        """Put the controller back exactly as it was ``steps_back`` steps ago (:meth:`Rewinder.restore`)."""
        self.rewinder.restore(self, steps_back)

    def reset_onto_reference(self) -> None:
        """Put the character onto the reference at the playhead (after a fall, or from the viewer)."""
        self.rewinder.clear()  # a rewind past a reset would undo it
        self.obs, _ = self.env.reset(options={"clip": 0, "frame": min(self.frame, len(self.buffer) - 2)})

    def _trim(self) -> None:
        """Drop the reference no rewind and no live display can return to (:meth:`ReferenceBuffer.drop_behind`)."""
        cut = self.buffer.drop_behind(self.rewinder.oldest_frame(self.frame) - self.rewinder.span)
        if cut:  # the environment's frame moved back with it
            self.frame -= cut
            self.rewinder.drop_front(cut)

    # --- stepping ---
    def step(self, action: np.ndarray | None = None) -> dict:
        """One 30 Hz step, with the policy's action or the given one; returns whether the character fell
        (a fall undone is reported as ``rewound`` instead), the tracking reward and the environment's info."""
        if self.queue.feed is not None:
            self.queue.keep_fed(self.buffer.positions[-1, 0, :2], self.add_goal)
        if self.rewinding:
            self.rewinder.capture(self)
        self._fill()
        if self.frame + self.horizon >= len(self.buffer):
            if self.queue.planned < len(self.queue):
                self.log.underruns += 1  # planning did not keep up
            self.buffer.hold(self.config.hold_frames)
        if action is None:
            if self.policy is None:
                raise ValueError("this controller has no policy: pass each step's action")
            action = self.policy.act(self.obs)
        self.obs, reward, terminated, _, info = self.env.step(action)
        self.frame = self.env.frame
        qpos = self.env.data.qpos.copy()
        shift = self.buffer.recentre(qpos, self.frame, self.config.recentre_rate, self.config.recentre_dead_zone)
        if self.rewinding:
            self.rewinder.history[-1].shift = shift
        self.log.record(qpos, self.frame + self.buffer.trimmed, info)
        fell = info.get("fell", False) or "physics_error" in info
        t = len(self.log.qpos) / CONTROL_HZ
        self.queue.measure(qpos[:2], t, self.config.goal_radius)
        if self.queue.missed(self.frame + self.buffer.trimmed, self.config.missed_goal_seconds * CONTROL_HZ):
            self.log.missed_goal_replans += 1  # the character drifted past it: the reference turns back to it
            self.replan()
        rewound = fell and self.rewinding and self.rewinder.undo_fall(self)
        kept = fell and not rewound
        if kept:
            self.log.falls += 1
            if self.config.reset_on_fall:
                self.reset_onto_reference()
        self._trim()
        return dict(fell=kept, rewound=rewound, terminated=terminated, time=t, reward=reward, info=info)

    def run(self, duration: float | None = None, **options) -> dict:
        """Step until the run ends (:func:`hsn_sim.controller.run.run`: its options); returns the summary."""
        return run(self, duration, **options)

    def summary(self, wall_seconds: float) -> dict:
        return self.log.summary(self.queue.report(), self.done, self.ended, wall_seconds)
