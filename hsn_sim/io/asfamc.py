"""Acclaim ASF (skeleton) and AMC (motion), the format the CMU motion-capture database serves.

Each ASF bone has a rest direction and length in world axes, an ``axis`` (the orientation of its
local frame C) and its degrees of freedom. A bone's motion rotation M is expressed in that local
frame, so its world rotation is W = W_parent C M C^-1, and the bone runs from its start (the end
of its parent) along W (direction * length). Rotations compose in the order listed
(``dof rx ry rz`` applies x first: M = Rz Ry Rx), as in the CMU viewer.

The points returned are named after the bone that starts there, as BVH joints are, with an
``<bone>_end`` point at the end of each leaf bone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from hsn_sim.io.source import MAX_SOURCE_VALUE, MotionFileError, SourceMotion, read_text

CMU_FPS = 120.0


@dataclass
class _Bone:
    name: str
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.eye(3))
    dof: list[str] = field(default_factory=list)
    parent: str | None = None


@dataclass
class Skeleton:
    path: str
    bones: dict[str, _Bone]
    order: list[str]  # parents before children, starting with "root"
    root_order: list[str]
    root_position: np.ndarray
    root_axis: np.ndarray
    degrees: bool


def _rotation(order: str, angles, degrees: bool) -> np.ndarray:
    return Rotation.from_euler(order.lower(), angles, degrees=degrees).as_matrix()


def read_asf(path: str | Path, data: bytes | None = None) -> Skeleton:
    path = str(path)
    lines = read_text(path, data).splitlines()
    section = None
    degrees = True
    bones: dict[str, _Bone] = {}
    root_order = ["TX", "TY", "TZ", "RX", "RY", "RZ"]
    root_axis_order, root_orientation, root_position = "XYZ", [0.0, 0.0, 0.0], np.zeros(3)
    bone: _Bone | None = None
    hierarchy: list[tuple[str, list[str], int]] = []
    for lineno, raw in enumerate(lines, 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if tokens[0].startswith(":"):
            section = tokens[0][1:].lower()
            continue
        try:
            if section == "units" and tokens[0] == "angle":
                degrees = tokens[1].lower().startswith("deg")
            elif section == "root":
                if tokens[0] == "order":
                    root_order = [t.upper() for t in tokens[1:]]
                elif tokens[0] == "axis":
                    root_axis_order = tokens[1]
                elif tokens[0] == "position":
                    root_position = np.array([float(v) for v in tokens[1:4]])
                elif tokens[0] == "orientation":
                    root_orientation = [float(v) for v in tokens[1:4]]
            elif section == "bonedata":
                key = tokens[0]
                if key == "begin":
                    bone = _Bone(name="")
                elif key == "end":
                    if bone is None or not bone.name:
                        raise MotionFileError(path, "bone without a name", line=lineno)
                    bones[bone.name] = bone
                    bone = None
                elif bone is None:
                    raise MotionFileError(path, f"{key!r} outside begin/end", line=lineno)
                elif key == "name":
                    bone.name = tokens[1]
                elif key == "direction":
                    bone.direction = np.array([float(v) for v in tokens[1:4]])
                elif key == "length":
                    bone.length = float(tokens[1])
                elif key == "axis":
                    bone.axis = _rotation(tokens[4], [float(v) for v in tokens[1:4]], degrees)
                elif key == "dof":
                    bone.dof = [t.lower() for t in tokens[1:]]
            elif section == "hierarchy":
                if tokens[0] not in ("begin", "end"):
                    hierarchy.append((tokens[0], tokens[1:], lineno))
        except (IndexError, ValueError):
            raise MotionFileError(path, f"malformed line {line!r} in :{section}", line=lineno) from None
    if not bones:
        raise MotionFileError(path, "no :bonedata (not an ASF file?)")
    for parent, children, lineno in hierarchy:
        for child in children:
            if child not in bones:
                raise MotionFileError(path, f"hierarchy names unknown bone {child!r}", line=lineno)
            if parent != "root" and parent not in bones:
                raise MotionFileError(path, f"hierarchy names unknown bone {parent!r}", line=lineno)
            bones[child].parent = parent
    order = ["root"]
    pending = [b for b in bones]
    while pending:
        ready = [b for b in pending if bones[b].parent in order]
        if not ready:
            raise MotionFileError(path, f"bones not connected to the root: {pending}")
        order += ready
        pending = [b for b in pending if b not in ready]
    return Skeleton(
        path=path,
        bones=bones,
        order=order,
        root_order=root_order,
        root_position=root_position,
        root_axis=_rotation(root_axis_order, root_orientation, degrees),
        degrees=degrees,
    )


def read_amc(path: str | Path, skeleton: Skeleton, fps: float = CMU_FPS, data: bytes | None = None) -> SourceMotion:
    """Read an AMC file on its ASF skeleton. CMU captures at 120 fps unless its trial list says 60."""
    path = str(path)
    lines = read_text(path, data).splitlines()
    frames: list[dict[str, list[float]]] = []
    frame_lines: list[int] = []
    for lineno, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line or line.startswith("#") or line.startswith(":"):
            continue
        tokens = line.split()
        if len(tokens) == 1 and tokens[0].isdigit():
            frames.append({})
            frame_lines.append(lineno)
            continue
        if not frames:
            raise MotionFileError(path, f"data before the first frame number: {line[:40]!r}", line=lineno)
        name = tokens[0]
        if name != "root" and name not in skeleton.bones:
            raise MotionFileError(
                path, f"unknown bone {name!r} (not in {Path(skeleton.path).name})", line=lineno, frame=len(frames) - 1
            )
        try:
            frames[-1][name] = [float(v) for v in tokens[1:]]
        except ValueError:
            raise MotionFileError(
                path, f"non-numeric value in {line!r}", line=lineno, frame=len(frames) - 1, joint=name
            ) from None
        big = [v for v in frames[-1][name] if not abs(v) <= MAX_SOURCE_VALUE / 100]  # NaN too
        if big:
            raise MotionFileError(path, f"implausible value {big[0]:g}", line=lineno, frame=len(frames) - 1, joint=name)
        expected = len(skeleton.root_order) if name == "root" else len(skeleton.bones[name].dof)
        if len(frames[-1][name]) != expected:
            raise MotionFileError(path, f"{len(frames[-1][name])} values, expected {expected}", line=lineno, joint=name)
    if not frames:
        raise MotionFileError(path, "no frames")

    T = len(frames)
    names = [*skeleton.order]
    leaves = [b for b in skeleton.order[1:] if not any(skeleton.bones[c].parent == b for c in skeleton.bones)]
    names += [f"{b}_end" for b in leaves]
    index = {n: i for i, n in enumerate(names)}
    J = len(names)
    pos = np.zeros((T, J, 3))
    rot = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    parents = np.full(J, -1)

    def values(name: str, k: int) -> np.ndarray:
        out = np.zeros((T, k))
        for t, f in enumerate(frames):
            if name in f:
                out[t] = f[name]
        return out

    root = values("root", len(skeleton.root_order))
    trans = np.zeros((T, 3))
    root_angles = {}
    for c, ch in enumerate(skeleton.root_order):
        if ch.startswith("T"):
            trans[:, "XYZ".index(ch[1])] = root[:, c]
        else:
            root_angles[ch[1].lower()] = root[:, c]
    rot_order = "".join(ch[1].lower() for ch in skeleton.root_order if ch.startswith("R"))
    C = skeleton.root_axis
    M = _rotation(rot_order, np.stack([root_angles[a] for a in rot_order], axis=1), skeleton.degrees) if rot_order else np.eye(3)
    rot[:, 0] = C @ M @ C.T
    pos[:, 0] = skeleton.root_position + trans
    end = {"root": pos[:, 0]}
    for name in skeleton.order[1:]:
        bone = skeleton.bones[name]
        j, p = index[name], index[bone.parent]
        parents[j] = p
        angles = [d for d in bone.dof if d in ("rx", "ry", "rz")]
        local = np.eye(3)
        if angles:
            v = values(name, len(bone.dof))
            cols = [bone.dof.index(d) for d in angles]
            local = _rotation("".join(a[1] for a in angles), v[:, cols], skeleton.degrees)
        rot[:, j] = rot[:, p] @ (bone.axis @ local @ bone.axis.T)
        pos[:, j] = end[bone.parent]
        end[name] = pos[:, j] + rot[:, j] @ (bone.direction * bone.length)
    for b in leaves:
        j = index[f"{b}_end"]
        parents[j] = index[b]
        pos[:, j] = end[b]
        rot[:, j] = rot[:, index[b]]
    src = SourceMotion(
        path=path,
        names=names,
        parents=parents,
        positions=pos,
        rotations=rot,
        fps=float(fps),
        up_axis="y",
        meta={"format": "amc", "skeleton": skeleton.path, "frame_lines": frame_lines},
    )
    src.check_plausible()
    return src
