"""The canonical skeleton: 21 joints, read from the body tree of ``assets/humanoid.xml``.

The model file is the single source of truth: every joint name, parent and rest offset here
comes from it, so the data pipeline, the generator, inverse kinematics and physics agree by
construction. Conventions: metres, Z up, the character faces +X and its left is +Y in the rest
pose; positions are joint centres; standing, the soles are at z = 0.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hsn_sim.paths import asset_path

NUM_JOINTS = 21

# The canonical joints the paper's J = 21 state needs, in the order of the model's body tree.
JOINT_NAMES = (
    "pelvis",
    "spine",
    "chest",
    "neck",
    "head",
    "left_clavicle",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_clavicle",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_toe",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_toe",
)


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Joint names, tree and rest offsets of the canonical skeleton."""

    names: tuple[str, ...]
    parents: np.ndarray  # (J,) int, -1 for the root
    offsets: np.ndarray  # (J, 3) rest offset of each joint from its parent (the root: its rest position)
    source: Path

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @functools.cached_property
    def rest_positions(self) -> np.ndarray:
        """(J, 3) world joint positions in the rest (standing) pose."""
        pos = np.zeros((self.num_joints, 3))
        for j, p in enumerate(self.parents):
            pos[j] = self.offsets[j] + (pos[p] if p >= 0 else 0.0)
        return pos

    @functools.cached_property
    def bone_lengths(self) -> np.ndarray:
        """(J,) length of the bone from each joint's parent to it (0 for the root)."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        lengths[self.parents < 0] = 0.0
        return lengths

    @functools.cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        return tuple(tuple(int(c) for c in np.flatnonzero(self.parents == j)) for j in range(self.num_joints))

    def index(self, name: str) -> int:
        """Index of a joint by name; an unknown name raises with the list of valid ones."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"unknown canonical joint {name!r}; valid joints: {', '.join(self.names)}") from None

    def indices(self, names) -> np.ndarray:
        return np.array([self.index(n) for n in names], dtype=int)

    @functools.cached_property
    def mirror(self) -> np.ndarray:
        """(J,) index of each joint's left/right counterpart (itself on the midline)."""
        swap = {"left_": "right_", "right_": "left_"}
        out = []
        for name in self.names:
            for a, b in swap.items():
                if name.startswith(a):
                    name = b + name[len(a) :]
                    break
            out.append(self.index(name))
        return np.array(out)

    @property
    def foot_joints(self) -> np.ndarray:
        """Indices of the joints whose sole points touch the ground: left ankle, left toe, right ankle, right toe."""
        return self.indices(["left_ankle", "left_toe", "right_ankle", "right_toe"])

    @functools.cached_property
    def sole_heights(self) -> np.ndarray:
        """(4,) height of the foot joints above the sole (ankle and toe, left then right), from the rest pose."""
        return self.rest_positions[self.foot_joints, 2].copy()

    @functools.cached_property
    def leg_length(self) -> float:
        """Hip-to-ankle length along the bones (thigh + shank), the scale used to retarget root motion."""
        return float(self.bone_lengths[self.indices(["left_knee", "left_ankle"])].sum())


def _parse_vector(text: str | None, body: str, path: Path) -> np.ndarray:
    if text is None:
        return np.zeros(3)
    values = text.split()
    if len(values) != 3:
        raise ValueError(f"{path}: body {body!r} has pos={text!r}; expected three numbers")
    return np.array([float(v) for v in values])


def load_skeleton(path: str | Path | None = None) -> Skeleton:
    """Read the canonical skeleton from a MuJoCo model's body tree.

    The tree must contain exactly the canonical joints as bodies (other bodies, such as props,
    are not allowed under the pelvis), each without a rest orientation.
    """
    path = Path(path) if path is not None else asset_path("humanoid.xml")
    root = ET.parse(path).getroot()
    worldbody = root.find("worldbody")
    if worldbody is None:
        raise ValueError(f"{path}: no <worldbody>")
    pelvis = worldbody.find("body[@name='pelvis']")
    if pelvis is None:
        raise ValueError(f"{path}: no body named 'pelvis' directly under <worldbody>")

    found: dict[str, tuple[str | None, np.ndarray]] = {}

    def visit(body: ET.Element, parent: str | None) -> None:
        name = body.get("name")
        if name is None:
            raise ValueError(f"{path}: a body under {parent!r} has no name")
        for attr in ("quat", "euler", "axisangle", "xyaxes", "zaxis"):
            if body.get(attr) is not None:
                raise ValueError(f"{path}: body {name!r} has {attr}=...; skeleton bodies must not be rotated at rest")
        found[name] = (parent, _parse_vector(body.get("pos"), name, path))
        for child in body.findall("body"):
            visit(child, name)

    visit(pelvis, None)
    missing = [n for n in JOINT_NAMES if n not in found]
    extra = [n for n in found if n not in JOINT_NAMES]
    if missing or extra:
        raise ValueError(f"{path}: body tree does not match the canonical skeleton; missing {missing}, unexpected {extra}")
    parents = np.array([-1 if found[n][0] is None else JOINT_NAMES.index(found[n][0]) for n in JOINT_NAMES])
    if np.any(parents >= np.arange(NUM_JOINTS)):
        raise ValueError(f"{path}: canonical joints must be listed parents first")
    offsets = np.stack([found[n][1] for n in JOINT_NAMES])
    for a in (parents, offsets):
        a.setflags(write=False)
    return Skeleton(names=JOINT_NAMES, parents=parents, offsets=offsets, source=path)


@functools.cache
def canonical() -> Skeleton:
    """The project's skeleton, read once from the packaged ``humanoid.xml``."""
    return load_skeleton()
