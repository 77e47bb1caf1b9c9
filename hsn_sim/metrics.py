"""Kinematic feasibility metrics of motions and reference trajectories, with units.

All are measured on the foot geometry (the sole), not on the ankle joint. For a :class:`Motion`
the sole is the four sole points of the canonical foot (under the ankle and under the ball of
each foot, see :func:`hsn_sim.motion.sole_points`); for a :class:`ReferenceTrajectory` it is the
four bottom corners of each of the humanoid's foot boxes.

Definitions (T frames at ``fps``; h = height of a sole point above the ground z = 0):

- ``skate_speed`` (m/s): mean horizontal speed of sole points that are in contact in two
  consecutive frames (h < ``CONTACT_HEIGHT`` in both), as PhysDiff (Yuan et al. 2023) and GMD
  (Karunratanakul et al. 2023) measure foot skating. ``skate_ratio``: the fraction of those
  contact steps faster than ``SKATE_SPEED`` (GMD's skid of 2.5 cm per frame at 20 fps, as a speed).
- ``penetration`` (m): mean over frames of the depth of the lowest sole point below the ground,
  max(0, -min h); ``penetration_max`` its largest value (PhysDiff's "Penetrate").
- ``floating`` (m): mean over frames of the height of the lowest sole point above
  ``FLOAT_TOLERANCE``, max(0, min h - tol) (PhysDiff's "Float"; a jump's flight counts).
- ``bone_length_error`` (m): largest deviation of a bone from its canonical length.
- ``jerk`` (m/s^3): mean norm of the third time derivative of the joint positions.
- ``joint_limit_violation`` (rad): largest excess of a hinge beyond its range, and
  ``at_limit_fraction``: the fraction of hinge values on or beyond a limit (within 1 mrad).
- ``self_intersection``: the fraction of frames in which two body parts that are not
  neighbours in the tree (more than two steps apart: not parent, grandparent or sibling) interpenetrate
  by more than ``INTERSECTION_DEPTH``, by MuJoCo's collision detection on the humanoid's geoms;
  ``self_intersection_depth`` (m): mean deepest interpenetration over those frames.

One dynamic metric, of simulated motion only (:func:`actuator_saturation`): how often the humanoid's
actuators sit at their torque limits (``forcerange``), where the motion asks for more than the body
can give.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from hsn_sim.motion import Motion
from hsn_sim.paths import asset_path
from hsn_sim.skeleton import canonical

CONTACT_HEIGHT = 0.05  # m
SKATE_SPEED = 0.5  # m/s: GMD's 2.5 cm skid per frame at its 20 fps
FLOAT_TOLERANCE = 0.005  # m
INTERSECTION_DEPTH = 0.01  # m


def foot_sole(obj) -> np.ndarray:
    """(T, K, 3) sole points of a Motion (K = 4) or of a ReferenceTrajectory's foot boxes (K = 8)."""
    from hsn_sim.sim.reference import ReferenceTrajectory

    if isinstance(obj, Motion):
        return obj.foot_positions
    if isinstance(obj, ReferenceTrajectory):
        return _box_soles(obj)
    raise TypeError(f"expected a Motion or a ReferenceTrajectory, got {type(obj).__name__}")


def _box_soles(ref) -> np.ndarray:
    from hsn_sim.sim.model import load_humanoid

    h = load_humanoid()
    sk = h.skeleton
    out = []
    for side in ("left", "right"):
        geom = h.model.geom(f"{side}_foot")
        centre, half = geom.pos, geom.size
        corners = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)]) * half + centre  # in the ankle body frame
        j = sk.index(f"{side}_ankle")
        rot = Rotation.from_quat(ref.body_orientations[:, j][:, [1, 2, 3, 0]]).as_matrix()  # stored as w, x, y, z
        out.append(ref.body_positions[:, j, None, :] + np.einsum("tij,kj->tki", rot, corners))
    return np.concatenate(out, axis=1)


def foot_skating(sole: np.ndarray, fps: float) -> dict:
    h = sole[..., 2]
    contact = (h[1:] < CONTACT_HEIGHT) & (h[:-1] < CONTACT_HEIGHT)
    speed = np.linalg.norm(np.diff(sole[..., :2], axis=0), axis=-1) * fps
    if not contact.any():
        return {"skate_speed": 0.0, "skate_ratio": 0.0, "contact_fraction": 0.0}
    return {
        "skate_speed": float(speed[contact].mean()),
        "skate_ratio": float((speed[contact] > SKATE_SPEED).mean()),
        "contact_fraction": float(contact.mean()),
    }


def ground_metrics(sole: np.ndarray) -> dict:
    lowest = sole[..., 2].min(axis=1)
    depth = np.maximum(0.0, -lowest)
    return {
        "penetration": float(depth.mean()),
        "penetration_max": float(depth.max()),
        "floating": float(np.maximum(0.0, lowest - FLOAT_TOLERANCE).mean()),
    }


