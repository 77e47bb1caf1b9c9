"""BVH (Biovision Hierarchy) reading and writing.

Reading accepts any skeleton: 3 or 6 channels (or any subset of the six) per joint in any order,
End Sites (kept as extra points named ``<parent>_end``), CRLF line ends and tabs. Position
channels of a joint replace its OFFSET, as Bandai-Namco and CMU files use them. Rotation
channels compose in the order listed (``Zrotation Xrotation Yrotation`` is Rz @ Rx @ Ry).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from hsn_sim.io.source import MotionFileError, SourceMotion, check_angles, forward_kinematics, read_text

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    first_channel: int  # column of the joint's first channel in a frame row
    end_site: bool = False


def _parse_hierarchy(lines: list[str], path: str) -> tuple[list[_Joint], int]:
    """Parse HIERARCHY; returns the joints and the index of the line that holds MOTION."""
    joints: list[_Joint] = []
    stack: list[int] = []  # open joints
    pending: _Joint | None = None  # declared, waiting for '{'
    n_channels = 0
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i == len(lines) or lines[i].split()[0].upper() != "HIERARCHY":
        raise MotionFileError(path, "missing HIERARCHY (not a BVH file?)", line=i + 1 if i < len(lines) else None)
    i += 1
    while i < len(lines):
        tokens = lines[i].split()
        lineno = i + 1
        i += 1
        if not tokens:
            continue
        key = tokens[0]
        if key in ("ROOT", "JOINT"):
            if len(tokens) < 2:
                raise MotionFileError(path, f"{key} without a name", line=lineno)
            if key == "ROOT" and (stack or joints):
                raise MotionFileError(path, "more than one ROOT is not supported", line=lineno)
            parent = stack[-1] if stack else -1
            if key == "JOINT" and parent < 0:
                raise MotionFileError(path, "JOINT outside of a ROOT", line=lineno)
            pending = _Joint(" ".join(tokens[1:]), parent, np.zeros(3), [], n_channels)
        elif key == "End" and len(tokens) >= 2 and tokens[1] == "Site":
            if not stack:
                raise MotionFileError(path, "End Site outside of a joint", line=lineno)
            pending = _Joint(joints[stack[-1]].name + "_end", stack[-1], np.zeros(3), [], n_channels, end_site=True)
        elif key == "{":
            if pending is None:
                raise MotionFileError(path, "unexpected '{'", line=lineno)
            joints.append(pending)
            stack.append(len(joints) - 1)
            pending = None
        elif key == "}":
            if not stack:
                raise MotionFileError(path, "unbalanced '}'", line=lineno)
            stack.pop()
        elif key == "OFFSET":
            if not stack:
                raise MotionFileError(path, "OFFSET outside of a joint", line=lineno)
            try:
                values = [float(v) for v in tokens[1:]]
            except ValueError:
                raise MotionFileError(path, f"OFFSET has a non-numeric value: {' '.join(tokens[1:])!r}", line=lineno) from None
            if len(values) != 3:
                raise MotionFileError(path, f"OFFSET needs 3 numbers, got {len(values)}", line=lineno)
            joints[stack[-1]].offset = np.array(values)
        elif key == "CHANNELS":
            joint = joints[stack[-1]] if stack else None
            if joint is None or joint.end_site:
                raise MotionFileError(path, "CHANNELS outside of a joint", line=lineno)
            try:
                count = int(tokens[1])
            except (IndexError, ValueError):
                raise MotionFileError(path, "CHANNELS needs a count", line=lineno) from None
            names = tokens[2:]
            if len(names) != count:
                raise MotionFileError(path, f"CHANNELS says {count} but lists {len(names)}", line=lineno, joint=joint.name)
            if len(set(names)) != len(names):
                raise MotionFileError(path, f"repeated channel in {' '.join(names)}", line=lineno, joint=joint.name)
            for name in names:
                if name not in _CHANNELS:
                    raise MotionFileError(
                        path, f"unknown channel {name!r}; valid channels: {', '.join(_CHANNELS)}", line=lineno, joint=joint.name
                    )
            joint.channels = names
            joint.first_channel = n_channels
            n_channels += count
        elif key == "MOTION":
            if stack:
                raise MotionFileError(path, f"MOTION before joint {joints[stack[-1]].name!r} was closed", line=lineno)
            if not joints:
                raise MotionFileError(path, "HIERARCHY defines no joint", line=lineno)
            return joints, i - 1
        else:
            raise MotionFileError(path, f"unexpected {key!r} in HIERARCHY", line=lineno)
    raise MotionFileError(path, "file ends before MOTION (truncated?)", line=len(lines))


def _header_value(lines: list[str], i: int, label: str, path: str) -> str:
    if i >= len(lines):
        raise MotionFileError(path, f"file ends before {label!r} (truncated MOTION section)", line=i)
    line = " ".join(lines[i].split())  # tabs or runs of spaces inside 'Frame Time:'
    if not line.startswith(label):
        raise MotionFileError(path, f"expected {label!r}, found {line[:40]!r}", line=i + 1)
    return line[len(label) :].strip()


def _parse_frames(lines: list[str], start: int, n_frames: int, n_channels: int, path: str) -> np.ndarray:
    """Frame rows as an (n_frames, n_channels) array, with errors that name the line."""
    rows = [(k, ln) for k, ln in enumerate(lines[start:], start) if ln.strip()]
    if len(rows) != n_frames:
        where = rows[-1][0] + 1 if rows else start
        raise MotionFileError(path, f"MOTION has {len(rows)} frame rows but 'Frames:' says {n_frames}", line=where)
    if n_channels == 0:
        return np.zeros((n_frames, 0))
    text = " ".join(ln for _, ln in rows)
    try:
        values = np.array(text.split(), dtype=np.float64)
    except ValueError:
        values = None
    if values is not None and values.size == n_frames * n_channels:
        return values.reshape(n_frames, n_channels)
    for frame, (k, ln) in enumerate(rows):  # slow path: find the row at fault
        tokens = ln.split()
        for tok in tokens:
            try:
                float(tok)
            except ValueError:
                raise MotionFileError(path, f"non-numeric value {tok!r}", line=k + 1, frame=frame) from None
        if len(tokens) != n_channels:
            raise MotionFileError(path, f"row has {len(tokens)} values, expected {n_channels}", line=k + 1, frame=frame)
    raise MotionFileError(path, "malformed frame data")  # unreachable: the rows above account for every value


def snap_fps(fps: float) -> float:
    """Round a rate computed from a printed frame time (1 / 0.0333333 = 30.00003) to the integer it stands for."""
    return float(round(fps)) if abs(fps - round(fps)) < 0.01 else fps


def read_bvh(path: str | Path, fps: float | None = None, data: bytes | None = None) -> SourceMotion:
    """Read a BVH file into world joint positions and rotations on its own skeleton.

    ``fps`` overrides the file's ``Frame Time`` (CMU conversions claim 120 fps for trials
    captured at 60). ``data`` reads the file's bytes from memory (archive members).
    """
    path = str(path)
    lines = read_text(path, data).splitlines()
    joints, motion_line = _parse_hierarchy(lines, path)
    frames_text = _header_value(lines, motion_line + 1, "Frames:", path)
    try:
        n_frames = int(frames_text)
    except ValueError:
        raise MotionFileError(path, f"'Frames:' is not an integer: {frames_text!r}", line=motion_line + 2) from None
    if n_frames <= 0:
        raise MotionFileError(path, f"'Frames:' must be positive, got {n_frames}", line=motion_line + 2)
    time_text = _header_value(lines, motion_line + 2, "Frame Time:", path)
    try:
        frame_time = float(time_text)
    except ValueError:
        raise MotionFileError(path, f"'Frame Time:' is not a number: {time_text!r}", line=motion_line + 3) from None
    if not frame_time > 0 or not np.isfinite(frame_time):
        raise MotionFileError(path, f"'Frame Time:' must be positive, got {time_text}", line=motion_line + 3)
    n_channels = sum(len(j.channels) for j in joints)
    values = _parse_frames(lines, motion_line + 3, n_frames, n_channels, path)
    bad = ~np.isfinite(values)
    if bad.any():
        frame, col = np.argwhere(bad)[0]
        joint = next(j for j in joints if j.first_channel <= col < j.first_channel + len(j.channels))
        raise MotionFileError(
            path, "NaN or infinite value", line=motion_line + 4 + int(frame), frame=int(frame), joint=joint.name
        )

    J = len(joints)
    translations = np.broadcast_to(np.stack([j.offset for j in joints]), (n_frames, J, 3)).copy()
    local_rot = np.broadcast_to(np.eye(3), (n_frames, J, 3, 3)).copy()
    for k, joint in enumerate(joints):
        cols = {name: joint.first_channel + c for c, name in enumerate(joint.channels)}
        position = [name for name in joint.channels if name.endswith("position")]
        if position:
            for axis, name in enumerate(("Xposition", "Yposition", "Zposition")):
                if name in cols:
                    translations[:, k, axis] = values[:, cols[name]]
        rotation = [name for name in joint.channels if name.endswith("rotation")]
        if rotation:
            order = "".join(name[0] for name in rotation)  # intrinsic axes, e.g. "ZXY"
            angles = values[:, [cols[name] for name in rotation]]
            check_angles(path, angles, lambda c, j=joint: j.name, first_line=motion_line + 4)
            local_rot[:, k] = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    parents = np.array([j.parent for j in joints])
    positions, rotations = forward_kinematics(parents, translations, local_rot)
    src = SourceMotion(
        path=path,
        names=[j.name for j in joints],
        parents=parents,
        positions=positions,
        rotations=rotations,
        fps=float(fps) if fps is not None else snap_fps(1.0 / frame_time),
        up_axis="y",
        meta={
            "format": "bvh",
            "file_fps": 1.0 / frame_time,
            "end_sites": [j.name for j in joints if j.end_site],
            "first_frame_line": motion_line + 4,
            "fps_line": motion_line + 3 if fps is None else None,
        },
    )
    src.check_plausible()
    return src


def write_bvh(
    path: str | Path,
    names: list[str],
    parents: np.ndarray,
    offsets: np.ndarray,
    root_positions: np.ndarray,
    local_rotations: np.ndarray,
    fps: float,
    end_sites: dict[int, np.ndarray] | None = None,
) -> None:
    """Write a BVH file: the root with 6 channels, every other joint with 3 (Z, Y, X rotation).

    ``offsets`` (J, 3) are rest offsets from the parent, ``root_positions`` (T, 3), ``local_rotations``
    (T, J, 3, 3); all in the file's axes and units. ``end_sites`` maps a joint to the offset of an
    End Site below it (joints without children get a zero-length End Site otherwise).
    """
    end_sites = end_sites or {}
    T, J = local_rotations.shape[:2]
    children = [[c for c in range(J) if parents[c] == j] for j in range(J)]
    out: list[str] = ["HIERARCHY"]

    def vec(v) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        out.append(f"{pad}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        out.append(pad + "{")
        out.append(f"{pad}  OFFSET {vec(offsets[j])}")
        if parents[j] < 0:
            out.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
        else:
            out.append(f"{pad}  CHANNELS 3 Zrotation Yrotation Xrotation")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j] or j in end_sites:
            out.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET {vec(end_sites.get(j, np.zeros(3)))}", pad + "  }"])
        out.append(pad + "}")

    roots = [j for j in range(J) if parents[j] < 0]
    if len(roots) != 1:
        raise ValueError(f"BVH needs exactly one root joint, got {len(roots)}")
    order: list[int] = []

    def walk(j: int) -> None:
        order.append(j)
        for c in children[j]:
            walk(c)

    emit(roots[0], 0)
    walk(roots[0])
    euler = Rotation.from_matrix(local_rotations.reshape(-1, 3, 3)).as_euler("ZYX", degrees=True).reshape(T, J, 3)
    columns = [root_positions] + [euler[:, j] for j in order]
    table = np.concatenate(columns, axis=1)
    out += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / fps:.8f}"]
    out += [" ".join(f"{x:.6f}" for x in row) for row in table]
    Path(path).write_text("\n".join(out) + "\n")
