"""``hsn-sim eval interp``: transitions and full generated sequences measured on D_R.

- transition accuracy (the paper's Fig. 6a): N = 40 gaps whose start and end come from the same D_R
  sequence; per predicted frame the mean joint position error (m), for the model, linear
  interpolation of the positions, per-bone slerp of the directions (with the root interpolated
  linearly) and, if given, the ablation that predicts positions directly;
- every model both as trained and with :func:`hsn_sim.generator.interp.blend_seams` (what
  ``InterpModel.transition`` returns);
- bone lengths: the largest deviation from the canonical lengths over every predicted frame;
- seams: the joint velocity change |v(t+) - v(t-)| (m/s, largest over joints) at a transition's first
  and last frames, against the 99th percentile of the same quantity over every frame of the real
  D_R clips;
- the paper's Fig. 6b: the right foot's height through one transition, its end state rotated about
  the vertical by several angles;
- full sequences from ``HierarchicalGenerator`` (goals 3 m apart, so they walk): foot skating and
  jerk next to the real D_R locomotion clips of Bandai-Namco (walks, runs, turns; standing clips would
  flatter the comparison), and
  diversity (std over 20 seeds with the same start and goals of root-relative joint coordinates in
  the start's canonical frame, averaged over joints, coordinates and the frames all 20 have).
"""

from __future__ import annotations

import numpy as np
import torch

from hsn_sim.data.dataset import LOCOMOTION, Dataset
from hsn_sim.generator.bones import directions, forward_kinematics, slerp_directions
from hsn_sim.generator.interp import InterpModel, blend_seams
from hsn_sim.generator.train_interp import generate, transition_clips
from hsn_sim.metrics import foot_skating, jerk
from hsn_sim.motion import FPS, Motion, rotation_z
from hsn_sim.skeleton import canonical


def linear_transition(clips: torch.Tensor) -> torch.Tensor:
    n = clips.shape[1] - 2
    w = torch.linspace(0.0, 1.0, n, dtype=clips.dtype)[1:-1, None, None]
    return (1 - w) * clips[:, 1:2] + w * clips[:, n : n + 1]


def slerp_transition(clips: torch.Tensor) -> torch.Tensor:
    n = clips.shape[1] - 2
    dirs = slerp_directions(directions(clips[:, 1]), directions(clips[:, n]), n)[:, 1:-1]
    w = torch.linspace(0.0, 1.0, n, dtype=clips.dtype)[1:-1, None]
    root = (1 - w) * clips[:, 1:2, 0] + w * clips[:, n : n + 1, 0]
    return forward_kinematics(root, dirs)


def per_frame_error(pred: torch.Tensor, clips: torch.Tensor) -> np.ndarray:
    n = clips.shape[1] - 2
    return torch.linalg.norm(pred - clips[:, 2:n], dim=-1).mean(dim=(0, 2)).numpy()


def velocity_change(positions: np.ndarray, fps: float = FPS) -> np.ndarray:
    """(T - 2,) largest joint velocity change (m/s) at each inner frame of (T, 21, 3)."""
    v = np.diff(positions, axis=0) * fps
    return np.linalg.norm(np.diff(v, axis=0), axis=-1).max(-1)


@torch.no_grad()
def evaluate_transitions(models: dict[str, InterpModel], ds: Dataset, max_clips: int = 2000, seed: int = 0) -> dict:
    torch.set_num_threads(1)
    first = next(iter(models.values()))
    clips_np, _, _ = transition_clips(ds, "held_out", first.frames, stride=first.frames, max_clips=max_clips, seed=seed)
    clips = torch.as_tensor(clips_np, dtype=torch.float32)
    errors = {
        "linear": per_frame_error(linear_transition(clips), clips),
        "slerp": per_frame_error(slerp_transition(clips), clips),
    }
    bone_error, seams = {}, {}
    sk = canonical()
    n = first.frames
    start, end = clips[:, 1], clips[:, n]
    v_start, v_end = start - clips[:, 0], clips[:, n + 1] - end
    predictions = {"linear": linear_transition(clips), "slerp": slerp_transition(clips)}
    for name, model in models.items():
        out, _ = generate(model.net, clips)
        predictions[f"{name}, no seam blending"] = out["fused"]
        predictions[name] = blend_seams(start, end, v_start, v_end, out["fused"])
    for name, inner in predictions.items():
        errors[name] = per_frame_error(inner, clips)
        p = inner.double().numpy()
        bones = np.linalg.norm(p[..., 1:, :] - p[..., sk.parents[1:], :], axis=-1)
        bone_error[name] = float(np.abs(bones - sk.bone_lengths[1:]).max())
        seq = torch.cat([clips[:, :2], inner, clips[:, n:]], 1).double().numpy()  # before, start, inner, end, after
        change = np.stack([velocity_change(s) for s in seq])  # (K, N): the N frames from start to end
        seams[name] = {"start": change[:, 0], "end": change[:, -1]}
    real = np.concatenate(
        [velocity_change(ds.motion(i).positions) for i, c in enumerate(ds.clips) if c.split == "held_out" and c.frames > 3]
    )
    p99 = float(np.percentile(real, 99))
    report = {
        "transitions": int(len(clips)),
        "frames": first.frames,
        "mean_error_mm": {k: 1000 * float(v.mean()) for k, v in errors.items()},
        "per_frame_error_mm": {k: (1000 * v).round(2).tolist() for k, v in errors.items()},
        "max_bone_length_error_mm": {k: 1000 * v for k, v in bone_error.items()},
        "real_velocity_change_p99_m_s": p99,
        "seams": {
            k: {
                "start_mean_m_s": float(v["start"].mean()),
                "end_mean_m_s": float(v["end"].mean()),
                "within_real_p99": float(np.mean(np.concatenate([v["start"], v["end"]]) <= p99)),
            }
            for k, v in seams.items()
        },
    }
    for k in predictions:
        base = min(report["mean_error_mm"]["linear"], report["mean_error_mm"]["slerp"])
        report.setdefault("reduction_vs_best_baseline", {})[k] = 1.0 - report["mean_error_mm"][k] / base
    return report


