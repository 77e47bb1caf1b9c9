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
goal it holds its final pose.

A fall (a body other than the feet touching the ground) is undone: the controller keeps a snapshot
of itself at every step of the last ``history_seconds`` (3 s), rewinds ``rewind_seconds`` (1.5 s),
cuts the reference there as for a goal change and replans with another seed; a fall that comes
back within a second is a retry of the same one, rewound 0.5 s further each time, and after
``rewind_tries`` (4) it is kept; so is a fall after the last goal (a replan would hold the same
final pose). Whoever shows the motion live shows it ``history_seconds``
behind the simulation (:mod:`hsn_sim.viz.demo`), so that what it shows is never taken back; what
the log and the summary hold is the motion kept. A fall kept is counted; with ``reset_on_fall`` the
character is put back onto the reference and continues. Without a policy of its own (training in
the loop, :mod:`hsn_sim.envs.control`) the controller does not rewind: there the falls are what
the policy learns from.

A goal farther than ``MAX_GOAL_DISTANCE`` from the previous one, or a goal list whose path cannot
be walked within the duration at ``REACH_SPEED``, is refused up front (:func:`check_goal_list`, the one
rule for every command). With a ``goal_feed`` (:class:`RandomGoals`, ``hsn-sim demo --random-goals``)
goals keep coming: two always lie beyond those the reference leads to.

Memory stays flat however long a run lasts: the reference buffer drops what lies more than a second
behind the oldest step the rewinder may return to (in chunks of ``TRIM_FRAMES``). What a run keeps by
design is its log, one row per step in arrays (:class:`Rows`): the simulated qpos (35 float64), the
reference frame and the body error, 296 bytes a step, 0.53 MB a simulated minute; a video is written
as the run goes (:func:`hsn_sim.viz.demo.record_video`).
"""

from __future__ import annotations

import contextlib
import ctypes
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from hsn_sim.envs.library import CLIP_FIELDS, Clip, MotionLibrary, make_clip
from hsn_sim.envs.track import CONTROL_HZ, EnvState, TrackingEnv
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.motion import Motion, facing_directions
from hsn_sim.sim.ik import Retargeter
from hsn_sim.sim.model import load_humanoid
from hsn_sim.sim.reference import ReferenceTrajectory

MAX_GOAL_DISTANCE = 50.0  # m
PLAN_REACH = 6.0  # m: a farther goal is planned towards in legs of this length (bounds a plan's latency)
REACH_SPEED = 1.5  # m/s: a brisk walk, the pace a goal list must be reachable at within the duration
SAME_FALL_SECONDS = 1.0  # a fall this soon after the last one (or before it) is a retry of that one
GOALS_WATCHED = 8  # pending goals whose distance a step measures (the next one is the only one it can reach)
TRIM_FRAMES = 900  # the reference buffer drops frames behind the rewind history 30 s at a time (one copy per 30 s)


def _fixed_mmap_threshold() -> None:
    """Have glibc give arrays of 1 MB and more their own mappings, returned whole when freed. Its default
    threshold rises as such arrays are freed, after which the reference arrays the controller rebuilds
    at every plan land on the heap and fragment it: resident memory then grew 1.5 MB a simulated minute."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).mallopt(-3, 1 << 20)  # M_MMAP_THRESHOLD


