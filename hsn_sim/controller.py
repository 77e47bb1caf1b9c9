"""The real-time character controller: goals in, a simulated humanoid walking there.

Each 30 Hz step the controller

1. keeps a kinematic reference buffer ahead of the playhead: when less than ``lookahead`` seconds
   of reference are left and goals remain, the hierarchical generator plans towards the next goal
   from the reference's current state (its last two frames), the plan is retargeted onto the
   humanoid by IK and appended (its first frame is the state it started from, so it is dropped);
   a goal farther than ``PLAN_REACH`` is planned towards in legs of that length, so that no plan
   takes longer than a few windows' worth of generation and IK;
2. builds the tracker's observation from the simulation and the buffer, asks the policy for an
   action and advances the physics by one control step (8 steps of 1/240 s) through
   :class:`hsn_sim.envs.track.TrackingEnv`.

New goals may arrive at any time (:meth:`Controller.set_goals`, :meth:`Controller.add_goal`): the
buffer is cut a few frames after the playhead (the frames the policy already looks at stay) and
replanned from there, so the reference stays continuous. When the reference has reached the last
goal it holds its final pose. A fall (a body other than the feet touching the ground) is counted;
with ``reset_on_fall`` the character is put back onto the reference and continues.

A goal farther than ``MAX_GOAL_DISTANCE`` from the previous one, or a goal list whose path cannot
be walked within the duration at ``REACH_SPEED``, is refused up front.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hsn_sim.envs.library import CLIP_FIELDS, Clip, MotionLibrary, make_clip
from hsn_sim.envs.track import CONTROL_HZ, TrackingEnv
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.motion import Motion, facing_directions
from hsn_sim.sim.ik import Retargeter
from hsn_sim.sim.model import load_humanoid
from hsn_sim.sim.reference import ReferenceTrajectory

MAX_GOAL_DISTANCE = 50.0  # m
PLAN_REACH = 6.0  # m: a farther goal is planned towards in legs of this length (bounds a plan's latency)
REACH_SPEED = 1.5  # m/s: a brisk walk, the pace a goal list must be reachable at within the duration


@dataclass
class ControllerConfig:
    lookahead: float = 2.0  # s of reference kept ahead of the playhead
    goal_radius: float = 0.5  # m: a goal counts as reached when the pelvis passes this close
    reset_on_fall: bool = False
    keep_after_replan: int = 3  # frames after the playhead kept when goals change
    hold_frames: int = 45  # frames of the final pose appended once the last goal is planned
    recentre_rate: float = 0.1  # share of the pelvis's horizontal drift from the reference taken out per step
    recentre_dead_zone: float = 0.05  # m of drift left alone
    refine_ik: bool = False  # mink refinement of limit-clipped frames: 1.7 vs 2.7 mm mean residual, but ~5x slower


@dataclass
class ControllerLog:
    qpos: list = field(default_factory=list)
    reference_frame: list = field(default_factory=list)
    body_error: list = field(default_factory=list)
    plan_seconds: list = field(default_factory=list)
    falls: int = 0
    underruns: int = 0
    physics_errors: list = field(default_factory=list)


def check_goal_list(start_xy: np.ndarray, goals: np.ndarray, duration: float | None) -> np.ndarray:
    goals = np.asarray(goals, dtype=float).reshape(-1, 2)
    bad = ~np.isfinite(goals).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"goal {k} is not finite: {goals[k].tolist()}")
    legs = np.linalg.norm(np.diff(np.vstack([start_xy, goals]), axis=0), axis=1)
    far = np.flatnonzero(legs > MAX_GOAL_DISTANCE)
    if len(far):
        k = int(far[0])
        raise ValueError(
            f"goal {k} {goals[k].tolist()} is {legs[k]:.1f} m from the previous point; the limit is {MAX_GOAL_DISTANCE:g} m"
        )
    if duration is not None and legs.sum() > REACH_SPEED * duration:
        raise ValueError(
            f"the goals' path is {legs.sum():.1f} m long: out of reach within {duration:g} s at {REACH_SPEED:g} m/s; "
            "give a longer duration or nearer goals"
        )
    return goals


class ZeroPolicy:
    """Zero actions: the PD servos follow the reference as it is (a baseline and for tests)."""

    future_frames = 2
    far_frames = ()

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.zeros(35, dtype=np.float32)


def scenario_goals(start_xy: np.ndarray, heading: float, seed: int) -> np.ndarray:
    """The goals of random scenario ``seed``: 3-5 goals, each 2-6 m from the previous one, turning by at
    most 90 degrees, from the start's position and heading (radians)."""
    rng = np.random.default_rng(seed)
    goals, here = [], np.asarray(start_xy, dtype=float)
    for _ in range(int(rng.integers(3, 6))):
        heading += rng.uniform(-np.pi / 2, np.pi / 2)
        here = here + rng.uniform(2.0, 6.0) * np.array([np.cos(heading), np.sin(heading)])
        goals.append(here)
    return np.array(goals)


