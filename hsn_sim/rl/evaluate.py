"""``hsn-sim eval tracker``: how well a tracker follows references it may never have seen.

Each reference is tracked from its first frame for its whole length or 10 s, whichever comes
first. An episode succeeds when it gets there without a fall (a body other than the feet on
the ground) and the mean body position error never exceeds 0.5 m, as UHC and PHC define
success. Reported: success rate, fall rate, mean per-joint position error (global, and
root-relative: both skeletons moved to their own pelvis), root drift at the end, and the
feasibility metrics of the simulated motion (:mod:`hsn_sim.metrics`, on the humanoid's geometry).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.track import CONTROL_HZ, TrackingEnv
from hsn_sim.metrics import actuator_saturation, feasibility
from hsn_sim.rl.policy import TrackerPolicy
from hsn_sim.rl.rollouts import SUCCESS_ERROR, Episode, summary, track_clips
from hsn_sim.sim.reference import ReferenceTrajectory

MAX_SECONDS = 10.0


def run_episode(env: TrackingEnv, policy: TrackerPolicy, clip_index: int, max_steps: int) -> Episode:
    """One Track-v0 episode from the clip's first frame."""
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
        steps=len(sim) - 1,
        target_steps=steps,
        success=bool(reached and not terminated and not fell),
        fell=bool(fell),
        physics_error=None,
        mean_error=float(errors.mean()),
        mean_local_error=float(local.mean()),
        max_body_error=float(max(body_errors, default=0.0)),
        root_drift=float(np.linalg.norm(sim_arr[-1, 0, :2] - ref_arr[-1, 0, :2])),
        qpos=np.array(qpos),
        reference=ref_arr,
        reference_qpos=clip.qpos[: len(qpos)],
    )


def track_episodes(policy: TrackerPolicy, library: MotionLibrary, max_steps: int, progress: bool = True) -> list[Episode]:
    """Each clip of the library once from its first frame: Track-v1 policies with a batch of
    environments, Track-v0 policies one episode at a time."""
    task = policy.task
    if task is not None:
        return track_clips(policy.act_batch, library, task, max_steps=max_steps, record=True, progress=progress)
    from tqdm import tqdm

    env = TrackingEnv(
        library,
        future_frames=policy.future_frames,
        far_frames=policy.far_frames,
        termination_distance=SUCCESS_ERROR,
        failure_weighted=False,
        phase_obs=policy.phase_obs,
    )
    return [run_episode(env, policy, k, max_steps) for k in tqdm(range(len(library)), desc="tracking", disable=not progress)]


def _trajectory(qpos: np.ndarray) -> ReferenceTrajectory:
    return ReferenceTrajectory.from_qpos(qpos, CONTROL_HZ, np.zeros((len(qpos), 4), bool), np.zeros((len(qpos), 21)))


def _mean_feasibility(trajectories: list[ReferenceTrajectory]) -> dict:
    feas = [feasibility(t) for t in trajectories if len(t) >= 4]
    return {k: float(np.mean([f[k] for f in feas])) for k in (feas[0] if feas else {})}


def _rows(episodes: list[Episode]) -> dict:
    return {
        "clips": len(episodes),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "mean_joint_error_mm": float(np.mean([e.mean_error for e in episodes]) * 1000),
    }