class Rows:
    """A log column: equal rows appended one at a time, stored in chunks of fixed size, so that a long
    run costs its data and no per-row Python object. Reads like a sequence or an array."""

    CHUNK = 1800  # one simulated minute at 30 Hz

    def __init__(self, dtype=np.float64):
        self.dtype = dtype
        self._chunks: list[np.ndarray] = []
        self._n = 0

    def append(self, row) -> None:
        row = np.asarray(row, dtype=self.dtype)
        k, i = divmod(self._n, self.CHUNK)
        if k == len(self._chunks):
            self._chunks.append(np.empty((self.CHUNK, *row.shape), self.dtype))
        self._chunks[k][i] = row
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            if not -self._n <= key < self._n:
                raise IndexError(f"row {key} of {self._n}")
            k, i = divmod(int(key) % self._n, self.CHUNK)
            return self._chunks[k][i].copy()
        return self.array()[key]

    def __delitem__(self, key) -> None:
        """Only ``del rows[n:]`` (a rewind drops the newest rows)."""
        if not (isinstance(key, slice) and key.stop is None and key.step is None):
            raise TypeError("only the newest rows can be deleted: del rows[n:]")
        n = key.start or 0
        self._n = max(0, min(n + self._n if n < 0 else n, self._n))
        del self._chunks[-(-self._n // self.CHUNK) :]  # the chunks past the last row kept

    def __iter__(self):
        return (self[k] for k in range(self._n))

    def array(self) -> np.ndarray:
        if not self._n:
            return np.empty((0,), self.dtype)
        return np.concatenate(self._chunks)[: self._n]

    def __array__(self, dtype=None, copy=None):
        out = self.array()
        return out.astype(dtype) if dtype is not None else out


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
    rewind_seconds: float = 1.5  # how far a fall rewinds the simulation before replanning (0: falls are not undone)
    rewind_growth: float = 0.5  # s further back for each retry of the same fall
    rewind_tries: int = 4  # rewinds of one fall before it is kept

    @property
    def history_seconds(self) -> float:
        """How far back the controller can rewind: how far behind the simulation a live display must be."""
        return self.rewind_seconds + (self.rewind_tries - 1) * self.rewind_growth if self.rewind_seconds > 0 else 0.0


@dataclass
class ControllerLog:
    qpos: Rows = field(default_factory=Rows)
    reference_frame: Rows = field(default_factory=lambda: Rows(np.int64))  # counted from the run's first frame
    body_error: Rows = field(default_factory=Rows)
    plan_seconds: list = field(default_factory=list)
    falls: int = 0  # falls kept
    rewinds: int = 0  # rewinds made: a fall that comes back within a second is rewound again, and each counts
    underruns: int = 0
    physics_errors: list = field(default_factory=list)


@dataclass
class Snapshot:
    """The controller at the start of a step (:meth:`Controller.restore`). The reference buffer is not
    copied: frames appended later are cut off, and the recentring of the frames ahead is undone."""

    env: EnvState
    obs: np.ndarray
    buffer_frames: int
    reached: list
    closest: list
    planned_goals: int
    rng: dict
    logged: tuple[int, int, int]  # lengths of the log's qpos (and reference_frame), body_error, physics_errors
    falls: int
    underruns: int
    shift: tuple[int, float, float] | None = None  # the recentring this step made: first frame, dx, dy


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


class RandomGoals:
    """Goals that keep coming: each 2-6 m from the previous one, turning by at most 90 degrees, and turned
    back towards the origin once farther than ``radius`` from it, so that a run of any length stays on stage."""

    def __init__(self, seed: int, radius: float = 15.0):
        self.rng = np.random.default_rng([seed, 1])
        self.radius = radius

    def __call__(self, previous: np.ndarray, heading: float) -> np.ndarray:
        if np.linalg.norm(previous) > self.radius:
            heading = float(np.arctan2(-previous[1], -previous[0])) + self.rng.uniform(-np.pi / 4, np.pi / 4)
        else:
            heading += self.rng.uniform(-np.pi / 2, np.pi / 2)
        return previous + self.rng.uniform(2.0, 6.0) * np.array([np.cos(heading), np.sin(heading)])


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
        goal_feed: Callable[[np.ndarray, float], np.ndarray] | None = None,
    ):
        _fixed_mmap_threshold()
        self.generator = generator
        self.goal_feed = goal_feed  # (previous goal, heading) -> next goal; keeps two goals pending
        if duration is not None and not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration {duration} s: give a positive number of seconds")
        self.policy = policy
        self.future_frames = policy.future_frames if policy is not None else (future_frames or 2)
        far_frames = tuple(policy.far_frames) if policy is not None else tuple(far_frames)
        self.horizon = max((self.future_frames, *far_frames))  # the farthest reference frame the policy observes
        self.style = style
        self.config = config or ControllerConfig()
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.rewinding = policy is not None and self.config.rewind_seconds > 0
        self.history: deque[Snapshot] = deque(maxlen=int(round(self.config.history_seconds * CONTROL_HZ)))
        self._last_fall: int | None = None  # log length at the last fall, for telling a retry from a new fall
        self._fall_retries = 0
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
        self.trimmed = 0  # frames dropped from the front of the buffer (positions, clip, env frame count from there)
        if goal_feed is not None and not len(np.asarray(goals).reshape(-1, 2)):
            fx, fy = facing_directions(self.positions[-1:])[0]
            heading = float(np.arctan2(fy, fx))
            goals = [goal_feed(self.positions[-1, 0, :2], heading)]
            goals.append(goal_feed(goals[0], heading))
        self.goals = check_goal_list(self.positions[-1, 0, :2], np.asarray(goals, dtype=float).reshape(-1, 2), duration)
        self.duration = duration
        self.planned_goals = 0  # goals the reference buffer already leads to
        self.reached: list[float | None] = [None] * len(self.goals)
        self.closest = [np.inf] * len(self.goals)
        self.log = ControllerLog()
        self.ended = "time_out"  # why the last run ended (see summary)
        self.clip = self._make_clip(self.positions)
        library = MotionLibrary([self.clip])
        self.env = TrackingEnv(
            library, future_frames=self.future_frames, far_frames=far_frames, termination_distance=np.inf, failure_weighted=False
        )
        self.env.steps_after_termination = True  # a fall kept stays on screen, or is reset onto the reference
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

    def _trim(self) -> None:
        """Drop the frames more than a second behind the oldest step the rewinder may return to (what a live
        display still shows lies within that second), once there are TRIM_FRAMES of them."""
        oldest = min([s.env.frame for s in self.history] + [self.frame])
        cut = oldest - (self.history.maxlen or 0) - CONTROL_HZ
        if cut < TRIM_FRAMES:
            return
        self.positions = self.positions[cut:].copy()  # copies: a view would keep the whole old array alive
        c = self.clip
        self.clip = Clip(name=c.name, **{f: getattr(c, f)[cut:].copy() for f in CLIP_FIELDS}, fps=c.fps)
        self.env.library.clips[0] = self.clip
        self.env.frame -= cut
        self.frame -= cut
        self.trimmed += cut
        for s in self.history:
            s.env = replace(s.env, frame=s.env.frame - cut)
            s.buffer_frames -= cut
            if s.shift is not None:
                s.shift = (s.shift[0] - cut, *s.shift[1:])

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
        self.history.clear()  # the steps before are kept: a rewind would bring the old goals back
        self._replan()

    def _replan(self) -> None:
        """Cut the buffer a few frames after the playhead (the frames the policy looks at stay) and plan
        from there towards the goals not reached yet."""
        self.planned_goals = sum(t is not None for t in self.reached)  # reached in order
        self._truncate(self.frame + self.horizon + self.config.keep_after_replan)
        self._ensure_buffer()

    def _feed_goals(self) -> None:
        """Keep two goals beyond the reference's plans (a missed goal must not stop the reference); a goal
        beyond those already planned is simply appended."""
        while len(self.goals) - self.planned_goals < 2:
            prev = self.goals[-2] if len(self.goals) > 1 else self.positions[-1, 0, :2]
            last = self.goals[-1]
            goal = self.goal_feed(last, float(np.arctan2(*(last - prev)[::-1])))
            if self.planned_goals < len(self.goals):
                self.goals = np.vstack([self.goals, check_goal_list(last, goal, None)])
                self.reached.append(None)
                self.closest.append(np.inf)
            else:
                self.add_goal(goal)

    def add_goal(self, xy) -> None:
        pending = [g for g, t in zip(self.goals, self.reached, strict=True) if t is None]
        self.set_goals(np.vstack([*pending, np.asarray(xy, dtype=float)[None]]) if pending else np.asarray(xy, dtype=float)[None])

    def _recentre(self, qpos: np.ndarray) -> tuple[int, float, float] | None:
        """Carry the reference ahead of the playhead towards the character's horizontal position, so that a
        drifting character is not pulled back by targets it has fallen behind (the goals stay where they are:
        the next plan starts from the moved reference). Returns the shift made, if any."""
        drift = qpos[:2] - self.clip.qpos[self.frame, :2]
        size = np.linalg.norm(drift)
        if size <= self.config.recentre_dead_zone:
            return None
        sx, sy = self.config.recentre_rate * drift * (1.0 - self.config.recentre_dead_zone / size)
        self._shift_from(self.frame + 1, float(sx), float(sy))
        return self.frame + 1, float(sx), float(sy)

    def _shift_from(self, first: int, sx: float, sy: float) -> None:
        ahead = slice(first, None)
        # one scalar per axis: numpy adds a length-2 vector over a strided last axis several times slower
        for axis, shift in ((0, sx), (1, sy)):
            self.clip.qpos[ahead, axis] += shift
            self.clip.body_pos[ahead, :, axis] += shift
            self.positions[ahead, :, axis] += shift

    # --- rewinding ---
    def _snapshot(self) -> Snapshot:
        return Snapshot(
            env=self.env.save_state(),
            obs=self.obs,  # replaced, never changed in place
            buffer_frames=len(self.positions),
            reached=list(self.reached),
            closest=list(self.closest),
            planned_goals=self.planned_goals,
            rng=self.rng.bit_generator.state,
            logged=(len(self.log.qpos), len(self.log.body_error), len(self.log.physics_errors)),
            falls=self.log.falls,
            underruns=self.log.underruns,
        )

    def restore(self, steps_back: int) -> None:
        """Put the controller back exactly as it was ``steps_back`` steps ago (at most ``len(self.history)``;
        the log drops those steps, the planning latencies stay)."""
        if not 1 <= steps_back <= len(self.history):
            raise ValueError(f"can rewind 1 to {len(self.history)} steps, not {steps_back}")
        undone = [self.history.pop() for _ in range(steps_back)]  # newest first
        snap = undone[-1]
        self._truncate(snap.buffer_frames)
        for s in undone:
            if s.shift is not None:
                first, sx, sy = s.shift
                self._shift_from(first, -sx, -sy)
        self.env.restore_state(snap.env)
        self.frame, self.obs = snap.env.frame, snap.obs
        more = len(self.goals) - len(snap.reached)  # goals fed since stay
        self.reached, self.closest = list(snap.reached) + [None] * more, list(snap.closest) + [np.inf] * more
        self.planned_goals = snap.planned_goals
        self.rng.bit_generator.state = snap.rng
        n_qpos, n_error, n_physics = snap.logged
        del self.log.qpos[n_qpos:], self.log.reference_frame[n_qpos:]
        del self.log.body_error[n_error:], self.log.physics_errors[n_physics:]
        self.log.falls, self.log.underruns = snap.falls, snap.underruns

    def _undo_fall(self) -> bool:
        """Rewind past the fall just made and replan with another seed; False when this fall has had its tries."""
        n, cfg = len(self.log.qpos), self.config
        same = self._last_fall is not None and n < self._last_fall + SAME_FALL_SECONDS * CONTROL_HZ
        self._fall_retries = self._fall_retries + 1 if same else 0
        self._last_fall = max(n, self._last_fall) if same else n
        back = min(int(round((cfg.rewind_seconds + self._fall_retries * cfg.rewind_growth) * CONTROL_HZ)), len(self.history))
        if self._fall_retries >= cfg.rewind_tries or back == 0:
            return False
        if all(t is not None for t in self.history[-back].reached):
            return False  # every goal reached by then: the replan would hold the same final pose again
        self.restore(back)
        self.log.rewinds += 1
        self.rng = np.random.default_rng([self.seed, self.log.rewinds])  # another plan than the one that fell
        self._replan()
        return True

    def reset_onto_reference(self) -> None:
        """Put the character onto the reference at the playhead (after a fall, or from the viewer)."""
        self.history.clear()  # a rewind past a reset would undo it
        self.obs, _ = self.env.reset(options={"clip": 0, "frame": min(self.frame, len(self.clip) - 2)})

    # --- what was shown at a step of the log ---
    def reference_at(self, step: int) -> np.ndarray:
        """(bodies, 3) reference body positions the character tracked at log step ``step`` (a step more than a
        second older than the rewind history: its frames were dropped, see :meth:`_trim`)."""
        frame = int(self.log.reference_frame[step]) - self.trimmed
        if frame < 0:
            raise ValueError(f"the reference of step {step} was dropped from the buffer (it keeps what a display still shows)")
        return self.clip.body_pos[min(frame, len(self.clip) - 1)]

    @property
    def settled_steps(self) -> int:
        """Steps of the log no rewind can take back any more."""
        return len(self.log.qpos) - len(self.history)

    def pending_goals_at(self, step: int) -> list[np.ndarray]:
        """The goals not reached yet after log step ``step``."""
        t = (step + 1) / CONTROL_HZ
        return [g for g, r in zip(self.goals, self.reached, strict=True) if r is None or r > t + 1e-9]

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
        """One 30 Hz step, with the policy's action or the given one; returns whether the character fell
        (a fall undone is reported as ``rewound`` instead), the tracking reward and the environment's info."""
        if self.goal_feed is not None:
            self._feed_goals()
        if self.rewinding:
            self.history.append(self._snapshot())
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
        shift = self._recentre(qpos)
        if self.rewinding:
            self.history[-1].shift = shift
        self.log.qpos.append(qpos)
        self.log.reference_frame.append(self.frame + self.trimmed)
        if "physics_error" in info:
            self.log.physics_errors.append(info["physics_error"])
        else:
            self.log.body_error.append(info["body_error"])
        fell = info.get("fell", False) or "physics_error" in info
        t = len(self.log.qpos) / CONTROL_HZ
        first = self.reached.index(None) if None in self.reached else len(self.goals)  # goals are reached in order
        for k in range(first, min(first + GOALS_WATCHED, len(self.goals))):  # a step's cost stays flat
            goal = self.goals[k]
            if self.reached[k] is None:
                dist = float(np.linalg.norm(qpos[:2] - goal))
                self.closest[k] = min(self.closest[k], dist)
                if dist < self.config.goal_radius and all(r is not None for r in self.reached[:k]):
                    self.reached[k] = t
        rewound = fell and self.rewinding and self._undo_fall()
        if fell and not rewound:
            self.log.falls += 1
            if self.config.reset_on_fall:
                self.reset_onto_reference()
        self._trim()
        return {
            "fell": fell and not rewound,
            "rewound": rewound,
            "terminated": terminated,
            "time": t,
            "reward": reward,
            "info": info,
        }

    def run(
        self,
        duration: float | None = None,
        stop_when_done: bool = True,
        stop_on_fall: bool = True,
        on_step: Callable[[Controller], None] | None = None,
        show_progress: bool = False,
    ) -> dict:
        """Step until the log holds the duration (or every goal is reached, or a fall is kept without reset);
        returns the summary, whose ``ended`` says which. ``on_step`` runs after each step (a video writer);
        its time is not the controller's."""
        from hsn_sim.progress import progress

        duration = duration or self.duration or 60.0
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration {duration} s: give a positive number of seconds")
        total = int(round(duration * CONTROL_HZ))
        began, outside = time.perf_counter(), 0.0
        self.ended = "time_out"
        with progress(total=total, desc="simulating", unit=" steps", disable=not show_progress, leave=False) as bar:
            while len(self.log.qpos) < total:  # rewinds take steps back
                result = self.step()
                bar.update(len(self.log.qpos) - bar.n)  # a rewind takes it back
                if on_step is not None:
                    tick = time.perf_counter()
                    on_step(self)
                    outside += time.perf_counter() - tick
                if stop_when_done and self.done:
                    self.ended = "all_goals_reached"
                    break
                if result["fell"] and stop_on_fall and not self.config.reset_on_fall:
                    self.ended = "fall_kept"
                    break
        return self.summary(time.perf_counter() - began - outside)

    def simulated(self) -> ReferenceTrajectory:
        """The simulated motion as a trajectory (for metrics and video)."""
        from hsn_sim.sim.reference import ReferenceTrajectory

        qpos = self.log.qpos.array()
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
            "ended": self.ended,  # all_goals_reached, fall_kept (a fall neither rewound nor reset), time_out, or viewer_closed
            "falls": self.log.falls,
            "rewinds": self.log.rewinds,
            "physics_errors": self.log.physics_errors,
            "simulated_seconds": sim_seconds,
            "wall_seconds": wall_seconds,
            "real_time_factor": sim_seconds / wall_seconds if wall_seconds > 0 else None,
            "mean_body_error_m": float(np.mean(self.log.body_error.array())) if len(self.log.body_error) else None,
            "planning_ms": {
                "count": len(self.log.plan_seconds),
                "mean": 1000 * float(np.mean(self.log.plan_seconds)) if self.log.plan_seconds else None,
                "max": 1000 * float(np.max(self.log.plan_seconds)) if self.log.plan_seconds else None,
            },
            "underruns": self.log.underruns,
            "feasibility": {k: feas[k] for k in ("skate_speed", "skate_ratio", "penetration", "floating", "jerk") if k in feas},
        }
