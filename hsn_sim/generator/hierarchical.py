"""The hierarchical generator: reference search, short-range style transfer, long-range transitions.

``generate`` returns [s_S, S^{0,1}, S^1, S^{1,2}, ..., S^L, S^{L,L+1}, s_E] as in the paper: the start
state, a transition, the first reference window (restyled when a style is asked for), a transition,
and so on, then a transition into the end state when one is given (without an end state the
motion ends with S^L). Each transition has N = 40 frames, its first and last being the states it
joins, so N - 2 new frames go between two pieces; in them, planted feet are held in place
(:mod:`hsn_sim.generator.footlock`; ``foot_locking=False`` turns it off). Restyled windows are the
style network's output, not captured motion, and their feet slide as the transitions' do: their planted
feet are held in place too (full sequences in random styles skated 1.28x real instead of 1.30x; taking
the captured window's contacts as the planted frames instead gave 1.29x). Before that, each restyled
window is put back on its content's route (:func:`keep_route`).

Placement. The plan is a list of ground goals (the user's, or the paper's random sub-goals). A
segment towards a goal expects a transition first, which covers about the current root speed
times (N - 1) / fps; the window is then searched for the remaining distance, started at the end
of that expected transition and rotated so that its own root displacement points at the goal.
Goals farther than the bank's longest window are reached through evenly spaced intermediate
goals. Random sub-goals follow the paper: a window of the right distance, rotated to the segment's
direction. User goals (goal mode, what the controller uses) also ask for a window that bends
towards the goal (``MemoryBank.query_turn``, judged on the part of it the segment keeps) and start
it facing within 5 degrees of where the motion before it ends facing; the rest of the turn, up to
60 degrees, the window's path is bent by, evenly along it (``search.bent``). A transition that
turns the body at once is where a tracker falls: with 25-30 degrees at the seam about 40 % of the
transitions threw the simulated character, with under 5 degrees 5 % (see the controller's model
card). A window that misses its goal by more than 0.4 m is followed by one that may turn up to 30
degrees at its seam and bends for the rest (turning to the goal in full at the seam threw the
character in about a quarter of such retries; with both, 77-79 % of the controller's scenarios
complete instead of 72-74 %, see its model card).

Goal mode after motion is motion matching: the window is chosen to begin the way the motion ends
(pose and joint velocities), so its frame 0 is put where the motion ends and it is played from
frame N - 1; the transition stands in for the window's own first N - 1 intervals. (Starting the
window at frame 0 would ask the interpolator for N - 2 frames between two nearly identical
states: the swinging foot stops and restarts, and the reference jerks at both seams; with this,
a tracker fails fewer scenarios, see the controller's model card.) From a single pose the window
plays from frame 0 after a transition that covers the gap at the mean of its end speeds.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

from hsn_sim.generator.footlock import lock_feet
from hsn_sim.generator.interp import InterpModel
from hsn_sim.generator.search import MemoryBank, Placement, check_goals, entry_feature, random_goals
from hsn_sim.generator.style import StyleModel
from hsn_sim.motion import FPS, Motion, facing_directions

MAX_TRANSITION_TURN = np.radians(5.0)  # goal mode: the most a transition turns the character
MISSED_GOAL_TURN = np.radians(30.0)  # goal mode: how far the window after a missed goal may turn at its seam
MAX_BEND = np.radians(60.0)  # goal mode: the most a window's path is bent by (search.bent)
MAX_SEGMENTS_PER_GOAL = 3  # goal mode: windows placed until one ends within GOAL_TOLERANCE of the goal
GOAL_TOLERANCE = 0.4  # m: within the controller's 0.5 m goal radius, by the reference's usual tracking error


ROUTE_SMOOTHING = 1.0  # s: keep_route corrects drift slower than this, not a style's sway within a stride


def keep_route(output: Motion, content: Motion) -> Motion:
    """``output`` (a transfer of ``content``) turned and moved, frame by frame, by the heading and ground offset
    between the two smoothed over ``ROUTE_SMOOTHING``, so that it follows the content's route. The network
    decodes its root by integrating velocities, and its path drifts from the content's (a median 0.22 m
    and 4 degrees by the end of a 120-frame window, up to 1.2 m and 23 degrees); the next window is placed
    where the content ends, so a short transition had to cover the gap, at up to 4.6 m/s."""
    width = max(1, int(round(ROUTE_SMOOTHING * output.fps)))
    smooth = lambda x: uniform_filter1d(x, width, axis=0, mode="nearest")  # noqa: E731
    heading = lambda m: np.unwrap(np.arctan2(*facing_directions(m.positions)[:, ::-1].T))  # noqa: E731
    turn = smooth(heading(content) - heading(output))
    c, s = np.cos(turn), np.sin(turn)
    root = output.positions[:, :1, :2]
    rel = output.positions[..., :2] - root
    turned = output.positions.copy()
    turned[..., 0] = root[..., 0] + c[:, None] * rel[..., 0] - s[:, None] * rel[..., 1]
    turned[..., 1] = root[..., 1] + s[:, None] * rel[..., 0] + c[:, None] * rel[..., 1]
    turned[..., :2] += smooth(content.positions[:, 0, :2] - root[:, 0])[:, None]
    return Motion(turned, output.fps, output.provenance)


def _window_start(here: np.ndarray, across: float, goal: np.ndarray, gap: float, heading: float):
    """Where a window starts: ``gap`` metres from ``here`` along ``across``, at most half the way to ``goal``;
    with the direction from there to the goal (``heading`` if it is there) and the distance left."""
    gap = min(gap, 0.5 * float(np.linalg.norm(goal - here)))
    start = here + gap * np.array([np.cos(across), np.sin(across)])
    left = goal - start
    toward = float(np.arctan2(left[1], left[0])) if np.linalg.norm(left) > 1e-6 else heading
    return start, toward, float(np.linalg.norm(left))


class HierarchicalGenerator:
    def __init__(self, bank: MemoryBank, interp: InterpModel, style_model: StyleModel | None = None, foot_locking: bool = True):
        self.bank = bank
        self.foot_locking = foot_locking
        self.interp = interp
        self.style_model = style_model

    @classmethod
    def pretrained(cls, bank: MemoryBank | None = None, cache=None) -> HierarchicalGenerator:
        """The models shipped in ``policies/`` and, by default, a bank of the cache's training windows."""
        from hsn_sim.data.dataset import Dataset
        from hsn_sim.generator.interp import default_interp_model
        from hsn_sim.generator.style import default_style_model
        from hsn_sim.paths import cache_dir

        if bank is None:
            bank = MemoryBank.from_dataset(Dataset.load(cache or cache_dir()), "train")
        return cls(bank, default_interp_model(), default_style_model())

    # --- the plan ---
    @staticmethod
    def _state(state, name: str) -> np.ndarray:
        """(T, 21, 3) frames of a Motion or a (21, 3) pose, checked."""
        positions = state.positions if isinstance(state, Motion) else np.asarray(state, dtype=float)
        if positions.ndim == 2:
            positions = positions[None]
        if positions.ndim != 3 or positions.shape[1:] != (21, 3) or len(positions) == 0:
            raise ValueError(f"{name} must be a Motion or a (21, 3) pose, got shape {positions.shape}")
        if not np.isfinite(positions).all():
            raise ValueError(f"{name} state has NaN or inf")
        return positions

    def _start(self, start, rng: np.random.Generator) -> np.ndarray:
        if start is None:
            return self.bank.motion(int(rng.integers(len(self.bank)))).positions[:1]
        return self._state(start, "start")[-2:]

    def _expand(self, here: np.ndarray, goals: np.ndarray) -> list[np.ndarray]:
        """Goals with intermediate ones wherever a leg is longer than the bank's longest window allows."""
        out, reach = [], max(self.bank.d_max, 0.5)
        for g in goals:
            legs = max(1, int(np.ceil(np.linalg.norm(g - here) / (0.9 * reach))))
            out += [here + (g - here) * (k / legs) for k in range(1, legs + 1)]
            here = g
        return out

    def plan(self, before: np.ndarray, goals: np.ndarray, rng: np.random.Generator, goal_mode: bool = True) -> list[Placement]:
        n, fps = self.interp.frames, FPS
        here = before[-1, 0, :2].copy()
        last, previous = before[-1], before[-2:]
        speed = np.linalg.norm(before[-1, 0, :2] - before[-2, 0, :2]) * fps if len(before) > 1 else 0.0
        placements = []
        for goal in self._expand(here, goals) if goal_mode else goals:
            for attempt in range(MAX_SEGMENTS_PER_GOAL if goal_mode else 1):  # goal mode: until the goal is reached
                limit = MAX_TRANSITION_TURN if attempt == 0 else MISSED_GOAL_TURN  # a missed goal: a sharper seam
                to_goal = goal - here
                heading = float(np.arctan2(to_goal[1], to_goal[0])) if np.linalg.norm(to_goal) > 1e-6 else 0.0
                fx, fy = facing_directions(last[None])[0]
                facing = float(np.arctan2(fy, fx))
                across = heading
                if goal_mode:  # the transition walks on the way the motion faces, turning half its allowance
                    turn = np.clip(np.angle(np.exp(1j * (heading - facing))), -limit / 2, limit / 2)
                    across = facing + float(turn)
                span = (n - 1) / fps  # a transition's N frames span N - 1 intervals
                # goal mode after motion: motion matching, the window begins as the motion ends (see the docstring)
                lead = goal_mode and len(previous) > 1
                window_start, heading_on, distance = _window_start(here, across, goal, 0.0 if lead else speed * span, heading)
                if goal_mode:  # a window that bends towards the goal, started facing the way the motion faces
                    entry = entry_feature(previous) if lead else None
                    first = n - 1 if lead else 0
                    turn = float(np.angle(np.exp(1j * (heading_on - facing))))
                    index = self.bank.query_turn(distance, turn, rng, entry, first=first)
                    if not lead:  # from rest: the transition covers its gap at the mean of the speeds it leaves and arrives at
                        gap = 0.5 * (speed + self.bank.entry_speed(index)) * span
                        window_start, heading_on, distance = _window_start(here, across, goal, gap, heading)
                    p = self.bank.place(
                        index, window_start, heading_on, distance, facing=facing, max_turn=limit, first=first, max_bend=MAX_BEND
                    )
                else:  # the paper's search: distance only, the window rotated to the segment's direction
                    p = self.bank.place(self.bank.query(distance, rng), window_start, heading_on, distance)
                placements.append(p)
                placed = self.bank.placed(p).positions
                here, last, previous = placed[-1, 0, :2].copy(), placed[-1], placed[-2:]
                speed = np.linalg.norm(placed[-1, 0, :2] - placed[-2, 0, :2]) * fps
                if np.linalg.norm(here - goal) < GOAL_TOLERANCE:
                    break
        return placements

    def _style_source(self, style, rng: np.random.Generator) -> Motion | None:
        if style is None:
            return None
        if self.style_model is None:
            raise ValueError("a style was asked for but this generator has no style model")
        if isinstance(style, Motion):
            return style
        known = sorted(set(self.bank.styles) - {None})
        if not known:
            raise ValueError(
                f"style {style!r} needs style labels, and memory bank {self.bank.name!r} has none: labels come with "
                "imported labelled data (hsn-sim data download bandai; hsn-sim data import); without it, "
                "give a motion file as the style"
            )
        if style == "random":
            return self.bank.motion(int(rng.choice(np.flatnonzero(self.bank.styles.astype(bool)))))
        candidates = self.bank.style_windows(style)
        if len(candidates) == 0:
            raise ValueError(f"no window of style {style!r} in the memory bank; styles there: {known}")
        return self.bank.motion(int(rng.choice(candidates)))

    # --- generation ---
    def generate(
        self, start=None, end=None, goals=None, segments: int | None = None, style=None, seed: int | None = None
    ) -> Motion:
        """A long motion from ``start`` (a Motion, whose last frames are the start state, or a (21, 3) pose;
        default: the first frame of a random bank window) through ``goals`` ((K, 2) ground points) or
        ``segments`` random sub-goals, to ``end`` (optional state: a Motion, whose first frames are used, or a pose).
        ``style``: None (the references as found), "random", a style label of the bank, or a Motion."""
        rng = np.random.default_rng(seed)
        before = self._start(start, rng)
        after = None if end is None else self._state(end, "end")[:2]
        user_goals = goals is not None
        if user_goals:
            goals = check_goals(goals)
        else:
            if segments is None or segments < 1:
                raise ValueError(f"give goals or a number of segments of at least 1 (got segments={segments})")
            fx, fy = facing_directions(before[-1:])[0]
            goals = random_goals(before[-1, 0, :2], float(np.arctan2(fy, fx)), segments, self.bank, rng)
        if after is not None and not user_goals:  # the last random sub-goal is where the end state stands
            goals = np.concatenate([goals[:-1], after[:1, 0, :2]])
        placements = self.plan(before, goals, rng, goal_mode=user_goals)
        style_source = self._style_source(style, rng)
        pieces = []
        for p in placements:
            window = self.bank.window(p)
            if style_source is not None:
                window = keep_route(self.style_model.transfer(window, style_source, seed=int(rng.integers(2**31))), window)
            pieces.append(window.transformed(p.yaw, p.translation).positions)
        frames, editable = [before[-1:]], [np.zeros(1, bool)]
        previous = before
        for piece in pieces + ([after] if after is not None else []):
            inner = self.interp.transition(previous, piece)
            shown = piece if piece is not after else after[:1]
            restyled = style_source is not None and piece is not after
            frames += [inner, shown]
            editable += [np.ones(len(inner), bool), np.full(len(shown), restyled)]
            previous = piece
        positions = np.concatenate(frames)
        if self.foot_locking:
            positions = lock_feet(positions, np.concatenate(editable))
        provenance = {
            "source": "hsn_sim.generate",
            "generated": "hierarchical",
            "seed": seed,
            "windows": [self.bank.dataset.window_id(self.bank.windows[p.index]) for p in placements],
            "window_frames": [p.frames - p.first for p in placements],
            "window_first_frames": [p.first for p in placements],
            "goals": np.asarray(goals).tolist(),
            "style": style if isinstance(style, str) or style is None else str(style.provenance.get("source", "motion")),
            "transition_frames": self.interp.frames,
            "foot_locking": self.foot_locking,
        }
        return Motion(positions, FPS, provenance)
