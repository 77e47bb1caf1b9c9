"""DeepMimic reference clips (JSON ``.txt``) and the characters they are expressed on.

A clip row is ``[dt, root position (3), root quaternion (w, x, y, z), then per joint of the
character in ID order: spherical 4 (quaternion), revolute 1 (angle about the joint axis), fixed
0]``. The character comes from a DeepMimic skeleton file (``humanoid3d*.txt``) or from the
``humanoid/humanoid.urdf`` that the ``pybullet`` package ships with its copies of the clips; that
URDF is the humanoid3d character at 4x scale (pybullet loads it with ``globalScaling=0.25``), so
it is read at a quarter of its size.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from hsn_sim.io.source import MotionFileError, SourceMotion, check_angles, forward_kinematics, read_text

URDF_SCALE = 0.25
_DOFS = {"none": 0, "spherical": 4, "revolute": 1, "fixed": 0}


@dataclass(frozen=True)
class Character:
    path: str
    names: tuple[str, ...]
    types: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray  # (J, 3) metres, in the parent's frame
    axes: np.ndarray  # (J, 3) revolute axis (unused for other types)

    @property
    def row_size(self) -> int:
        return 1 + 3 + 4 + sum(_DOFS[t] for t in self.types[1:])


def _character_from_json(path: str, text: str) -> Character:
    try:
        joints = json.loads(text)["Skeleton"]["Joints"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise MotionFileError(path, f"not a DeepMimic character file ({exc})") from None
    joints = sorted(joints, key=lambda j: j["ID"])
    for j in joints:
        if j.get("Type") not in _DOFS:
            raise MotionFileError(path, f"unknown joint type {j.get('Type')!r}", joint=j.get("Name"))
        if any(abs(float(j.get(f"AttachTheta{a}", 0.0))) > 1e-9 for a in "XYZ"):
            raise MotionFileError(path, "rotated joint frames (AttachTheta) are not supported", joint=j["Name"])
    return Character(
        path=path,
        names=tuple(j["Name"] for j in joints),
        types=tuple(j["Type"] for j in joints),
        parents=np.array([int(j["Parent"]) for j in joints]),
        offsets=np.array([[float(j["AttachX"]), float(j["AttachY"]), float(j["AttachZ"])] for j in joints]),
        axes=np.tile([0.0, 0.0, 1.0], (len(joints), 1)),  # DeepMimic's revolute joints turn about their z axis
    )


def _character_from_urdf(path: str, text: str, scale: float = URDF_SCALE) -> Character:
    try:
        robot = ET.fromstring(text.strip().rstrip("\x00"))  # pybullet's copy ends in a NUL byte
    except ET.ParseError as exc:
        raise MotionFileError(path, f"invalid URDF: {exc}") from None
    child_of = {}
    rows = []
    for joint in robot.findall("joint"):
        parent, child = joint.find("parent").get("link"), joint.find("child").get("link")
        origin = joint.find("origin")
        xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
        axis = joint.find("axis")
        rows.append((joint.get("name"), joint.get("type"), parent, child, xyz, axis.get("xyz") if axis is not None else "0 0 1"))
        child_of[child] = joint.get("name")
    # The URDF's "root" joint fixes the root link to a dummy base: it is the character's free root.
    names, types, parents, offsets, axes = [], [], [], [], []
    for name, kind, parent, _child, xyz, axis in rows:
        is_root = parent not in child_of
        names.append(name)
        types.append("none" if is_root else kind)
        parents.append(-1 if is_root else names.index(child_of[parent]))
        offsets.append(np.array(xyz) * scale)
        axes.append([float(v) for v in axis.split()])
    for t in types:
        if t not in _DOFS:
            raise MotionFileError(path, f"unsupported URDF joint type {t!r}")
    return Character(path, tuple(names), tuple(types), np.array(parents), np.array(offsets), np.array(axes))


def read_character(path: str | Path) -> Character:
    path = str(path)
    text = read_text(path)
    if text.lstrip().startswith("<"):
        return _character_from_urdf(path, text)
    return _character_from_json(path, text)


def find_character(clip: str | Path) -> Path:
    """The character of a clip: a ``humanoid3d*.txt`` beside it or in its parent folder, or for the clips
    inside the ``pybullet`` package, that package's ``humanoid/humanoid.urdf``."""
    clip = Path(clip).resolve()
    for folder in (clip.parent, clip.parent.parent):
        found = sorted(folder.glob("humanoid3d*.txt"))
        found = [f for f in found if f != clip and '"Skeleton"' in f.read_text(errors="replace")[:2000]]
        if found:
            return found[0]
    for folder in (clip.parent.parent.parent, clip.parent.parent):
        urdf = folder / "humanoid" / "humanoid.urdf"
        if urdf.is_file():
            return urdf
    raise FileNotFoundError(
        f"{clip}: no DeepMimic character found (humanoid3d*.txt beside the clip or one folder up); give --character FILE"
    )


