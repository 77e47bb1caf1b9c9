"""Stick-figure strips: a quick look at a motion, to see that a retarget is right."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsn_sim.motion import Motion

_LEFT, _RIGHT, _MID = "#d62728", "#1f77b4", "#333333"


def _color(name: str) -> str:
    return _LEFT if name.startswith("left_") else _RIGHT if name.startswith("right_") else _MID


def preview_strip(motion: Motion, path: str | Path, frames: int = 8, title: str | None = None) -> Path:
    """Save a PNG of ``frames`` evenly spaced poses, each seen from the side and from the front.

    Left limbs are red, right limbs blue; the ground line is z = 0 and the sole points are
    drawn as dots, so floating or sinking feet are visible.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sk = motion.skeleton
    picks = np.linspace(0, len(motion) - 1, min(frames, len(motion))).round().astype(int)
    fig, axes = plt.subplots(2, len(picks), figsize=(1.6 * len(picks), 5.2), squeeze=False)
    soles = motion.foot_positions
    for col, t in enumerate(picks):
        pose = motion.positions[t] - np.array([motion.root_positions[t, 0], motion.root_positions[t, 1], 0.0])
        fx, fy = motion.facing[t]
        side = np.array([fx, fy])  # horizontal axis of the side view: the facing direction
        front = np.array([-fy, fx])  # horizontal axis of the front view: the character's left
        sole = soles[t] - np.array([motion.root_positions[t, 0], motion.root_positions[t, 1], 0.0])
        for row, axis in enumerate((side, front)):
            ax = axes[row, col]
            h = pose[:, :2] @ axis
            for j in range(1, sk.num_joints):
                p = sk.parents[j]
                ax.plot([h[p], h[j]], [pose[p, 2], pose[j, 2]], color=_color(sk.names[j]), lw=2)
            ax.scatter(sole[:, :2] @ axis, sole[:, 2], s=6, color="k", zorder=3)
            ax.axhline(0.0, color="#8c564b", lw=1)
            ax.set_xlim(-0.9, 0.9)
            ax.set_ylim(-0.1, 1.9)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([] if col else [0, 0.5, 1.0, 1.5])
            if row == 0:
                ax.set_title(f"{t / motion.fps:.2f} s", fontsize=8)
        axes[0, 0].set_ylabel("side (m)")
        axes[1, 0].set_ylabel("front (m)")
    fig.suptitle(title or str(motion.provenance.get("source", "")), fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
