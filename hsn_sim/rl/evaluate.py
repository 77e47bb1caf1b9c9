"""``hsn-sim eval tracker``: how well a tracker follows references it may never have seen.

Each reference is tracked from its first frame for its whole length or 10 s, whichever comes
first. An episode succeeds when it gets there without a fall (a body other than the feet on
the ground) and the mean body position error never exceeds 0.5 m, as UHC and PHC define
success. Reported: success rate, fall rate, mean per-joint position error (global, and
root-relative: both skeletons moved to their own pelvis), root drift at the end, and the
feasibility metrics of the simulated motion (:mod:`hsn_sim.metrics`, on the humanoid's geometry).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.track import CONTROL_HZ, TrackingEnv
from hsn_sim.metrics import feasibility
from hsn_sim.rl.policy import TrackerPolicy
from hsn_sim.sim.reference import ReferenceTrajectory

SUCCESS_ERROR = 0.5  # m
MAX_SECONDS = 10.0


@dataclass
class Episode:
    clip: str
    frames: int
    success: bool
    fell: bool
    mean_error: float  # m, global, over joints and frames
    mean_local_error: float  # m, root-relative
    max_body_error: float  # m, largest per-frame mean body error
    root_drift: float  # m, horizontal pelvis distance at the end
    qpos: np.ndarray
    reference: np.ndarray  # (T, 21, 3) reference body positions, frames 0..T-1


def run_episode(env: TrackingEnv, policy: TrackerPolicy, clip_index: int, max_steps: int) -> Episode:
    obs, _ = env.reset(options={"clip": clip_index, "frame": 0})
    clip = env.library.clips[clip_index]
    qpos, sim, ref = [env.data.qpos.copy()], [env.body_pos.copy()], [clip.body_pos[0]]
    steps = min(max_steps, len(clip) - 1)
    fell = terminated = False
    body_errors = []
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        if "physics_error" in info:
            fell = True
            break
        qpos.append(env.data.qpos.copy())
        sim.append(env.body_pos.copy())
        ref.append(clip.body_pos[env.frame])
        body_errors.append(info["body_error"])
        fell = info["fell"]
        if terminated or truncated:
            break
    sim_arr, ref_arr = np.array(sim), np.array(ref)
    errors = np.linalg.norm(sim_arr - ref_arr, axis=-1)
    local = np.linalg.norm((sim_arr - sim_arr[:, :1]) - (ref_arr - ref_arr[:, :1]), axis=-1)
    reached = len(sim) - 1 >= steps
    return Episode(
        clip=clip.name,
        frames=len(sim),
        success=bool(reached and not terminated and not fell),
        fell=bool(fell),
        mean_error=float(errors.mean()),
        mean_local_error=float(local.mean()),
        max_body_error=float(max(body_errors, default=0.0)),
        root_drift=float(np.linalg.norm(sim_arr[-1, 0, :2] - ref_arr[-1, 0, :2])),
        qpos=np.array(qpos),
        reference=ref_arr,
    )


def evaluate_tracker(
    policy: TrackerPolicy,
    library: MotionLibrary,
    max_seconds: float = MAX_SECONDS,
    videos: str | Path | None = None,
    progress: bool = True,
) -> dict:
    from tqdm import tqdm

    env = TrackingEnv(
        library,
        future_frames=policy.future_frames,
        far_frames=policy.far_frames,
        termination_distance=SUCCESS_ERROR,
        failure_weighted=False,
        phase_obs=bool(policy.meta.get("phase_obs", False)),
    )
    max_steps = int(max_seconds * CONTROL_HZ) if max_seconds else max(len(c) for c in library.clips)
    episodes = [run_episode(env, policy, k, max_steps) for k in tqdm(range(len(library)), desc="tracking", disable=not progress)]
    sims = [
        ReferenceTrajectory.from_qpos(e.qpos, CONTROL_HZ, np.zeros((len(e.qpos), 4), bool), np.zeros((len(e.qpos), 21)))
        for e in episodes
    ]
    feas = [feasibility(s) for s in sims if len(s) >= 4]
    keys = feas[0].keys() if feas else []
    report = {
        "episodes": len(episodes),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "fall_rate": float(np.mean([e.fell for e in episodes])),
        "mean_joint_error_mm": float(np.mean([e.mean_error for e in episodes]) * 1000),
        "mean_local_joint_error_mm": float(np.mean([e.mean_local_error for e in episodes]) * 1000),
        "mean_root_drift_m": float(np.mean([e.root_drift for e in episodes])),
        "tracked_seconds": float(sum(e.frames - 1 for e in episodes) / CONTROL_HZ),
        "feasibility_of_simulation": {k: float(np.mean([f[k] for f in feas])) for k in keys},
        "per_clip": [
            {
                "clip": e.clip,
                "frames": e.frames,
                "success": e.success,
                "fell": e.fell,
                "mean_joint_error_mm": e.mean_error * 1000,
                "mean_local_joint_error_mm": e.mean_local_error * 1000,
                "root_drift_m": e.root_drift,
            }
            for e in episodes
        ],
    }
    if videos is not None:
        report["videos"] = write_best_and_worst(episodes, Path(videos))
    return report


def write_best_and_worst(episodes: list[Episode], folder: Path) -> dict:
    """Videos of the best episode (lowest error among the successes, else overall) and the worst (shortest, then largest error)."""
    from hsn_sim.viz.render import write_video

    folder.mkdir(parents=True, exist_ok=True)
    ranked = sorted(episodes, key=lambda e: (not e.success, e.mean_error))
    worst = sorted(episodes, key=lambda e: (e.success, -e.mean_error, e.frames))[0]
    out = {}
    for label, e in (("best", ranked[0]), ("worst", worst)):
        sim = ReferenceTrajectory.from_qpos(e.qpos, CONTROL_HZ, np.zeros((len(e.qpos), 4), bool), np.zeros((len(e.qpos), 21)))
        path = write_video(sim, folder / f"{label}.mp4", ghost=e.reference, ghost_mode="over", progress=False)
        out[label] = {"video": str(path), "clip": e.clip, "success": e.success, "mean_joint_error_mm": e.mean_error * 1000}
    return out