def evaluate_tracker(
    policy: TrackerPolicy,
    library: MotionLibrary,
    max_seconds: float = MAX_SECONDS,
    videos: str | Path | None = None,
    progress: bool = True,
    labels: dict[str, tuple[str | None, str | None]] | None = None,
    save_folder: str | Path | None = None,
) -> dict:
    """The report of ``hsn-sim eval tracker``. ``labels``: clip name -> (content, style), for the
    tables per content and per style. The feasibility metrics of the simulated motion stand beside
    those of the reference frames it tracked, on the same body points (the foot boxes' corners), and
    with a Track-v1 policy the actuators' torque saturation over every tracked step.
    ``save_folder``: a recording of each episode there (:func:`save_episodes`)."""
    max_steps = int(max_seconds * CONTROL_HZ) if max_seconds else max(len(c) for c in library.clips)
    episodes = track_episodes(policy, library, max_steps, progress)
    sim_feasibility = _mean_feasibility([_trajectory(e.qpos) for e in episodes])
    ref_feasibility = _mean_feasibility([_trajectory(e.reference_qpos) for e in episodes])
    report = {
        **summary(episodes),
        "tracked_seconds": float(sum(e.steps for e in episodes) / CONTROL_HZ),
        "feasibility_of_simulation": sim_feasibility,
        "feasibility_of_reference": ref_feasibility,
    }
    if sim_feasibility and ref_feasibility.get("skate_speed"):
        report["skate_speed_ratio"] = sim_feasibility["skate_speed"] / ref_feasibility["skate_speed"]
    forces = [e.actuator_force for e in episodes if e.actuator_force is not None]  # Track-v1 episodes
    if forces:
        from hsn_sim.sim.model import load_humanoid

        model = load_humanoid().model
        names = [model.actuator(a).name for a in range(model.nu)]
        report["actuator_saturation_of_simulation"] = actuator_saturation(
            np.concatenate(forces), model.actuator_forcerange[:, 1], names
        )
    if labels:
        for key, column in (("per_content", 0), ("per_style", 1)):
            groups: dict[str, list[Episode]] = {}
            for e in episodes:
                label = labels.get(e.clip, (None, None))[column]
                if label:
                    groups.setdefault(label, []).append(e)
            report[key] = {label: _rows(group) for label, group in sorted(groups.items())}
    report["per_clip"] = [
        {
            "clip": e.clip,
            "frames": e.steps + 1,
            "success": e.success,
            "fell": e.fell,
            "mean_joint_error_mm": e.mean_error * 1000,
            "mean_local_joint_error_mm": e.mean_local_error * 1000,
            "root_drift_m": e.root_drift,
        }
        for e in episodes
    ]
    if videos is not None:
        report["videos"] = write_best_and_worst(episodes, Path(videos))
    if save_folder is not None:
        report["recordings"] = str(save_episodes(episodes, Path(save_folder)))
    return report


def save_episodes(episodes: list[Episode], folder: Path) -> Path:
    """One recording per episode (``NNNN_<clip>.npz``, in library order: the simulated motion and the
    reference frames it tracked; ``hsn-sim play`` plays one with the reference as the ghost)."""
    import re

    from hsn_sim.sim.recording import Recording

    folder.mkdir(parents=True, exist_ok=True)
    for k, e in enumerate(episodes):
        name = re.sub(r"[^A-Za-z0-9._-]+", "_", e.clip).strip("_")[-80:]
        provenance = {"source": "hsn-sim eval tracker", "clip": e.clip, "success": e.success, "fell": e.fell}
        Recording(e.qpos, e.reference_qpos, e.reference, float(CONTROL_HZ), provenance=provenance).save(
            folder / f"{k:04d}_{name}.npz"
        )
    return folder


def write_best_and_worst(episodes: list[Episode], folder: Path) -> dict:
    """Videos of the best episode (lowest error among the successes, else overall) and the worst (shortest, then largest error)."""
    from hsn_sim.viz.render import write_video

    folder.mkdir(parents=True, exist_ok=True)
    ranked = sorted(episodes, key=lambda e: (not e.success, e.mean_error))
    worst = sorted(episodes, key=lambda e: (e.success, -e.mean_error, e.steps))[0]
    out = {}
    for label, e in (("best", ranked[0]), ("worst", worst)):
        path = write_video(_trajectory(e.qpos), folder / f"{label}.mp4", ghost=e.reference, ghost_mode="over", progress=False)
        out[label] = {"video": str(path), "clip": e.clip, "success": e.success, "mean_joint_error_mm": e.mean_error * 1000}
    return out
