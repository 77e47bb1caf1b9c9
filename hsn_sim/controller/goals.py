"""The goal queue: ground goals in the order they are to be reached, when each was reached and how close
the pelvis came; the one rule every goal list must pass; goals that keep coming; the random scenarios.

A goal farther than ``MAX_GOAL_DISTANCE`` from the previous one, or a goal list whose path cannot be
walked within the duration at ``REACH_SPEED``, is refused up front (:func:`check_goal_list`, the one
rule for every command). With a feed (:class:`RandomGoals`, ``hsn-sim demo --random-goals``) goals
keep coming: two always lie beyond those the reference leads to.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

MAX_GOAL_DISTANCE = 50.0  # m
REACH_SPEED = 1.5  # m/s: a brisk walk, the pace a goal list must be reachable at within the duration
GOALS_WATCHED = 8  # pending goals whose distance a step measures (the next one is the only one it can reach)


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


class GoalQueue:
    """``points`` (K, 2), ``reached`` (the time each was reached, or None), ``closest`` (m), ``planned``
    (how many the reference already leads to) and ``arrival`` (the frame, counted from the run's first, at
    which the reference's plan arrives at each planned goal). Goals are reached in order."""

    def __init__(
        self,
        start_xy: np.ndarray,
        goals,
        duration: float | None,
        heading: float = 0.0,
        feed: Callable[[np.ndarray, float], np.ndarray] | None = None,
    ):
        self.feed = feed  # (previous goal, heading) -> next goal; keeps two goals pending
        if feed is not None and not len(np.asarray(goals).reshape(-1, 2)):
            goals = [feed(start_xy, heading)]
            goals.append(feed(goals[0], heading))
        self.points = check_goal_list(start_xy, np.asarray(goals, dtype=float).reshape(-1, 2), duration)
        self.reached: list[float | None] = [None] * len(self.points)
        self.closest = [np.inf] * len(self.points)
        self.arrival: list[int | None] = [None] * len(self.points)
        self.planned = 0

    def __len__(self) -> int:
        return len(self.points)

    @property
    def done(self) -> bool:
        return all(t is not None for t in self.reached)

    @property
    def last_reached(self) -> float:
        """When the last goal was reached (s; 0 with no goals); only meaningful once :attr:`done`."""
        return max([0.0, *(t for t in self.reached if t is not None)])

    def pending(self) -> list[np.ndarray]:
        return [g for g, t in zip(self.points, self.reached, strict=True) if t is None]

    def pending_at(self, t: float) -> list[np.ndarray]:
        """The goals not reached yet at time ``t``."""
        return [g for g, r in zip(self.points, self.reached, strict=True) if r is None or r > t + 1e-9]

    def replace_pending(self, here: np.ndarray, goals) -> None:
        """The goals not reached yet become ``goals`` (checked from ``here``); the plan starts over from the reached ones."""
        new = check_goal_list(here, goals, None)
        done = [k for k, t in enumerate(self.reached) if t is not None]
        self.points = np.concatenate([self.points[done], new]) if done else new
        self.reached = [self.reached[k] for k in done] + [None] * len(new)
        self.closest = [self.closest[k] for k in done] + [np.inf] * len(new)
        self.arrival = [self.arrival[k] for k in done] + [None] * len(new)
        self.planned = len(done)

    def keep_fed(self, start_xy: np.ndarray, add_goal: Callable[[np.ndarray], None]) -> None:
        """Keep two goals beyond the reference's plans (a missed goal must not stop the reference); a goal
        beyond those already planned is simply appended, one the reference would have to turn to goes
        through ``add_goal`` (which replans)."""
        while len(self) - self.planned < 2:
            prev = self.points[-2] if len(self) > 1 else start_xy
            last = self.points[-1]
            goal = self.feed(last, float(np.arctan2(*(last - prev)[::-1])))
            if self.planned < len(self):
                self.points = np.vstack([self.points, check_goal_list(last, goal, None)])
                self.reached.append(None)
                self.closest.append(np.inf)
                self.arrival.append(None)
            else:
                add_goal(goal)

    def measure(self, xy: np.ndarray, t: float, radius: float) -> None:
        """The pelvis at ``xy`` at time ``t``: the closest distances, and the goals reached within ``radius``."""
        first = self.reached.index(None) if None in self.reached else len(self)
        for k in range(first, min(first + GOALS_WATCHED, len(self))):  # a step's cost stays flat
            if self.reached[k] is None:
                dist = float(np.linalg.norm(xy - self.points[k]))
                self.closest[k] = min(self.closest[k], dist)
                if dist < radius and all(r is not None for r in self.reached[:k]):
                    self.reached[k] = t

    def unplan_pending(self) -> None:
        """The goals not reached yet are to be planned again (goals are reached in order)."""
        self.planned = sum(t is not None for t in self.reached)
        self.arrival[self.planned :] = [None] * (len(self) - self.planned)

    def missed(self, frame: int, grace: float) -> bool:
        """Whether the next goal was passed: the reference arrived there more than ``grace`` frames before
        ``frame`` (counted from the run's first) and the character did not come within the radius."""
        k = self.reached.index(None) if None in self.reached else len(self)
        return k < self.planned and self.arrival[k] is not None and frame > self.arrival[k] + grace

    def state(self) -> tuple[list, list, list, int]:
        return list(self.reached), list(self.closest), list(self.arrival), self.planned

    def restore(self, state: tuple[list, list, list, int]) -> None:
        """Back to a :meth:`state`; goals fed since stay, not reached."""
        reached, closest, arrival, planned = state
        more = len(self) - len(reached)
        self.reached, self.closest = list(reached) + [None] * more, list(closest) + [np.inf] * more
        self.arrival = list(arrival) + [None] * more
        self.planned = planned

    def report(self) -> list[dict]:
        return [
            {"goal": g.tolist(), "reached": t is not None, "time_s": t, "closest_m": float(c)}
            for g, t, c in zip(self.points, self.reached, self.closest, strict=True)
        ]
