"""Learning curve of a tracker run: the evaluations on the held-out clips against env steps.

Plots the mean evaluation episode length (seconds tracked before a fall, a 0.3 m drift, the clip's
end or the 10 s limit) and the mean return, read from the run's TensorBoard logs (which keep the
whole history across resumptions).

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


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run")
    parser.add_argument("-o", "--output", required=True)
    args = parser.parse_args()
    run = Path(args.run)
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
