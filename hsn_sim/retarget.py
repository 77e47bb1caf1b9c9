"""Retargeting any source skeleton onto the canonical one.

A joint map says, for each of the 21 canonical joints, which point of the source skeleton it
corresponds to: a source joint by name, a point between two joints (``{"lerp": [A, B, t]}``), or
a point fixed in a joint's frame (``{"offset": [A, [x, y, z]]}``, source units and axes) for
joints the source lacks.

The canonical pose is then rebuilt with the canonical bone lengths, exactly:
- the pelvis and the chest are rigid bodies with three children each; their orientation comes
  from the source (left-right axis from the hips / shoulders, up from pelvis-to-spine /
  chest-to-neck) and their children sit at the canonical rest offsets in that frame, as they do
  on the MuJoCo humanoid;
- every other bone takes the direction of the corresponding source segment (rotation transfer
  up to the twist about the bone, which joint centres do not show);
- the root translation is scaled by canonical / source leg length, so strides fit the new legs;
- the motion is resampled to 30 fps and put on the ground (see :func:`ground_offset`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from hsn_sim.io.source import MAX_DISTANCE_M, MotionFileError, SourceMotion
from hsn_sim.motion import FPS, Motion, sole_points
from hsn_sim.skeleton import Skeleton, canonical

# Rigid bodies with several children: (left point, right point, up point) that fix their frame.
# From source points the chest takes its left-right axis from the shoulders, since some sources
# put both clavicle joints on the spine; on a canonical pose its own children fix it exactly.
_FRAME_BODIES = {
    "pelvis": ("left_hip", "right_hip", "spine"),
    "chest": ("left_shoulder", "right_shoulder", "neck"),
}
_CANONICAL_FRAME_BODIES = {
    "pelvis": ("left_hip", "right_hip", "spine"),
    "chest": ("left_clavicle", "right_clavicle", "neck"),
}

BUILTIN_MAPS = ("bandai", "cmu", "cmu-3dsmax", "cmu-asf", "deepmimic", "hsn_sim")


@dataclass(frozen=True)
class JointMap:
    name: str
    joints: dict  # canonical joint -> source spec
    description: str = ""
    first_frame: int = 0  # frames before it are calibration poses, not motion
    canonical_source: bool = False  # already on the canonical skeleton: keep the feet and height as they are

    def source_joints(self) -> set[str]:
        """Every source joint name the map refers to."""
        names = set()
        for spec in self.joints.values():
            if isinstance(spec, str):
                names.add(spec)
            elif "lerp" in spec:
                names.update(spec["lerp"][:2])
            else:
                names.add(spec["offset"][0])
        return names

    def missing_in(self, source_names) -> list[str]:
        return sorted(self.source_joints() - set(source_names))


def parse_joint_map(data: dict, origin: str, skeleton: Skeleton | None = None) -> JointMap:
    """Validate a joint map; errors name the file and the offending joint."""
    skeleton = skeleton or canonical()
    joints = data.get("joints") if isinstance(data, dict) else None
    if not isinstance(joints, dict):
        raise ValueError(f"{origin}: a joint map is a JSON object with a 'joints' object (canonical joint -> source joint)")
    unknown = [k for k in joints if k not in skeleton.names]
    if unknown:
        raise ValueError(f"{origin}: unknown canonical joint(s) {unknown}; valid canonical joints: {', '.join(skeleton.names)}")
    missing = [n for n in skeleton.names if n not in joints]
    if missing:
        raise ValueError(f"{origin}: joint map does not map canonical joint(s) {missing}")
    for key, spec in joints.items():
        ok = isinstance(spec, str)
        if isinstance(spec, dict) and "lerp" in spec:
            a = spec["lerp"]
            ok = isinstance(a, list) and len(a) == 3 and all(isinstance(x, str) for x in a[:2]) and isinstance(a[2], (int, float))
        elif isinstance(spec, dict) and "offset" in spec:
            a = spec["offset"]
            ok = isinstance(a, list) and len(a) == 2 and isinstance(a[0], str) and isinstance(a[1], list) and len(a[1]) == 3
        if not ok:
            raise ValueError(
                f"{origin}: canonical joint {key!r}: {spec!r} is not a source joint name, "
                '{"lerp": [A, B, t]} or {"offset": [A, [x, y, z]]}'
            )
    first_frame = data.get("first_frame", 0)
    if not isinstance(first_frame, int) or first_frame < 0:
        raise ValueError(f"{origin}: 'first_frame' must be a non-negative integer, got {first_frame!r}")
    return JointMap(
        name=str(data.get("name", Path(origin).stem)),
        joints=dict(joints),
        description=str(data.get("description", "")),
        first_frame=first_frame,
        canonical_source=bool(data.get("canonical_source", False)),
    )


def load_joint_map(name_or_path: str | Path) -> JointMap:
    """A built-in joint map by name (see BUILTIN_MAPS) or a user's JSON file."""
    if str(name_or_path) in BUILTIN_MAPS:
        text = (resources.files("hsn_sim.data") / "joint_maps" / f"{name_or_path}.json").read_text()
        return parse_joint_map(json.loads(text), f"built-in joint map {name_or_path!r}")
    path = Path(name_or_path)
    if not path.is_file():
        raise FileNotFoundError(
            f"joint map {str(name_or_path)!r} is neither a built-in map ({', '.join(BUILTIN_MAPS)}) nor a file"
        )
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}:{exc.lineno}: invalid JSON in joint map: {exc.msg}") from None
    return parse_joint_map(data, str(path))