def scenario_time_limit(start_xy: np.ndarray, goals: np.ndarray) -> float:
    """Twice the path length at 1 m/s plus 5 s."""
    path = np.linalg.norm(np.diff(np.vstack([start_xy, goals]), axis=0), axis=1).sum()
    return float(2.0 * path + 5.0)


class Controller:
    """``policy``: the tracker (``act(obs)``, ``future_frames`` and ``far_frames``), or None when the caller
    passes each step's action to :meth:`step` (training in the controller's loop, :mod:`hsn_sim.envs.control`)."""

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
    ):
        self.generator = generator
        self.policy = policy
        self.future_frames = policy.future_frames if policy is not None else (future_frames or 2)
        far_frames = tuple(policy.far_frames) if policy is not None else tuple(far_frames)
        self.horizon = max((self.future_frames, *far_frames))  # the farthest reference frame the policy observes
        self.style = style
        self.config = config or ControllerConfig()
        self.rng = np.random.default_rng(seed)
        self.humanoid = load_humanoid()
        self.retargeter = Retargeter(self.humanoid)
        if start is None:  # the first frames of a random walking window of the bank
            walks = [i for i in range(len(generator.bank)) if (generator.bank.label(i, "content") or "").endswith("_walk")]
            pick = walks[int(self.rng.integers(len(walks)))] if walks else int(self.rng.integers(len(generator.bank)))
            start = generator.bank.motion(pick).slice(0, 2)  # at the origin, facing +X
            first = np.asarray(goals, dtype=float).reshape(-1, 2)[:1]
            if len(first) and np.all(np.isfinite(first)) and np.linalg.norm(first) > 1e-6:
                start = start.transformed(float(np.arctan2(first[0, 1], first[0, 0])))  # facing the first goal
        self.positions = start.positions[-2:].copy()  # the kinematic reference (world joint positions)
        self.goals = check_goal_list(self.positions[-1, 0, :2], np.asarray(goals, dtype=float).reshape(-1, 2), duration)
        self.duration = duration
        self.planned_goals = 0  # goals the reference buffer already leads to
        self.reached: list[float | None] = [None] * len(self.goals)
        self.closest = [np.inf] * len(self.goals)
        self.log = ControllerLog()
        self.clip = self._make_clip(self.positions)
        library = MotionLibrary([self.clip])
        self.env = TrackingEnv(
            library, future_frames=self.future_frames, far_frames=far_frames, termination_distance=np.inf, failure_weighted=False
        )
        self.frame = 0
        _ = generator.bank.entry_features, generator.bank.root_tracks  # built once, before planning is timed
        self._ensure_buffer()
        self.obs, _ = self.env.reset(seed=seed, options={"clip": 0, "frame": 0})

    # --- the reference buffer ---
    def _make_clip(self, positions: np.ndarray) -> Clip:
        ref = ReferenceTrajectory.from_motion(Motion(positions, CONTROL_HZ), self.retargeter, refine=self.config.refine_ik)
        return make_clip(ref, "controller", self.humanoid)

    def _append(self, new_positions: np.ndarray) -> None:
        """Extend the reference: IK over the last two buffered frames and the new ones, keeping the old frames' solution."""
        context = 2
        ext = self._make_clip(np.concatenate([self.positions[-context:], new_positions]))
        old = self.clip
        clip = Clip(
            name=old.name,
            **{f: np.concatenate([getattr(old, f), getattr(ext, f)[context:]]) for f in CLIP_FIELDS},
            fps=old.fps,
        )
        self.positions = np.concatenate([self.positions, new_positions])
        self.clip = clip
        self.env.library.clips[0] = clip

    def _truncate(self, keep_until: int) -> None:
        keep_until = max(keep_until, 2)
        self.positions = self.positions[:keep_until]
        c = self.clip
        self.clip = Clip(
            name=c.name,
            **{f: getattr(c, f)[:keep_until] for f in CLIP_FIELDS},
            fps=c.fps,
        )
        self.env.library.clips[0] = self.clip

    def _ensure_buffer(self) -> None:
        need = self.frame + self.horizon + int(self.config.lookahead * CONTROL_HZ)
        while len(self.positions) < need and self.planned_goals < len(self.goals):
            began = time.perf_counter()
            goal = self.goals[self.planned_goals]
            leg = goal - self.positions[-1, 0, :2]
            length = float(np.linalg.norm(leg))
            last_leg = length <= PLAN_REACH
            plan = self.generator.generate(
                start=Motion(self.positions[-2:], CONTROL_HZ),
                goals=[goal if last_leg else self.positions[-1, 0, :2] + leg * (PLAN_REACH / length)],
                style=self.style,
                seed=int(self.rng.integers(2**31)),
            )
            self._append(plan.positions[1:])  # its first frame is the state it started from
            self.log.plan_seconds.append(time.perf_counter() - began)
            self.planned_goals += last_leg
            if self.planned_goals == len(self.goals):
                self._append(np.repeat(self.positions[-1:], self.config.hold_frames, axis=0))

    # --- goals ---
    def set_goals(self, goals) -> None:
        """Replace the goals that are not reached yet; the reference is replanned from just ahead of the playhead."""
        here = self.env.data.qpos[:2].copy()
        new = check_goal_list(here, goals, None)
        done = [k for k, t in enumerate(self.reached) if t is not None]
        self.goals = np.concatenate([self.goals[done], new]) if done else new
        self.reached = [self.reached[k] for k in done] + [None] * len(new)
        self.closest = [self.closest[k] for k in done] + [np.inf] * len(new)
        self.planned_goals = len(done)
        self._truncate(self.frame + self.horizon + self.config.keep_after_replan)
        self._ensure_buffer()

    def add_goal(self, xy) -> None:
        pending = [g for g, t in zip(self.goals, self.reached, strict=True) if t is None]
        self.set_goals(np.vstack([*pending, np.asarray(xy, dtype=float)[None]]) if pending else np.asarray(xy, dtype=float)[None])

    def _recentre(self, qpos: np.ndarray) -> None:
        """Carry the reference ahead of the playhead towards the character's horizontal position, so that a
        drifting character is not pulled back by targets it has fallen behind (the goals stay where they are:
        the next plan starts from the moved reference)."""
        drift = qpos[:2] - self.clip.qpos[self.frame, :2]
        size = np.linalg.norm(drift)
        if size <= self.config.recentre_dead_zone:
            return
        sx, sy = self.config.recentre_rate * drift * (1.0 - self.config.recentre_dead_zone / size)
        ahead = slice(self.frame + 1, None)
        # one scalar per axis: numpy adds a length-2 vector over a strided last axis several times slower
        for axis, shift in ((0, sx), (1, sy)):
            self.clip.qpos[ahead, axis] += shift
            self.clip.body_pos[ahead, :, axis] += shift
            self.positions[ahead, :, axis] += shift

    @property
    def done(self) -> bool:
        return all(t is not None for t in self.reached)

    @classmethod
    def scenario(cls, generator: HierarchicalGenerator, policy, seed: int, **kwargs) -> Controller:
        """Random scenario ``seed`` (:func:`scenario_goals`) from the start state this seed draws, with its
        time limit as the duration."""
        probe = cls(generator, policy, seed=seed, **kwargs)
        start = probe.positions[-1]
        fx, fy = facing_directions(start[None])[0]
        goals = scenario_goals(start[0, :2], float(np.arctan2(fy, fx)), seed)
        limit = scenario_time_limit(start[0, :2], goals)
        return cls(generator, policy, goals=goals, seed=seed, duration=limit, **kwargs)

    # --- stepping ---
    def step(self, action: np.ndarray | None = None) -> dict:
        """One 30 Hz step, with the policy's action or the given one; returns whether the character fell,
        the tracking reward and the environment's info."""
        self._ensure_buffer()
        if self.frame + self.horizon >= len(self.clip):
            if self.planned_goals < len(self.goals):
                self.log.underruns += 1  # planning did not keep up
            self._append(np.repeat(self.positions[-1:], self.config.hold_frames, axis=0))  # hold the last pose
        if action is None:
            if self.policy is None:
                raise ValueError("this controller has no policy: pass each step's action")
            action = self.policy.act(self.obs)
        self.obs, reward, terminated, _, info = self.env.step(action)
        self.frame = self.env.frame
        qpos = self.env.data.qpos.copy()
        self._recentre(qpos)
        self.log.qpos.append(qpos)
        self.log.reference_frame.append(self.frame)
        if "physics_error" in info:
            self.log.physics_errors.append(info["physics_error"])
        else:
            self.log.body_error.append(info["body_error"])
        fell = info.get("fell", False) or "physics_error" in info
        if fell:
            self.log.falls += 1
            if self.config.reset_on_fall:
                self.obs, _ = self.env.reset(options={"clip": 0, "frame": min(self.frame, len(self.clip) - 2)})
        t = len(self.log.qpos) / CONTROL_HZ
        for k, goal in enumerate(self.goals):
            if self.reached[k] is None:
                dist = float(np.linalg.norm(qpos[:2] - goal))
                self.closest[k] = min(self.closest[k], dist)
                if dist < self.config.goal_radius and all(r is not None for r in self.reached[:k]):
                    self.reached[k] = t
        return {"fell": fell, "terminated": terminated, "time": t, "reward": reward, "info": info}

    def run(self, duration: float | None = None, stop_when_done: bool = True, stop_on_fall: bool = True, on_step=None) -> dict:
        """Step until the duration passes (or every goal is reached, or a fall without reset); returns the summary."""
        duration = duration or self.duration or 60.0
        began = time.perf_counter()
        for _ in range(int(round(duration * CONTROL_HZ))):
            result = self.step()
            if on_step is not None:
                on_step(self)
            if (stop_when_done and self.done) or (result["fell"] and stop_on_fall and not self.config.reset_on_fall):
                break
        return self.summary(time.perf_counter() - began)

    def simulated(self) -> ReferenceTrajectory:
        """The simulated motion as a trajectory (for metrics and video)."""
        from hsn_sim.sim.reference import ReferenceTrajectory

        qpos = np.array(self.log.qpos)
        n = len(qpos)
        return ReferenceTrajectory.from_qpos(
            qpos, CONTROL_HZ, np.zeros((n, 4), bool), np.zeros((n, 21)), {"source": "controller"}
        )

    def summary(self, wall_seconds: float) -> dict:
        from hsn_sim.metrics import feasibility

        sim_seconds = len(self.log.qpos) / CONTROL_HZ
        feas = feasibility(self.simulated()) if len(self.log.qpos) >= 4 else {}
        return {
            "goals": [
                {"goal": g.tolist(), "reached": t is not None, "time_s": t, "closest_m": float(c)}
                for g, t, c in zip(self.goals, self.reached, self.closest, strict=True)
            ],
            "all_goals_reached": self.done,
            "falls": self.log.falls,
            "physics_errors": self.log.physics_errors,
            "simulated_seconds": sim_seconds,
            "wall_seconds": wall_seconds,
            "real_time_factor": sim_seconds / wall_seconds if wall_seconds > 0 else None,
            "mean_body_error_m": float(np.mean(self.log.body_error)) if self.log.body_error else None,
            "planning_ms": {
                "count": len(self.log.plan_seconds),
                "mean": 1000 * float(np.mean(self.log.plan_seconds)) if self.log.plan_seconds else None,
                "max": 1000 * float(np.max(self.log.plan_seconds)) if self.log.plan_seconds else None,
            },
            "underruns": self.log.underruns,
            "feasibility": {k: feas[k] for k in ("skate_speed", "skate_ratio", "penetration", "floating", "jerk") if k in feas},
        }
