"""A library of reference trajectories for the tracking environment, with everything the reward and
observation need per frame precomputed once (body velocities, centre-of-mass velocity)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hsn_sim.motion import Motion
from hsn_sim.sim.ik import Retargeter
from hsn_sim.sim.model import Humanoid, load_humanoid
from hsn_sim.sim.reference import ReferenceTrajectory

LIBRARY_VERSION = 1
CLIP_FIELDS = ("qpos", "qvel", "body_pos", "body_rot", "body_vel", "com_vel")  # the per-frame arrays of a Clip


@dataclass
class Clip:
    """One reference with its precomputed per-frame quantities (all (T, ...) float64)."""

    name: str
    qpos: np.ndarray
    qvel: np.ndarray
    body_pos: np.ndarray  # (T, 21, 3)
    body_rot: np.ndarray  # (T, 21, 3, 3)
    body_vel: np.ndarray  # (T, 21, 3) body origin velocities implied by qvel
    com_vel: np.ndarray  # (T, 3)
    fps: float

    def __len__(self) -> int:
        return len(self.qpos)


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    flat = quat.reshape(-1, 4)[:, [1, 2, 3, 0]]
    return Rotation.from_quat(flat).as_matrix().reshape(quat.shape[:-1] + (3, 3))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross is several times slower on small arrays)."""
    out = np.empty_like(b)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def origin_velocities(
    cvel: np.ndarray, xpos: np.ndarray, xipos: np.ndarray, centre: np.ndarray, mass: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World linear and angular velocities of bodies' origins (..., n, 3) each, and the centre of mass
    velocity (..., 3), from MuJoCo's ``cvel`` (..., n, 6) about the subtree centre ``centre`` (..., 3), the
    bodies' origins ``xpos`` and centres of mass ``xipos`` (..., n, 3) and masses (n,)."""
    w, v = cvel[..., :3], cvel[..., 3:]
    moment = lambda p: _cross(w.reshape(-1, 3), (p - centre[..., None, :]).reshape(-1, 3)).reshape(w.shape)  # noqa: E731
    at_com = v + moment(xipos)
    return v + moment(xpos), w.copy(), (mass @ at_com) / mass.sum()


def body_velocities(
    model: mujoco.MjModel, data: mujoco.MjData, body_ids: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`origin_velocities` of the bodies ``body_ids`` in ``data`` (mj_comVel must have run)."""
    return origin_velocities(
        data.cvel[body_ids], data.xpos[body_ids], data.xipos[body_ids], data.subtree_com[body_ids[0]], model.body_mass[body_ids]
    )


def make_clip(ref: ReferenceTrajectory, name: str, humanoid: Humanoid | None = None) -> Clip:
    """Precompute a reference's body velocities the way the environment measures the simulation's."""
    h = humanoid or load_humanoid()
    data = mujoco.MjData(h.model)
    T, b = len(ref), h.body_ids
    cvel, xpos, xipos, centre = np.empty((T, len(b), 6)), np.empty((T, len(b), 3)), np.empty((T, len(b), 3)), np.empty((T, 3))
    for t in range(T):
        data.qpos[:], data.qvel[:] = ref.qpos[t], ref.qvel[t]
        mujoco.mj_kinematics(h.model, data)
        mujoco.mj_comPos(h.model, data)
        mujoco.mj_comVel(h.model, data)
        cvel[t], xpos[t], xipos[t], centre[t] = data.cvel[b], data.xpos[b], data.xipos[b], data.subtree_com[b[0]]
    body_vel, _, com_vel = origin_velocities(cvel, xpos, xipos, centre, h.model.body_mass[b])
    return Clip(
        name=name,
        qpos=ref.qpos.astype(np.float64),
        qvel=ref.qvel.astype(np.float64),
        body_pos=ref.body_positions.astype(np.float64),
        body_rot=_quat_to_mat(ref.body_orientations),
        body_vel=body_vel,
        com_vel=com_vel,
        fps=ref.fps,
    )


class MotionLibrary:
    """Reference clips with sampling weights; sampling raises the weight of clips that fail
    (failure-weighted sampling) when :meth:`record` is told how episodes ended."""

    def __init__(self, clips: list[Clip], weights: np.ndarray | None = None):
        if not clips:
            raise ValueError("a motion library needs at least one clip")
        self.clips = clips
        self.weights = np.ones(len(clips)) if weights is None else np.asarray(weights, dtype=float)
        if self.weights.shape != (len(clips),) or np.any(self.weights < 0) or self.weights.sum() <= 0:
            raise ValueError("weights must be one non-negative number per clip, not all zero")
        self.failures = np.zeros(len(clips))

    def __len__(self) -> int:
        return len(self.clips)

    def subset(self, n: int, seed: int = 0) -> MotionLibrary:
        """``n`` clips drawn at random across the library (its order is alphabetical, so the first ``n``
        would be one dataset's), kept in library order."""
        if n >= len(self.clips):
            return self
        picks = np.sort(np.random.default_rng(seed).choice(len(self.clips), n, replace=False))
        return MotionLibrary([self.clips[i] for i in picks], self.weights[picks])

    def reweighted(self, scales: dict[str, float]) -> MotionLibrary:
        """The same clips, each weight multiplied by the factor of every pattern its name contains (to
        sample a content more often, e.g. ``{"_run_": 4.0}``); a pattern that names no clip is refused."""
        weights = self.weights.copy()
        for pattern, factor in scales.items():
            if not (np.isfinite(factor) and factor >= 0):
                raise ValueError(f"weight factor for {pattern!r} must be a non-negative number, got {factor}")
            weights[self.named(pattern)] *= factor
        return MotionLibrary(self.clips, weights)

    def matching(self, patterns: list[str]) -> MotionLibrary:
        """The clips whose names contain any of ``patterns``, in library order with their weights; a pattern
        that names no clip is refused."""
        picks = np.flatnonzero(np.any([self.named(pattern) for pattern in patterns], axis=0))
        return MotionLibrary([self.clips[i] for i in picks], self.weights[picks])

    def named(self, pattern: str) -> np.ndarray:
        """(clips,) bool: whose names contain ``pattern``; a pattern that names no clip is refused."""
        hits = np.array([pattern in c.name for c in self.clips])
        if not hits.any():
            raise ValueError(f"no clip name contains {pattern!r} (of {len(self.clips)} clips, e.g. {self.clips[0].name!r})")
        return hits

    @property
    def frames(self) -> int:
        return sum(len(c) for c in self.clips)

    def digest(self) -> str:
        """SHA-256 of the library's reference data, to record in model cards."""
        h = hashlib.sha256()
        for c in self.clips:
            h.update(c.name.encode())
            h.update(np.ascontiguousarray(c.qpos, dtype=np.float32).tobytes())
        return h.hexdigest()

    def probabilities(self) -> np.ndarray:
        p = self.weights * (1.0 + self.failures)
        return p / p.sum()

    def sample(self, rng: np.random.Generator, min_frames_left: int = 2) -> tuple[int, int]:
        """A random clip (by weight) and a random start frame with at least ``min_frames_left`` frames after it."""
        k = int(rng.choice(len(self.clips), p=self.probabilities()))
        last = max(len(self.clips[k]) - 1 - min_frames_left, 0)
        return k, int(rng.integers(0, last + 1))

    def record(self, clip: int, failed: bool) -> None:
        """Failure-weighted sampling: a running failure rate per clip raises its sampling weight."""
        self.failures[clip] = 0.9 * self.failures[clip] + (0.1 * 4.0 if failed else 0.0)

    @classmethod
    def from_references(cls, refs: list[ReferenceTrajectory], names: list[str] | None = None, weights=None) -> MotionLibrary:
        names = names or [str(r.provenance.get("source", f"clip{i}")) for i, r in enumerate(refs)]
        h = load_humanoid()
        return cls([make_clip(r, n, h) for r, n in zip(refs, names, strict=True)], weights)

    @classmethod
    def from_motions(cls, motions: list[Motion], weights=None, show_progress: bool = False) -> MotionLibrary:
        from hsn_sim.progress import progress

        ik = Retargeter()
        bar = progress(motions, desc="retargeting clips (IK)", unit=" clips", disable=not show_progress)
        refs = [ReferenceTrajectory.from_motion(m, ik) for m in bar]
        return cls.from_references(refs, [str(m.provenance.get("source", f"motion{i}")) for i, m in enumerate(motions)], weights)

    @classmethod
    def packaged(cls) -> MotionLibrary:
        """The clips that need no download (:mod:`hsn_sim.data.packaged`): straight and curved walks and runs."""
        from hsn_sim.data.packaged import packaged_motions

        return cls.from_motions(
            packaged_motions(turns=np.radians([-30.0, -15.0, 0.0, 15.0, 30.0]))
        )  # 10 clips: a few seconds of IK

    def save(self, path: str | Path) -> None:
        """One .npz with every clip (for fast loading in training processes)."""
        arrays = {
            "library_version": np.int64(LIBRARY_VERSION),
            "names": np.array([c.name for c in self.clips]),
            "weights": self.weights,
        }
        arrays["model_sha256"] = np.array(load_humanoid().xml_sha256)
        for k, c in enumerate(self.clips):
            for field in CLIP_FIELDS:
                arrays[f"{k}/{field}"] = getattr(c, field).astype(np.float32)
            arrays[f"{k}/fps"] = np.float64(c.fps)
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> MotionLibrary:
        with np.load(path, allow_pickle=False) as f:
            if int(f["library_version"]) != LIBRARY_VERSION:
                raise ValueError(
                    f"{path}: motion library version {int(f['library_version'])}, this hsn_sim reads {LIBRARY_VERSION}"
                )
            if str(f["model_sha256"]) != load_humanoid().xml_sha256:
                raise ValueError(f"{path}: built for another version of humanoid.xml; rebuild it")
            names = [str(n) for n in f["names"]]
            # each field of all clips in one array, the clips views into it, so that a ReferenceBank of
            # the library takes it as it is instead of concatenating a second copy (4 GB for a million frames)
            bounds = np.concatenate([[0], np.cumsum([len(f[f"{k}/qpos"]) for k in range(len(names))])])
            joined = {}
            for field in CLIP_FIELDS:
                joined[field] = np.empty((bounds[-1], *f[f"0/{field}"].shape[1:]))
                for k in range(len(names)):
                    joined[field][bounds[k] : bounds[k + 1]] = f[f"{k}/{field}"]
            clips = [
                Clip(
                    name=n,
                    **{field: joined[field][bounds[k] : bounds[k + 1]] for field in CLIP_FIELDS},
                    fps=float(f[f"{k}/fps"]),
                )
                for k, n in enumerate(names)
            ]
            return cls(clips, f["weights"])
