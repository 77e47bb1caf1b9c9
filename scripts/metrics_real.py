"""Feasibility metrics of the real clips in the cache: the reference that generated motion is judged against.

For every clip: the metrics of the canonical Motion (sole points) and of its ReferenceTrajectory on
the humanoid (foot boxes, joint limits, self-intersection). Prints a table per dataset (mean over
clips) and writes it as Markdown. Usage: python scripts/metrics_real.py [--cache DIR] [-o docs/metrics_real.md]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from hsn_sim.data.dataset import Dataset
from hsn_sim.metrics import feasibility
from hsn_sim.paths import cache_dir
from hsn_sim.sim.ik import Retargeter
from hsn_sim.sim.reference import ReferenceTrajectory

COLUMNS = [
    ("skate_speed", "skate (m/s)", 1),
    ("skate_ratio", "skate ratio", 1),
    ("penetration", "penetration (mm)", 1000),
    ("floating", "floating (mm)", 1000),
    ("jerk", "jerk (m/s^3)", 1),
    ("bone_length_error", "bone error (mm)", 1000),
]
REFERENCE_ONLY = [("at_limit_fraction", "at joint limit", 1), ("self_intersection", "self-intersecting frames", 1)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cache", default=str(cache_dir()))
    parser.add_argument("-o", "--output", default="docs/metrics_real.md")
    args = parser.parse_args()
    ds = Dataset.load(args.cache)
    ik = Retargeter()
    rows: dict[str, dict[str, list[dict]]] = defaultdict(lambda: {"motion": [], "reference": []})
    for i in range(len(ds)):
        motion = ds.motion(i)
        if len(motion) < 4:
            continue
        group = ds.clips[i].group
        rows[group]["motion"].append(feasibility(motion))
        rows[group]["reference"].append(feasibility(ReferenceTrajectory.from_motion(motion, ik)))
    lines = [
        "# Feasibility metrics of the real motion capture",
        "",
        "Mean over the clips of each dataset, as imported by `hsn-sim data import` (30 fps, canonical skeleton).",
        "*Motion*: the canonical joint positions, measured on the four sole points of the canonical feet.",
        "*Humanoid*: the same clips retargeted onto the MuJoCo humanoid by IK, measured on the corners of its foot boxes.",
        "Definitions: `hsn_sim/metrics.py`. Command: `python scripts/metrics_real.py`.",
        "",
    ]
    header = ["dataset", "clips", "on"] + [c[1] for c in COLUMNS] + [c[1] for c in REFERENCE_ONLY]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    summary = {}
    for group in sorted(rows):
        for kind, label in (("motion", "Motion"), ("reference", "Humanoid")):
            stats = rows[group][kind]
            mean = {k: float(np.mean([s[k] for s in stats])) for k in stats[0]}
            summary[f"{group}/{kind}"] = mean
            cells = [group, str(len(stats)), label] + [f"{mean[k] * scale:.3g}" for k, _, scale in COLUMNS]
            cells += [f"{mean[k] * scale:.3g}" if k in mean else "" for k, _, scale in REFERENCE_ONLY]
            lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    with open(args.output, "w") as f:
        f.write(text)
    with open(args.output.replace(".md", ".json"), "w") as f:
        json.dump(summary, f, indent=1)


if __name__ == "__main__":
    main()
