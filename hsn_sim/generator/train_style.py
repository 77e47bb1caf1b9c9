"""``hsn-sim train style``: train the short-range style model on the D_T windows of the cache.

Run folder ``<log_folder>/style/run_<N>/``: ``config.json``, ``tensorboard/``, ``last.pt`` (model,
optimiser, scheduler, epoch and random states, for exact resumption), ``model.pt`` (the StyleModel,
rewritten after every epoch so that a stopped run leaves a usable model; its meta says how many
epochs it has) and ``epoch_<N>.pt`` every ``snapshot_every`` epochs. Deterministic for a fixed seed
on CPU (one thread, deterministic algorithms).

Beside the paper's losses (``StyleModel.losses``), optional training-only critics that read the
windows' style and content labels (:mod:`hsn_sim.generator.style_critics`): ``content_adversary``
and ``style_adversary`` (gradient-reversal weights of a style adversary on the content code and of
a content adversary on the clip's style code) and ``discriminator_weight`` (the weight of a
label-conditioned real/fake discriminator's term on the transfer outputs). ``init_model`` starts the
network from a saved model's weights (layers it lacks, a new style modulation, start as in a new
network) and its feature statistics. ``ema_decay`` saves an exponential moving average of the network's
weights (torch's ``AveragedModel``, as GANs' generators are kept) instead of the last step's, so that a
snapshot does not depend on where in the adversarial game's swing an epoch ended.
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
from torch import nn
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from hsn_sim.data.dataset import Dataset
from hsn_sim.generator.features import Normalizer, window_features
from hsn_sim.generator.style import MODE_SEEKING_SPACES, WINDOW, StyleModel, StyleNetConfig, StyleTransferNet
from hsn_sim.generator.style_critics import UNLABELLED, CodeAdversary, StyleDiscriminator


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
    mode_seeking_weight: float = 0.0  # weight of L_ms (style.mode_seeking); 0: none
    mode_seeking_bound: float | None = None  # L_ms's ratio clipped here (None: not clipped)
    mode_seeking_space: str = "features"  # what L_ms compares of two outputs (style.MODE_SEEKING_SPACES)
    style_regression_weight: float = 0.0  # weight of L_sr, the output's style code against its source's (0: none)
    bone_weight: float = 0.0  # weight of L_bone, the outputs' bone lengths against the canonical ones (0: none)
    snapshot_every: int = 0  # also keep model.pt as epoch_<N>.pt every this many epochs (0: never)
    content_adversary: float = 0.0  # gradient-reversal weight of a style adversary on the content code (0: none)
    style_adversary: float = 0.0  # gradient-reversal weight of a content adversary on the mean style code (0: none)
    discriminator_weight: float = 0.0  # weight of the label-conditioned discriminator's term (0: none)
    discriminator_learning_rate: float = 2e-4
    discriminator_labels: str = "style"  # the discriminator's outputs: see DISCRIMINATOR_LABELS
    init_model: str | None = None  # start from this model file's weights and feature statistics
    ema_decay: float = 0.0  # save a moving average of the weights with this decay per step (0: the last step's)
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


def window_labels(ds: Dataset, clip_ids: np.ndarray, key: str) -> tuple[list[str], np.ndarray]:
    """(sorted label names, (N,) each window's index into them or UNLABELLED) of ``key`` ("style" or
    "content") of the windows' clips."""
    names = [getattr(ds.clips[int(c)], key) for c in clip_ids]
    classes = sorted({n for n in names if n is not None})
    index = {n: i for i, n in enumerate(classes)}
    return classes, np.array([index.get(n, UNLABELLED) if n is not None else UNLABELLED for n in names])


