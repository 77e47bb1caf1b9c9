"""Standing: can a Track-v1 tracker hold a standing reference?

A 20 s reference of one standing frame held still: with --library LIB, episode i holds the first
frame of the i-th of LIB's clips that begin standing still (as many different frames as there are
episodes, or as such clips), or with --clip K that clip's first frame for every episode; without
--library, the model's standing keyframe (which no training clip holds); EPISODES episodes, each from an initial state perturbed as in
training (hinges +-0.05 rad, velocities +-0.1 rad/s and m/s, floor friction x [0.5, 1.25], masses
x [0.9, 1.1], the policy's own TrackingConfig.perturbation) without pushes, unless --pushes; the
time limit lifted to 20 s. Held: no fall and the mean body error never above 0.5 m; the episodes
not held are counted by what ended them (a fall, the error, the physics diverging) and listed with
the clip whose frame they held and the second they ended.

Usage: python scripts/eval_standing.py POLICY [--library LIB.npz [--clip K]] [--episodes 100] [--seconds 20]
       [--pushes] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.tracking.batch import TrackingBatch
from hsn_sim.envs.tracking.config import SamplingConfig, TerminationConfig
from hsn_sim.envs.tracking.motions import ReferenceBank
from hsn_sim.envs.tracking.references import held, standing_pose
from hsn_sim.paths import packaged_or_path
from hsn_sim.rl.libraries import standing_frames
from hsn_sim.rl.policy import TrackerPolicy


def episodes_ended(out: dict, alive: np.ndarray, frames_of: list[str], seconds: float) -> list[dict]:
    """The episodes still alive that a batch step ended (``out``: TrackingBatch.step's), each with the clip
    whose frame it held and what ended it: the physics diverging, else a fall, else the body error."""
    ended = []
    for i in np.flatnonzero(alive & out["terminated"]):
        why = "physics_error" if out["physics_error"][i] is not None else "fell" if out["fell"][i] else "drifted"
        ended.append({"episode": int(i), "frame_of": frames_of[i], "seconds": seconds, "ended_by": why})
    return ended


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("policy")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--pushes", action="store_true", help="keep the training's pushes too")
    parser.add_argument("--library", help="take the standing frame from this library (default: the standing keyframe)")
    parser.add_argument(
        "--clip", type=int, help="with --library: this clip's first frame (default: the first clip that begins standing)"
    )
    parser.add_argument("--json")
    args = parser.parse_args()
    policy = TrackerPolicy.load(packaged_or_path(args.policy))
    task = policy.task
    if task is None:
        raise SystemExit(f"{args.policy}: a Track-v0 policy; this evaluation runs Track-v1 policies")
    perturbation = task.perturbation if args.pushes else dataclasses.replace(task.perturbation, push_interval=(0.0, 0.0))
    config = task.replace(
        perturbation=perturbation,
        sampling=SamplingConfig(adaptive=False),
        termination=TerminationConfig(distance=0.5),
    )
    seconds = args.seconds + 1.0 / 30
    if args.library:
        library = MotionLibrary.load(args.library)
        picks = (
            [args.clip]
            if args.clip is not None
            else [i for i, c in enumerate(library.clips) if 0 in standing_frames(c.body_pos[:, 0], c.fps)]
        )
        picks = picks[: args.episodes]
        clips = [held(library.clips[k].qpos[0], seconds, name=library.clips[k].name) for k in picks]
        source = f"frame 0 of {len(clips)} clip(s) of {args.library} that begin standing"
    else:
        clips, source = [held(standing_pose(), seconds)], "the model's standing keyframe"
    batch = TrackingBatch(ReferenceBank(MotionLibrary(clips), 30), config, args.episodes, threads=2)
    for i in range(args.episodes):
        batch.rngs[i] = np.random.default_rng(i)
        batch.reset_env(i, i % len(clips), 0)
    steps = int(round(args.seconds * 30))
    alive = np.ones(args.episodes, bool)
    held_for = np.zeros(args.episodes)
    errors = []
    not_held = []  # the episodes not held: which frame, when and why they ended
    frames_of = [clips[i % len(clips)].name for i in range(args.episodes)]  # as reset above
    obs = batch.observe()
    for t in range(steps):
        out = batch.step(policy.act_batch(obs))
        not_held += episodes_ended(out, alive, frames_of, (t + 1) / 30)
        alive &= ~out["terminated"]
        held_for[alive] = (t + 1) / 30
        errors.append(out["body_error"][alive])
        obs = batch.observe()
    result = {
        "policy": str(args.policy),
        "standing_frame": source,
        "episodes": args.episodes,
        "seconds": args.seconds,
        "pushes": bool(args.pushes),
        "perturbation": dataclasses.asdict(perturbation),
        "held_share": float(alive.mean()),
        "mean_seconds_held": float(held_for.mean()),
        "not_held_because": {why: sum(e["ended_by"] == why for e in not_held) for why in ("fell", "drifted", "physics_error")},
        "not_held": not_held,
        "mean_body_error_mm": float(np.concatenate(errors).mean() * 1000),
        "final_pelvis_height_m": float(np.mean(batch.qpos[alive, 2])) if alive.any() else None,
    }
    print(json.dumps(result, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
