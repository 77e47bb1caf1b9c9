"""The planner: what the reference does next, appended to the buffer.

While goals are left to plan, the hierarchical generator plans from the buffer's end (its last two
frames; from rest, its last pose) towards the next goal, and the plan is appended (its first frame
is the state it started from, so it is dropped); a goal farther than ``PLAN_REACH`` is planned
towards in legs of that length, so that no plan takes longer than a few windows' worth of
generation and IK. Once no goal is left to plan (after the last goal), the plan stops: the
interpolator makes the transition from the walk into the standing pose (how the people of the
imported data stand, :func:`data_standing_pose`; with no data, the model's ``stand`` keyframe),
turned the way the walk faces and put where a steady stop from the walk's speed ends, and the pose
is then held. A character without goals (before the first) stands. A new goal starts walking from
standing (the generator's start from one pose). The walks of the memory bank are all in stride, so
a plan from rest is played sped up from ``RAMP_FLOOR`` of its speed over its first ``RAMP_FRAMES``
frames, and the plan into the stop slowed down the same way (:func:`eased`). A call does one piece of
work unless the buffer would run out before the next: a leg is generated in one call (:class:`Staged`)
and retargeted onto the buffer in the next, and the stop is planned in a later call than the last
leg, so that a step waits for about half a leg's planning at most.
"""

from __future__ import annotations

import functools
import time

import mujoco
import numpy as np

from hsn_sim.controller.buffer import ReferenceBuffer, Staged
from hsn_sim.controller.goals import GoalQueue
from hsn_sim.data.dataset import Dataset
from hsn_sim.envs.track import CONTROL_HZ
from hsn_sim.generator.footlock import lock_feet
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.motion import Motion, facing_directions, rotation_z
from hsn_sim.rl.libraries import standing_frames
from hsn_sim.sim.model import Humanoid

PLAN_REACH = 6.0  # m: a farther goal is planned towards in legs of this length (bounds a plan's latency)
RAMP_FRAMES = 30  # frames over which a start from rest speeds up, and a stop slows down (real gait takes ~2 steps)
RAMP_FLOOR = 0.2  # playback speed a start's ramp begins at and a stop's ends at


def ramp_phases(frames: int, ramp: int = RAMP_FRAMES, floor: float = RAMP_FLOOR) -> np.ndarray:
    """Where each output frame samples a motion of ``frames`` frames (fractional frame indices) when its
    playback speeds up linearly from ``floor`` to full speed over ``ramp`` output frames: the motion is
    played whole, its first ``ramp`` output frames slowed (scaled so that the ramp ends on a whole frame)."""
    speeds = floor + (1.0 - floor) * np.arange(ramp) / ramp
    slowed = np.concatenate([[0.0], np.cumsum(speeds)])
    covered = min(max(round(slowed[-1]), 1), frames - 1)
    slowed *= covered / slowed[-1]
    return np.concatenate([slowed, np.arange(covered + 1, frames, dtype=float)])