def detect_joint_map(source: SourceMotion, candidates=BUILTIN_MAPS) -> JointMap:
    """The first built-in map whose source joints are all present; else one found from the joint names and
    tree (:mod:`hsn_sim.automap`), which refuses clearly what it cannot map."""
    from hsn_sim.automap import auto_joint_map

    for name in candidates:
        jm = load_joint_map(name)
        if not jm.missing_in(source.names):
            return jm
    return auto_joint_map(source)[0]


def source_points(source: SourceMotion, joint_map: JointMap, skeleton: Skeleton | None = None) -> np.ndarray:
    """(T, 21, 3) source-space points that correspond to the canonical joints."""
    skeleton = skeleton or canonical()
    missing = joint_map.missing_in(source.names)
    if missing:
        wanted = [k for k, v in joint_map.joints.items() if isinstance(v, str) and v in missing]
        raise MotionFileError(
            source.path,
            f"joint map {joint_map.name!r} cannot be applied: source joints {missing} not in the file "
            f"(needed for canonical joints {wanted or 'derived points'}); source joints found: {', '.join(source.names)}",
        )
    out = np.empty((source.num_frames, skeleton.num_joints, 3))
    for j, name in enumerate(skeleton.names):
        spec = joint_map.joints[name]
        if isinstance(spec, str):
            out[:, j] = source.positions[:, source.index(spec)]
        elif "lerp" in spec:
            a, b, t = spec["lerp"]
            out[:, j] = (1 - t) * source.positions[:, source.index(a)] + t * source.positions[:, source.index(b)]
        else:
            a, offset = spec["offset"]
            k = source.index(a)
            out[:, j] = source.positions[:, k] + source.rotations[:, k] @ np.asarray(offset, dtype=float)
    return out


def to_z_up(points: np.ndarray, up_axis: str) -> np.ndarray:
    """Convert Y-up coordinates to Z-up by a proper rotation (x, y, z) -> (x, -z, y)."""
    if up_axis == "z":
        return points
    if up_axis != "y":
        raise ValueError(f"unsupported up axis {up_axis!r}")
    return np.stack([points[..., 0], -points[..., 2], points[..., 1]], axis=-1)