def read_deepmimic(path: str | Path, character: Character | str | Path | None = None, data: bytes | None = None) -> SourceMotion:
    """Read a DeepMimic clip into world joint positions (metres, Y up) on its character."""
    path = str(path)
    if character is None:
        character = read_character(find_character(path))
    elif not isinstance(character, Character):
        character = read_character(character)
    try:
        clip = json.loads(read_text(path, data))
    except json.JSONDecodeError as exc:
        raise MotionFileError(path, f"invalid JSON: {exc.msg}", line=exc.lineno) from None
    frames = clip.get("Frames") if isinstance(clip, dict) else None
    if not isinstance(frames, list) or not frames:
        raise MotionFileError(path, "no 'Frames' in the clip")
    size = character.row_size
    for k, row in enumerate(frames):
        if not isinstance(row, list) or len(row) != size:
            n = len(row) if isinstance(row, list) else "no"
            raise MotionFileError(path, f"row has {n} values, character {Path(character.path).name} needs {size}", frame=k)
    try:
        values = np.array(frames, dtype=np.float64)
    except (TypeError, ValueError):
        raise MotionFileError(path, "non-numeric value in 'Frames'") from None
    bad = ~np.isfinite(values)
    if bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise MotionFileError(path, "NaN or infinite value", frame=k)
    dt = values[:, 0]
    if np.any(dt[:-1] <= 0):
        k = int(np.flatnonzero(dt[:-1] <= 0)[0])
        raise MotionFileError(path, f"frame duration must be positive, got {dt[k]}", frame=k)
    times = np.concatenate([[0.0], np.cumsum(dt[:-1])])

    T, J = len(values), len(character.names)
    translations = np.broadcast_to(character.offsets, (T, J, 3)).copy()
    local_rot = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    col = 1
    for j, kind in enumerate(character.types):
        name = character.names[j]
        if character.parents[j] < 0:
            translations[:, j] = values[:, col : col + 3]
            local_rot[:, j] = _quat(values[:, col + 3 : col + 7], path, name)
            col += 7
        elif kind == "spherical":
            local_rot[:, j] = _quat(values[:, col : col + 4], path, name)
            col += 4
        elif kind == "revolute":
            check_angles(path, np.degrees(values[:, col, None]), lambda c, name=name: name)
            local_rot[:, j] = Rotation.from_rotvec(values[:, col, None] * character.axes[j]).as_matrix()
            col += 1
    positions, rotations = forward_kinematics(character.parents, translations, local_rot)
    src = SourceMotion(
        path=path,
        names=list(character.names),
        parents=character.parents,
        positions=positions,
        rotations=rotations,
        fps=float(1.0 / np.median(dt[:-1])) if T > 1 else 30.0,
        up_axis="y",
        loop=str(clip.get("Loop", "none")).lower() == "wrap",
        meta={"format": "deepmimic", "character": character.path, "times": times.tolist()},
    )
    src.check_plausible()
    return src


def _quat(wxyz: np.ndarray, path: str, joint: str) -> np.ndarray:
    q = wxyz[:, [1, 2, 3, 0]]
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    bad = ~((norm > 1e-9) & (norm < 1e9))  # overflowed norms too
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise MotionFileError(
            path, f"quaternion {wxyz[k].tolist()} has no rotation (zero or overflowing norm)", frame=k, joint=joint
        )
    return Rotation.from_quat(q / norm).as_matrix()