def jerk(positions: np.ndarray, fps: float) -> float:
    if len(positions) < 4:
        return 0.0
    third = np.diff(positions, n=3, axis=0) * fps**3
    return float(np.linalg.norm(third, axis=-1).mean())


def bone_length_error(positions: np.ndarray) -> float:
    sk = canonical()
    lengths = np.linalg.norm(positions[:, 1:] - positions[:, sk.parents[1:]], axis=-1)
    return float(np.abs(lengths - sk.bone_lengths[1:]).max())


def joint_limits(qpos: np.ndarray) -> dict:
    from hsn_sim.sim.model import load_humanoid

    h = load_humanoid()
    q = qpos[:, h.hinge_qpos]
    lo, hi = h.hinge_ranges[:, 0], h.hinge_ranges[:, 1]
    excess = np.maximum(lo - q, 0) + np.maximum(q - hi, 0)
    at = (q <= lo + 1e-3) | (q >= hi - 1e-3)
    return {"joint_limit_violation": float(excess.max()), "at_limit_fraction": float(at.mean())}


SATURATION = 0.98  # an actuator at >= 98 % of its torque limit counts as at the limit


def actuator_saturation(forces: np.ndarray, limits: np.ndarray, names: list[str]) -> dict:
    """Torque saturation of forces (T, nu) against limits (nu,) (N m, positive): ``at_limit_fraction``, the
    share of (step, actuator) values at >= ``SATURATION`` of the limit; ``steps_with_one_at_limit``, the
    share of steps with at least one actuator there; ``per_actuator``, each actuator's share of steps."""
    at = np.abs(forces) >= SATURATION * np.asarray(limits)
    if not len(at):
        return {"at_limit_fraction": 0.0, "steps_with_one_at_limit": 0.0, "per_actuator": dict.fromkeys(names, 0.0)}
    return {
        "at_limit_fraction": float(at.mean()),
        "steps_with_one_at_limit": float(at.any(axis=1).mean()),
        "per_actuator": {n: float(s) for n, s in zip(names, at.mean(axis=0), strict=True)},
    }


class SelfIntersection:
    """Interpenetration of non-neighbouring body geoms, by MuJoCo's collision detection."""

    def __init__(self):
        self.model = mujoco.MjModel.from_xml_path(str(asset_path("humanoid.xml")))  # a copy: contacts are changed below
        m = self.model
        floor = m.geom("floor").id
        m.geom_contype[:] = 1
        m.geom_conaffinity[:] = 1
        m.geom_contype[floor] = 0
        m.geom_conaffinity[floor] = 0
        m.body_contype[1:] = 1  # the per-body masks that the broad phase reads
        m.body_conaffinity[1:] = 1
        self.data = mujoco.MjData(m)
        self.near = {
            (a, b) for a in range(1, m.nbody) for b in range(a + 1, m.nbody) if _tree_distance(m.body_parentid, a, b) <= 2
        }

    def depths(self, qpos: np.ndarray) -> np.ndarray:
        """(T,) deepest interpenetration (m) between non-neighbouring body parts in each frame."""
        m, d = self.model, self.data
        out = np.zeros(len(qpos))
        for t, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            for c in d.contact[: d.ncon]:
                b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
                if (min(b1, b2), max(b1, b2)) not in self.near:
                    out[t] = max(out[t], -c.dist)
        return out


def _tree_distance(parent: np.ndarray, a: int, b: int) -> int:
    def ancestors(x: int) -> list[int]:
        out = [x]
        while x != 0:
            x = int(parent[x])
            out.append(x)
        return out

    pa, pb = ancestors(a), ancestors(b)
    common = next(x for x in pa if x in pb)
    return pa.index(common) + pb.index(common)


def feasibility(obj, fps: float | None = None) -> dict:
    """Every metric that applies to a Motion or a ReferenceTrajectory, as a flat dict (SI units)."""
    from hsn_sim.sim.reference import ReferenceTrajectory

    fps = fps or obj.fps
    sole = foot_sole(obj)
    out = {**foot_skating(sole, fps), **ground_metrics(sole)}
    if isinstance(obj, Motion):
        out["jerk"] = jerk(obj.positions, fps)
        out["bone_length_error"] = bone_length_error(obj.positions)
    elif isinstance(obj, ReferenceTrajectory):
        out["jerk"] = jerk(obj.body_positions, fps)
        out["bone_length_error"] = bone_length_error(obj.body_positions)
        out.update(joint_limits(obj.qpos))
        depth = SelfIntersection().depths(obj.qpos)
        hit = depth > INTERSECTION_DEPTH
        out["self_intersection"] = float(hit.mean())
        out["self_intersection_depth"] = float(depth[hit].mean()) if hit.any() else 0.0
    return out
