"""How far the simulated character falls behind its reference early in each episode, from the recordings of
``hsn-sim eval tracker POLICY --motions LIB --save-folder DIR``.

A reference of the controller's kind begins standing and sets off within its first second; a tracker
that does not step off in time trails the reference from then on, and the mean body error reaches the
failure bound later even where nothing else goes wrong. Per episode: the first frame at which the
pelvis is more than --threshold m (horizontally) from the reference's, and where the pelvis is at
--frame along the reference's heading (negative: behind). Episodes shorter than --frame are
measured at their last frame.

Usage: python scripts/start_lag.py DIR [--threshold 0.15] [--within 40] [--frame 45] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hsn_sim.sim.recording import Recording


def episode_lag(recording: Recording, threshold: float, frame: int) -> dict:
    """The first frame past ``threshold`` (None: never) and the along-heading offset at ``frame``."""
    sim, ref = recording.qpos[:, :2], recording.reference_qpos[:, :2]
    error = np.linalg.norm(sim - ref, axis=1)
    past = np.flatnonzero(error > threshold)
    t = min(frame, len(sim) - 1)
    w, x, y, z = recording.reference_qpos[t, 3:7]  # the pelvis's heading: its local x axis on the ground
    heading = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)])
    heading /= max(np.linalg.norm(heading), 1e-9)
    return {
        "frames": len(sim),
        "success": bool(recording.provenance.get("success", False)),
        "first_frame_past_threshold": int(past[0]) if len(past) else None,
        "along_heading_m": float((sim[t] - ref[t]) @ heading),
    }


def main(argv: list[str] | None = None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", help="recordings of hsn-sim eval tracker --save-folder")
    parser.add_argument("--threshold", type=float, default=0.15, help="m of horizontal pelvis error")
    parser.add_argument("--within", type=int, default=40, help="count episodes past the threshold before this frame")
    parser.add_argument("--frame", type=int, default=45, help="frame at which the along-heading offset is read")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    files = sorted(Path(args.folder).glob("*.npz"))
    if not files:
        raise SystemExit(f"{args.folder}: no recordings (.npz); make them with hsn-sim eval tracker --save-folder")
    episodes = {f.name: episode_lag(Recording.load(f), args.threshold, args.frame) for f in files}
    first = {n: e["first_frame_past_threshold"] for n, e in episodes.items()}
    early = {n for n, t in first.items() if t is not None and t < args.within}
    failures = {n for n, e in episodes.items() if not e["success"]}
    summary = {
        "episodes": len(episodes),
        "success_rate": float(np.mean([e["success"] for e in episodes.values()])),
        f"past_{args.threshold}_m_before_frame_{args.within}": len(early),
        "failures": len(failures),
        "failures_past_it_early": len(early & failures),
        f"mean_along_heading_m_at_frame_{args.frame}": float(np.mean([e["along_heading_m"] for e in episodes.values()])),
    }
    for key, value in summary.items():
        print(f"{key}: {round(value, 3) if isinstance(value, float) else value}")
    if args.json:
        Path(args.json).write_text(json.dumps({"settings": vars(args), "summary": summary, "episodes": episodes}, indent=1))


if __name__ == "__main__":
    main()
