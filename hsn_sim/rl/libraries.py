"""The motion libraries a tracker trains, validates and is measured on, from the dataset cache.

Three disjoint sets by file, from the same file-name hash as the dataset's D_T / D_R split
(:func:`hsn_sim.data.importer.split_of`): ``train`` (D_T less the validation files), ``validation``
(about 10 % of D_T's files: every choice of checkpoint and setting is made on it) and
``held_out`` (D_R, measured only for the report). A training library holds every clip of every
content and style of the chosen groups, looping clips unrolled to 10 s, and standing still: the
standing frames that begin and end the clips, held for 10 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsn_sim.data.importer import HELD_OUT_FRACTION, split_of
from hsn_sim.envs.library import MotionLibrary

VALIDATION_FRACTION = 0.1  # of D_T's files
TRACKER_SETS = ("train", "validation", "held_out")
# Clips the humanoid cannot track under the tracking task's terminations (they lie on the floor or
# land on the hands): left out of training, still measured in the report of their group.
UNTRACKABLE = ("crawl", "getup_facedown", "getup_faceup", "roll", "backflip", "sideflip", "cartwheel")
STANDING_SPEED = 0.1  # m/s: a clip's end is standing when its pelvis moves slower over 5 frames
STANDING_SECONDS = 10.0
KEYFRAME_SHARE = 0.1  # the held keyframe's sampling weight, as a share of the data's standing clips'
LOOP_SECONDS = 10.0


def tracker_set(clip_id: str) -> str:
    """'train', 'validation' or 'held_out' for a clip of the cache."""
    if split_of(clip_id) == "held_out":
        return "held_out"
    wider = HELD_OUT_FRACTION + VALIDATION_FRACTION * (1.0 - HELD_OUT_FRACTION)
    return "validation" if split_of(clip_id, held_out=wider) == "held_out" else "train"


def select_clips(dataset, which: str, groups: tuple[str, ...] | None = None, trackable_only: bool = True) -> list[int]:
    """Indices of the dataset's clips in tracker set ``which`` (and ``groups``, prefixes of the group names)."""
    if which not in TRACKER_SETS:
        raise ValueError(f"unknown tracker set {which!r}; choose one of {TRACKER_SETS}")
    picks = []
    for i, c in enumerate(dataset.clips):
        if tracker_set(c.id) != which or (groups and not c.group.startswith(groups)):
            continue
        if trackable_only and any(Path(c.id).stem.endswith(u) for u in UNTRACKABLE):
            continue
        picks.append(i)
    return picks


def standing_frames(root: np.ndarray, fps: float) -> list[int]:
    """Which of the first and last frames of a pelvis track (T, 3) are standing still."""
    out = []
    for frame, span in ((0, root[:6]), (len(root) - 1, root[-6:])):
        if len(span) == 6 and np.linalg.norm(np.diff(span, axis=0), axis=1).max() * fps < STANDING_SPEED:
            out.append(frame)
    return out


def build_tracker_library(
    cache: str | Path,
    which: str,
    out: str | Path,
    groups: tuple[str, ...] | None = None,
    standing: int = 0,
    max_clips: int | None = None,
    seed: int = 0,
    progress: bool = True,
) -> MotionLibrary:
    """A library of tracker set ``which`` of the cache, saved to ``out``: each clip weighted by its
    frames (start bins uniform in time), plus ``standing`` standing clips (10 s each) drawn evenly
    from the standing first and last frames found, and with them the model's standing keyframe held, weighted
    ``KEYFRAME_SHARE`` of their weight (Track-v1's packaged clips stand in it, a pose no capture holds)."""
    from tqdm import tqdm

    from hsn_sim.data.dataset import Dataset
    from hsn_sim.envs.library import make_clip
    from hsn_sim.envs.tracking.references import held, standing_pose
    from hsn_sim.sim.ik import Retargeter
    from hsn_sim.sim.reference import ReferenceTrajectory

    ds = Dataset.load(cache)
    picks = select_clips(ds, which, groups)
    if not picks:
        raise ValueError(f"{cache}: no clips in tracker set {which!r}" + (f" of groups {list(groups)}" if groups else ""))
    rng = np.random.default_rng(seed)
    if max_clips and len(picks) > max_clips:
        picks = sorted(rng.choice(picks, max_clips, replace=False).tolist())
    ik = Retargeter()
    clips, still = [], []
    for i in tqdm(picks, desc=f"{which} library", disable=not progress):
        motion = ds.motion(i)
        if ds.clips[i].loop:
            motion = motion.unrolled(int(LOOP_SECONDS * motion.fps))
        ref = ReferenceTrajectory.from_motion(motion, ik)
        clips.append(make_clip(ref, ds.clips[i].id, ik.humanoid))
        still += [(len(clips) - 1, f) for f in standing_frames(motion.positions[:, 0], motion.fps)]
    if standing and still:
        chosen = np.linspace(0, len(still) - 1, min(standing, len(still))).round().astype(int)
        for k in chosen:
            c, f = still[k]
            clips.append(held(clips[c].qpos[f], STANDING_SECONDS, name=f"standing:{clips[c].name}@{f}"))
    weights = np.array([len(c) for c in clips], dtype=float)
    if standing and still:
        clips.append(held(standing_pose(), STANDING_SECONDS, name="standing:keyframe"))
        weights = np.append(weights, KEYFRAME_SHARE * len(chosen) * len(clips[-1]))
    library = MotionLibrary(clips, weights=weights)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    library.save(out)
    return library
