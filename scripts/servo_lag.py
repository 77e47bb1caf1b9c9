"""How far the PD servos alone lag a reference, for several velocity leads (ActionConfig.velocity_lead).

Each clip's reference drives the servos with zero action, target = q_ref(t + 1) + lead * dq_ref(t + 1),
while the root is carried along the reference and contacts are off, so that balance plays no part: what
is left is the servos' own lag (they damp the whole joint speed, kv dq). Printed per clip pattern and
lead: the mean and 90th percentile of |q - q_ref| over the hips' flexion and the knees, and the mean over
every hinge, over each clip's first ``--seconds``.

Usage: python scripts/servo_lag.py LIBRARY.npz --match _run_ _walk_ raise-up [--leads 0,0.033,0.067,0.1]
"""

from __future__ import annotations

import argparse
import copy

import mujoco
import numpy as np

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.tracking.config import TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank
from hsn_sim.sim.model import load_humanoid


def servo_lag(bank: ReferenceBank, clips: list[int], lead: float, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(frames, 35) |q - q_ref| after each control step, and the indices of the hip-flexion and knee hinges."""
    physics = TrackingConfig().physics
    m = copy.deepcopy(load_humanoid().model)  # never the shared cached model: its options change here
    m.opt.timestep = 1.0 / physics.physics_hz
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    d = mujoco.MjData(m)
    hinge_q = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
    hinge_v = np.array([m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
    legs = np.array([a for a in range(m.nu) if any(k in m.actuator(a).name for k in ("hip_flex", "knee"))])
    low, high = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    frames = int(round(seconds * physics.control_hz))
    errors = []
    for k in clips:
        start, last = int(bank.start[k]), int(bank.last[k])
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = bank.qpos[start], bank.qvel[start]
        for g in range(start, min(last, start + frames)):
            d.qpos[:7], d.qvel[:6] = bank.qpos[g, :7], bank.qvel[g, :6]  # the root carried along
            d.ctrl[:] = np.clip(bank.qpos[g + 1, hinge_q] + lead * bank.qvel[g + 1, hinge_v], low, high)
            mujoco.mj_step(m, d, nstep=physics.substeps)
            errors.append(np.abs(d.qpos[hinge_q] - bank.qpos[g + 1, hinge_q]))
    return np.array(errors), legs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("library", help="MotionLibrary .npz")
    parser.add_argument("--match", nargs="+", required=True, help="clip-name substrings, one table row group each")
    parser.add_argument("--leads", default="0,0.033,0.067,0.1", help="velocity leads in seconds, comma-separated")
    parser.add_argument("--seconds", type=float, default=3.0, help="of each clip, from its first frame")
    parser.add_argument("--max-clips", type=int, default=30, help="per pattern, the first ones in the library")
    args = parser.parse_args()
    library = MotionLibrary.load(args.library)
    bank = ReferenceBank(library, TrackingConfig().physics.control_hz)
    names = [c.name for c in library.clips]
    leads = [float(v) for v in args.leads.split(",")]
    print(f"{'clips':<14} {'n':>3} {'lead (s)':>8} {'legs mean':>10} {'legs p90':>9} {'all mean':>9}  (rad)")
    for pattern in args.match:
        clips = [i for i, n in enumerate(names) if pattern in n][: args.max_clips]
        if not clips:
            raise SystemExit(f"{args.library}: no clip name contains {pattern!r}")
        for lead in leads:
            errors, legs = servo_lag(bank, clips, lead, args.seconds)
            leg = errors[:, legs]
            print(
                f"{pattern:<14} {len(clips):>3} {lead:>8.3f} {leg.mean():>10.3f} {np.percentile(leg, 90):>9.3f} {errors.mean():>9.3f}"
            )


if __name__ == "__main__":
    main()