def resample(points: np.ndarray, times: np.ndarray, fps: float, loop: bool = False) -> np.ndarray:
    """Linear interpolation of (T, ...) samples taken at ``times`` onto a uniform grid at ``fps``.

    A looping clip keeps its last frame (the wrap-around pose): its grid is stretched by less
    than half a frame so that a whole number of frames spans the cycle.
    """
    duration = times[-1] - times[0]
    if loop:
        steps = max(int(round(duration * fps)), 1)
        grid = times[0] + np.arange(steps + 1) * (duration / steps)
    else:
        grid = times[0] + np.arange(int(np.floor(duration * fps + 1e-6)) + 1) / fps
    n = len(grid)
    if len(times) == 1:
        return points.copy()
    flat = points.reshape(points.shape[0], -1)
    idx = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 2)
    t0, t1 = times[idx], times[idx + 1]
    w = ((grid - t0) / np.maximum(t1 - t0, 1e-12))[:, None]
    out = (1 - w) * flat[idx] + w * flat[idx + 1]
    return out.reshape((n,) + points.shape[1:])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation whose columns are forward, left, up (left exact, up made orthogonal)."""
    y = _unit(left)
    z = _unit(up - np.sum(up * y, axis=-1, keepdims=True) * y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def frame_body_rotations(points: np.ndarray, skeleton: Skeleton, canonical_pose: bool = False) -> dict[int, np.ndarray]:
    """World rotations (T, 3, 3) of the rigid multi-child bodies (pelvis, chest), keyed by joint index,
    from source points or (``canonical_pose``) from a pose already on the canonical skeleton."""
    idx = skeleton.index
    bodies = _CANONICAL_FRAME_BODIES if canonical_pose else _FRAME_BODIES
    return {
        idx(body): _frame(points[:, idx(left)] - points[:, idx(right)], points[:, idx(up)] - points[:, idx(body)])
        for body, (left, right, up) in bodies.items()
    }


def fit_skeleton(points: np.ndarray, skeleton: Skeleton | None = None, canonical_source: bool = False) -> np.ndarray:
    """Canonical joint positions (T, 21, 3) that follow source points (Z up) with canonical bone lengths.

    ``canonical_source``: the points already are a canonical pose; it is reproduced exactly
    (no foot levelling).
    """
    sk = skeleton or canonical()
    idx = sk.index
    legs = []
    for side in ("left", "right"):
        hip, knee, ankle = (points[:, idx(f"{side}_{n}")] for n in ("hip", "knee", "ankle"))
        legs.append(np.linalg.norm(knee - hip, axis=-1) + np.linalg.norm(ankle - knee, axis=-1))
    source_leg = float(np.median(np.concatenate(legs)))
    if not source_leg > 0:
        raise ValueError("source legs have zero length: the joint map points hip, knee and ankle at one place")
    scale = sk.leg_length / source_leg

    out = np.empty_like(points)
    out[:, 0] = points[:, 0] * scale
    frames = frame_body_rotations(points, sk, canonical_pose=canonical_source)
    for j in range(1, sk.num_joints):
        p = sk.parents[j]
        if p in frames:
            out[:, j] = out[:, p] + frames[p] @ sk.offsets[j]
        else:
            out[:, j] = out[:, p] + sk.bone_lengths[j] * _unit(points[:, j] - points[:, p])
    pelvis_left = frames[0][:, :, 1]
    for side in ("left", "right") if not canonical_source else ():
        ankle, toe = idx(f"{side}_ankle"), idx(f"{side}_toe")
        foot = _level_foot(out[:, toe] - out[:, ankle], sk.offsets[toe], pelvis_left)
        out[:, toe] = out[:, ankle] + sk.bone_lengths[toe] * foot
    return out


def _pitch(v: np.ndarray) -> np.ndarray:
    return np.arctan2(v[..., 2], np.linalg.norm(v[..., :2], axis=-1))


def _level_foot(
    foot: np.ndarray, rest: np.ndarray, left: np.ndarray, stance_fraction: float = 0.2, max_correction: float = 0.5
) -> np.ndarray:
    """Unit ankle-to-toe directions re-pitched so that the foot is flat when planted.

    Source skeletons place the ankle and the ball of the foot at other heights above the sole
    than the canonical foot, so the same foot pose has another pitch. The correction is one angle
    per foot and clip: the canonical rest pitch minus the median source pitch over the frames in
    which the foot turns least (the stance), clamped to +-0.5 rad. It turns the foot about the
    pelvis' left-right axis (made perpendicular to the foot), which stays defined when the foot
    points straight down.
    """
    foot = _unit(foot)
    if len(foot) < 2:
        return foot
    turn = np.linalg.norm(np.diff(foot, axis=0), axis=-1)
    turn = np.concatenate([turn[:1], turn])
    stance = turn <= np.quantile(turn, stance_fraction)
    correction = float(np.clip(_pitch(rest) - np.median(_pitch(foot[stance])), -max_correction, max_correction))
    axis = _unit(left - np.sum(left * foot, axis=-1, keepdims=True) * foot)
    # turning by -correction about the left axis raises the toe by +correction (Rodrigues, axis perpendicular to foot)
    return foot * np.cos(correction) + np.cross(-axis, foot) * np.sin(correction)


def ground_offset(positions: np.ndarray, skeleton: Skeleton | None = None) -> float:
    """Height of the floor under a motion: the 10th percentile of the per-frame lowest sole point.

    A percentile rather than the minimum, so a single frame of foot penetration in the source
    does not lift the whole clip; for motions that stand on their feet at least a tenth of the
    time (locomotion, gestures) this is the contact height.
    """
    lowest = sole_points(positions, skeleton)[..., 2].min(axis=-1)
    return float(np.percentile(lowest, 10))


def _check_distance(source: SourceMotion, positions: np.ndarray, times: np.ndarray, fps: float) -> None:
    """Refuse a motion that leaves the stage (MAX_DISTANCE_M, in metres after scaling), naming the source frame."""
    far = ~(np.abs(positions).max(axis=2) <= MAX_DISTANCE_M)
    if far.any():
        t, j = (int(v) for v in np.argwhere(far)[0])
        frame = int(np.argmin(np.abs(np.asarray(times) - (times[0] + t / fps))))
        frame += source.num_frames - len(times)  # the frames the joint map skips
        value = float(np.abs(positions[t, j]).max())
        raise MotionFileError(
            source.path,
            f"a joint is {value:.3g} m from the origin, beyond the {MAX_DISTANCE_M:g} m a capture stage spans",
            line=source.line_of(frame),
            frame=frame,
            joint=canonical().names[j],
        )


def retarget(source: SourceMotion, joint_map: JointMap, fps: float = FPS, provenance: dict | None = None) -> Motion:
    """Canonical Motion at ``fps`` from a source motion and its joint map."""
    source.check_finite()
    first = joint_map.first_frame
    if source.num_frames <= first + 1:
        raise MotionFileError(
            source.path, f"only {source.num_frames} frames; joint map {joint_map.name!r} skips the first {first}"
        )
    points = to_z_up(source_points(source, joint_map), source.up_axis)[first:]
    times = source.meta.get("times")
    times = np.asarray(times)[first:] if times is not None else np.arange(first, source.num_frames) / source.fps
    if abs(source.fps - fps) > 1e-6 or source.meta.get("times") is not None:
        points = resample(points, times, fps, loop=source.loop)
    positions = fit_skeleton(points, canonical_source=joint_map.canonical_source)
    if not joint_map.canonical_source:
        positions[..., 2] -= ground_offset(positions)
    _check_distance(source, positions, times, fps)
    prov = {
        "source": source.path,
        "format": source.meta.get("format"),
        "joint_map": joint_map.name,
        "source_fps": source.fps,
        "source_frames": source.num_frames - first,
        "loop": source.loop,
    }
    prov.update(provenance or {})
    return Motion(positions, fps, prov)
