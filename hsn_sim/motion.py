"""Motion: world joint positions of the canonical skeleton over time, with route, contacts and provenance.

Everything that is derived from the positions (the paper's moving route: root position and
velocity, foot positions and velocities; foot contacts; the facing direction) is computed from
them on demand, so a Motion never disagrees with itself.
"""

from __future__ import annotations

import functools
import json
import zipfile
from pathlib import Path

import numpy as np

from hsn_sim.io.source import MAX_DISTANCE_M
from hsn_sim.skeleton import Skeleton, canonical

FPS = 30.0
FORMAT_VERSION = 1

# Foot contact: a sole point touches the ground when it is this low and this slow (horizontally).
CONTACT_HEIGHT = 0.04  # m
CONTACT_SPEED = 0.6  # m/s


class MotionError(ValueError):
    """An invalid Motion (wrong shape, NaN, bad file)."""


def check_positions(positions: np.ndarray, skeleton: Skeleton, what: str = "motion") -> None:
    if positions.ndim != 3 or positions.shape[1:] != (skeleton.num_joints, 3):
        raise MotionError(f"{what}: positions must have shape (T, {skeleton.num_joints}, 3), got {positions.shape}")
    if positions.shape[0] == 0:
        raise MotionError(f"{what}: motion has no frames")
    bad = ~np.isfinite(positions).all(axis=2)
    if bad.any():
        t, j = np.argwhere(bad)[0]
        raise MotionError(f"{what}: NaN or inf at frame {t}, joint {skeleton.names[j]!r} ({int(bad.sum())} values in all)")


def _foot_frame_coefficients(skeleton: Skeleton) -> np.ndarray:
    """Sole points below the ankle and toe joints, in (forward, up) coordinates of the rest foot.

    The foot frame is spanned by the ankle-to-toe direction and the world up made orthogonal to
    it (the foot is taken not to roll sideways, which joint centres cannot tell).
    """
    rest = skeleton.rest_positions
    coeffs = []
    for side in ("left", "right"):
        ankle, toe = rest[skeleton.index(f"{side}_ankle")], rest[skeleton.index(f"{side}_toe")]
        fwd = (toe - ankle) / np.linalg.norm(toe - ankle)
        up = np.array([0.0, 0.0, 1.0]) - fwd[2] * fwd
        up /= np.linalg.norm(up)
        for joint in (ankle, toe):
            down = np.array([0.0, 0.0, -joint[2]])  # from the joint straight down to the sole at z = 0
            coeffs.append([down @ fwd, down @ up])
    return np.array(coeffs)  # (4, 2): left ankle, left toe, right ankle, right toe


def sole_points(positions: np.ndarray, skeleton: Skeleton | None = None) -> np.ndarray:
    """(T, 4, 3) points of the soles under the left ankle, left toe, right ankle and right toe."""
    skeleton = skeleton or canonical()
    coeffs = _foot_frame_coefficients(skeleton)
    out = np.empty(positions.shape[:-2] + (4, 3))
    for k, side in enumerate(("left", "right")):
        ankle = positions[..., skeleton.index(f"{side}_ankle"), :]
        toe = positions[..., skeleton.index(f"{side}_toe"), :]
        fwd = toe - ankle
        fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
        up = np.zeros_like(fwd)
        up[..., 2] = 1.0
        up -= fwd[..., 2:3] * fwd
        up /= np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
        for m, joint in enumerate((ankle, toe)):
            a, b = coeffs[2 * k + m]
            out[..., 2 * k + m, :] = joint + a * fwd + b * up
    return out


def contacts_of_soles(sole: np.ndarray, sole_velocity: np.ndarray) -> np.ndarray:
    """(..., 4) bool of sole points (..., 4, 3) and their velocities: on the ground when below
    CONTACT_HEIGHT and horizontally slower than CONTACT_SPEED."""
    speed = np.linalg.norm(sole_velocity[..., :2], axis=-1)
    return (sole[..., 2] < CONTACT_HEIGHT) & (speed < CONTACT_SPEED)


