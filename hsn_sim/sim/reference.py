"""ReferenceTrajectory: a Motion retargeted onto the MuJoCo humanoid.

Holds what a tracking controller needs at every frame: generalized coordinates ``qpos`` and
velocities ``qvel``, the bodies' world positions and orientations, foot contacts, and the IK
residual of each joint. ``qvel`` comes from central differences of ``qpos`` with
``mujoco.mj_differentiatePos``, so it follows MuJoCo's conventions (the free joint's linear
velocity in the world frame, its angular velocity in the pelvis frame).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from hsn_sim.motion import Motion
from hsn_sim.sim.ik import Retargeter
from hsn_sim.sim.model import Humanoid, load_humanoid

FORMAT_VERSION = 1


def finite_difference_qvel(model: mujoco.MjModel, qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T, nv) velocities: central differences inside, one-sided at the ends."""
    T = len(qpos)
    qvel = np.zeros((T, model.nv))
    if T < 2:
        return qvel
    dt = 1.0 / fps
    for t in range(T):
        a, b = max(t - 1, 0), min(t + 1, T - 1)
        mujoco.mj_differentiatePos(model, qvel[t], (b - a) * dt, qpos[a], qpos[b])
    return qvel


@dataclass
class ReferenceTrajectory:
    qpos: np.ndarray  # (T, nq)
    qvel: np.ndarray  # (T, nv)
    body_positions: np.ndarray  # (T, 21, 3) world positions of the canonical bodies (joint centres)
    body_orientations: np.ndarray  # (T, 21, 4) world quaternions (w, x, y, z)
    contacts: np.ndarray  # (T, 4) bool: left heel, left ball, right heel, right ball
    residuals: np.ndarray  # (T, 21) m, IK residual of each joint
    fps: float
    provenance: dict = field(default_factory=dict)
    model_sha256: str = ""

    def __len__(self) -> int:
        return len(self.qpos)

    @property
    def duration(self) -> float:
        return len(self) / self.fps

    @classmethod
    def from_qpos(
        cls,
        qpos: np.ndarray,
        fps: float,
        contacts: np.ndarray,
        residuals: np.ndarray,
        provenance: dict | None = None,
        humanoid: Humanoid | None = None,
    ) -> ReferenceTrajectory:
        h = humanoid or load_humanoid()
        data = mujoco.MjData(h.model)
        T = len(qpos)
        pos = np.empty((T, len(h.body_ids), 3))
        quat = np.empty((T, len(h.body_ids), 4))
        for t in range(T):
            data.qpos[:] = qpos[t]
            mujoco.mj_kinematics(h.model, data)
            pos[t] = data.xpos[h.body_ids]
            quat[t] = data.xquat[h.body_ids]
        return cls(
            qpos=qpos,
            qvel=finite_difference_qvel(h.model, qpos, fps),
            body_positions=pos,
            body_orientations=quat,
            contacts=np.asarray(contacts, dtype=bool),
            residuals=residuals,
            fps=fps,
            provenance=dict(provenance or {}),
            model_sha256=h.xml_sha256,
        )

    @classmethod
    def from_motion(
        cls, motion: Motion, retargeter: Retargeter | None = None, refine: bool = True, previous: np.ndarray | None = None
    ) -> ReferenceTrajectory:
        """``previous``: the generalized coordinates of the frame before ``motion`` (see :meth:`Retargeter.geometric`)."""
        retargeter = retargeter or Retargeter()
        result = retargeter.solve(motion.positions, refine=refine, previous=previous)
        prov = dict(motion.provenance, refined_frames=result.refined_frames)
        return cls.from_qpos(result.qpos, motion.fps, motion.contacts, result.residuals, prov, retargeter.humanoid)

    def residual_report(self, names) -> dict:
        """Mean and 95th percentile residual per joint and overall, in metres."""
        r = self.residuals
        return {
            "mean": float(r.mean()),
            "p95": float(np.percentile(r, 95)),
            "max": float(r.max()),
            "per_joint_mean": {n: float(v) for n, v in zip(names, r.mean(axis=0), strict=True)},
        }

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            path,
            qpos=self.qpos,
            qvel=self.qvel,
            body_positions=self.body_positions,
            body_orientations=self.body_orientations,
            contacts=self.contacts,
            residuals=self.residuals,
            fps=np.float64(self.fps),
            provenance=np.array(json.dumps(self.provenance)),
            model_sha256=np.array(self.model_sha256),
            kind=np.array("ReferenceTrajectory"),
            format_version=np.int64(FORMAT_VERSION),
        )

    @classmethod
    def load(cls, path: str | Path, humanoid: Humanoid | None = None) -> ReferenceTrajectory:
        h = humanoid or load_humanoid()
        try:
            with np.load(path, allow_pickle=False) as f:
                if str(f.get("kind", "")) != "ReferenceTrajectory":
                    raise ValueError("not a reference trajectory")
                version = int(f["format_version"])
                if version != FORMAT_VERSION:
                    raise ValueError(f"format version {version}, this hsn_sim reads {FORMAT_VERSION}")
                ref = cls(
                    qpos=f["qpos"],
                    qvel=f["qvel"],
                    body_positions=f["body_positions"],
                    body_orientations=f["body_orientations"],
                    contacts=f["contacts"],
                    residuals=f["residuals"],
                    fps=float(f["fps"]),
                    provenance=json.loads(str(f["provenance"])),
                    model_sha256=str(f["model_sha256"]),
                )
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path}: cannot load a reference trajectory ({exc})") from None
        if ref.qpos.shape[1] != h.nq:
            raise ValueError(f"{path}: made for a model with nq={ref.qpos.shape[1]}, this humanoid has nq={h.nq}")
        if ref.model_sha256 != h.xml_sha256:
            raise ValueError(
                f"{path}: made for another version of humanoid.xml (sha256 {ref.model_sha256[:12]}...); re-create it from its motion"
            )
        return ref


def is_reference_file(path: str | Path) -> bool:
    """Whether ``path`` is a ReferenceTrajectory saved by hsn_sim (rather than a Motion)."""
    try:
        with np.load(path, allow_pickle=False) as f:
            return str(f.get("kind", "")) == "ReferenceTrajectory"
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return False  # not one: Motion.load then says what the file is
