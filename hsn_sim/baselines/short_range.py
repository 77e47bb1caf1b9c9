"""Short-range baselines of the paper's comparison, retrained on our windows (faithful in spirit).

Both take the same input as the style model: normalised per-frame features of 120-frame windows
(:mod:`hsn_sim.generator.features`) and answer ``transfer(content, style, seed)`` with a Motion in
the content's place, so every short-range evaluation runs on them unchanged.

DeepSyn (Holden, Saito and Komura, "A deep learning framework for character motion synthesis and
editing", SIGGRAPH 2016):

- a convolutional motion autoencoder: Conv1d width 25 (65 -> 256), ReLU, max pooling by 2 gives the
  hidden units H (256 channels at 15 Hz); the decoder unpools (nearest), drops out 25 % and convolves
  back (width 25); trained to reconstruct with input dropout (denoising) and an L1 penalty on H (0.1);
- a feed-forward network from the control signal (our moving route: root and foot positions and
  velocities, 30 channels) to H: Conv1d widths 45, 25, 15 (30 -> 64 -> 128 -> 256), ReLU, trained with
  the decoder frozen to reproduce the motion;
- synthesis and style: H0 = network(route of the content); style by optimising H (Adam, 100 steps)
  to minimise s ||G(H) - G(Phi(style))||^2 + c ||H - H0||^2 with G the Gram matrix over time
  (s = 1, c = 0.1 on H's scale, as the paper weighs style against content), then decoding.

QuaterNet (Pavllo, Grangier and Auli, "QuaterNet: a quaternion-based recurrent model for human
motion", BMVC 2018), its locomotion variant (motion from a given trajectory):

- a 2-layer GRU (256 units) per frame reads the previous frame's bone rotations (20 unit
  quaternions, each relative to its parent bone's, so the tree is a chain of rotations) and root
  height, and the control (the root's ground velocity this frame, canonical frame); it outputs
  the frame's rotations (normalised, with the paper's penalty on their norm before normalisation)
  and root height;
- forward kinematics (rest offsets of the canonical skeleton rotated down the tree) gives positions,
  the loss is on positions (the paper's FK loss); trained free-running over each window after 10
  warm-up frames of ground truth;
- "transfer(content, style)": it has no style input, so the style clip's first 10 frames warm it up
  and it then walks the content's route: the only source of its diversity.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from hsn_sim.generator.artifact import load_model, save_model
from hsn_sim.generator.features import N_FEATURES, N_ROUTE, Normalizer, features_to_positions
from hsn_sim.generator.style import FeatureCodec, gram
from hsn_sim.generator.train_style import training_windows
from hsn_sim.motion import Motion, rotation_z
from hsn_sim.skeleton import canonical

MODEL_VERSION = 1
WARM_UP = 10  # frames of ground truth QuaterNet reads before it runs free


@dataclass(frozen=True)
class BaselineTrainConfig:
    cache: str
    fraction: float = 1.0
    epochs: int = 6
    batch_size: int = 64
    learning_rate: float = 1e-3
    seed: int = 0


# ---------------------------------------------------------------- DeepSyn
class DeepSynNet(nn.Module):
    def __init__(self, hidden: int = 256, width: int = 25):
        super().__init__()
        self.encoder = nn.Conv1d(N_FEATURES, hidden, width, padding=width // 2)
        self.decoder = nn.Conv1d(hidden, N_FEATURES, width, padding=width // 2)
        self.control = nn.Sequential(
            nn.Conv1d(N_ROUTE, 64, 45, padding=22),
            nn.ReLU(),
            nn.Conv1d(64, 128, 25, padding=12),
            nn.ReLU(),
            nn.Conv1d(128, hidden, 15, padding=7),
            nn.ReLU(),
            nn.MaxPool1d(2),
        )
        self.dropout = nn.Dropout(0.25)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, 65) -> H (B, 256, T / 2)."""
        return nn.functional.max_pool1d(torch.relu(self.encoder(x.transpose(1, 2))), 2)

    def decode(self, h: torch.Tensor) -> torch.Tensor:
        up = nn.functional.interpolate(h, scale_factor=2, mode="nearest")
        return self.decoder(self.dropout(up)).transpose(1, 2)


