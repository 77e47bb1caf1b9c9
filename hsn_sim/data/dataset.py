"""The imported dataset: clips from the cache, M-frame windows, the D_T / D_R split.

Windows are cut from each clip with a configurable stride. A clip shorter than M enters as one
shorter window when it has at least ``MIN_WINDOW`` frames (1 s); a looping clip (DeepMimic
``"Loop": "wrap"``) is first unrolled to M frames. Clips below the minimum are counted, never
dropped silently. The split is by file (see :func:`hsn_sim.data.importer.split_of`): no frame
of D_R is ever in D_T.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hsn_sim.data.cache import list_imports, read_import
from hsn_sim.motion import Motion

WINDOW = 120  # M, the paper's short-range clip length
STRIDE = 30
MIN_WINDOW = 30


@dataclass(frozen=True)
class Clip:
    id: str
    dataset: str  # the import it came from
    group: str
    split: str
    frames: int
    fps: float
    loop: bool
    content: str | None
    style: str | None
    description: str | None
    offset: int
    meta: dict


@dataclass(frozen=True)
class Window:
    clip: int  # index into Dataset.clips
    start: int
    stop: int

    @property
    def length(self) -> int:
        return self.stop - self.start


class Dataset:
    """Every clip of one or more imports in the cache."""

    def __init__(self, clips: list[Clip], positions: list[np.ndarray]):
        self.clips = clips
        self._positions = positions  # one float32 array per import, indexed by Clip.offset

    def __len__(self) -> int:
        return len(self.clips)

    @classmethod
    def load(cls, cache: str | Path, names: list[str] | None = None) -> Dataset:
        cache = Path(cache)
        available = list_imports(cache)  # refuses a --cache that is a file
        if not available:
            raise FileNotFoundError(f"{cache}: no imported data; run 'hsn-sim data import PATH' first")
        names = names or available
        unknown = [n for n in names if n not in available]
        if unknown:
            raise KeyError(f"{cache}: no import named {unknown}; imports found: {', '.join(available)}")
        clips, arrays = [], []
        for k, name in enumerate(names):
            index, positions, _ = read_import(cache, name)
            arrays.append(positions)
            for c in index["clips"]:
                clips.append(
                    Clip(
                        id=c["id"],
                        dataset=name,
                        group=c["group"],
                        split=c["split"],
                        frames=c["frames"],
                        fps=c["fps"],
                        loop=c["loop"],
                        content=c.get("content"),
                        style=c.get("style"),
                        description=c.get("description"),
                        offset=c["offset"],
                        meta={"array": k, "format": c["format"], "joint_map": c["joint_map"], "source_fps": c["source_fps"]},
                    )
                )
        return cls(clips, arrays)

    @classmethod
    def from_motions(cls, motions: list[Motion], split: str = "train", group: str = "motions") -> Dataset:
        """An in-memory dataset of canonical-skeleton motions (labels from their provenance)."""
        clips, offset = [], 0
        for m in motions:
            prov = m.provenance
            clips.append(
                Clip(
                    id=str(prov.get("source", f"motion{len(clips)}")),
                    dataset="memory",
                    group=group,
                    split=split,
                    frames=len(m),
                    fps=m.fps,
                    loop=False,
                    content=prov.get("content"),
                    style=prov.get("style"),
                    description=None,
                    offset=offset,
                    meta={"array": 0},
                )
            )
            offset += len(m)
        return cls(clips, [np.concatenate([m.positions for m in motions]).astype(np.float32)])

    def clip_index(self, clip_id: str) -> int:
        for i, c in enumerate(self.clips):
            if c.id == clip_id:
                return i
        raise KeyError(f"no clip {clip_id!r} in the dataset")

    def frames(self, i: int, which) -> np.ndarray:
        """Frames ``which`` (a slice or indices) of clip ``i``'s joint positions, without reading the rest."""
        c = self.clips[i]
        return np.asarray(self._positions[c.meta["array"]][c.offset : c.offset + c.frames][which], dtype=np.float64)

    def motion(self, i: int) -> Motion:
        c = self.clips[i]
        positions = np.asarray(self._positions[c.meta["array"]][c.offset : c.offset + c.frames], dtype=np.float64)
        return Motion(positions, c.fps, _provenance(c))

    def windows(
        self, split: str | None = None, length: int = WINDOW, stride: int = STRIDE, min_length: int = MIN_WINDOW
    ) -> list[Window]:
        """Windows of ``length`` frames every ``stride`` frames; see the module docstring for short and looping clips."""
        out = []
        for i, c in enumerate(self.clips):
            if split is not None and c.split != split:
                continue
            n = max(c.frames, length) if c.loop else c.frames
            if n >= length:
                out += [Window(i, s, s + length) for s in range(0, n - length + 1, stride)]
            elif n >= min_length:
                out.append(Window(i, 0, n))
        return out

    def window_motion(self, w: Window, canonical: bool = True) -> Motion:
        """The window as a Motion, by default in the canonical frame (root over the origin, facing +X at its first frame)."""
        c = self.clips[w.clip]
        if w.stop > c.frames:
            window = self.motion(w.clip).unrolled(w.stop).slice(w.start, w.stop)
        else:  # only the window's frames are read and checked, not the whole clip's
            positions = np.asarray(self._positions[c.meta["array"]][c.offset + w.start : c.offset + w.stop], dtype=np.float64)
            window = Motion(positions, c.fps, {**_provenance(c), "frame_start": w.start, "frame_stop": w.stop})
        return window.canonicalized(0) if canonical else window

    def window_id(self, w: Window) -> str:
        return f"{self.clips[w.clip].id}@{w.start}:{w.stop}"

    def parse_window_id(self, text: str) -> Window:
        """Inverse of :meth:`window_id`: ``CLIP@START:STOP``."""
        clip_id, _, span = text.rpartition("@")
        try:
            start, stop = (int(v) for v in span.split(":"))
        except ValueError:
            raise ValueError(f"window id {text!r} is not CLIP@START:STOP") from None
        i = self.clip_index(clip_id)
        c = self.clips[i]
        last = max(c.frames, WINDOW) if c.loop else c.frames  # a looping clip unrolls to one window, as in windows()
        if not 0 <= start < stop <= last or stop - start < 2:
            raise ValueError(
                f"window id {text!r}: clip {clip_id!r} has {c.frames} frames"
                + (f" (looping: windows up to frame {last})" if c.loop else "")
                + f"; give 0 <= START < STOP <= {last} with at least 2 frames"
            )
        return Window(i, start, stop)

    def summary(self, length: int = WINDOW, stride: int = STRIDE, min_length: int = MIN_WINDOW) -> dict:
        """Counts per group and split: files, frames, minutes, windows, and clips too short for a window."""
        rows: dict[tuple[str, str], Counter] = {}
        for split in ("train", "held_out"):
            wins = Counter(self.clips[w.clip].group for w in self.windows(split, length, stride, min_length))
            for c in self.clips:
                if c.split != split:
                    continue
                row = rows.setdefault((c.group, split), Counter())
                row["files"] += 1
                row["frames"] += c.frames
                short = (not c.loop) and c.frames < min_length
                row["too_short_files"] += short
                row["too_short_frames"] += c.frames if short else 0
            for g, n in wins.items():
                rows[(g, split)]["windows"] = n
        return {f"{g}/{s}": dict(v) for (g, s), v in sorted(rows.items())}

    def label_counts(self, key: str = "style") -> dict[str, dict[str, int]]:
        """Files per label and split, e.g. ``{"dataset-1_angry": {"train": 10, "held_out": 2}}``."""
        out: dict[str, Counter] = {}
        for c in self.clips:
            label = getattr(c, key)
            if label is not None:
                out.setdefault(label, Counter())[c.split] += 1
        return {k: dict(v) for k, v in sorted(out.items())}


# Content labels (after their dataset prefix, e.g. "dataset-2_walk") of the clips that move the character.
LOCOMOTION = ("walk", "run", "dash", "walk-back", "walk-left", "walk-right", "walk-turn-left", "walk-turn-right")
WALKS = ("walk", "walk-turn-left", "walk-turn-right")


def _provenance(c: Clip) -> dict:
    return {"source": c.id, "dataset": c.dataset, "group": c.group, "split": c.split, "content": c.content, "style": c.style}
