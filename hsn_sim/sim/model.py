"""The MuJoCo humanoid model and names for its parts, so nothing else indexes raw arrays."""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import mujoco
import numpy as np

from hsn_sim.paths import asset_path
from hsn_sim.skeleton import Skeleton, canonical


@dataclass(frozen=True, eq=False)
class Hinge:
    name: str
    body: int  # canonical joint index of the body it turns
    axis: np.ndarray  # unit axis in the body frame
    qpos: int  # address in qpos
    dof: int  # address in qvel
    range: tuple[float, float]


@dataclass(frozen=True, eq=False)
class Humanoid:
    """The compiled model with the canonical skeleton's bodies, hinges and sites looked up by name."""

    model: mujoco.MjModel
    skeleton: Skeleton
    body_ids: np.ndarray  # (21,) MuJoCo body id of each canonical joint
    site_ids: np.ndarray  # (21,) site at each joint centre
    sole_site_ids: np.ndarray  # (4,) left heel, left ball, right heel, right ball
    hinges: tuple[Hinge, ...]
    xml_sha256: str

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def control_dt(self) -> float:
        return 1.0 / 30.0

    def hinges_of(self, body: int) -> list[Hinge]:
        return [h for h in self.hinges if h.body == body]

    @functools.cached_property
    def hinge_qpos(self) -> np.ndarray:
        return np.array([h.qpos for h in self.hinges])

    @functools.cached_property
    def hinge_ranges(self) -> np.ndarray:
        return np.array([h.range for h in self.hinges])

    @functools.cached_property
    def actuator_hinges(self) -> np.ndarray:
        """(nu,) index into ``hinges`` of the joint each actuator drives."""
        names = [h.name for h in self.hinges]
        return np.array([names.index(self.model.joint(int(self.model.actuator_trnid[a, 0])).name) for a in range(self.model.nu)])


def _check_skeleton(model: mujoco.MjModel, skeleton: Skeleton) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for j, name in enumerate(skeleton.names):
        got = data.xpos[model.body(name).id]
        if not np.allclose(got, skeleton.rest_positions[j], atol=1e-9):
            raise ValueError(f"model body {name!r} rests at {got}, the skeleton says {skeleton.rest_positions[j]}")


@functools.cache
def load_humanoid() -> Humanoid:
    """The packaged humanoid, compiled once, checked against the canonical skeleton."""
    path = asset_path("humanoid.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    skeleton = canonical()
    _check_skeleton(model, skeleton)
    body_ids = np.array([model.body(n).id for n in skeleton.names])
    site_ids = np.array([model.site(n).id for n in skeleton.names])
    soles = np.array([model.site(n).id for n in ("left_heel", "left_ball", "right_heel", "right_ball")])
    body_to_joint = {int(b): j for j, b in enumerate(body_ids)}
    hinges = []
    for k in range(model.njnt):
        if model.jnt_type[k] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        hinges.append(
            Hinge(
                name=model.joint(k).name,
                body=body_to_joint[int(model.jnt_bodyid[k])],
                axis=model.jnt_axis[k].copy(),
                qpos=int(model.jnt_qposadr[k]),
                dof=int(model.jnt_dofadr[k]),
                range=(float(model.jnt_range[k, 0]), float(model.jnt_range[k, 1])),
            )
        )
    return Humanoid(
        model=model,
        skeleton=skeleton,
        body_ids=body_ids,
        site_ids=site_ids,
        sole_site_ids=soles,
        hinges=tuple(hinges),
        xml_sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
    )
