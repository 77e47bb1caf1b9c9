"""Long-range baselines of the paper's comparison (its Fig. 6a), retrained on our transition clips.

Both are temporal prediction models that the paper feeds the ending state as well as the start;
they see what the interpolator sees (the clips of :func:`hsn_sim.generator.train_interp.transition_clips`:
N + 2 frames in the canonical frame of the start state, the frame before the start and the one
after the end giving the velocities) and predict the N - 2 inner frames as joint positions.

HP-GAN (Barsoum, Kender and Liu, "HP-GAN: probabilistic 3D human motion prediction via GAN",
CVPR-W 2018): a GRU encoder reads the four context frames, a GRU decoder conditioned on its state and
a noise vector z ~ U(-1, 1)^32 unrolls the inner frames (each a residual on the previous pose); a
WGAN-GP critic (an MLP over the whole N + 2 frame sequence, gradient penalty 10) and HP-GAN's
bone-length consistency loss train it. Ours adds an L2 term to the ground truth: with minutes of CPU
training the adversarial signal alone does not bring the frames to the end state.

MT-VAE (Yan et al., "MT-VAE: learning motion transformations to generate multimodal human
dynamics", ECCV 2018): LSTM encoders embed the context and the ground-truth transition; the
motion transformation (the difference of the two embeddings) is encoded as a Gaussian latent z
(KL weight 0.01); a recurrent (GRU-cell) decoder given the context embedding and z unrolls the inner
frames. At
evaluation z is the prior's mean (0), the deterministic prediction.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from hsn_sim.generator.artifact import load_model, save_model
from hsn_sim.skeleton import canonical

MODEL_VERSION = 1
POSE = 63


@dataclass(frozen=True)
class TransitionBaselineConfig:
    cache: str
    frames: int = 40
    epochs: int = 30
    batch_size: int = 128
    learning_rate: float = 1e-3
    hidden: int = 256
    seed: int = 0
    max_clips: int | None = None  # a random subset of the training clips (tests)


def context(clips: torch.Tensor) -> torch.Tensor:
    """(K, 4, 63): the frame before the start, the start, the end and the frame after it."""
    n = clips.shape[1] - 2
    return clips[:, [0, 1, n, n + 1]].flatten(2)


class Decoder(nn.Module):
    """A recurrent decoder unrolling ``steps`` poses, each a residual on the previous one."""

    def __init__(self, extra: int, hidden: int):
        super().__init__()
        self.cell = nn.GRUCell(POSE + extra, hidden)
        self.out = nn.Linear(hidden, POSE)

    def forward(self, first: torch.Tensor, extra: torch.Tensor, state: torch.Tensor, steps: int) -> torch.Tensor:
        pose, out = first, []
        for _ in range(steps):
            state = self.cell(torch.cat([pose, extra], -1), state)
            pose = pose + self.out(state)
            out.append(pose)
        return torch.stack(out, 1)


class HPGANGenerator(nn.Module):
    noise = 32

    def __init__(self, hidden: int = 256):
        super().__init__()
        self.encoder = nn.GRU(POSE, hidden, batch_first=True)
        self.decoder = Decoder(self.noise + POSE, hidden)

    def forward(self, ctx: torch.Tensor, steps: int, z: torch.Tensor | None = None) -> torch.Tensor:
        _, h = self.encoder(ctx)
        if z is None:
            z = torch.zeros(len(ctx), self.noise)
        return self.decoder(ctx[:, 1], torch.cat([z, ctx[:, 2]], -1), h[0], steps)


class Critic(nn.Module):
    def __init__(self, frames: int, hidden: int = 256):
        super().__init__()
        self.net = nn.Sequential(
            nn.Flatten(),
            nn.Linear(frames * POSE, hidden),
            nn.LeakyReLU(0.2),
            nn.Linear(hidden, hidden),
            nn.LeakyReLU(0.2),
            nn.Linear(hidden, 1),
        )

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        return self.net(seq)


class MTVAENet(nn.Module):
    latent = 32

    def __init__(self, hidden: int = 256):
        super().__init__()
        self.context_encoder = nn.LSTM(POSE, hidden, batch_first=True)
        self.motion_encoder = nn.LSTM(POSE, hidden, batch_first=True)
        self.posterior = nn.Linear(hidden, 2 * self.latent)
        self.decoder = Decoder(self.latent + POSE, hidden)

    def embed(self, encoder: nn.LSTM, seq: torch.Tensor) -> torch.Tensor:
        return encoder(seq)[1][0][0]

    def forward(self, ctx: torch.Tensor, steps: int, truth: torch.Tensor | None = None):
        h_ctx = self.embed(self.context_encoder, ctx)
        if truth is None:  # the prior's mean
            z, kl = torch.zeros(len(ctx), self.latent), torch.zeros(())
        else:  # the transformation from the context's embedding to the transition's
            mu, log_var = self.posterior(self.embed(self.motion_encoder, truth) - h_ctx).chunk(2, -1)
            z = mu + torch.randn_like(mu) * torch.exp(0.5 * log_var)
            kl = -0.5 * torch.mean(torch.sum(1 + log_var - mu**2 - log_var.exp(), -1))
        return self.decoder(ctx[:, 1], torch.cat([z, ctx[:, 2]], -1), h_ctx, steps), kl


class TransitionBaseline:
    """A trained HP-GAN or MT-VAE: ``predict(clips)`` gives the inner frames (K, N - 2, 21, 3)."""

    kinds = {"hpgan": "hsn_sim.baseline.hpgan", "mtvae": "hsn_sim.baseline.mtvae"}

    def __init__(self, name: str, net: nn.Module, config: TransitionBaselineConfig, meta: dict | None = None):
        if name not in self.kinds:
            raise ValueError(f"unknown transition baseline {name!r}; choose one of {sorted(self.kinds)}")
        self.name, self.net, self.config = name, net.eval(), config
        self.meta = dict(meta or {})

    @torch.no_grad()
    def predict(self, clips: torch.Tensor) -> torch.Tensor:
        steps = clips.shape[1] - 4
        ctx = context(clips)
        out = self.net(ctx, steps)[0] if self.name == "mtvae" else self.net(ctx, steps)
        return out.view(len(clips), steps, 21, 3)

    def save(self, path) -> None:
        save_model(
            path,
            self.kinds[self.name],
            MODEL_VERSION,
            config=asdict(self.config),
            state_dict=self.net.state_dict(),
            meta=self.meta,
        )

    @classmethod
    def load(cls, path, name: str) -> TransitionBaseline:
        blob = load_model(path, cls.kinds[name], MODEL_VERSION, f"{name} baseline")
        config = TransitionBaselineConfig(**blob["config"])
        net = (HPGANGenerator if name == "hpgan" else MTVAENet)(config.hidden)
        net.load_state_dict(blob["state_dict"])
        return cls(name, net, config, blob.get("meta"))


def bone_length_loss(seq: torch.Tensor) -> torch.Tensor:
    """HP-GAN's consistency loss: squared deviation of every bone length from the canonical skeleton's (m^2)."""
    sk = canonical()
    pos = seq.view(*seq.shape[:2], 21, 3)
    lengths = (pos[:, :, 1:] - pos[:, :, list(sk.parents[1:])]).norm(dim=-1)
    return torch.mean((lengths - torch.as_tensor(np.array(sk.bone_lengths[1:]), dtype=seq.dtype)) ** 2)


def train_transition_baseline(name: str, config: TransitionBaselineConfig, ds=None, progress=None) -> TransitionBaseline:
    from hsn_sim.data.dataset import Dataset
    from hsn_sim.generator.train_interp import transition_clips

    torch.manual_seed(config.seed)
    ds = ds or Dataset.load(config.cache)
    clips_np, _, _ = transition_clips(
        ds, "train", config.frames, stride=40, max_clips=config.max_clips, seed=config.seed
    )  # as the interpolator
    clips = torch.as_tensor(clips_np).flatten(2)  # (K, N + 2, 63)
    steps = config.frames - 2
    net = (HPGANGenerator if name == "hpgan" else MTVAENet)(config.hidden)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
    critic = Critic(config.frames + 2) if name == "hpgan" else None
    critic_optimizer = torch.optim.Adam(critic.parameters(), lr=config.learning_rate, betas=(0.5, 0.9)) if critic else None
    generator = torch.Generator().manual_seed(config.seed)
    for epoch in range(config.epochs):
        order = torch.randperm(len(clips), generator=generator)
        for s in range(0, len(clips), config.batch_size):
            batch = clips[order[s : s + config.batch_size]]
            ctx, truth = context(batch.view(len(batch), -1, 21, 3)), batch[:, 2:-2]
            if name == "hpgan":
                z = torch.rand(len(batch), HPGANGenerator.noise, generator=generator) * 2 - 1
                fake_inner = net(ctx, steps, z)
                fake = torch.cat([batch[:, :2], fake_inner, batch[:, -2:]], 1)
                # critic: Wasserstein estimate with gradient penalty
                alpha = torch.rand(len(batch), 1, 1, generator=generator)
                mixed = (alpha * batch + (1 - alpha) * fake.detach()).requires_grad_(True)
                grad = torch.autograd.grad(critic(mixed).sum(), mixed, create_graph=True)[0]
                penalty = ((grad.flatten(1).norm(dim=1) - 1) ** 2).mean()
                critic_loss = critic(fake.detach()).mean() - critic(batch).mean() + 10.0 * penalty
                critic_optimizer.zero_grad()
                critic_loss.backward()
                critic_optimizer.step()
                loss = (
                    -0.01 * critic(fake).mean() + torch.mean((fake_inner - truth) ** 2) * 100 + bone_length_loss(fake_inner) * 100
                )
            else:
                pred, kl = net(ctx, steps, truth)
                loss = torch.mean((pred - truth) ** 2) * 100 + 0.01 * kl
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            optimizer.step()
        if progress:
            progress(f"{name} epoch {epoch + 1}: {loss.item():.4f}")
    return TransitionBaseline(name, net, config, meta={"config": asdict(config), "clips": len(clips)})
