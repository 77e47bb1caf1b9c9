"""Is 120 Hz physics (4 steps per 30 Hz action) as good as 240 Hz for tracking? Checks at each rate:

- standing: the standing keyframe held 20 s, PD on it (zero action), from the exact pose and from
  initial states perturbed as in training (hinges +-0.05 rad, velocities +-0.1): share of episodes
  held, mean body error;
- zero-action tracking on real clips: PD on the reference alone (no policy) from each clip's first
  frame; seconds until the episode ends and mean body error over the first second (a reference the
  PD loop cannot follow at one rate but can at the other shows up here);
- contact stability on the same clips: deepest foot penetration, largest contact force per body
  weight, and MuJoCo warnings;
- with ``--policy``: that trained policy (the same weights at both rates) on the library's clips whose
  names hold ``--match`` (default: runs), from each clip's first frame, no perturbations: the share
  that lasts 3 s and the median of each episode's peak joint speed until it ends. This is the check
  that decided against 120 Hz: there a running character's ankles and spine chatter.

Usage: python scripts/physics_rate.py [--library LIB.npz] [--clips 60] [--policy P --match _run_] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import mujoco
import numpy as np

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.tracking import TrackingConfig, TrackingEnv
from hsn_sim.envs.tracking.config import NO_PERTURBATIONS, PhysicsConfig, SamplingConfig
from hsn_sim.envs.tracking.references import held, packaged_library, standing_pose


def config(hz: int, perturbed: bool) -> TrackingConfig:
    base = TrackingConfig(physics=PhysicsConfig(physics_hz=hz), sampling=SamplingConfig(adaptive=False))
    if perturbed:  # initial-state noise as in training, no pushes
        return base.replace(perturbation=dataclasses.replace(base.perturbation, push_interval=(0.0, 0.0)))
    return base.replace(perturbation=NO_PERTURBATIONS)


def episode(env: TrackingEnv, clip: int, seed: int, max_steps: int) -> dict:
    env.reset(seed=seed, options={"clip": clip, "frame": 0})
    m, d = env.model, env.data
    weight = m.body_subtreemass[1] * -m.opt.gravity[2]
    errors, penetration, force, steps = [], 0.0, 0.0, 0
    fell = physics = False
    wrench = np.zeros(6)
    for step in range(1, min(max_steps, len(env.library.clips[clip]) - 1) + 1):
        _, _, terminated, truncated, info = env.step(np.zeros(35))
        steps = step
        physics |= "physics_error" in info
        errors.append(info["body_error"])
        for k in range(d.ncon):
            penetration = max(penetration, -d.contact.dist[k])
            mujoco.mj_contactForce(m, d, k, wrench)
            force = max(force, abs(wrench[0]) / weight)
        if terminated or truncated:
            fell = terminated
            break
    return {
        "seconds": steps / 30.0,
        "fell": bool(fell),
        "physics_error": bool(physics),
        "error_first_second_mm": 1000 * float(np.mean(errors[:30])) if errors else float("nan"),
        "penetration_mm": 1000 * penetration,
        "contact_force_per_weight": force,
    }


def policy_on_clips(policy, library: MotionLibrary, match: str, hz: int, seconds: float = 3.0) -> dict:
    """``policy`` tracking each clip of ``library`` with ``match`` in its name at ``hz``, in lockstep."""
    from hsn_sim.envs.tracking.batch import TrackingBatch
    from hsn_sim.envs.tracking.motions import ReferenceBank

    task = policy.task.evaluation().merged({"physics": {"physics_hz": hz}})
    bank = ReferenceBank(library, task.physics.control_hz)
    steps = int(seconds * task.physics.control_hz)
    clips = [k for k, c in enumerate(library.clips) if match in c.name and bank.length(k) > steps]
    if not clips:
        raise SystemExit(f"no clip of more than {seconds} s has {match!r} in its name")
    batch = TrackingBatch(bank, task, len(clips), threads=1)
    for i, k in enumerate(clips):
        batch.reset_env(i, k, 0)
    alive, peak = np.ones(len(clips), bool), np.zeros(len(clips))
    obs = batch.observe()
    for _ in range(steps):
        out = batch.step(policy.act_batch(obs))
        obs = batch.observe()
        peak[alive] = np.maximum(peak[alive], np.abs(batch.qvel[alive, 6:]).max(1))
        alive &= ~out["terminated"]
    return {"clips": len(clips), "lasted_share": float(alive.mean()), "peak_joint_speed_median": float(np.median(peak))}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--library", help="real clips (MotionLibrary .npz); default: the packaged clips")
    parser.add_argument("--clips", type=int, default=60)
    parser.add_argument("--standing-episodes", type=int, default=20)
    parser.add_argument("--policy", help="a trained Track-v1 policy to run at both rates on --match clips")
    parser.add_argument("--match", default="_run_")
    parser.add_argument("--json")
    args = parser.parse_args()
    policy = None
    if args.policy:
        from hsn_sim.rl.policy import TrackerPolicy

        policy = TrackerPolicy.load(args.policy)
        if policy.task is None:
            parser.error(f"--policy {args.policy}: a Track-v0 policy; this compares Track-v1 rates")
    full = MotionLibrary.load(args.library) if args.library else packaged_library()
    clips = full.subset(args.clips)
    standing = MotionLibrary([held(standing_pose(), 20.0)])
    out = {}
    for hz in (240, 120):
        stand_exact = episode(TrackingEnv(standing, config(hz, False)), 0, 0, 600)
        noisy = TrackingEnv(standing, config(hz, True))
        stand_noisy = [episode(noisy, 0, seed, 600) for seed in range(args.standing_episodes)]
        env = TrackingEnv(clips, config(hz, False))
        tracks = [episode(env, k, 0, 300) for k in range(len(clips))]
        out[f"{hz} Hz"] = {
            "standing_exact_held": not stand_exact["fell"],
            "standing_exact_error_mm": stand_exact["error_first_second_mm"],
            "standing_perturbed_held_share": float(np.mean([not e["fell"] for e in stand_noisy])),
            "zero_action_seconds_mean": float(np.mean([e["seconds"] for e in tracks])),
            "zero_action_error_first_second_mm": float(np.nanmean([e["error_first_second_mm"] for e in tracks])),
            "penetration_max_mm": float(max(e["penetration_mm"] for e in tracks)),
            "penetration_mean_mm": float(np.mean([e["penetration_mm"] for e in tracks])),
            "contact_force_max_per_weight": float(max(e["contact_force_per_weight"] for e in tracks)),
            "physics_errors": int(sum(e["physics_error"] for e in tracks)),
            "clips": len(tracks),
        }
        if policy is not None:
            out[f"{hz} Hz"][f"policy_on_{args.match.strip('_')}"] = policy_on_clips(policy, full, args.match, hz)
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
