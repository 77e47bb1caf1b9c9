"""Benchmark: retarget every clip of the imported cache onto the humanoid (Bandai-Namco, CMU, DeepMimic).

Prints joint residuals (mean, 95th percentile, per joint) and the speed in frames per second on
one core (one process, torch with one thread), including the numerical refinement of the
frames that joint limits clip. Usage: python scripts/bench_ik.py [--cache DIR] [--limit N]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from hsn_sim.data.dataset import Dataset
from hsn_sim.paths import cache_dir
from hsn_sim.sim.ik import Retargeter


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cache", default=str(cache_dir()))
    parser.add_argument("--limit", type=int, help="only the first N clips")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args()
    torch.set_num_threads(1)
    ds = Dataset.load(args.cache)
    clips = list(range(len(ds)))[: args.limit]
    ik = Retargeter()
    residuals, groups, frames, refined, seconds = [], [], 0, 0, 0.0
    for i in clips:
        motion = ds.motion(i)
        start = time.perf_counter()
        result = ik.solve(motion.positions)
        seconds += time.perf_counter() - start
        residuals.append(result.residuals)
        groups += [ds.clips[i].group] * len(motion)
        frames += len(motion)
        refined += result.refined_frames
    r = np.concatenate(residuals)
    groups = np.array(groups)
    names = ik.humanoid.skeleton.names
    report = {
        "clips": len(clips),
        "frames": frames,
        "frames_per_second": frames / seconds,
        "refined_frames": refined,
        "residual_mean_m": float(r.mean()),
        "residual_p95_m": float(np.percentile(r, 95)),
        "residual_max_m": float(r.max()),
        "per_joint_mean_mm": {n: round(float(v) * 1000, 2) for n, v in zip(names, r.mean(0), strict=True)},
        "per_joint_p95_mm": {n: round(float(v) * 1000, 2) for n, v in zip(names, np.percentile(r, 95, axis=0), strict=True)},
        "per_group": {
            g: {
                "frames": int((groups == g).sum()),
                "mean_mm": float(r[groups == g].mean() * 1000),
                "p95_mm": float(np.percentile(r[groups == g], 95) * 1000),
            }
            for g in sorted(set(groups))
        },
    }
    print(f"{len(clips)} clips, {frames} frames, {refined} refined: {report['frames_per_second']:.0f} frames/s on one core")
    print(f"joint residual: mean {r.mean() * 1000:.2f} mm, p95 {np.percentile(r, 95) * 1000:.2f} mm, max {r.max() * 1000:.1f} mm")
    for g, row in report["per_group"].items():
        print(f"  {g:16s} {row['frames']:7d} frames   mean {row['mean_mm']:5.2f} mm   p95 {row['p95_mm']:5.2f} mm")
    for n in names:
        print(f"  {n:16s} mean {report['per_joint_mean_mm'][n]:6.2f} mm   p95 {report['per_joint_p95_mm'][n]:6.2f} mm")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
