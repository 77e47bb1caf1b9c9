"""Reference motion search in a memory bank of real windows (Xu et al. 2020, "Reference Motion Search").

Every window of the bank (M = 120 frames, in its canonical frame: root over the origin, facing +X
at its first frame) is indexed by d, the distance between its root's ground positions at the first
and the last frame, and by the direction alpha of that displacement. A segment that must cover a
distance d_l along a heading theta takes a window with d_l - sigma < d < d_l (sigma = 0.05 m),
chosen at random among them, rotated by theta - alpha and moved to the segment's start. The
distances are sorted once, so a query is a binary search; a plan of ten segments, windows read and
placed, takes a few milliseconds on a bank of 20,000 windows (``scripts/bench_generate.py``).

Plans: ``random_goals`` draws the paper's L - 1 sub-goals (distances d_l ~ U(d_min, d_max),
directions ~ U(-pi/2, pi/2) relative to the previous heading); in goal mode the user's ground
points are the sub-goals, a goal farther than d_max is reached by several segments, and
``query_turn`` also weighs how a window bends and how it begins (motion matching).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from hsn_sim.data.dataset import Dataset, Window
from hsn_sim.motion import Motion, facing_directions, rotation_z

SIGMA = 0.05  # m
MIN_KEPT_FRAMES = 30  # a window cut short still keeps this many frames (and two past the one it plays from)
ENTRY_TRAVEL_SECONDS = 0.3  # the entry feature measures joint travel over this long at the current velocity


@dataclass(frozen=True)
class Placement:
    """A bank window placed in the world: rotate its canonical positions by ``yaw``, then translate."""

    index: int  # into the bank
    yaw: float
    translation: np.ndarray
    target_distance: float
    frames: int  # the window's frames before ``frames`` are used ...
    first: int = 0  # ... from this one on (goal mode: the transition before it stands in for frames 1 ... first - 1)
    bend: float = 0.0  # radians the window's path is bent by, gradually from its frame 0 to its last used frame


def bent(motion: Motion, bend: float) -> Motion:
    """``motion`` walked along a gradually bent path: frame k turned about the vertical through its root by
    ``bend * k / (T - 1)``, and each root step turned by the angle of the frame it arrives at, so frame 0
    stays as it is and the heading turns at an even rate. A planted foot slides by the turn per frame times
    its distance from the root (about 2 mm a frame for 45 degrees over 4 s), far less than turning the
    whole window at once would ask of the transition before it."""
    if bend == 0.0 or len(motion) < 2:
        return motion
    p = motion.positions
    angles = bend * np.arange(len(p)) / (len(p) - 1)
    c, s = np.cos(angles), np.sin(angles)
    steps = np.diff(p[:, 0, :2], axis=0)
    steps = np.stack([c[1:] * steps[:, 0] - s[1:] * steps[:, 1], s[1:] * steps[:, 0] + c[1:] * steps[:, 1]], axis=1)
    root = np.concatenate([p[:1, 0, :2], p[0, 0, :2] + np.cumsum(steps, axis=0)])
    local = p[:, :, :2] - p[:, :1, :2]
    out = p.copy()
    out[:, :, 0] = root[:, None, 0] + c[:, None] * local[..., 0] - s[:, None] * local[..., 1]
    out[:, :, 1] = root[:, None, 1] + s[:, None] * local[..., 0] + c[:, None] * local[..., 1]
    return Motion(out, motion.fps, motion.provenance)


class MemoryBank:
    """Windows of a dataset with their root displacements, ready for distance queries."""

    def __init__(self, dataset: Dataset, windows: list[Window], name: str = "bank"):
        if not windows:
            raise ValueError(f"memory bank {name!r} is empty: no window of at least the required length")
        self.dataset = dataset
        self.windows = windows
        self.name = name
        self.distance, self.alpha = self._displacements()
        self._entry = None
        self._tracks = None
        self._order = np.argsort(self.distance, kind="stable")
        self._sorted = self.distance[self._order]
        self.d_min, self.d_max = float(self._sorted[0]), float(self._sorted[-1])

    @classmethod
    def from_dataset(
        cls,
        dataset: Dataset,
        split: str | None = "train",
        length: int = 120,
        stride: int = 30,
        contents: list[str] | None = None,
        exclude_styles: tuple[str, ...] = (),
    ) -> MemoryBank:
        """Full-length windows of a split (optionally only clips whose content ends with one of ``contents``,
        and none whose style label starts with one of ``exclude_styles``)."""

        def wanted(clip) -> bool:
            if contents is not None and not any((clip.content or "").endswith("_" + c) for c in contents):
                return False
            return not (clip.style or "").startswith(tuple(exclude_styles))

        windows = [
            w
            for w in dataset.windows(split, length=length, stride=stride)
            if w.length == length and wanted(dataset.clips[w.clip])
        ]
        name = f"{split or 'all'}{'/' + ','.join(contents) if contents else ''}{' without ' + ','.join(exclude_styles) if exclude_styles else ''}"
        return cls(dataset, windows, name=name)

    def _displacements(self) -> tuple[np.ndarray, np.ndarray]:
        """Distance and direction (in the window's canonical frame) of each window's root displacement."""
        distance, alpha = np.empty(len(self.windows)), np.empty(len(self.windows))
        clips: dict[int, np.ndarray] = {}
        for k, w in enumerate(self.windows):
            if w.stop > self.dataset.clips[w.clip].frames:  # an unrolled loop
                p = self.dataset.window_motion(w, canonical=False).positions[[0, -1]]
            else:
                if w.clip not in clips:
                    clips = {w.clip: self.dataset.motion(w.clip).positions}  # windows come clip by clip
                p = clips[w.clip][[w.start, w.stop - 1]]
            disp = p[1, 0, :2] - p[0, 0, :2]
            fx, fy = facing_directions(p[:1])[0]
            heading = np.arctan2(fy, fx)
            distance[k] = np.linalg.norm(disp)
            alpha[k] = np.arctan2(disp[1], disp[0]) - heading
        return distance, alpha

    def __len__(self) -> int:
        return len(self.windows)

    def label(self, index: int, key: str) -> str | None:
        return getattr(self.dataset.clips[self.windows[index].clip], key)

    def motion(self, index: int) -> Motion:
        """The window in its canonical frame."""
        return self.dataset.window_motion(self.windows[index])

    def window(self, p: Placement) -> Motion:
        """The frames of placement ``p`` in the window's canonical frame, bent as it asks."""
        return bent(self.motion(p.index).slice(0, p.frames), p.bend).slice(p.first, p.frames)

    def placed(self, p: Placement) -> Motion:
        return self.window(p).transformed(p.yaw, p.translation)

    def query(self, d: float, rng: np.random.Generator) -> int:
        """A random window with d - sigma < distance < d (the nearest one if none is in that band)."""
        lo, hi = np.searchsorted(self._sorted, [d - SIGMA, d], side="right")
        if hi > lo:
            return int(self._order[rng.integers(lo, hi)])
        k = min(int(np.searchsorted(self._sorted, d)), len(self._sorted) - 1)
        k = k - 1 if k > 0 and abs(self._sorted[k - 1] - d) < abs(self._sorted[k] - d) else k
        return int(self._order[k])

    @property
    def entry_features(self) -> np.ndarray:
        """(W, 126) how each window begins: :func:`entry_feature` of its first two frames."""
        if self._entry is None:
            self._entry = np.stack([entry_feature(self.motion(i).positions[:2]) for i in range(len(self))])
        return self._entry

    @property
    def root_tracks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(W, M, 2) each window's root ground track in its canonical frame (a shorter window padded with
        its last point), (W,) the windows' lengths and (W, M) how far each frame's root is from frame 0's."""
        if self._tracks is None:
            lengths = np.array([w.length for w in self.windows])
            tracks = np.zeros((len(self), lengths.max(), 2))
            for i in range(len(self)):
                root = self.motion(i).root_positions[:, :2]
                tracks[i, : len(root)], tracks[i, len(root) :] = root, root[-1]
            self._tracks = tracks, lengths, np.linalg.norm(tracks - tracks[:, :1], axis=2)
        return self._tracks

    def cut_displacements(self, target: float, first: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(W,) distance and direction (canonical frame) of each window's root displacement over the frames
        :meth:`place` keeps of it for a segment of ``target`` metres played from frame ``first``."""
        tracks, lengths, covered = self.root_tracks
        frames = _cut_frames(covered, lengths, self.distance, target, _min_kept(first))
        disp = tracks[np.arange(len(self)), frames - 1] - tracks[:, 0]
        return np.linalg.norm(disp, axis=1), np.arctan2(disp[:, 1], disp[:, 0])

    def entry_speed(self, index: int) -> float:
        """Horizontal root speed (m/s) at which window ``index`` begins (from its entry feature's root travel)."""
        return float(np.linalg.norm(self.entry_features[index, 63:65]) / ENTRY_TRAVEL_SECONDS)

    def query_turn(
        self, d: float, turn: float, rng: np.random.Generator, entry: np.ndarray | None = None, choices: int = 5, first: int = 0
    ) -> int:
        """Goal mode: one of the ``choices`` windows nearest to covering ``d`` metres in a direction ``turn``
        radians from their initial facing, and, given ``entry`` (:func:`entry_feature` of the motion before),
        to beginning the way that motion ends (motion matching). Distance and direction are those of the
        part of each window that :meth:`place` keeps (played from ``first``). Weights: 0.25 m of distance,
        15 degrees of direction and 5 cm of mean joint position or of joint travel in 0.3 s count alike."""
        distance, alpha = self.cut_displacements(d, first)
        miss = np.abs(distance - d) / 0.25 + np.abs(np.angle(np.exp(1j * (alpha - turn)))) / np.radians(15.0)
        if entry is not None:
            miss = miss + np.abs(self.entry_features - entry).mean(axis=1) / 0.05
        best = np.argpartition(miss, min(choices, len(miss) - 1))[:choices]
        return int(rng.choice(np.sort(best)))

    def place(
        self,
        index: int,
        start_xy: np.ndarray,
        heading: float,
        target: float,
        facing: float | None = None,
        max_turn: float = np.pi,
        first: int = 0,
        max_bend: float = 0.0,
    ) -> Placement:
        """Window ``index`` rotated so that its displacement points along ``heading``, starting at ``start_xy``.
        A window that goes farther than ``target`` (+ sigma) is cut where its root has covered ``target``.
        With ``facing``, the rotation is kept within ``max_turn`` of it, so that the window starts facing
        no more than ``max_turn`` away from where the motion before it ends facing; what that leaves of the
        turn, up to ``max_bend``, the window's path is :func:`bent` by. ``first``: the frame it is played
        from (its frame 0 still stands at ``start_xy``)."""
        motion = self.motion(index)
        root = motion.root_positions[:, :2]
        covered = np.linalg.norm(root - root[0], axis=1)
        frames = int(
            _cut_frames(covered[None], np.array([len(motion)]), self.distance[index : index + 1], target, _min_kept(first))[0]
        )
        if not 0 <= first < frames - 1:
            raise ValueError(f"window {index}: first frame {first} leaves fewer than 2 of its {frames} frames")
        used = motion.slice(0, frames)
        direction = _displacement_direction(used)
        yaw = float(heading - direction) if direction is not None else float(heading)
        bend = 0.0
        if facing is not None:
            wanted = float(np.angle(np.exp(1j * (yaw - facing))))
            yaw = facing + float(np.clip(wanted, -max_turn, max_turn))
            if max_bend > 0 and abs(wanted) > max_turn and direction is not None:
                # the bent path's displacement turns by about half the bend: three steps find the bend that aims it
                for _ in range(3):
                    after = _displacement_direction(bent(used, bend))
                    miss = float(np.angle(np.exp(1j * (heading - yaw - after))))
                    bend = float(np.clip(bend + 2.0 * miss, -max_bend, max_bend))
        root0 = rotation_z(yaw) @ motion.root_positions[0]
        return Placement(index, yaw, np.array([start_xy[0] - root0[0], start_xy[1] - root0[1], 0.0]), target, frames, first, bend)

    @functools.cached_property
    def styles(self) -> np.ndarray:
        """(windows,) each window's style label (None where its clip has none), as objects."""
        return np.array([self.dataset.clips[w.clip].style for w in self.windows], dtype=object)

    def style_windows(self, style: str) -> np.ndarray:
        return np.flatnonzero(self.styles == style)


def _displacement_direction(motion: Motion) -> float | None:
    """Direction of the root's ground displacement from the first to the last frame (None if under 1 mm)."""
    disp = motion.root_positions[-1, :2] - motion.root_positions[0, :2]
    return float(np.arctan2(disp[1], disp[0])) if np.linalg.norm(disp) > 1e-3 else None


def _min_kept(first: int) -> int:
    return max(MIN_KEPT_FRAMES, first + 2)


def _cut_frames(covered: np.ndarray, lengths: np.ndarray, distance: np.ndarray, target: float, min_frames: int) -> np.ndarray:
    """How many frames of each window (root distance from frame 0 per frame (W, M), lengths (W,), full
    displacements (W,)) a segment of ``target`` metres keeps: a window that goes farther than ``target`` +
    sigma is cut where its root has covered ``target`` (at least ``min_frames`` kept); the others whole."""
    beyond = covered >= target
    frames = np.where(beyond.any(axis=1), beyond.argmax(axis=1) + 1, lengths)
    frames = np.clip(frames, np.minimum(min_frames, lengths), lengths)
    return np.where((distance > target + SIGMA) & (lengths > min_frames), frames, lengths)


def entry_feature(frames: np.ndarray, fps: float = 30.0) -> np.ndarray:
    """(126,) pose and motion at the second of two frames (2, 21, 3), in that frame's canonical frame:
    root-relative joint positions and the joints' travel over 0.3 s at their current velocity (m)."""
    fx, fy = facing_directions(frames[-1:])[0]
    rot = rotation_z(-np.arctan2(fy, fx))
    pose = (frames[-1] - frames[-1, 0]) @ rot.T
    travel = (frames[-1] - frames[-2]) @ rot.T * fps * ENTRY_TRAVEL_SECONDS
    return np.concatenate([pose.ravel(), travel.ravel()])


def random_goals(start_xy: np.ndarray, heading: float, segments: int, bank: MemoryBank, rng: np.random.Generator) -> np.ndarray:
    """The paper's random sub-goals: (segments, 2) ground points."""
    if segments < 1:
        raise ValueError(f"segments must be at least 1, got {segments}")
    points, here, theta = [], np.asarray(start_xy, dtype=float), heading
    for _ in range(segments):
        d = rng.uniform(bank.d_min, bank.d_max)
        theta = theta + rng.uniform(-np.pi / 2, np.pi / 2)
        here = here + d * np.array([np.cos(theta), np.sin(theta)])
        points.append(here)
    return np.array(points)


def check_goals(goals) -> np.ndarray:
    goals = np.asarray(goals, dtype=float)
    if goals.ndim != 2 or goals.shape[1] != 2 or len(goals) == 0:
        raise ValueError(f"goals must be a non-empty list of (x, y) ground points, got shape {goals.shape}")
    bad = ~np.isfinite(goals).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"goal {k} is not finite: {goals[k].tolist()}")
    return goals


def packaged_bank(length: int = 120, stride: int = 10, contents=None) -> MemoryBank:
    """A memory bank that needs no download: the packaged clips (:mod:`hsn_sim.data.packaged`), those of
    ``contents`` that are packaged (None: all)."""
    from hsn_sim.data.packaged import PACKAGED_CLIPS, packaged_motions

    chosen = tuple(PACKAGED_CLIPS) if contents is None else tuple(c for c in contents if c in PACKAGED_CLIPS)
    if not chosen:
        raise ValueError(f"none of the contents {list(contents)} is packaged; the packaged are {list(PACKAGED_CLIPS)}")
    ds = Dataset.from_motions(packaged_motions(chosen), group="pybullet")
    return MemoryBank.from_dataset(ds, split=None, length=length, stride=stride)


def cache_bank(cache, split: str | None = "train", contents=None, exclude_styles=()) -> MemoryBank:
    """The windows of the imported data's ``split`` in ``cache`` (``contents``, ``exclude_styles``: see
    :meth:`MemoryBank.from_dataset`), or, with nothing imported, the packaged clips (those of ``contents``)."""
    import time

    from hsn_sim.data.dataset import list_imports
    from hsn_sim.progress import notice

    began = time.perf_counter()
    if list_imports(cache):
        notice(f"building the memory bank from {cache} ...")
        selection = {"contents": list(contents), "exclude_styles": tuple(exclude_styles)} if contents else {}
        bank = MemoryBank.from_dataset(Dataset.load(cache), split, **selection)
    else:
        notice(f"no imported dataset in {cache}: the memory bank is the DeepMimic clips of the pybullet package ...")
        bank = packaged_bank(contents=contents or None)
    notice(f"memory bank: {len(bank)} windows ({time.perf_counter() - began:.1f} s)")
    return bank
