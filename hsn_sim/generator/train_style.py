"""``hsn-sim train style``: train the short-range style model on the D_T windows of the cache.

Run folder ``<log_folder>/style/run_<N>/``: ``config.json``, ``tensorboard/``, ``last.pt`` (model,
optimiser, scheduler, epoch and random states, for exact resumption), ``model.pt`` (the StyleModel,
rewritten after every epoch so that a stopped run leaves a usable model; its meta says how many
epochs it has) and ``epoch_<N>.pt`` every ``snapshot_every`` epochs. Deterministic for a fixed seed
on CPU (one thread, deterministic algorithms).
"""

from __future__ import annotations

import copy
import json
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from hsn_sim.data.dataset import Dataset
from hsn_sim.generator.features import Normalizer, window_features
from hsn_sim.generator.style import WINDOW, StyleModel, StyleNetConfig, StyleTransferNet


@dataclass
class StyleTrainConfig:
    cache: str
    epochs: int = 15
    fraction: float = 1.0
    batch_size: int = 64
    stride: int = 30
    learning_rate: float = 5e-4
    lr_decay: float = 0.97
    weight_decay: float = 1e-5
    transfer_loss: bool = True
    foot_weight: float = 0.0  # weight of L_foot (StyleModel.losses); 0: the paper's objective
    snapshot_every: int = 0  # also keep model.pt as epoch_<N>.pt every this many epochs (0: never)
    seed: int = 0
    device: str = "cpu"
    log_folder: str = "runs"


def training_windows(ds: Dataset, split: str, fraction: float, seed: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, 120, 65) features of full-length windows of the split and (N,) their clip indices;
    ``fraction`` keeps that share of the split's files (the same ones for a given seed)."""
    windows = [w for w in ds.windows(split, length=WINDOW, stride=stride) if w.length == WINDOW]
    clips = sorted({w.clip for w in windows})
    if fraction < 1.0:
        keep = np.random.default_rng(seed).permutation(clips)[: max(1, int(round(fraction * len(clips))))]
        windows = [w for w in windows if w.clip in set(keep.tolist())]
    feats = np.stack([window_features(ds.window_motion(w)) for w in windows]).astype(np.float32)
    return feats, np.array([w.clip for w in windows])


def style_pairs(clip_ids: np.ndarray, generator: torch.Generator) -> torch.Tensor:
    """For each item a partner from another clip (the style source of L_trn)."""
    n = len(clip_ids)
    perm = torch.randperm(n, generator=generator)
    same = np.flatnonzero(clip_ids[perm.numpy()] == clip_ids)
    for k in same:  # rare collisions: take the next item that comes from another clip
        for step in range(1, n):
            cand = perm[(k + step) % n]
            if clip_ids[cand] != clip_ids[k]:
                perm[k] = cand
                break
    return perm


def next_run(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    ids = [int(m.group(1)) for p in root.iterdir() if (m := re.fullmatch(r"run_(\d+)", p.name))]
    return root / f"run_{max(ids, default=0) + 1}"


def open_run(config, resume: str | None, kind: str, net_config, net_config_type: type):
    """(run folder, training config, network config) of a new ``<log_folder>/<kind>/run_<N>`` whose
    config.json is written here, or of a resumed run as its config.json says (epochs raised to
    ``config.epochs``)."""
    if resume:
        run = Path(resume)
        saved = json.loads((run / "config.json").read_text())
        net_config = net_config_type(**saved.pop("net"))
        return run, type(config)(**{**saved, "epochs": config.epochs}), net_config
    run = next_run(Path(config.log_folder) / kind)
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({**asdict(config), "net": asdict(net_config)}, indent=1))
    return run, config, net_config


def train_style(
    config: StyleTrainConfig, resume: str | None = None, progress: bool = True, net_config: StyleNetConfig | None = None
) -> Path:
    """Train (or resume) a style model; returns the run folder. ``net_config``: the network's widths
    (default StyleNetConfig()), saved in the run's config.json so that a resumed run rebuilds it."""
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    run, config, net_config = open_run(config, resume, "style", net_config or StyleNetConfig(), StyleNetConfig)
    torch.manual_seed(config.seed)
    ds = Dataset.load(config.cache)
    feats, clip_ids = training_windows(ds, "train", config.fraction, config.seed, config.stride)
    normalizer = Normalizer.fit(feats)
    net = StyleTransferNet(net_config)
    model = StyleModel(net, normalizer)
    x_all = model.normalize(torch.as_tensor(feats))
    optimizer = torch.optim.Adam(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=config.lr_decay)
    generator = torch.Generator().manual_seed(config.seed)
    start_epoch, seconds = 0, 0.0
    if resume and (run / "last.pt").is_file():
        state = torch.load(run / "last.pt", weights_only=False)
        net.load_state_dict(state["net"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        start_epoch = state["epoch"]
        seconds = state.get("seconds", 0.0)
    writer = SummaryWriter(str(run / "tensorboard"))
    step = start_epoch * ((len(x_all) + config.batch_size - 1) // config.batch_size)
    began = time.time()
    for epoch in range(start_epoch, config.epochs):
        net.train()
        order = torch.randperm(len(x_all), generator=generator)
        totals: dict[str, float] = {}
        batches = range(0, len(order), config.batch_size)
        for s in tqdm(batches, desc=f"epoch {epoch + 1}/{config.epochs}", disable=not progress, leave=False):
            idx = order[s : s + config.batch_size]
            if len(idx) < 2:
                continue
            pair = style_pairs(clip_ids[idx.numpy()], generator)
            terms = model.losses(
                x_all[idx],
                pair,
                generator,
                transfer_loss=config.transfer_loss,
                foot_weight=config.foot_weight,
            )
            optimizer.zero_grad()
            terms["total"].backward()
            optimizer.step()
            for k, v in terms.items():
                totals[k] = totals.get(k, 0.0) + v.item() * len(idx)
                writer.add_scalar(f"losses/{k}", v.item(), step)
            step += 1
        scheduler.step()
        writer.add_scalar("charts/learning_rate", scheduler.get_last_lr()[0], step)
        summary = {k: v / len(x_all) for k, v in totals.items()}
        if progress:
            print(f"epoch {epoch + 1}: " + ", ".join(f"{k} {v:.4f}" for k, v in summary.items()))
        torch.save(
            {
                "net": net.state_dict(),
                "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(),
                "generator": generator.get_state(),
                "torch_rng": torch.get_rng_state(),
                "epoch": epoch + 1,
                "seconds": seconds + time.time() - began,
            },
            run / "last.pt",
        )
        meta = {
            "windows": int(len(x_all)),
            "clips": int(len(set(clip_ids.tolist()))),
            "epochs": epoch + 1,
            "fraction": config.fraction,
            "transfer_loss": config.transfer_loss,
            "foot_weight": config.foot_weight,
            "seconds": seconds + time.time() - began,
            "seed": config.seed,
        }
        trained = StyleModel(copy.deepcopy(net).eval(), normalizer, meta=meta)
        trained.save(run / "model.pt")
        if config.snapshot_every and (epoch + 1) % config.snapshot_every == 0:
            trained.save(run / f"epoch_{epoch + 1}.pt")
    writer.close()
    return run
