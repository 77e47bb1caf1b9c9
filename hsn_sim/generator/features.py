"""Network features of motion windows, and the moving route computed from them.

A window is taken in its canonical frame (root over the origin, facing +X at its first frame).
Per frame the features are

    local joint positions (63): positions minus the root's ground projection (x, y), z absolute
    root ground velocity (2): m/s, forward differences (the first frame's is zero)

and the moving route (the paper's c, after Holden et al. 2016) is

    root position (3), root velocity (3), foot joint positions (12: ankles and toes), foot velocities (12)

computed from the features by the same differentiable function for inputs and outputs, so the
route loss compares like with like. Velocities are forward differences times the frame rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hsn_sim.motion import FPS, Motion
from hsn_sim.skeleton import canonical

N_FEATURES = 65
N_ROUTE = 30
FOOT_JOINTS = tuple(canonical().foot_joints.tolist())


def motion_features(positions: np.ndarray, fps: float = FPS) -> np.ndarray:
    """(T, 65) features of canonical-frame joint positions (T, 21, 3)."""
    root = positions[:, 0]
    local = positions - np.concatenate([root[:, :2], np.zeros((len(root), 1))], axis=1)[:, None, :]
    vel = np.zeros((len(root), 2))
    vel[1:] = np.diff(root[:, :2], axis=0) * fps
    return np.concatenate([local.reshape(len(root), 63), vel], axis=1)


def features_to_positions(features: torch.Tensor | np.ndarray, fps: float = FPS):
    """Inverse of :func:`motion_features`: (..., T, 65) -> (..., T, 21, 3), root starting over the origin."""
    lib = torch if isinstance(features, torch.Tensor) else np
    local = features[..., :63].reshape(features.shape[:-1] + (21, 3))
    root_xy = lib.cumsum(features[..., 63:65], -2) / fps
    zero = lib.zeros_like(root_xy[..., :1])
    offset = lib.concatenate([root_xy, zero], -1) if lib is np else torch.cat([root_xy, zero], -1)
    return local + offset[..., None, :]


def route(features: torch.Tensor, fps: float = FPS) -> torch.Tensor:
    """(B, T, 30) moving route of (B, T, 65) features."""
    pos = features_to_positions(features, fps)
    root = pos[..., 0, :]
    feet = pos[..., list(FOOT_JOINTS), :].flatten(-2)
    track = torch.cat([root, feet], -1)  # (B, T, 15)
    vel = torch.diff(track, dim=-2, prepend=track[..., :1, :]) * fps
    return torch.cat([root, vel[..., :3], feet, vel[..., 3:]], -1)


@dataclass
class Normalizer:
    """Per-channel mean and standard deviation of features and routes over the training windows."""

    mean: np.ndarray
    std: np.ndarray
    route_mean: np.ndarray
    route_std: np.ndarray

    @classmethod
    def fit(cls, windows: np.ndarray, fps: float = FPS) -> Normalizer:
        flat = windows.reshape(-1, N_FEATURES)
        r = route(torch.as_tensor(windows, dtype=torch.float64), fps).reshape(-1, N_ROUTE).numpy()
        return cls(flat.mean(0), flat.std(0) + 1e-4, r.mean(0), r.std(0) + 1e-4)

    def to_dict(self) -> dict:
        return {k: torch.as_tensor(getattr(self, k), dtype=torch.float32) for k in ("mean", "std", "route_mean", "route_std")}

    @classmethod
    def from_dict(cls, d: dict) -> Normalizer:
        return cls(*(d[k].double().numpy() for k in ("mean", "std", "route_mean", "route_std")))


def window_features(motion: Motion) -> np.ndarray:
    """Features of a Motion taken in its own canonical frame (at its first frame)."""
    return motion_features(motion.canonicalized(0).positions, motion.fps)