def init_weights(net: StyleTransferNet, model: StyleModel) -> None:
    """Copy a saved model's weights into ``net``; only a style modulation that the model lacks may be left
    as initialised (zero: the saved network's function), anything else that differs is refused."""
    try:
        missing, unexpected = net.load_state_dict(model.net.state_dict(), strict=False)
    except RuntimeError as exc:  # layers of other sizes
        raise ValueError(f"the initial model does not fit this network: {exc}") from None
    left = [k for k in missing if not k.startswith("modulation.")]
    if left or unexpected:
        raise ValueError(f"the initial model does not fit this network: missing {left}, unexpected {unexpected}")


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
    if config.mode_seeking_space not in MODE_SEEKING_SPACES:
        raise ValueError(f"mode_seeking_space {config.mode_seeking_space!r}: choose one of {list(MODE_SEEKING_SPACES)}")
    run, config, net_config = open_run(config, resume, "style", net_config or StyleNetConfig(), StyleNetConfig)
    torch.manual_seed(config.seed)
    ds = Dataset.load(config.cache)
    feats, clip_ids = training_windows(ds, "train", config.fraction, config.seed, config.stride)
    net = StyleTransferNet(net_config)
    if config.init_model:
        initial = StyleModel.load(config.init_model)
        init_weights(net, initial)
        normalizer = initial.normalizer
    else:
        normalizer = Normalizer.fit(feats)
    model = StyleModel(net, normalizer)
    x_all = model.normalize(torch.as_tensor(feats))
    style_classes, style_labels = window_labels(ds, clip_ids, "style")
    content_classes, content_labels = window_labels(ds, clip_ids, "content")
    style_labels, content_labels = torch.as_tensor(style_labels), torch.as_tensor(content_labels)
    critics = nn.ModuleDict()
    if config.content_adversary > 0:
        critics["content_code"] = CodeAdversary(net_config.content_channels, len(style_classes), temporal=True)
    if config.style_adversary > 0:
        critics["style_code"] = CodeAdversary(net_config.style_channels, len(content_classes), temporal=False)
    optimizer = torch.optim.Adam(
        list(net.parameters()) + list(critics.parameters()), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    discriminator, d_optimizer = None, None
    if config.discriminator_labels not in DISCRIMINATOR_LABELS:
        raise ValueError(f"discriminator_labels {config.discriminator_labels!r}: choose one of {list(DISCRIMINATOR_LABELS)}")
    real_pairs = set(zip(style_labels.tolist(), content_labels.tolist(), strict=True))
    d_labels = DiscriminatorLabels(
        style_labels, content_labels, len(style_classes), len(content_classes), config.discriminator_labels, real_pairs
    )
    if config.discriminator_weight > 0:
        discriminator = StyleDiscriminator(d_labels.classes())
        d_optimizer = torch.optim.Adam(discriminator.parameters(), lr=config.discriminator_learning_rate, betas=(0.5, 0.999))
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=config.lr_decay)
    averaged = AveragedModel(net, multi_avg_fn=get_ema_multi_avg_fn(config.ema_decay)) if config.ema_decay else None
    generator = torch.Generator().manual_seed(config.seed)
    start_epoch, seconds = 0, 0.0
    if resume and (run / "last.pt").is_file():
        state = torch.load(run / "last.pt", weights_only=False)
        net.load_state_dict(state["net"])
        critics.load_state_dict(state.get("critics", {}))
        if discriminator is not None:
            discriminator.load_state_dict(state["discriminator"])
            d_optimizer.load_state_dict(state["d_optimizer"])
        if averaged is not None:
            averaged.load_state_dict(state["averaged"])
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
            tensors: dict = {}
            terms = model.losses(
                x_all[idx],
                pair,
                generator,
                transfer_loss=config.transfer_loss,
                foot_weight=config.foot_weight,
                tensors=tensors,
                mode_seeking_weight=config.mode_seeking_weight,
                mode_seeking_bound=config.mode_seeking_bound,
                mode_seeking_space=config.mode_seeking_space,
                style_regression_weight=config.style_regression_weight,
                bone_weight=config.bone_weight,
            )
            critic_terms(terms, tensors, config, critics, discriminator, d_labels, idx, pair)
            optimizer.zero_grad()
            terms["total"].backward()
            optimizer.step()
            if averaged is not None:
                averaged.update_parameters(net)
            if discriminator is not None:
                d_optimizer.zero_grad()
                real, fake = d_labels.real(idx), d_labels.fake(idx, pair)
                terms["disc"] = discriminator.loss(x_all[idx], real, tensors["transfer"], fake)
                terms["disc"].backward()
                d_optimizer.step()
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
                "critics": critics.state_dict(),
                **(
                    {"discriminator": discriminator.state_dict(), "d_optimizer": d_optimizer.state_dict()}
                    if discriminator is not None
                    else {}
                ),
                **({"averaged": averaged.state_dict()} if averaged is not None else {}),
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
            "mode_seeking_weight": config.mode_seeking_weight,
            "mode_seeking_bound": config.mode_seeking_bound,
            "mode_seeking_space": config.mode_seeking_space,
            "style_regression_weight": config.style_regression_weight,
            "bone_weight": config.bone_weight,
            "content_adversary": config.content_adversary,
            "style_adversary": config.style_adversary,
            "discriminator_weight": config.discriminator_weight,
            "ema_decay": config.ema_decay,
            "init_model": Path(config.init_model).name if config.init_model else None,  # no machine paths in a shipped file
            "seconds": seconds + time.time() - began,
            "seed": config.seed,
        }
        saved = averaged.module if averaged is not None else net
        trained = StyleModel(copy.deepcopy(saved).eval(), normalizer, meta=meta)
        trained.save(run / "model.pt")
        if config.snapshot_every and (epoch + 1) % config.snapshot_every == 0:
            trained.save(run / f"epoch_{epoch + 1}.pt")
    writer.close()
    return run