class ShortRangeBaseline(FeatureCodec):
    """A trained network with the feature statistics of its training windows, saved as one tagged file."""

    kind: str  # the artifact's tag
    title: str  # its name in errors
    net_type: type

    def __init__(self, net: nn.Module, normalizer: Normalizer, fps: float = 30.0, meta: dict | None = None):
        super().__init__(normalizer, fps)
        self.net = net.eval()
        self.meta = dict(meta or {})

    def save(self, path) -> None:
        save_model(
            path, self.kind, MODEL_VERSION, state_dict=self.net.state_dict(), normalizer=self.normalizer.to_dict(), meta=self.meta
        )

    @classmethod
    def load(cls, path):
        blob = load_model(path, cls.kind, MODEL_VERSION, cls.title)
        net = cls.net_type()
        net.load_state_dict(blob["state_dict"])
        return cls(net, Normalizer.from_dict(blob["normalizer"]), meta=blob.get("meta"))


class DeepSyn(ShortRangeBaseline):
    kind, title, net_type = "hsn_sim.baseline.deepsyn", "DeepSyn baseline", DeepSynNet

    def synthesize(self, x: torch.Tensor) -> torch.Tensor:
        return self.net.control(self.route_of(x).transpose(1, 2))

    def transfer(self, content: Motion, style: Motion, seed: int | None = None, steps: int = 100) -> Motion:
        x, yaw, shift = self._content_tensor(content)
        frames = x.shape[1]
        if frames % 2:  # pooling halves the time axis: repeat the last frame, cut it off again below
            x = torch.cat([x, x[:, -1:]], 1)
        s = self._style_tensor(style, x.shape[1], seed)
        with torch.no_grad():
            h0 = self.synthesize(x)
            target = gram(self.net.encode(s).transpose(1, 2))
        h = h0.clone().requires_grad_(True)
        optimizer = torch.optim.Adam([h], lr=0.01)
        for _ in range(steps):
            loss = torch.sum((gram(h.transpose(1, 2)) - target) ** 2) + 0.1 * torch.sum((h - h0) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        with torch.no_grad():
            out = self.net.decode(torch.relu(h))[:, :frames]
        return self._to_motion(out, content, yaw, shift, {"generated": "deepsyn"})


def _batches(n: int, size: int, generator: torch.Generator):
    order = torch.randperm(n, generator=generator)
    return [order[s : s + size] for s in range(0, n, size)]


def train_deepsyn(config: BaselineTrainConfig, ds=None, progress=None) -> DeepSyn:
    from hsn_sim.data.dataset import Dataset

    torch.manual_seed(config.seed)
    ds = ds or Dataset.load(config.cache)
    feats, _ = training_windows(ds, "train", config.fraction, config.seed, stride=30)
    normalizer = Normalizer.fit(feats)
    model = DeepSyn(DeepSynNet(), normalizer, meta={"config": asdict(config), "windows": len(feats)})
    net = model.net.train()
    x_all = model.normalize(torch.as_tensor(feats))
    generator = torch.Generator().manual_seed(config.seed)
    autoencoder = list(net.encoder.parameters()) + list(net.decoder.parameters())
    optimizer = torch.optim.Adam(autoencoder, lr=config.learning_rate)
    for epoch in range(config.epochs):  # the autoencoder, denoising, with sparse hidden units
        for idx in _batches(len(x_all), config.batch_size, generator):
            x = x_all[idx]
            h = net.encode(nn.functional.dropout(x, 0.25))
            loss = torch.mean((net.decode(h) - x) ** 2) + 0.1 * h.abs().mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        if progress:
            progress(f"deepsyn autoencoder epoch {epoch + 1}: {loss.item():.4f}")
    optimizer = torch.optim.Adam(net.control.parameters(), lr=config.learning_rate)
    net.decoder.requires_grad_(False)
    for epoch in range(config.epochs):  # the control network, through the frozen decoder
        for idx in _batches(len(x_all), config.batch_size, generator):
            x = x_all[idx]
            loss = torch.mean((net.decode(model.synthesize(x)) - x) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        if progress:
            progress(f"deepsyn control epoch {epoch + 1}: {loss.item():.4f}")
    net.decoder.requires_grad_(True)
    model.net.eval()
    return model


# ---------------------------------------------------------------- QuaterNet
def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.linalg.cross(u, v)
    return v + w * t + torch.linalg.cross(u, t)


def quat_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The smallest rotation taking unit vectors a to b (..., 3) -> (..., 4); opposite vectors turn about a perpendicular."""
    w = 1.0 + (a * b).sum(-1, keepdim=True)
    q = torch.cat([w, torch.linalg.cross(a, b)], -1)
    perpendicular = torch.linalg.cross(a, torch.tensor([0.0, 0.0, 1.0], dtype=a.dtype).expand_as(a))
    along_z = perpendicular.norm(dim=-1, keepdim=True) < 1e-3
    perpendicular = torch.where(
        along_z, torch.linalg.cross(a, torch.tensor([1.0, 0.0, 0.0], dtype=a.dtype).expand_as(a)), perpendicular
    )
    flip = torch.cat([torch.zeros_like(w), perpendicular], -1)
    q = torch.where(w < 1e-6, flip, q)
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-9)


class BoneChain:
    """Positions <-> per-bone rotations relative to the parent bone's (bone j ends at joint j)."""

    def __init__(self):
        sk = canonical()
        self.parents = [int(p) for p in sk.parents]
        offsets = torch.as_tensor(np.array(sk.offsets), dtype=torch.float32)
        self.lengths = offsets[1:].norm(dim=-1)
        self.rest = offsets[1:] / self.lengths[:, None]  # (20, 3) rest direction of each bone

    def forward(self, root: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
        """root (..., 3), local rotations (..., 20, 4) -> positions (..., 21, 3)."""
        world, pos = [None] * 21, [root] + [None] * 20
        for j in range(1, 21):
            p = self.parents[j]
            q = local[..., j - 1, :] if p == 0 else quat_mul(world[p], local[..., j - 1, :])
            world[j] = q
            pos[j] = pos[p] + self.lengths[j - 1] * quat_rotate(q, self.rest[j - 1].expand_as(pos[p]))
        return torch.stack(pos, -2)

    def inverse(self, positions: torch.Tensor) -> torch.Tensor:
        """Swing-only rotations that reproduce the positions' bone directions exactly: (..., 21, 3) -> (..., 20, 4)."""
        world, local = [None] * 21, []
        for j in range(1, 21):
            p = self.parents[j]
            d = positions[..., j, :] - positions[..., p, :]
            d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-9)
            if p != 0:
                inv = world[p] * torch.tensor([1.0, -1.0, -1.0, -1.0])
                d = quat_rotate(inv, d)
            q = quat_between(self.rest[j - 1].expand_as(d), d)
            local.append(q)
            world[j] = q if p == 0 else quat_mul(world[p], q)
        return torch.stack(local, -2)


class QuaterNetNet(nn.Module):
    def __init__(self, hidden: int = 256):
        super().__init__()
        self.gru = nn.GRU(20 * 4 + 1 + 2, hidden, num_layers=2, batch_first=True)
        self.head = nn.Linear(hidden, 20 * 4 + 1)

    def step(self, rotations, height, control, state):
        """One frame: previous (B, 20, 4), (B, 1), this frame's control (B, 2) -> raw rotations, height, state."""
        inp = torch.cat([rotations.flatten(1), height, control], -1)[:, None]
        out, state = self.gru(inp, state)
        y = self.head(out[:, 0])
        raw = rotations + y[:, :80].view(-1, 20, 4)  # residual on the previous rotations, as QuaterNet
        return raw, height + y[:, 80:], state


class QuaterNet(ShortRangeBaseline):
    kind, title, net_type = "hsn_sim.baseline.quaternet", "QuaterNet baseline", QuaterNetNet

    def __init__(self, net: QuaterNetNet, normalizer: Normalizer, fps: float = 30.0, meta: dict | None = None):
        super().__init__(net, normalizer, fps, meta)
        self.chain = BoneChain()

    def rollout(self, warm: torch.Tensor, control: torch.Tensor, frames: int):
        """Warm up on (B, W, 21, 3) canonical positions, then run free for ``frames`` frames along the
        root ground velocities ``control`` (B, frames, 2); returns positions (B, frames, 21, 3) rooted
        at the warm-up's last ground position, and the mean squared norm error of the raw quaternions."""
        rotations = self.chain.inverse(warm)
        state, penalty = None, []
        for t in range(warm.shape[1] - 1):  # teacher-forced warm-up
            _, _, state = self.net.step(rotations[:, t], warm[:, t, :1, 2], torch.zeros_like(warm[:, t, 0, :2]), state)
        rot, height = rotations[:, -1], warm[:, -1, :1, 2]
        xy = warm[:, -1, 0, :2]
        out = []
        for t in range(frames):
            raw, height, state = self.net.step(rot, height, control[:, t], state)
            norm = raw.norm(dim=-1, keepdim=True)
            penalty.append(((norm - 1.0) ** 2).mean())
            rot = raw / norm.clamp_min(1e-6)
            xy = xy + control[:, t] / self.fps
            root = torch.cat([xy, height], -1)
            out.append(self.chain.forward(root, rot))
        return torch.stack(out, 1), torch.stack(penalty).mean()

    @torch.no_grad()
    def transfer(self, content: Motion, style: Motion, seed: int | None = None) -> Motion:
        x, yaw, shift = self._content_tensor(content)
        feats = self.denormalize(x)
        warm_motion = style.canonicalized(0).slice(0, WARM_UP)
        warm = torch.tensor(warm_motion.positions, dtype=torch.float32)[None]
        warm = warm - torch.cat([warm[:, -1:, :1, :2], torch.zeros(1, 1, 1, 1)], -1)  # its last root over the origin
        generated, _ = self.rollout(warm, feats[:, :, 63:65], x.shape[1])
        positions = generated[0].double().numpy()
        positions[:, :, :2] -= positions[:1, :1, :2]  # the route starts where the content's does
        first = features_to_positions(feats[0].double().numpy())[0, 0, :2]
        positions[:, :, :2] += first
        return Motion((positions - shift) @ rotation_z(-yaw).T, content.fps, {**content.provenance, "generated": "quaternet"})


def train_quaternet(config: BaselineTrainConfig, ds=None, progress=None) -> QuaterNet:
    from hsn_sim.data.dataset import Dataset

    torch.manual_seed(config.seed)
    ds = ds or Dataset.load(config.cache)
    feats, _ = training_windows(ds, "train", config.fraction, config.seed, stride=30)
    model = QuaterNet(QuaterNetNet(), Normalizer.fit(feats), meta={"config": asdict(config), "windows": len(feats)})
    positions = features_to_positions(torch.as_tensor(feats))  # canonical frame, root starting over the origin
    net = model.net.train()
    optimizer = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
    generator = torch.Generator().manual_seed(config.seed)
    for epoch in range(config.epochs):
        for idx in _batches(len(feats), config.batch_size, generator):
            p = positions[idx]
            control = torch.as_tensor(feats[idx.numpy(), WARM_UP:, 63:65])
            pred, penalty = model.rollout(p[:, :WARM_UP], control, p.shape[1] - WARM_UP)
            loss = torch.mean(torch.sum((pred - p[:, WARM_UP:]) ** 2, -1)) + 0.01 * penalty
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            optimizer.step()
        if progress:
            progress(f"quaternet epoch {epoch + 1}: {loss.item():.4f}")
    model.net.eval()
    return model
