"""``hsn-sim train interp``: train the transition interpolator on D_T.

Training clips are N + 2 frames of the training split (the frame before the start and the frame
after the end give the end velocities), taken in the start's canonical frame. Each batch pairs
every clip with the end of a clip from another sequence, rotated to the first clip's end facing
and moved to its end position, for the adversarial term. Run folder ``<log_folder>/interp/run_<N>/``
as for the style model: ``config.json``, ``tensorboard/``, ``last.pt`` (exact resumption) and
``model.pt``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hsn_sim.data.dataset import Dataset
from hsn_sim.generator.interp import (
    TRANSITION,
    Discriminator,
    InterpConfig,
    InterpModel,
    Interpolator,
    canonical_transform,
    position_loss,
)
from hsn_sim.generator.train_style import open_run
from hsn_sim.motion import facing_directions, rotation_z


@dataclass
class InterpTrainConfig:
    cache: str
    epochs: int = 12
    batch_size: int = 128
    stride: int = 40
    learning_rate: float = 5e-4
    lr_decay: float = 0.97
    weight_decay: float = 1e-5
    adversarial: bool = True
    parameterisation: str = "bones"
    seed: int = 0
    device: str = "cpu"
    log_folder: str = "runs"
    max_clips: int | None = None


def transition_clips(
    ds: Dataset, split: str, frames: int = TRANSITION, stride: int = 20, max_clips: int | None = None, seed: int = 0
):
    """(K, frames + 2, 21, 3) clips in the canonical frame of their frame 1 (the start state),
    (K,) their sequence ids and (K,) the facing angle of their end state (frame ``frames``)."""
    clips, ids, facing = [], [], []
    for w in ds.windows(split, length=frames + 2, stride=stride):
        if w.length != frames + 2:
            continue
        p = ds.window_motion(w, canonical=False).positions
        yaw, shift = canonical_transform(p[1])
        p = p @ rotation_z(yaw).T + shift
        fx, fy = facing_directions(p[frames : frames + 1])[0]
        clips.append(p.astype(np.float32))
        ids.append(w.clip)
        facing.append(np.arctan2(fy, fx))
    clips, ids, facing = np.stack(clips), np.array(ids), np.array(facing)
    if max_clips and len(clips) > max_clips:
        keep = np.sort(np.random.default_rng(seed).choice(len(clips), max_clips, replace=False))
        clips, ids, facing = clips[keep], ids[keep], facing[keep]
    return clips, ids, facing


def _rot_z(angle: torch.Tensor) -> torch.Tensor:
    c, s = torch.cos(angle), torch.sin(angle)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([torch.stack([c, -s, zero], -1), torch.stack([s, c, zero], -1), torch.stack([zero, zero, one], -1)], -2)


def mixed_ends(clips: torch.Tensor, facing: torch.Tensor, partner: torch.Tensor) -> torch.Tensor:
    """(B, 2, 21, 3) end state and the frame after it, from ``partner``'s clips, rotated to the own
    end facing and moved to the own end root position (ground plane; height kept)."""
    n = clips.shape[1] - 2
    theirs = clips[partner, n:]
    rot = _rot_z(facing - facing[partner])
    root = theirs[:, :1, :1] * torch.tensor([1.0, 1.0, 0.0])
    moved = (theirs - root) @ rot.transpose(1, 2)[:, None]
    return moved + clips[:, n : n + 1, :1] * torch.tensor([1.0, 1.0, 0.0])


def generate(net: Interpolator, clips: torch.Tensor, ends: torch.Tensor | None = None) -> tuple[dict, torch.Tensor]:
    """Predictions for clips (B, N + 2, 21, 3), with their own ends or the given ones (B, 2, 21, 3);
    returns the predictions and the full N-frame transitions of the fused one."""
    n = clips.shape[1] - 2
    end, after = (clips[:, n], clips[:, n + 1]) if ends is None else (ends[:, 0], ends[:, 1])
    start = clips[:, 1]
    out = net(start, end, start - clips[:, 0], after - end)
    full = torch.cat([start[:, None], out["fused"], end[:, None]], 1)
    return out, full


def train_interp(
    config: InterpTrainConfig, resume: str | None = None, progress: bool = True, net_config: InterpConfig | None = None
) -> Path:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    net_config = net_config or InterpConfig(parameterisation=config.parameterisation)
    run, config, net_config = open_run(config, resume, "interp", net_config, InterpConfig)
    torch.manual_seed(config.seed)
    ds = Dataset.load(config.cache)
    clips_np, ids, facing_np = transition_clips(ds, "train", net_config.frames, config.stride, config.max_clips, config.seed)
    clips, facing = torch.as_tensor(clips_np), torch.as_tensor(facing_np, dtype=torch.float32)
    net, critic = Interpolator(net_config), Discriminator()
    opt_g = torch.optim.Adam(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    opt_d = torch.optim.Adam(critic.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    sched = [torch.optim.lr_scheduler.ExponentialLR(o, gamma=config.lr_decay) for o in (opt_g, opt_d)]
    generator = torch.Generator().manual_seed(config.seed)
    start_epoch = 0
    if resume and (run / "last.pt").is_file():
        state = torch.load(run / "last.pt", weights_only=False)
        net.load_state_dict(state["net"])
        critic.load_state_dict(state["critic"])
        for o, s in zip((opt_g, opt_d), state["optimizers"], strict=True):
            o.load_state_dict(s)
        for o, s in zip(sched, state["schedulers"], strict=True):
            o.load_state_dict(s)
        generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        start_epoch = state["epoch"]
    writer = SummaryWriter(str(run / "tensorboard"))
    per_epoch = (len(clips) + config.batch_size - 1) // config.batch_size
    step = start_epoch * per_epoch
    began = time.time()
    n = net_config.frames
    for epoch in range(start_epoch, config.epochs):
        net.train()
        order = torch.randperm(len(clips), generator=generator)
        totals: dict[str, float] = {}
        for s in tqdm(
            range(0, len(order), config.batch_size), desc=f"epoch {epoch + 1}/{config.epochs}", disable=not progress, leave=False
        ):
            idx = order[s : s + config.batch_size]
            if len(idx) < 2:
                continue
            batch, face = clips[idx], facing[idx]
            partner = torch.roll(torch.arange(len(idx)), 1)
            clash = torch.as_tensor(ids[idx.numpy()] == ids[idx.numpy()][partner.numpy()])
            partner = torch.where(clash, torch.roll(torch.arange(len(idx)), 2), partner)
            out, _ = generate(net, batch)
            truth = batch[:, 2:n]
            terms = {"pos": sum(position_loss(out[k], truth) for k in ("fused", "forward", "backward"))}
            loss = terms["pos"]
            if config.adversarial:
                _, fake = generate(net, batch, mixed_ends(batch, face, partner))
                terms["g"] = 0.5 * torch.mean((critic(fake) - 1.0) ** 2)
                loss = loss + 0.01 * terms["g"]
            opt_g.zero_grad()
            loss.backward()
            opt_g.step()
            if config.adversarial:
                real = batch[:, 1 : n + 1]
                terms["d"] = 0.5 * (torch.mean((critic(real) - 1.0) ** 2) + torch.mean(critic(fake.detach()) ** 2))
                opt_d.zero_grad()
                (0.01 * terms["d"]).backward()
                opt_d.step()
            for k, v in terms.items():
                totals[k] = totals.get(k, 0.0) + v.item() * len(idx)
                writer.add_scalar(f"losses/{k}", v.item(), step)
            step += 1
        for o in sched:
            o.step()
        summary = {k: v / len(clips) for k, v in totals.items()}
        if progress:
            print(f"epoch {epoch + 1}: " + ", ".join(f"{k} {v:.4f}" for k, v in summary.items()), flush=True)
        torch.save(
            {
                "net": net.state_dict(),
                "critic": critic.state_dict(),
                "optimizers": [o.state_dict() for o in (opt_g, opt_d)],
                "schedulers": [o.state_dict() for o in sched],
                "generator": generator.get_state(),
                "torch_rng": torch.get_rng_state(),
                "epoch": epoch + 1,
            },
            run / "last.pt",
        )
    writer.close()
    meta = {
        "clips": int(len(clips)),
        "sequences": int(len(set(ids.tolist()))),
        "epochs": config.epochs,
        "adversarial": config.adversarial,
        "parameterisation": net_config.parameterisation,
        "seconds": time.time() - began,
        "seed": config.seed,
    }
    InterpModel(net, meta).save(run / "model.pt")
    return run
