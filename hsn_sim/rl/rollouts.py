"""Tracking whole clips from their first frame with a batch of environments: what validation during
training and ``hsn-sim eval tracker`` measure.

An episode succeeds when it tracks its clip to the end or for ``max_steps`` (10 s) with no fall and
the mean body position error never above 0.5 m (UHC's and PHC's definition); perturbations are
off (:meth:`TrackingConfig.evaluation`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.tracking.batch import TrackingBatch
from hsn_sim.envs.tracking.config import TerminationConfig, TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank

SUCCESS_ERROR = 0.5  # m


@dataclass
class Episode:
    clip: str
    steps: int  # steps tracked
    target_steps: int  # steps to track for success
    success: bool
    fell: bool
    physics_error: str | None
    mean_error: float  # m, global joint position error over joints and frames
    mean_local_error: float  # m, both skeletons moved to their own pelvis
    max_body_error: float
    root_drift: float  # m, horizontal pelvis distance at the end
    qpos: np.ndarray | None = None  # (steps + 1, nq) simulated, when recorded
    reference: np.ndarray | None = None  # (steps + 1, 21, 3) reference body positions, when recorded
    reference_qpos: np.ndarray | None = None  # (steps + 1, nq) the reference frames tracked, when recorded
    # (steps, nu) N m, each control step's largest |force| over its physics steps, when recorded
    actuator_force: np.ndarray | None = None


def track_clips(
    act: Callable[[np.ndarray], np.ndarray],
    motions: MotionLibrary | ReferenceBank,
    config: TrackingConfig,
    clips: list[int] | None = None,
    max_steps: int = 300,
    batch: int = 64,
    threads: int = 2,
    record: bool = False,
    progress: bool = False,
) -> list[Episode]:
    """Track each clip (all by default) once from frame 0 with the policy ``act`` (observations (n, D)
    to actions (n, 35))."""
    from tqdm import tqdm

    config = config.evaluation().replace(termination=TerminationConfig(distance=SUCCESS_ERROR))
    bank = motions if isinstance(motions, ReferenceBank) else ReferenceBank(motions, config.physics.control_hz)
    clips = list(range(len(bank))) if clips is None else list(clips)
    results: dict[int, Episode] = {}
    bar = tqdm(total=len(clips), desc="tracking", disable=not progress)
    for first in range(0, len(clips), batch):
        group = clips[first : first + batch]
        core = TrackingBatch(bank, config, len(group), threads)
        if record:
            core.peak_force = np.zeros((len(group), core.models[0].nu))
        for i, k in enumerate(group):
            core.reset_env(i, k, 0)
        target = np.array([min(max_steps, bank.length(k) - 1) for k in group])
        active = np.ones(len(group), bool)
        sim_pos = [[core.xpos[i, 1:].copy()] for i in range(len(group))]
        ref_pos = [[bank.body_pos[bank.start[k]]] for k in group]
        qpos = [[core.qpos[i].copy()] for i in range(len(group))]
        forces = [[] for _ in group]
        max_err = np.zeros(len(group))
        outcome: list[tuple[bool, str | None]] = [(False, None)] * len(group)
        obs = core.observe()
        while active.any():
            out = core.step(act(obs))
            for i in np.flatnonzero(active):
                error = out["physics_error"][i]
                if error is None:
                    sim_pos[i].append(core.xpos[i, 1:].copy())
                    ref_pos[i].append(bank.body_pos[bank.start[group[i]] + core.frame[i]])
                    max_err[i] = max(max_err[i], out["body_error"][i])
                    if record:
                        qpos[i].append(core.qpos[i].copy())
                        forces[i].append(core.peak_force[i].copy())
                if out["terminated"][i] or core.steps[i] >= target[i]:
                    active[i] = False
                    outcome[i] = (bool(out["fell"][i] or error is not None), error)
                    bar.update(1)
            for i in np.flatnonzero(~active):  # finished environments go on stepping, ignored: keep them valid
                if core.frame[i] >= bank.length(group[i]) - 1 or out["terminated"][i]:
                    core.reset_env(i, group[i], 0)  # (a fallen one left to step can blow up, and MuJoCo says so)
            obs = core.observe()
        core.close()
        for i, k in enumerate(group):
            sim, ref = np.array(sim_pos[i]), np.array(ref_pos[i])
            steps = len(sim) - 1
            errors = np.linalg.norm(sim - ref, axis=-1)
            local = np.linalg.norm((sim - sim[:, :1]) - (ref - ref[:, :1]), axis=-1)
            fell, physics_error = outcome[i]
            results[k] = Episode(
                clip=bank.names[k],
                steps=steps,
                target_steps=int(target[i]),
                success=bool(steps >= target[i] and not fell and max_err[i] <= SUCCESS_ERROR),
                fell=fell,
                physics_error=physics_error,
                mean_error=float(errors.mean()),
                mean_local_error=float(local.mean()),
                max_body_error=float(max_err[i]),
                root_drift=float(np.linalg.norm(sim[-1, 0, :2] - ref[-1, 0, :2])),
                qpos=np.array(qpos[i]) if record else None,
                reference=ref if record else None,
                reference_qpos=bank.qpos[bank.start[k] : bank.start[k] + steps + 1] if record else None,
                actuator_force=np.array(forces[i], dtype=float).reshape(steps, core.models[0].nu) if record else None,
            )
    bar.close()
    return [results[k] for k in clips]


def summary(episodes: list[Episode]) -> dict:
    return {
        "episodes": len(episodes),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "fall_rate": float(np.mean([e.fell for e in episodes])),
        "mean_joint_error_mm": float(np.mean([e.mean_error for e in episodes]) * 1000),
        "mean_local_joint_error_mm": float(np.mean([e.mean_local_error for e in episodes]) * 1000),
        "mean_root_drift_m": float(np.mean([e.root_drift for e in episodes])),
    }