def facing_directions(positions: np.ndarray, skeleton: Skeleton | None = None) -> np.ndarray:
    """(T, 2) unit ground-plane facing direction: perpendicular to the hips' and shoulders' left-right axis."""
    skeleton = skeleton or canonical()
    idx = skeleton.indices(["left_hip", "right_hip", "left_shoulder", "right_shoulder"])
    p = positions[..., idx, :]
    across = (p[..., 0, :] - p[..., 1, :]) + (p[..., 2, :] - p[..., 3, :])  # points to the character's left
    fwd = np.stack([across[..., 1], -across[..., 0]], axis=-1)  # left x up
    return fwd / np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)


def velocity(x: np.ndarray, fps: float) -> np.ndarray:
    """Per-frame velocity by finite differences (central inside, one-sided at the ends)."""
    if x.shape[0] < 2:
        return np.zeros_like(x)
    return np.gradient(x, 1.0 / fps, axis=0)


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Motion:
    """Canonical-skeleton motion: ``positions`` (T, 21, 3) in metres, Z up, at ``fps`` frames per second.

    ``provenance`` records where it came from (file, format, labels, frame range); it is kept
    through slicing and saved with the motion.
    """

    def __init__(self, positions: np.ndarray, fps: float = FPS, provenance: dict | None = None, skeleton: Skeleton | None = None):
        self.skeleton = skeleton or canonical()
        positions = np.array(positions, dtype=np.float64)  # a copy: the motion owns its (read-only) frames
        check_positions(positions, self.skeleton, (provenance or {}).get("source", "motion"))
        if not fps > 0:
            raise MotionError(f"fps must be positive, got {fps}")
        self.positions = positions
        self.positions.setflags(write=False)
        self.fps = float(fps)
        self.provenance = dict(provenance or {})

    def __len__(self) -> int:
        return self.positions.shape[0]

    def __repr__(self) -> str:
        src = self.provenance.get("source", "?")
        return f"Motion({len(self)} frames at {self.fps:g} fps, {self.duration:.2f} s, from {src})"

    @property
    def num_frames(self) -> int:
        return len(self)

    @property
    def duration(self) -> float:
        return len(self) / self.fps

    # --- the moving route (paper: root position and velocity, foot positions and velocities) ---
    @property
    def root_positions(self) -> np.ndarray:
        return self.positions[:, 0]

    @functools.cached_property
    def root_velocities(self) -> np.ndarray:
        return velocity(self.root_positions, self.fps)

    @functools.cached_property
    def foot_positions(self) -> np.ndarray:
        """(T, 4, 3) sole points: left ankle, left toe, right ankle, right toe."""
        return sole_points(self.positions, self.skeleton)

    @functools.cached_property
    def foot_velocities(self) -> np.ndarray:
        return velocity(self.foot_positions, self.fps)

    def route(self) -> np.ndarray:
        """(T, 30) the moving route: root position (3), root velocity (3), foot positions (12), foot velocities (12)."""
        T = len(self)
        return np.concatenate(
            [self.root_positions, self.root_velocities, self.foot_positions.reshape(T, 12), self.foot_velocities.reshape(T, 12)],
            axis=1,
        )

    @functools.cached_property
    def contacts(self) -> np.ndarray:
        """(T, 4) bool: each sole point is on the ground (see :func:`contacts_of_soles`)."""
        return contacts_of_soles(self.foot_positions, self.foot_velocities)

    @functools.cached_property
    def facing(self) -> np.ndarray:
        """(T, 2) unit ground-plane facing direction."""
        return facing_directions(self.positions, self.skeleton)

    # --- editing ---
    def _derived(self, positions: np.ndarray, **changes) -> Motion:
        prov = dict(self.provenance)
        prov.update(changes)
        return Motion(positions, self.fps, prov, self.skeleton)

    def slice(self, start: int, stop: int) -> Motion:
        if not 0 <= start < stop <= len(self):
            raise MotionError(f"frame range [{start}, {stop}) outside a motion of {len(self)} frames")
        offset = self.provenance.get("frame_start", 0)
        return self._derived(self.positions[start:stop], frame_start=offset + start, frame_stop=offset + stop)

    def transformed(self, yaw: float = 0.0, translation=(0.0, 0.0, 0.0)) -> Motion:
        """Rotated by ``yaw`` about the world Z axis through the origin, then translated."""
        rot = rotation_z(yaw)
        return self._derived(self.positions @ rot.T + np.asarray(translation, dtype=float))

    def canonical_frame_transform(self, frame: int = 0) -> tuple[float, np.ndarray]:
        """(yaw, translation) that put the root over the origin, facing +X, at ``frame``."""
        fx, fy = self.facing[frame]
        yaw = -np.arctan2(fy, fx)
        root = rotation_z(yaw) @ self.root_positions[frame]
        return yaw, np.array([-root[0], -root[1], 0.0])

    def canonicalized(self, frame: int = 0) -> Motion:
        """The motion moved so that at ``frame`` the root is over the origin and the character faces +X."""
        yaw, shift = self.canonical_frame_transform(frame)
        return self.transformed(yaw, shift)

    def unrolled(self, min_frames: int, turn: float = 0.0) -> Motion:
        """A looping clip (last frame = first pose, moved) repeated until it has at least ``min_frames``.

        Each repetition is the previous one carried by the ground-plane rigid motion (yaw and
        translation) that takes the first frame's root and facing to the last frame's, turned by a
        further ``turn`` radians per cycle (a straight walk cycle becomes a curve).
        """
        if len(self) < 3:
            raise MotionError("a looping clip needs at least 3 frames to unroll")
        f0, f1 = self.facing[0], self.facing[-1]
        yaw = np.arctan2(f1[1], f1[0]) - np.arctan2(f0[1], f0[0]) + turn
        rot = rotation_z(yaw)
        r0, r1 = self.root_positions[0], self.root_positions[-1]
        shift = np.array([r1[0], r1[1], 0.0]) - rot @ np.array([r0[0], r0[1], 0.0])
        parts, last = [self.positions], self.positions
        while sum(len(p) for p in parts) < min_frames:
            last = last @ rot.T + shift
            parts.append(last[1:])
        return self._derived(np.concatenate(parts), unrolled=True)

    # --- files ---
    def save(self, path: str | Path) -> None:
        """Save as ``.npz`` (positions, fps, provenance as JSON, format version)."""
        np.savez_compressed(
            path,
            positions=self.positions,
            fps=np.float64(self.fps),
            provenance=np.array(json.dumps(self.provenance)),
            joint_names=np.array(self.skeleton.names),
            format_version=np.int64(FORMAT_VERSION),
        )

    @classmethod
    def load(cls, path: str | Path) -> Motion:
        try:
            with np.load(path, allow_pickle=False) as f:
                version = int(f["format_version"])
                if version != FORMAT_VERSION:
                    raise MotionError(f"{path}: motion format version {version}, this hsn_sim reads version {FORMAT_VERSION}")
                names = tuple(str(n) for n in f["joint_names"])
                if names != canonical().names:
                    raise MotionError(f"{path}: saved for another skeleton (joints {names[:3]}...)")
                positions, fps = f["positions"], float(f["fps"])
                provenance = json.loads(str(f["provenance"]))
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            if isinstance(exc, MotionError):
                raise
            raise MotionError(f"{path}: not a hsn_sim motion file ({type(exc).__name__}: {exc})") from None
        far = ~(np.abs(np.asarray(positions, dtype=np.float64)).max(axis=(1, 2)) <= MAX_DISTANCE_M)  # NaN too
        if far.any():
            t = int(np.argmax(far))
            raise MotionError(f"{path}: frame {t} is not finite or beyond {MAX_DISTANCE_M:g} m from the origin")
        provenance.setdefault("source", str(path))
        return cls(positions, fps, provenance)
