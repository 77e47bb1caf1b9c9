"""Long-range generation: bi-directional interpolation of a transition (Xu et al. 2020, Sec. 3.3).

A transition of N = 40 frames joins a start state (frame 0) to an end state (frame N - 1); the
network predicts the N - 2 frames between them. Everything happens in the start's canonical
frame (start root over the origin, start facing +X).

Conditioning (the same for every frame): both states as root-relative joint positions (2 x 63),
the end root relative to the start root (3), and the joint velocities at both ends (2 x 63, per
frame, from the frame before the start and the frame after the end: the paper's states are poses
only; the velocities let the seams continue the motion on either side; zeros where a side has no
motion, such as a standing start).

- psi_f, psi_b: LSTMs (hidden 128) over the frames, forwards from the start and backwards from
  the end, fed the conditioning and the time (tau = t / (N - 1), 1 - tau); each has a linear head
  that predicts the frame's parameters;
- psi_fse: an MLP that fuses both hidden states and both predictions into the final parameters.

Parameters per frame, "bones" (the paper's): for each of the 20 bones (gamma, lambda) around the
per-bone slerp (gamma = tau * Omega / max(Omega, MIN_OMEGA) + delta_gamma, lambda = delta_lambda;
see :mod:`hsn_sim.generator.bones`), and the root's path, which the bone directions do not cover:
root_t = lerp(root_0, root_{N-1}, tau) + delta_root_t. Forward kinematics with the canonical bone
lengths gives the positions, so bones are exact by construction. "positions" (the ablation):
root-relative joint positions and the root predicted directly, as residuals over linear
interpolation.

Losses: L_pos, the mean squared joint position error over the predicted frames divided by
(0.1 m)^2, summed over the fused, forward and backward predictions. Adversarial generalisation to
states from different sequences: an LSGAN discriminator of residual 1D-convolution blocks (after
Chen et al. 2019) judges N-frame clips (root-relative positions and root velocity); the generator
step minimises L_pos + 0.01 L_G on pairs from one sequence plus 0.01 L_G on pairs whose end comes
from another sequence, the discriminator step 0.01 L_D.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from hsn_sim.generator.artifact import load_model, save_model
from hsn_sim.generator.bones import MIN_OMEGA, NUM_BONES, directions, forward_kinematics, from_params, plane_frame
from hsn_sim.motion import facing_directions, rotation_z
from hsn_sim.paths import policies_dir

MODEL_VERSION = 1
TRANSITION = 40
POSITION_SCALE = 0.1  # m
COND = 63 * 4 + 3


@dataclass(frozen=True)
class InterpConfig:
    frames: int = TRANSITION
    hidden: int = 128
    fusion_hidden: int = 256
    parameterisation: str = "bones"  # or "positions" (the ablation)

    @property
    def outputs(self) -> int:
        return 2 * NUM_BONES + 3 if self.parameterisation == "bones" else 63 + 3


def canonical_transform(pose: np.ndarray) -> tuple[float, np.ndarray]:
    """(yaw, translation) that put the root of a (21, 3) pose over the origin facing +X."""
    fx, fy = facing_directions(pose[None])[0]
    yaw = -np.arctan2(fy, fx)
    root = rotation_z(yaw) @ pose[0]
    return float(yaw), np.array([-root[0], -root[1], 0.0])


class Interpolator(nn.Module):
    def __init__(self, config: InterpConfig = InterpConfig()):
        super().__init__()
        self.config = c = config
        self.forward_lstm = nn.LSTM(COND + 2, c.hidden, batch_first=True)
        self.backward_lstm = nn.LSTM(COND + 2, c.hidden, batch_first=True)
        self.forward_head = nn.Linear(c.hidden, c.outputs)
        self.backward_head = nn.Linear(c.hidden, c.outputs)
        self.fusion = nn.Sequential(
            nn.Linear(2 * c.hidden + 2 * c.outputs + 1, c.fusion_hidden),
            nn.LeakyReLU(0.2),
            nn.Linear(c.fusion_hidden, c.outputs),
        )
        for head in (self.forward_head, self.backward_head, self.fusion[-1]):
            nn.init.zeros_(head.weight)  # start from the interpolation baseline
            nn.init.zeros_(head.bias)

    def forward(self, start: torch.Tensor, end: torch.Tensor, v_start: torch.Tensor, v_end: torch.Tensor) -> dict:
        """Canonical-frame states (B, 21, 3) and end velocities (B, 21, 3, m/frame) ->
        {"fused", "forward", "backward"}: (B, N - 2, 21, 3) positions of the frames between."""
        n = self.config.frames
        cond = torch.cat(
            [
                (start - start[:, :1]).flatten(1),
                (end - end[:, :1]).flatten(1),
                end[:, 0] - start[:, 0],
                v_start.flatten(1) * 10.0,
                v_end.flatten(1) * 10.0,
            ],
            -1,
        )
        tau = torch.linspace(0.0, 1.0, n, dtype=start.dtype)[1:-1]
        time = torch.stack([tau, 1.0 - tau], -1).expand(len(start), -1, -1)
        inputs = torch.cat([cond[:, None].expand(-1, n - 2, -1), time], -1)
        h_f, _ = self.forward_lstm(inputs)
        h_b, _ = self.backward_lstm(inputs.flip(1))
        h_b = h_b.flip(1)
        p_f, p_b = self.forward_head(h_f), self.backward_head(h_b)
        fused = self.fusion(torch.cat([h_f, h_b, p_f, p_b, time[..., :1]], -1))
        return {k: self.decode(start, end, tau, p) for k, p in (("fused", fused), ("forward", p_f), ("backward", p_b))}

    def decode(self, start: torch.Tensor, end: torch.Tensor, tau: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """Parameters (B, T, outputs) -> positions (B, T, 21, 3)."""
        w = tau[None, :, None]
        root = (1 - w) * start[:, None, 0] + w * end[:, None, 0] + params[..., -3:] * POSITION_SCALE
        if self.config.parameterisation == "positions":
            local = (1 - w[..., None]) * (start - start[:, :1])[:, None] + w[..., None] * (end - end[:, :1])[:, None]
            local = local + params[..., :63].reshape(params.shape[:-1] + (21, 3)) * POSITION_SCALE
            return local + root[..., None, :]
        v1, vn = directions(start), directions(end)
        _, _, _, omega = plane_frame(v1, vn)
        base = tau[None, :, None] * (omega / omega.clamp_min(MIN_OMEGA))[:, None]
        gamma = base + params[..., :NUM_BONES]
        lam = params[..., NUM_BONES : 2 * NUM_BONES]
        return forward_kinematics(root, from_params(v1, vn, gamma, lam))


class ResidualBlock(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.body = nn.Sequential(nn.Conv1d(width, width, 3, padding=1), nn.LeakyReLU(0.2), nn.Conv1d(width, width, 3, padding=1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nn.functional.leaky_relu(x + self.body(x), 0.2)


class Discriminator(nn.Module):
    """LSGAN critic of N-frame clips: root-relative positions and root velocity per frame."""

    def __init__(self, width: int = 128, blocks: int = 3):
        super().__init__()
        self.inp = nn.Conv1d(66, width, 3, padding=1)
        self.blocks = nn.Sequential(*[ResidualBlock(width) for _ in range(blocks)])
        self.out = nn.Linear(width, 1)

    def forward(self, positions: torch.Tensor) -> torch.Tensor:
        """(B, T, 21, 3) -> (B,) scores."""
        local = (positions - positions[:, :, :1]).flatten(2)
        vel = torch.diff(positions[:, :, 0], dim=1, prepend=positions[:, :1, 0]) * 10.0
        x = torch.cat([local, vel], -1).transpose(1, 2)
        return self.out(self.blocks(nn.functional.leaky_relu(self.inp(x), 0.2)).mean(-1))[:, 0]


SEAM_FRAMES = 10


def blend_seams(
    start: torch.Tensor, end: torch.Tensor, v_start: torch.Tensor, v_end: torch.Tensor, inner: torch.Tensor
) -> torch.Tensor:
    """Continue the motion's velocity through both seams (a step applied to the network's output).

    The first predicted frame should be start + v_start and the last end - v_end; the misses are
    spread over the first and last ``SEAM_FRAMES`` frames with weights (1 - k / SEAM_FRAMES)^2,
    then the bone directions of the corrected positions are put back onto the canonical bone
    lengths by forward kinematics, so the bones stay exact. States (B, 21, 3), inner (B, N - 2, 21, 3)."""
    n = inner.shape[1]
    k = torch.arange(n, dtype=inner.dtype)
    w_start = (1.0 - k / SEAM_FRAMES).clamp_min(0.0) ** 2
    w_end = w_start.flip(0)
    miss_start = start + v_start - inner[:, 0]
    miss_end = end - v_end - inner[:, -1]
    corrected = inner + w_start[None, :, None, None] * miss_start[:, None] + w_end[None, :, None, None] * miss_end[:, None]
    return forward_kinematics(corrected[..., 0, :], directions(corrected))


def position_loss(pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    return torch.mean(torch.sum((pred - truth) ** 2, -1)) / POSITION_SCALE**2


class InterpModel:
    """The interpolator's library face: transitions between world-frame states."""

    def __init__(self, net: Interpolator, meta: dict | None = None):
        self.net = net.eval()
        self.meta = dict(meta or {})

    @property
    def frames(self) -> int:
        return self.net.config.frames

    @torch.no_grad()
    def transition(self, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """The N - 2 frames between ``before[-1]`` and ``after[0]``, world frame.

        ``before`` (>= 1, 21, 3): the motion up to the start state (its last two frames give the start
        velocity; one frame means at rest); ``after`` likewise from the end state on."""
        for name, x in (("before", before), ("after", after)):
            if x.ndim != 3 or x.shape[1:] != (21, 3) or len(x) == 0:
                raise ValueError(f"transition: {name} must have shape (T >= 1, 21, 3), got {x.shape}")
            if not np.isfinite(x).all():
                raise ValueError(f"transition: {name} has NaN or inf")
        yaw, shift = canonical_transform(before[-1])
        rot = rotation_z(yaw)

        def canon(x):
            return x @ rot.T + shift

        s, e = canon(before[-1]), canon(after[0])
        vs = s - canon(before[-2]) if len(before) > 1 else np.zeros_like(s)
        ve = canon(after[1]) - e if len(after) > 1 else np.zeros_like(e)
        tensors = [torch.as_tensor(a[None], dtype=torch.float32) for a in (s, e, vs, ve)]
        out = blend_seams(*tensors, self.net(*tensors)["fused"])[0].double().numpy()
        return (out - shift) @ rot  # back to the world frame

    def save(self, path: str | Path) -> None:
        save_model(
            path,
            "hsn_sim.interp",
            MODEL_VERSION,
            config=asdict(self.net.config),
            state_dict=self.net.state_dict(),
            meta=self.meta,
        )

    @classmethod
    def load(cls, path: str | Path) -> InterpModel:
        blob = load_model(path, "hsn_sim.interp", MODEL_VERSION, "interpolation model")
        net = Interpolator(InterpConfig(**blob["config"]))
        net.load_state_dict(blob["state_dict"])
        return cls(net, blob.get("meta"))


def default_interp_model(name: str = "interp") -> InterpModel:
    """A pretrained interpolator shipped in ``policies/``: ``interp`` (the paper's N = 40 frames) or
    ``interp10`` (N = 10, the controller's: short transitions between motion-matched windows)."""
    path = policies_dir() / name / "model.pt"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no pretrained interpolation model; train one with `hsn-sim train interp`")
    return InterpModel.load(path)
