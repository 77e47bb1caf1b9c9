"""Inverse kinematics: canonical joint positions to the humanoid's generalized coordinates.

The humanoid's body tree is the canonical skeleton, so for a pose within the joint limits the
solution is geometric and exact, and it is computed for all frames at once (tens of thousands of
frames per second):

- pelvis and chest: full orientation from their three children (as retargeting built them);
- upper arm / thigh: bone direction plus the elbow / knee hinge axis, which is normal to the
  plane of the limb; when the limb is nearly straight that plane is undefined and the axis
  blends continuously into the least-twisted one; whether the hinge bends the limb forwards or
  (the axis turned by half a turn) backwards is chosen over the sequence
  (:meth:`Retargeter._limb_axis`), so the twist does not jump;
- foot: ankle-to-toe direction with no roll (the foot's side axis stays horizontal) while the
  foot is near level, turning with the knee's axis as the foot approaches vertical;
- spine, neck, clavicles: the least rotation that points the bone at its child;
- each body's rotation relative to its actual (already limited) parent is split into its
  hinges' angles (see :meth:`Retargeter._hinge_angles`: no 2 pi jumps; of the two Euler
  solutions, the sequence that fits the joint ranges with the least joint travel, so that a
  shoulder does not flip between them from frame to frame) and clipped to the joint ranges; where
  a joint still changes branch (or the end of its range it is held at), the jump is spread over a
  few frames (:func:`_eased_jumps`).

Where a limit clips a pose, the residual grows; :meth:`Retargeter.solve` then refines those
frames with mink (a QP-based differential IK that respects the joint limits), warm-started from
the geometric solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial.transform import Rotation

from hsn_sim.io.export import _min_rotation
from hsn_sim.retarget import frame_body_rotations
from hsn_sim.sim.model import Humanoid, load_humanoid

FOOT_LEVEL, FOOT_STEEP = 0.9, 0.5  # cosines of the foot pitch: below FOOT_LEVEL the foot's side axis turns to the knee's
TWIST_SMOOTHING = 5  # frames: a limb's twist is averaged over this many (the plane of a nearly straight limb is noisy)
STRAIGHT_BLEND = 0.02  # sin of the bend below which a limb's hinge axis follows its least-twisted place
JUMP, JUMP_EASE = 1.0, 6  # rad of a joint's hinges in one frame, and frames either side a jump is spread over
REFINE_TOLERANCE = 0.01  # m: frames with a larger joint residual are refined numerically
REFINE_MOVE = 0.3  # rad: the most a refinement may move a hinge from the geometric solution
# Bumped when the same positions retarget differently, so that libraries built and cached by name are rebuilt
# (2: Euler branches and whole turns chosen over the sequence instead of frame by frame; 3: so is the side
# a limb bends to; 4: a joint's jumps eased)
RETARGET_VERSION = 4


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame_from(u: np.ndarray, v: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations taking the orthonormal local pair (u, v) to the world pair (a, b) (T, 3)."""
    local = np.stack([u, v, np.cross(u, v)], axis=-1)  # (3, 3)
    world = np.stack([a, b, np.cross(a, b)], axis=-1)  # (T, 3, 3)
    return world @ local.T


def _viterbi(cost0: np.ndarray, step: np.ndarray, violation: np.ndarray) -> list[int]:
    """The least-cost path over S states: ``cost0`` (S,) at frame 0, ``step`` (T - 1, S now, S before) between
    frames, ``violation`` (T, S) at each. Plain Python on lists: the loops are short and numpy's call
    overhead per frame would be most of the time."""
    cost, steps, extra = cost0.tolist(), step.tolist(), violation.tolist()
    back = []
    for t in range(1, len(extra)):
        choice, reached = [], []
        for row, here in zip(steps[t - 1], extra[t], strict=True):
            best, least = 0, cost[0] + row[0]
            for j in range(1, len(cost)):
                if cost[j] + row[j] < least:  # strictly: a tie keeps the earlier state
                    best, least = j, cost[j] + row[j]
            choice.append(best)
            reached.append(least + here)
        cost = reached
        back.append(choice)
    path = [min(range(len(cost)), key=cost.__getitem__)]
    for choice in reversed(back):
        path.append(choice[path[-1]])
    return path[::-1]