# "style": one output per style label, an output judged under its style source's style; "style-content":
# one per (style, content) pair, an output under (its style source's style, its content's content);
# "style+content": one per style and one per content, an output judged under both (the terms averaged).
DISCRIMINATOR_LABELS = ("style", "style-content", "style+content")


@dataclass
class DiscriminatorLabels:
    """Every training window's style and content label (the code adversaries read them too) and the
    discriminator's output indices (DISCRIMINATOR_LABELS) of real windows (their own labels) and of
    transfer outputs (the style source's style, the content's content). With "style-content" a pair
    that no training window has is UNLABELLED (no real motion to compare)."""

    style: torch.Tensor  # (N,) style index of every training window
    content: torch.Tensor  # (N,) content index
    styles: int  # the number of style labels
    contents: int  # the number of content labels
    mode: str
    seen: set  # the (style, content) pairs of the training windows

    def classes(self) -> int:
        return {"style": self.styles, "style-content": self.styles * self.contents}.get(self.mode, self.styles + self.contents)

    def _index(self, style: torch.Tensor, content: torch.Tensor) -> torch.Tensor:
        if self.mode == "style":
            return style
        if self.mode == "style+content":
            return torch.stack([style, torch.where(content == UNLABELLED, UNLABELLED, self.styles + content)], -1)
        pairs = zip(style.tolist(), content.tolist(), strict=True)
        known = torch.tensor([(s, c) in self.seen and UNLABELLED not in (s, c) for s, c in pairs], dtype=torch.bool)
        return torch.where(known, style * self.contents + content, UNLABELLED)

    def real(self, idx: torch.Tensor) -> torch.Tensor:
        return self._index(self.style[idx], self.content[idx])

    def fake(self, idx: torch.Tensor, pair: torch.Tensor) -> torch.Tensor:
        return self._index(self.style[idx][pair], self.content[idx])


def critic_terms(
    terms: dict,
    tensors: dict,
    config: StyleTrainConfig,
    critics: nn.ModuleDict,
    discriminator: StyleDiscriminator | None,
    labels: DiscriminatorLabels,
    idx: torch.Tensor,
    pair: torch.Tensor,
) -> None:
    """Add the critics' terms to ``terms`` (and to its "total"): the adversaries' cross-entropies (their
    gradient reversal gives the encoders the negated gradient times their weight), their accuracies
    (logged only) and the discriminator's generator term on the transfer output."""
    if "content_code" in critics:
        code = tensors["content"][..., : critics["content_code"].channels]
        terms["adv_c"], terms["adv_c_acc"] = critics["content_code"].loss(code, labels.style[idx], config.content_adversary)
        terms["total"] = terms["total"] + terms["adv_c"]
    if "style_code" in critics:
        code = tensors["style"].mean(1)
        terms["adv_s"], terms["adv_s_acc"] = critics["style_code"].loss(code, labels.content[idx], config.style_adversary)
        terms["total"] = terms["total"] + terms["adv_s"]
    if discriminator is not None and "transfer" in tensors:
        terms["gan"] = discriminator.generator_loss(tensors["transfer"], labels.fake(idx, pair))
        terms["total"] = terms["total"] + config.discriminator_weight * terms["gan"]