def resampled(positions: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """Frames of ``positions`` at fractional frame indices (linear between neighbours)."""
    low = np.minimum(np.floor(phases).astype(int), len(positions) - 2)
    w = (phases - low)[:, None, None]
    return (1.0 - w) * positions[low] + w * positions[low + 1]


def eased(positions: np.ndarray, start: bool, stop: bool) -> np.ndarray:
    """The motion with its start sped up from rest and/or its end slowed towards rest (:func:`ramp_phases`)."""
    if start:
        positions = resampled(positions, ramp_phases(len(positions)))
    if stop:
        positions = resampled(positions[::-1], ramp_phases(len(positions)))[::-1]
    return positions


def at_origin(pose: np.ndarray) -> np.ndarray:
    """A (21, 3) pose turned to face +X with its pelvis over the origin (its height kept)."""
    fx, fy = facing_directions(pose[None])[0]
    pose = pose @ rotation_z(-float(np.arctan2(fy, fx))).T
    pose[:, :2] -= pose[0, :2]
    return pose


def standing_pose(humanoid: Humanoid) -> np.ndarray:
    """(21, 3) joint positions of the model's ``stand`` keyframe: at the origin, facing +X, feet on the floor."""
    data = mujoco.MjData(humanoid.model)
    data.qpos[:] = humanoid.model.key("stand").qpos
    mujoco.mj_kinematics(humanoid.model, data)
    return at_origin(data.xpos[humanoid.body_ids].copy())


@functools.lru_cache(maxsize=4)
def data_standing_pose(dataset: Dataset, split: str = "train") -> np.ndarray | None:
    """(21, 3) how the people of ``dataset`` stand: of its ``split`` clips' first and last frames that
    stand still (:func:`hsn_sim.rl.libraries.standing_frames`), the one nearest their mean, at the origin
    facing +X; None without any. A tracker stands in such frames (87 % of D_R's over 20 s) but not in the
    model's straight-legged keyframe, which no capture holds (1 %)."""
    poses = []
    for i, clip in enumerate(dataset.clips):
        if clip.split != split or clip.frames < 6:
            continue
        ends = dataset.frames(i, np.r_[0:6, clip.frames - 6 : clip.frames])  # the first and the last six
        for f in standing_frames(ends[:, 0], clip.fps):
            poses.append(at_origin(ends[0] if f == 0 else ends[-1]))
    if not poses:
        return None
    poses = np.array(poses)
    pose = poses[int(np.argmin(np.linalg.norm(poses - poses.mean(0), axis=(1, 2))))]
    pose.flags.writeable = False  # cached: shared by every planner of the dataset
    return pose


def placed(pose: np.ndarray, xy: np.ndarray, heading: float) -> np.ndarray:
    """A pose made by :func:`standing_pose`, turned to ``heading`` (radians) with its pelvis over ``xy``."""
    out = pose @ rotation_z(heading).T
    out[:, :2] += xy
    return out


class Planner:
    def __init__(self, generator: HierarchicalGenerator, style, seed: int, humanoid: Humanoid):
        self.generator = generator
        self.style = style
        self.rng = np.random.default_rng(seed)
        self.staged: Staged | None = None  # the leg the next call puts on the buffer
        from_data = data_standing_pose(generator.bank.dataset)
        self.standing = standing_pose(humanoid) if from_data is None else from_data

    def start_pose(self, goals) -> np.ndarray:
        """(2, 21, 3): standing at the origin, facing the first of ``goals`` (without one: +X)."""
        heading, first = 0.0, np.asarray(goals, dtype=float).reshape(-1, 2)[:1]
        if len(first) and np.all(np.isfinite(first)) and np.linalg.norm(first) > 1e-6:
            heading = float(np.arctan2(first[0, 1], first[0, 0]))
        return np.repeat(placed(self.standing, np.zeros(2), heading)[None], 2, axis=0)

    def fill(
        self, buffer: ReferenceBuffer, goals: GoalQueue, need: int, hold_frames: int, plan_seconds: list, urgent: int = 0
    ) -> None:
        """Plan until the buffer holds ``need`` frames, one piece per call (a step waits for one piece only)
        unless the buffer holds fewer than ``urgent`` frames; appends to ``plan_seconds`` how long the call
        planned. A piece is the staged leg put on the buffer (its IK), a leg towards the next goal to plan
        generated and staged, or, once every goal is planned and the buffer does not end at rest, the stop
        (:meth:`stop`) and ``hold_frames`` of standing."""
        began, planned = time.perf_counter(), False
        while len(buffer) < (urgent if planned else need):
            staged, self.staged = self.staged, None
            frames = None if staged is None else staged.onto(buffer)
            if frames is not None:
                buffer.append(frames)
                if staged.goal is not None:
                    goals.arrival[staged.goal] = buffer.trimmed + len(buffer) - 1
                    goals.planned += 1
            elif goals.planned < len(goals):
                self._leg(buffer, goals)
            elif not buffer.at_rest:
                buffer.append(self.stop(buffer.positions[-2:]))
                buffer.hold(hold_frames)
            else:
                break
            planned = True
        if planned:
            plan_seconds.append(time.perf_counter() - began)

    def _leg(self, buffer: ReferenceBuffer, goals: GoalQueue) -> None:
        """Plan towards the next goal to plan (at most ``PLAN_REACH`` of the way) and stage the plan."""
        goal = goals.points[goals.planned]
        here = buffer.positions[-1, 0, :2]
        length = float(np.linalg.norm(goal - here))
        last_leg = length <= PLAN_REACH
        plan = self.generator.generate(
            start=buffer.positions[-1] if buffer.at_rest else Motion(buffer.positions[-2:], CONTROL_HZ),
            goals=[goal if last_leg else here + (goal - here) * (PLAN_REACH / length)],
            style=self.style,
            seed=int(self.rng.integers(2**31)),
        )
        positions = eased(plan.positions, start=buffer.at_rest, stop=last_leg and goals.planned + 1 == len(goals))
        self.staged = Staged(  # its first frame is the state it started from
            positions[1:], buffer.positions[-1].copy(), buffer.trimmed + len(buffer), goals.planned if last_leg else None
        )

    def stop(self, before: np.ndarray) -> np.ndarray:
        """The frames from the motion ending in ``before`` (its last two frames) into standing: the
        interpolator's transition, planted feet held, then the standing pose itself. The pose faces the
        way the motion ends facing, its pelvis a steady stop's distance on along the pelvis's path (half
        the speed times the transition's span)."""
        velocity = (before[-1, 0, :2] - before[-2, 0, :2]) * CONTROL_HZ
        span = (self.generator.interp.frames - 1) / CONTROL_HZ  # a transition's N frames span N - 1 intervals
        fx, fy = facing_directions(before[-1:])[0]
        pose = placed(self.standing, before[-1, 0, :2] + 0.5 * velocity * span, float(np.arctan2(fy, fx)))
        inner = self.generator.interp.transition(before, np.repeat(pose[None], 2, axis=0))
        frames = np.concatenate([before[-1:], inner, pose[None]])
        if self.generator.foot_locking:
            editable = np.r_[False, np.ones(len(inner), bool), False]
            frames = lock_feet(frames, editable)
        return frames[1:]