def _least_travel(angles: np.ndarray, violation: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """(T,) branch per frame: angles (B, T, n), clipping (B, T) rad; the summed clipping and L1 joint
    travel between frames (and from ``previous`` (n,)) is least."""
    travel = np.abs(angles[:, None, 1:] - angles[None, :, :-1]).sum(axis=-1)  # (now, before, T - 1)
    start = violation[:, 0] + (0.0 if previous is None else np.abs(angles[:, 0] - previous).sum(axis=-1))
    return np.array(_viterbi(start, travel.transpose(2, 0, 1), violation.T))


TURNS = np.array([0.0, -2 * np.pi, 2 * np.pi])  # whole turns an angle may be moved by (none first: ties keep it)


def _least_clipped_turns(angles: np.ndarray, lo: np.ndarray, hi: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """(T, n) angles clipped to [lo, hi] after each hinge's angle (T, n) is moved by the whole turns
    (:data:`TURNS`) whose clipping plus travel between frames (and from ``previous``) is least, hinge by hinge."""
    candidates = angles[:, :, None] + TURNS  # (T, n, 3)
    clipped = np.clip(candidates, lo[None, :, None], hi[None, :, None])
    violation = np.abs(candidates - clipped)
    out = clipped[..., 0].copy()  # no turn
    for i in range(angles.shape[1]):
        if not violation[:, i, 0].any() and (previous is None or abs(out[0, i] - previous[i]) < np.pi / 2):
            continue  # within the range throughout: nothing to choose
        c = clipped[:, i]  # (T, 3)
        start = violation[0, i] + (0.0 if previous is None else np.abs(c[0] - previous[i]))
        path = _viterbi(start, np.abs(c[1:, :, None] - c[:-1, None, :]), violation[:, i])
        out[:, i] = c[np.arange(len(c)), path]
    return out


def _eased_jumps(angles: np.ndarray) -> np.ndarray:
    """(T, n) a joint's hinge angles with each jump (a change of Euler branch or of the end a twist is held
    at: more than ``JUMP`` rad summed over the hinges in one frame) spread linearly over the ``JUMP_EASE``
    frames on either side. The two branches turn the body alike, so the pose does not jump, but the joint
    would turn by up to a whole turn within one frame, which no simulated joint can follow; eased, the
    limb leaves the target for those frames (the angles stay within the ranges, which are intervals)."""
    steps = np.abs(np.diff(angles, axis=0)).sum(axis=1)
    out = angles.copy()
    for t in np.flatnonzero(steps > JUMP):
        a, b = max(t - JUMP_EASE, 0), min(t + 1 + JUMP_EASE, len(angles) - 1)  # angles[t] -> angles[t + 1] jumped
        w = np.linspace(0.0, 1.0, b - a + 1)[:, None]
        out[a : b + 1] = (1 - w) * out[a] + w * out[b]
    return out


@dataclass
class IKResult:
    qpos: np.ndarray  # (T, nq)
    residuals: np.ndarray  # (T, 21) m, distance of each joint centre from its target
    refined_frames: int


class Retargeter:
    """Geometric IK with numerical refinement; one instance per model, reusable across motions."""

    def __init__(self, humanoid: Humanoid | None = None):
        self.humanoid = humanoid or load_humanoid()
        h = self.humanoid
        sk = h.skeleton
        self.data = mujoco.MjData(h.model)
        self._plan = []  # (body, kind, extra) in tree order
        for j in range(1, sk.num_joints):
            hinges = h.hinges_of(j)
            if not hinges:
                continue
            kids = sk.children[j]
            if j in (sk.index("chest"),):
                kind = "frame"
            elif any(len(h.hinges_of(c)) == 1 for c in kids):
                kind = "limb"  # shoulder, hip: the child is a one-hinge elbow or knee
            elif len(hinges) == 1:
                kind = "hinge_child"  # elbow, knee: shares the axis found for its parent
            elif "ankle" in sk.names[j]:
                kind = "foot"
            else:
                kind = "point"
            self._plan.append((j, kind, hinges))
        self._euler = {j: self._euler_sequence(hinges) for j, _, hinges in self._plan}
        limbs = [j for j, kind, _ in self._plan if kind == "limb"]
        self._limb_children = [sk.children[j][0] for j in limbs]
        self._twist_reach = {j: self._twist_reach_of(j) for j in limbs}

    def _twist_reach_of(self, j: int) -> float:
        """How far (rad) joint ``j`` turns its bone about itself: the most of its hinge along the bone (0 without one)."""
        h = self.humanoid
        (c,) = h.skeleton.children[j]
        bone = _unit(h.skeleton.offsets[c])
        along = [max(-x.range[0], x.range[1]) for x in h.hinges_of(j) if np.isclose(abs(np.dot(x.axis, bone)), 1.0)]
        return max(along, default=0.0)

    @staticmethod
    def _euler_sequence(hinges) -> tuple[str, np.ndarray]:
        """Intrinsic Euler letters of the hinges (padded to three) and the sign of each hinge axis."""
        letters, signs = "", []
        for hinge in hinges:
            k = int(np.argmax(np.abs(hinge.axis)))
            if not np.isclose(abs(hinge.axis[k]), 1.0):
                raise ValueError(f"hinge {hinge.name!r} is not about a body axis; the geometric IK needs coordinate axes")
            letters += "XYZ"[k]
            signs.append(np.sign(hinge.axis[k]))
        for pad in "XYZ":
            if len(letters) == 3:
                break
            if pad not in letters:
                letters += pad
        return letters, np.array(signs)

    def geometric(self, positions: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """(T, nq) generalized coordinates for canonical joint positions (T, 21, 3); ``previous`` (nq,):
        the solution of the frame before, which the Euler joints continue from."""
        h, sk = self.humanoid, self.humanoid.skeleton
        T = positions.shape[0]
        qpos = np.zeros((T, h.nq))
        frames = frame_body_rotations(positions, sk, canonical_pose=True)
        pelvis = frames[0]
        qpos[:, 0:3] = positions[:, 0]
        quat = Rotation.from_matrix(pelvis).as_quat()[:, [3, 0, 1, 2]]  # w, x, y, z
        flips = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0, -1.0, 1.0))
        quat[1:] *= flips[:, None]  # keep the quaternion continuous in time
        qpos[:, 3:7] = quat
        world = {0: pelvis}
        limb_axis: dict[int, np.ndarray] = {}
        before_axes = None if previous is None else self._hinge_axes(previous)
        for j, kind, hinges in self._plan:
            parent = world[sk.parents[j]]
            if kind == "frame":
                desired = frames[j]
            elif kind == "limb":
                (c,) = sk.children[j]
                (g,) = sk.children[c]
                u = _unit(sk.offsets[c])
                d1 = _unit(positions[:, c] - positions[:, j])
                d2 = _unit(positions[:, g] - positions[:, c])
                v = h.hinges_of(c)[0].axis
                default = _min_rotation(parent @ u, d1) @ parent @ v
                limb_axis[c] = axis = self._limb_axis(j, c, d1, d2, default, None if previous is None else before_axes[c])
                desired = _frame_from(u, v, d1, axis)
            elif kind == "hinge_child":
                (c,) = sk.children[j]
                desired = _frame_from(
                    _unit(sk.offsets[c]), hinges[0].axis, _unit(positions[:, c] - positions[:, j]), limb_axis[j]
                )
            elif kind == "foot":
                (c,) = sk.children[j]
                f = _unit(positions[:, c] - positions[:, j])
                # no roll (side axis horizontal) where the foot is near level; the knee's axis takes over
                # as the foot turns towards vertical, where "horizontal" stops being defined
                knee_axis = limb_axis[sk.parents[j]]
                level = np.cross(np.array([0.0, 0.0, 1.0]), f)  # its length is the cosine of the foot's pitch
                level *= np.where(np.sum(level * knee_axis, axis=-1, keepdims=True) < 0, -1.0, 1.0)  # a foot past vertical
                w = np.clip((np.linalg.norm(level, axis=-1, keepdims=True) - FOOT_STEEP) / (FOOT_LEVEL - FOOT_STEEP), 0.0, 1.0)
                side = w * _unit(level) + (1 - w) * knee_axis
                side = _unit(side - np.sum(side * f, axis=-1, keepdims=True) * f)
                desired = _frame_from(_unit(sk.offsets[c]), np.array([0.0, 1.0, 0.0]), f, side)
            else:  # point
                (c,) = sk.children[j]
                desired = _min_rotation(parent @ _unit(sk.offsets[c]), _unit(positions[:, c] - positions[:, j])) @ parent
            local = np.swapaxes(parent, 1, 2) @ desired
            before = None if previous is None else previous[[hinge.qpos for hinge in hinges]]
            angles = self._hinge_angles(local, j, hinges, before)
            actual = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
            for k, hinge in enumerate(hinges):
                qpos[:, hinge.qpos] = angles[:, k]
                actual = actual @ Rotation.from_rotvec(angles[:, k, None] * hinge.axis).as_matrix()
            world[j] = parent @ actual
        return qpos

    def _hinge_axes(self, qpos: np.ndarray) -> dict[int, np.ndarray]:
        """World axes (3,) of the one-hinge joints (elbows, knees) at configuration ``qpos`` (nq,)."""
        h = self.humanoid
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(h.model, self.data)
        return {c: self.data.xmat[h.body_ids[c]].reshape(3, 3) @ h.hinges_of(c)[0].axis for c in self._limb_children}

    def _limb_axis(self, j: int, c: int, d1: np.ndarray, d2: np.ndarray, default: np.ndarray, previous: np.ndarray | None):
        """(T, 3) world axis of the one-hinge joint ``c`` (elbow, knee) below limb joint ``j`` (shoulder, hip), whose
        bones point along ``d1`` and ``d2`` (T, 3); ``default``: the least-twisted place of the axis; ``previous``
        (3,): the axis in the frame before.

        The axis is normal to the limb's plane, bending it forwards or, turned by half a turn, backwards; a
        nearly straight limb's plane is undefined, and there the axis blends into ``default``. Of the two,
        each frame takes the one that fits the ranges (the twist about the bone that ``j``'s twist hinge
        reaches, the backward bend that ``c``'s range allows) with the least turning of the axis between
        frames, over the whole sequence (:func:`_viterbi`): chosen frame by frame, a bent arm whose plane
        swept past the least-twisted one flipped its twist between the ranges' ends (tens of m/s at the hand).
        The twist is then kept within the reach at the end it reached (:func:`_least_clipped_turns`) and
        averaged over ``TWIST_SMOOTHING`` frames: the plane of a nearly straight limb swings with the
        positions' noise (in generated motion, by up to a half turn from one frame to the next)."""
        hinge = self.humanoid.hinges_of(c)[0]
        bend = np.cross(d1, d2)
        angle = np.arctan2(np.linalg.norm(bend, axis=-1), np.sum(d1 * d2, axis=-1))  # (T,) the limb's bend
        axes = []
        for sign in (1.0, -1.0):  # forwards, backwards
            axis = _unit(sign * bend + STRAIGHT_BLEND * default)
            axes.append(_unit(axis - np.sum(axis * d1, axis=-1, keepdims=True) * d1))
        axes = np.stack(axes)  # (2, T, 3)
        twist = np.arctan2(np.sum(np.cross(default, axes) * d1, axis=-1), np.sum(default * axes, axis=-1))
        violation = np.maximum(np.abs(twist) - self._twist_reach[j], 0.0)
        violation[1] += np.maximum(angle + hinge.range[0], 0.0)  # bent backwards past the range's end
        turning = np.arccos(np.clip(np.einsum("atk,btk->abt", axes[:, 1:], axes[:, :-1]), -1.0, 1.0))  # (now, before, T - 1)
        start = violation[:, 0] + (0.0 if previous is None else np.arccos(np.clip(axes[:, 0] @ previous, -1.0, 1.0)))
        path = _viterbi(start, turning.transpose(2, 0, 1), violation.T)
        reach = np.array([self._twist_reach[j]])
        before = None
        if previous is not None:
            before = np.arctan2(np.cross(default[0], previous) @ d1[0], default[0] @ previous)[None]
        twisted = _least_clipped_turns(twist[path, np.arange(len(path)), None], -reach, reach, before)[:, 0]
        twisted = uniform_filter1d(twisted, TWIST_SMOOTHING, mode="nearest")
        return np.cos(twisted)[:, None] * default + np.sin(twisted)[:, None] * np.cross(d1, default)

    def _hinge_angles(self, local: np.ndarray, j: int, hinges, previous: np.ndarray | None = None) -> np.ndarray:
        """(T, n) hinge angles, within the joint ranges, that best reproduce local rotations (T, 3, 3).

        Every angle is expressed within pi of its range's centre, so the same rotation always gives
        the same angle (no 2 pi jumps), then clipped to the range. Three hinges are Euler angles,
        which have two solutions, (a, b, c) and (a + pi, pi - b, c + pi): a pose past the middle
        hinge's quarter turn (an arm raised sideways above the shoulder) fits the ranges only in
        the second. Where both nearly fit, taking in each frame the one that needs less clipping
        flipped a shoulder by pi and back from one frame to the next (the reference's arm whipped
        round at tens of m/s); the branches are chosen over the whole sequence instead, by
        :func:`_least_travel`: the clipping (rad) plus the joint travel between frames (rad) is
        least, starting from ``previous`` (these hinges' angles just before, when given). Likewise
        a twist asked past its range's end was wrapped to the other end (a jump of 3.5 rad at a
        shoulder); :func:`_least_clipped_turns` keeps it at the end it reached instead, for as long
        as that clips less than the jump costs.
        """
        letters, signs = self._euler[j]
        n = len(hinges)
        lo = np.array([h.range[0] for h in hinges])
        hi = np.array([h.range[1] for h in hinges])
        centre = (lo + hi) / 2
        euler = Rotation.from_matrix(local).as_euler(letters)
        branches = [euler]
        if n == 3:
            branches.append(np.stack([euler[:, 0] + np.pi, np.pi - euler[:, 1], euler[:, 2] + np.pi], axis=1))
        wrapped = np.stack([centre + (b[:, :n] * signs - centre + np.pi) % (2 * np.pi) - np.pi for b in branches])
        clipped = np.clip(wrapped, lo, hi)  # (branches, T, n)
        if n < 3:
            return clipped[0]
        violation = np.abs(wrapped - clipped).sum(axis=-1)  # (branches, T)
        continues = previous is None or np.abs(clipped[0, 0] - previous).max() < np.pi / 2
        if not violation[0].any() and continues:  # the first solution fits throughout (most motion): no choice to make
            return clipped[0]
        path = _least_travel(clipped, violation, previous)
        return _eased_jumps(_least_clipped_turns(wrapped[path, np.arange(len(path))], lo, hi, previous))

    def joint_positions(self, qpos: np.ndarray) -> np.ndarray:
        """(T, 21, 3) joint centres of the humanoid at each configuration (MuJoCo forward kinematics)."""
        m, d, sites = self.humanoid.model, self.data, self.humanoid.site_ids
        out = np.empty((len(qpos), len(sites), 3))
        for t, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            out[t] = d.site_xpos[sites]
        return out

    def solve(
        self, positions: np.ndarray, refine: bool = True, tolerance: float = REFINE_TOLERANCE, previous: np.ndarray | None = None
    ) -> IKResult:
        qpos = self.geometric(positions, previous)
        residuals = np.linalg.norm(self.joint_positions(qpos) - positions, axis=-1)
        bad = np.flatnonzero(residuals.max(axis=1) > tolerance) if refine else np.array([], int)
        if len(bad):
            refined = self._refine(positions[bad], qpos[bad])
            after = np.linalg.norm(self.joint_positions(refined) - positions[bad], axis=-1)
            # keep the refinement only where it helped and moved no hinge far: it solves each frame alone, and
            # a large move is one its neighbours do not make (the jump the geometric solution eased)
            moved = np.abs(refined[:, 7:] - qpos[bad, 7:]).max(axis=1)
            better = (after.max(axis=1) < residuals[bad].max(axis=1)) & (moved < REFINE_MOVE)
            qpos[bad[better]] = refined[better]
            residuals[bad[better]] = after[better]
        return IKResult(qpos=qpos, residuals=residuals, refined_frames=len(bad))

    def _refine(self, targets: np.ndarray, start: np.ndarray, iterations: int = 4) -> np.ndarray:
        import mink

        h = self.humanoid
        sk = h.skeleton
        config = mink.Configuration(h.model)
        tasks = [mink.FrameTask(n, "site", position_cost=1.0, orientation_cost=0.0) for n in sk.names]
        limits = [mink.ConfigurationLimit(h.model)]
        dt = 0.1
        out = start.copy()
        for k, target in enumerate(targets):
            config.update(start[k])  # warm start: the geometric solution, limits already applied
            for task, p in zip(tasks, target, strict=True):
                task.set_target(mink.SE3.from_translation(p))
            for _ in range(iterations):
                vel = mink.solve_ik(config, tasks, dt, solver="daqp", damping=1e-4, limits=limits)
                config.integrate_inplace(vel, dt)
            out[k] = config.q
        return out
