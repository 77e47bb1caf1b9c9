"""Where a Track-v1 tracker's actuation runs out, per group of clips: over the first second of each
clip at least that long (from its first frame, no perturbations; a character that falls is counted on), the share of actions on the bound of [-1, 1] (the PD target
offset can go no further), the share of actuator forces at their forcerange limit (the servo can push
no harder), and the joints' mean lag behind the reference, for the joints ``--joints`` names:

    python scripts/action_limits.py policies/tracker LIBRARY.npz --match _run_ _walk_ raise-up

A group whose actions sit on their bound while its forces do not is limited by the action scales
(``TrackingConfig.action``), not by the model's strength.
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv: list[str] | None = None) -> int:
    from hsn_sim.envs.library import MotionLibrary
    from hsn_sim.envs.tracking.batch import TrackingBatch
    from hsn_sim.envs.tracking.motions import ReferenceBank
    from hsn_sim.rl.policy import TrackerPolicy

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy")
    parser.add_argument("library", help="a motion library (.npz), e.g. the one hsn-sim eval tracker builds for D_R")
    parser.add_argument("--match", nargs="+", required=True, help="a group per text: the clips whose name holds it")
    parser.add_argument("--joints", nargs="+", default=["hip_flex", "knee_flex"], help="actuator name parts (both sides)")
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--max-clips", type=int, default=64, help="per group")
    args = parser.parse_args(argv)
    policy = TrackerPolicy.load(args.policy)
    if policy.task is None:
        parser.error(f"{args.policy}: a Track-v0 policy; this measures Track-v1 policies")
    config = policy.task.evaluation()
    library = MotionLibrary.load(args.library)
    bank = ReferenceBank(library, config.physics.control_hz)
    names = [c.name for c in library.clips]
    print(
        "| clips | n | actions on the bound | forces at the limit | joint lag (rad), mean / p90 | reference speed max (rad/s) |"
    )
    print("|---|---|---|---|---|---|")
    for text in args.match:
        steps = int(args.seconds * config.physics.control_hz)
        clips = [k for k, name in enumerate(names) if text in name and bank.length(k) > steps][: args.max_clips]
        if not clips:
            raise SystemExit(f"{args.library}: no clip of {args.seconds} s or more has {text!r} in its name")
        batch = TrackingBatch(bank, config, len(clips), threads=1)
        model = batch.models[0]
        actuators = [a for a in range(model.nu) if any(j in model.actuator(a).name for j in args.joints)]
        if not actuators:
            raise SystemExit(f"--joints {args.joints}: no actuator of the humanoid is named so")
        qpos_at = np.array([model.jnt_qposadr[model.actuator_trnid[a, 0]] for a in actuators])
        dof_at = np.array([model.jnt_dofadr[model.actuator_trnid[a, 0]] for a in actuators])
        limit = model.actuator_forcerange[actuators, 1]
        for i, k in enumerate(clips):
            batch.reset_env(i, k, 0)
        on_bound, at_limit, lag, speed = [], [], [], []
        obs = batch.observe()
        for _ in range(steps):
            actions = policy.act_batch(obs)
            on_bound.append(np.abs(actions[:, actuators]) >= 1.0 - 1e-6)
            frames = bank.start[batch.clip] + batch.frame
            speed.append(np.abs(bank.qvel[frames][:, dof_at]))
            batch.step(actions)
            forces = np.array([d.actuator_force[actuators] for d in batch.datas])
            at_limit.append(np.abs(forces) >= 0.99 * limit)
            lag.append(np.abs(batch.qpos[:, qpos_at] - bank.qpos[bank.start[batch.clip] + batch.frame][:, qpos_at]))
            obs = batch.observe()
        lag = np.array(lag)
        print(
            f"| {text} | {len(clips)} | {np.mean(on_bound):.1%} | {np.mean(at_limit):.1%} | "
            f"{lag.mean():.3f} / {np.percentile(lag, 90):.2f} | {np.max(speed):.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
