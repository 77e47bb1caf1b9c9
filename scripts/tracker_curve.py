"""Learning curve of a tracker run.

Track-v1 runs: validation success rate and mean joint error against env steps and against wall
time, from the run's ``validation.csv`` (which keeps the whole history across resumptions).
Track-v0 runs: the mean evaluation episode length and return from the TensorBoard logs.

Usage: python scripts/tracker_curve.py RUN -o curve.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402


def scalars(run: Path, tag: str) -> tuple[np.ndarray, np.ndarray]:
    points = {}
    for events in sorted((run / "tensorboard").rglob("events.*")):
        acc = EventAccumulator(str(events))
        acc.Reload()
        if tag in acc.Tags()["scalars"]:
            points.update({e.step: e.value for e in acc.Scalars(tag)})
    steps = np.array(sorted(points))
    return steps, np.array([points[s] for s in steps])


def validation_curve(run: Path, output: str) -> None:
    import csv

    with open(run / "validation.csv") as f:
        rows = list(csv.DictReader(f))
    steps = np.array([float(r["steps"]) for r in rows]) / 1e6
    hours = np.array([float(r["wall_seconds"]) for r in rows]) / 3600
    success = np.array([float(r["success_rate"]) for r in rows]) * 100
    error = np.array([float(r["mean_joint_error_mm"]) for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, x, label in ((axes[0], steps, "env steps (millions)"), (axes[1], hours, "wall time (hours)")):
        ax.plot(x, success, marker=".", label="success (%)")
        ax.set_xlabel(label)
        ax.set_ylabel("validation success (%)")
        ax.set_ylim(0, 100)
        twin = ax.twinx()
        twin.plot(x, error, color="tab:orange", marker=".", label="joint error (mm)")
        twin.set_ylabel("mean joint error (mm)")
    axes[0].set_title(f"{run.name}: {rows[-1]['episodes']} validation clips from their first frame", fontsize=9)
    fig.tight_layout()
    fig.savefig(output, dpi=120)
    print(f"{output}: {len(rows)} validations; last at {rows[-1]['steps']} steps: {success[-1]:.1f} %, {error[-1]:.0f} mm")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run")
    parser.add_argument("-o", "--output", required=True)
    args = parser.parse_args()
    run = Path(args.run)
    if (run / "validation.csv").is_file():
        validation_curve(run, args.output)
        return
    steps, length = scalars(run, "eval/mean_ep_length")
    _, reward = scalars(run, "eval/mean_reward")
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    ax.plot(steps / 1e6, length / 30.0, label="mean episode (s)")
    ax.set_xlabel("env steps (millions)")
    ax.set_ylabel("seconds tracked (limit 10 s)")
    ax2 = ax.twinx()
    ax2.plot(steps / 1e6, reward, color="tab:orange", label="mean return")
    ax2.set_ylabel("return")
    ax.set_title(f"{run.name}: evaluations on held-out clips", fontsize=9)
    fig.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"{args.output}: {len(steps)} evaluations; last at {steps[-1]} steps: {length[-1] / 30:.2f} s, return {reward[-1]:.1f}")


if __name__ == "__main__":
    main()