def plot_transition_errors(report: dict, out: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    for name, values in report["per_frame_error_mm"].items():
        ax.plot(np.arange(1, len(values) + 1), values, label=f"{name} (mean {report['mean_error_mm'][name]:.0f} mm)")
    ax.set_xlabel("transition frame")
    ax.set_ylabel("mean joint position error (mm)")
    ax.set_title(f"{report['transitions']} held-out gaps of {report['frames']} frames", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


@torch.no_grad()
def plot_foot_height(model: InterpModel, ds: Dataset, out: str, angles=(0, 45, 90, 135, 180), seed: int = 0) -> str:
    """The paper's Fig. 6b: right-foot height through a transition whose end state is rotated about its root."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    clips_np, _, _ = transition_clips(ds, "held_out", model.frames, stride=model.frames, max_clips=400, seed=seed)
    sk = canonical()
    toe = sk.index("right_toe")
    moving = np.linalg.norm(clips_np[:, -1, 0, :2] - clips_np[:, 1, 0, :2], axis=-1)
    clip = torch.as_tensor(clips_np[int(np.argmax(moving > 1.0))])[None]  # a walking gap
    n = model.frames
    fig, ax = plt.subplots(figsize=(6, 3.4))
    for deg in angles:
        rot = torch.as_tensor(rotation_z(np.radians(deg)), dtype=torch.float32)
        ends = clip[:, n:].clone()
        root = ends[:, :1, :1] * torch.tensor([1.0, 1.0, 0.0])
        ends = (ends - root) @ rot.T + root
        _, full = generate(model.net, clip, ends)
        ax.plot(full[0, :, toe, 2].numpy(), label=f"{deg} deg")
    ax.set_xlabel("transition frame")
    ax.set_ylabel("right toe height (m)")
    ax.set_title("end state rotated about the vertical", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _canonical_root_relative(motion: Motion) -> np.ndarray:
    p = motion.canonicalized(0).positions
    return p - p[:, :1]


def evaluate_sequences(generator, ds: Dataset, conditions: int = 5, samples: int = 20, segments: int = 4, style="random") -> dict:
    """Feasibility of full sequences next to real D_R clips, and their diversity."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    sequences, spreads = [], []
    for c in range(conditions):
        start = generator.bank.motion(int(rng.integers(len(generator.bank)))).slice(0, 2)
        heading = rng.uniform(-np.pi, np.pi)
        goals = start.positions[-1, 0, :2] + np.cumsum(
            [[3.0 * np.cos(heading + 0.6 * k), 3.0 * np.sin(heading + 0.6 * k)] for k in range(segments)], axis=0
        )
        outs = [generator.generate(start=start, goals=goals, style=style, seed=1000 * c + s) for s in range(samples)]
        sequences += outs
        common = min(len(m) for m in outs)  # goal mode may take more windows for some seeds: the common start
        spreads.append(np.stack([_canonical_root_relative(m)[:common] for m in outs]).std(axis=0).mean())
    real = [
        ds.motion(i)
        for i, clip in enumerate(ds.clips)
        if clip.split == "held_out"
        and clip.group.startswith("bandai")
        and any((clip.content or "").endswith("_" + c) for c in LOCOMOTION)
    ]

    def stats(motions):
        skate = [foot_skating(m.foot_positions, m.fps) for m in motions]
        return {
            "skate_speed_m_s": float(np.mean([s["skate_speed"] for s in skate])),
            "skate_ratio": float(np.mean([s["skate_ratio"] for s in skate])),
            "jerk_m_s3": float(np.mean([jerk(m.positions, m.fps) for m in motions])),
        }

    generated, reference = stats(sequences), stats(real)
    return {
        "sequences": len(sequences),
        "seconds_each": float(np.mean([m.duration for m in sequences])),
        "generated": generated,
        "real_held_out_bandai_locomotion": reference,
        "ratio_to_real": {k: generated[k] / reference[k] for k in generated},
        "diversity_full_m": float(np.mean(spreads)),
        "diversity_conditions": conditions,
        "diversity_samples": samples,
    }
