"""A motion as a file describes it: the file's own skeleton, its units and axes, its frame rate."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# What a capture can plausibly hold; beyond these a file is refused rather than carried into the cache.
MIN_FPS, MAX_FPS = 1.0, 1000.0
MAX_CLIP_SECONDS = 1800.0  # 30 min: the longest public takes last a few minutes
MAX_DISTANCE_M = 500.0  # from the origin: a capture stage spans tens of metres
MAX_SOURCE_VALUE = 1e7  # any coordinate or angle in the file's own units (1e7 mm = 10 km)


class MotionFileError(ValueError):
    """A motion file that cannot be read; the message names the file and, where known, the line,
    frame and joint."""

    def __init__(self, path, message: str, *, line: int | None = None, frame: int | None = None, joint: str | None = None):
        self.path = str(path)
        self.line, self.frame, self.joint = line, frame, joint
        where = self.path + (f":{line}" if line is not None else "")
        extra = []
        if frame is not None:
            extra.append(f"frame {frame}")
        if joint is not None:
            extra.append(f"joint {joint!r}")
        super().__init__(f"{where}: {message}" + (f" ({', '.join(extra)})" if extra else ""))


@dataclass
class SourceMotion:
    """World-space joints of a motion on its source skeleton.

    ``positions`` are in the file's units with its up axis; ``rotations`` are the joints' world
    orientations (identity for points without one, such as BVH End Sites).
    """

    path: str
    names: list[str]
    parents: np.ndarray  # (J,) int, -1 for roots
    positions: np.ndarray  # (T, J, 3)
    rotations: np.ndarray  # (T, J, 3, 3)
    fps: float
    up_axis: str = "y"
    loop: bool = False  # the last frame wraps around to the first (DeepMimic "Loop": "wrap")
    meta: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return self.positions.shape[0]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.path}: no joint {name!r}; joints found: {', '.join(self.names)}") from None

    def line_of(self, frame: int) -> int | None:
        """The file line holding source frame ``frame``, for readers that record where the frames start."""
        if "frame_lines" in self.meta:  # AMC: a frame spans several lines; this is its number's
            return self.meta["frame_lines"][frame]
        first = self.meta.get("first_frame_line")
        return first + frame if first is not None else None

    def error(self, message: str, frame: int | None = None, joint: int | None = None) -> MotionFileError:
        line = self.line_of(frame) if frame is not None else None
        return MotionFileError(self.path, message, line=line, frame=frame, joint=self.names[joint] if joint is not None else None)

    def check_finite(self) -> None:
        bad = ~np.isfinite(self.positions).all(axis=2)
        if bad.any():
            t, j = np.argwhere(bad)[0]
            raise self.error("non-finite joint position", int(t), int(j))

    def check_plausible(self) -> None:
        """Refuse what no capture holds: a frame rate outside MIN_FPS..MAX_FPS, a clip longer than
        MAX_CLIP_SECONDS, coordinates that are not finite or beyond MAX_SOURCE_VALUE (every reader calls this)."""
        if not MIN_FPS <= self.fps <= MAX_FPS:  # NaN fails too
            raise MotionFileError(
                self.path, f"frame rate {self.fps:g} fps is outside {MIN_FPS:g}-{MAX_FPS:g} fps", line=self.meta.get("fps_line")
            )
        times = self.meta.get("times")
        seconds = times[-1] if times else self.num_frames / self.fps
        if seconds > MAX_CLIP_SECONDS:
            raise MotionFileError(
                self.path,
                f"{seconds:.0f} s long ({self.num_frames} frames at {self.fps:g} fps); the limit is {MAX_CLIP_SECONDS:g} s",
            )
        self.check_finite()
        big = np.abs(self.positions).max(axis=2) > MAX_SOURCE_VALUE
        if big.any():
            t, j = (int(v) for v in np.argwhere(big)[0])
            value = float(np.abs(self.positions[t, j]).max())
            raise self.error(f"joint position {value:.3g} (file units) is implausibly far from the origin", t, j)


def check_angles(path: str, degrees: np.ndarray, joint_of: Callable[[int], str], first_line: int | None = None) -> None:
    """Refuse rotation channels (T, C) in degrees beyond MAX_SOURCE_VALUE / 100 (1e5 degrees, about 280 turns)."""
    big = ~(np.abs(degrees) <= MAX_SOURCE_VALUE / 100)
    if big.any():
        t, c = (int(v) for v in np.argwhere(big)[0])
        raise MotionFileError(
            path,
            f"rotation of {degrees[t, c]:.3g} degrees is implausible",
            line=first_line + t if first_line is not None else None,
            frame=t,
            joint=joint_of(c),
        )


def forward_kinematics(parents: np.ndarray, translations: np.ndarray, local_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions and rotations from per-joint local translations (T, J, 3) and rotations (T, J, 3, 3).

    Each joint's frame sits at its parent's frame moved by the translation (in the parent's
    frame) and turned by the local rotation. Parents must come before children.
    """
    T, J = translations.shape[:2]
    pos = np.empty((T, J, 3))
    rot = np.empty((T, J, 3, 3))
    for j in range(J):
        p = parents[j]
        if p < 0:
            pos[:, j] = translations[:, j]
            rot[:, j] = local_rot[:, j]
        else:
            pos[:, j] = pos[:, p] + np.einsum("tij,tj->ti", rot[:, p], translations[:, j])
            rot[:, j] = rot[:, p] @ local_rot[:, j]
    return pos, rot


def sniff_format(head: bytes) -> str | None:
    """Recognise a file's format from its first bytes: 'bvh', 'asf', 'amc', 'deepmimic', 'deepmimic-character',
    'labels' (Bandai-Namco label JSON), 'zip', 'tar' or None."""
    if head.startswith(b"PK\x03\x04"):
        return "zip"
    if head.startswith(b"\xfd7zXZ\x00") or head.startswith(b"\x1f\x8b") or head.startswith(b"BZh") or head[257:262] == b"ustar":
        return "tar"
    text = head.lstrip(b"\xef\xbb\xbf").decode("utf-8", errors="replace")
    stripped = text.lstrip()
    first = stripped.split(None, 1)[0] if stripped else ""
    if first.upper() == "HIERARCHY":
        return "bvh"
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    if lines and lines[0].startswith(":") and any(ln.startswith(":bonedata") or ln.startswith(":version") for ln in lines):
        return "asf"
    if lines and lines[0].upper().startswith((":FULLY-SPECIFIED", ":DEGREES", ":RADIANS")):
        return "amc"
    if stripped.startswith("{"):
        compact = "".join(stripped.split())
        if '"Frames"' in compact or '"Loop"' in compact:
            return "deepmimic"
        if '"Skeleton"' in compact:
            return "deepmimic-character"
        if '"content"' in compact and '"style"' in compact:
            return "labels"
    return None


def read_text(path: str | Path, data: bytes | None = None) -> str:
    raw = Path(path).read_bytes() if data is None else data
    if not raw.strip():
        raise MotionFileError(path, "file is empty")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")
