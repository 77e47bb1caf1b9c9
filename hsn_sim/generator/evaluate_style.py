"""``hsn-sim eval style``: the style model measured on D_R, the held-out windows it never saw.

- reconstruction: mean per-joint position error (mm), root-relative, of ``reconstruct`` on every
  full 120-frame D_R window (non-overlapping);
- style transfer: a style classifier and a content classifier (small 1D CNNs, :class:`WindowClassifier`)
  trained on real D_T windows of one labelled dataset (Bandai-Namco dataset 2 by default: 7 styles,
  10 contents) and checked on its real D_R windows; then for pairs (x, y) of D_R windows of different
  styles, ``transfer(content=x, style=y)`` is classified: how often the style classifier says y's
  style, how often x's, and how often the content classifier still says x's content, next to the two
  trivial baselines (returning x unchanged; returning y);
- diversity (the paper's Fig. 4a, made precise): for each content window, 20 outputs with style sources
  drawn at random from D_R; the standard deviation over the 20 of the root-relative joint coordinates
  (m, in the content's canonical frame), averaged over joints, coordinates and frames, then over
  contents;
- foot skating, penetration and floating (:mod:`hsn_sim.metrics`, on the sole points) and jerk of the outputs
  next to those of the real D_R windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from hsn_sim.data.dataset import Dataset, Window
from hsn_sim.generator.features import N_FEATURES, window_features
from hsn_sim.generator.style import WINDOW, StyleModel
from hsn_sim.metrics import foot_skating, ground_metrics, jerk
from hsn_sim.motion import Motion
from hsn_sim.progress import progress


def full_windows(ds: Dataset, split: str, group_prefix: str = "", stride: int = WINDOW) -> list[Window]:
    return [
        w
        for w in ds.windows(split, length=WINDOW, stride=stride)
        if w.length == WINDOW and ds.clips[w.clip].group.startswith(group_prefix)
    ]


def _check_styles(ds: Dataset, windows: list[Window], group: str) -> None:
    """Refuse data whose windows cannot make pairs of two styles (the pair draws would never end)."""
    styles = {ds.clips[w.clip].style for w in windows} - {None}
    if len(styles) < 2:
        raise ValueError(
            f"the held-out {WINDOW}-frame windows of group {group!r} carry {len(styles)} style label(s) "
            f"({', '.join(sorted(styles)) or 'none'}); style evaluation needs two or more. Import the "
            "Bandai-Namco data with its cfg/*_label.txt name lists so that its clips carry styles"
        )


def root_relative(positions: np.ndarray) -> np.ndarray:
    return positions - positions[:, :1]


def reconstruction_error(model: StyleModel, ds: Dataset, windows: list[Window]) -> float:
    """Mean per-joint position error (m), root-relative, of reconstruct() over the windows."""
    errors = []
    for w in progress(windows, desc="reconstruction", unit=" windows", leave=False):
        motion = ds.window_motion(w)
        out = model.reconstruct(motion)
        errors.append(np.linalg.norm(root_relative(out.positions) - root_relative(motion.positions), axis=-1).mean())
    return float(np.mean(errors))


class WindowClassifier(nn.Module):
    """Labels of 120-frame windows from their features: three Conv1d layers, mean over time, linear."""

    def __init__(self, classes: list[str], mean: np.ndarray, std: np.ndarray, width: int = 64):
        super().__init__()
        self.classes = list(classes)
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))
        self.body = nn.Sequential(
            nn.Conv1d(N_FEATURES, width, 5, padding=2),
            nn.LeakyReLU(0.2),
            nn.Conv1d(width, width, 5, padding=2, stride=2),
            nn.LeakyReLU(0.2),
            nn.Conv1d(width, width, 5, padding=2, stride=2),
            nn.LeakyReLU(0.2),
        )
        self.head = nn.Linear(width, len(classes))

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.head(self._pooled(feats))

    def _pooled(self, feats: torch.Tensor) -> torch.Tensor:
        return self.body(((feats - self.mean) / self.std).transpose(1, 2)).mean(-1)

    @torch.no_grad()
    def embed(self, feats: np.ndarray) -> np.ndarray:
        """(N, width) the features the classifier's head reads: a motion encoder trained on real labels."""
        self.eval()
        return self._pooled(torch.as_tensor(feats, dtype=torch.float32)).numpy()

    @torch.no_grad()
    def predict(self, feats: np.ndarray) -> np.ndarray:
        self.eval()
        return self.forward(torch.as_tensor(feats, dtype=torch.float32)).argmax(-1).numpy()

    @classmethod
    def fit(cls, feats: np.ndarray, labels: list[str], epochs: int = 15, seed: int = 0) -> WindowClassifier:
        torch.manual_seed(seed)
        classes = sorted(set(labels))
        y = torch.as_tensor([classes.index(v) for v in labels])
        flat = feats.reshape(-1, N_FEATURES)
        net = cls(classes, flat.mean(0), flat.std(0) + 1e-4)
        x = torch.as_tensor(feats, dtype=torch.float32)
        optimizer = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)
        generator = torch.Generator().manual_seed(seed)
        for _ in range(epochs):
            net.train()
            order = torch.randperm(len(x), generator=generator)
            for s in range(0, len(x), 64):
                idx = order[s : s + 64]
                loss = nn.functional.cross_entropy(net(x[idx]), y[idx])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        return net


def _labelled(ds: Dataset, windows: list[Window], key: str) -> tuple[np.ndarray, list[str]]:
    feats = np.stack([window_features(ds.window_motion(w)) for w in windows]).astype(np.float32)
    return feats, [getattr(ds.clips[w.clip], key) for w in windows]


def diversity(
    model: StyleModel, ds: Dataset, windows: list[Window], contents: int, samples: int, rng: np.random.Generator
) -> float:
    """Mean over ``contents`` random content windows of the std over ``samples`` outputs (random style
    windows) of root-relative joint coordinates (m), averaged over joints, coordinates and frames."""
    return float(np.mean(diversity_per_content(model, ds, windows, contents, samples, rng)))


def diversity_per_content(
    model, ds: Dataset, windows: list[Window], contents: int, samples: int, rng: np.random.Generator
) -> np.ndarray:
    """The spreads that :func:`diversity` averages, one per content window, in draw order: two models
    given generators in the same state get the same content and style windows, so their spreads pair."""
    spreads = []
    picks = rng.choice(len(windows), min(contents, len(windows)), replace=False)
    for c in progress(picks, desc=f"diversity ({samples} styles each)", unit=" contents", leave=False):
        x = ds.window_motion(windows[c])
        styles = rng.choice(len(windows), samples, replace=False)
        outs = np.stack([root_relative(model.transfer(x, ds.window_motion(windows[s])).positions) for s in styles])
        spreads.append(outs.std(axis=0).mean())
    return np.array(spreads)


def variance_within_labels(outputs: np.ndarray, labels: list) -> tuple[float, float]:
    """(total, within-label) variance of outputs (S, ...) made from S style sources with these labels: the
    variance over the S of every coordinate, averaged over coordinates; within-label is the mean over
    labels of that label's variance weighted by its count. Their ratio is how much of the spread depends
    on the exemplar beyond its label (a model that maps every source of a label to one output: 0)."""
    labels = np.asarray(labels)
    if len(outputs) != len(labels) or len(labels) < 2:
        raise ValueError(
            f"variance_within_labels: {len(outputs)} outputs and {len(labels)} labels; give two or more, one label each"
        )
    within = sum(outputs[labels == v].var(0).mean() * np.sum(labels == v) for v in set(labels.tolist())) / len(labels)
    return float(outputs.var(0).mean()), float(within)


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """||mu_a - mu_b||^2 + Tr(S_a + S_b - 2 (S_a S_b)^(1/2)) of two feature sets (N, D)."""
    mu_a, mu_b = a.mean(0), b.mean(0)
    s_a, s_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    w, v = np.linalg.eigh(s_a)
    root_a = (v * np.sqrt(np.clip(w, 0, None))) @ v.T
    cross = np.linalg.eigvalsh(root_a @ s_b @ root_a)
    return float(np.sum((mu_a - mu_b) ** 2) + np.trace(s_a) + np.trace(s_b) - 2 * np.sum(np.sqrt(np.clip(cross, 0, None))))


def feasibility_of(motions: list[Motion]) -> dict:
    """Means over the motions of foot skating, penetration, floating and jerk (:mod:`hsn_sim.metrics`)."""
    rows = [
        {**foot_skating(m.foot_positions, m.fps), **ground_metrics(m.foot_positions), "jerk": jerk(m.positions, m.fps)}
        for m in motions
    ]
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


@dataclass
class StyleEvaluation:
    report: dict
    classifiers: dict  # name -> WindowClassifier


def evaluate_style(
    model: StyleModel,
    ds: Dataset,
    labelled_group: str = "bandai-namco-2",
    pairs: int = 300,
    diversity_contents: int = 30,
    samples: int = 20,
    seed: int = 0,
    classifiers: dict | None = None,
) -> StyleEvaluation:
    """Every number of the module docstring, as a JSON-ready dict."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    _check_styles(ds, full_windows(ds, "held_out", labelled_group), labelled_group)
    held_out = full_windows(ds, "held_out")
    report: dict = {"held_out_windows": len(held_out)}
    report["reconstruction_mpjpe_mm"] = 1000 * reconstruction_error(model, ds, held_out)

    train_w = full_windows(ds, "train", labelled_group, stride=30)
    test_w = full_windows(ds, "held_out", labelled_group)
    if classifiers is None:
        classifiers = {}
        for key in ("style", "content"):
            feats, labels = _labelled(ds, train_w, key)
            classifiers[key] = WindowClassifier.fit(feats, labels, seed=seed)
    test_feats = np.stack([window_features(ds.window_motion(w)) for w in test_w]).astype(np.float32)
    for key, clf in classifiers.items():
        truth = [getattr(ds.clips[w.clip], key) for w in test_w]
        pred = [clf.classes[i] for i in clf.predict(test_feats)]
        report[f"{key}_classifier_accuracy_real_held_out"] = float(np.mean([p == t for p, t in zip(pred, truth, strict=True)]))
    report["labelled_group"] = labelled_group
    report["classes"] = {k: c.classes for k, c in classifiers.items()}

    # style transfer between held-out windows of different styles
    chosen = []
    while len(chosen) < pairs:  # ends: _check_styles found two styles among these windows
        a, b = rng.integers(0, len(test_w), 2)
        if ds.clips[test_w[a].clip].style != ds.clips[test_w[b].clip].style:
            chosen.append((int(a), int(b)))
    outputs, x_feats, y_feats = [], [], []
    for a, b in progress(chosen, desc="style transfer", unit=" pairs", leave=False):
        x, y = ds.window_motion(test_w[a]), ds.window_motion(test_w[b])
        outputs.append(model.transfer(x, y))
        x_feats.append(test_feats[a])
        y_feats.append(test_feats[b])
    out_feats = np.stack([window_features(m) for m in outputs]).astype(np.float32)
    label = {k: [getattr(ds.clips[test_w[i].clip], k) for i in range(len(test_w))] for k in ("style", "content")}
    style_clf, content_clf = classifiers["style"], classifiers["content"]
    transfer = {}
    for name, feats in (("transfer", out_feats), ("baseline_x_unchanged", np.stack(x_feats)), ("baseline_y", np.stack(y_feats))):
        s_pred = [style_clf.classes[i] for i in style_clf.predict(feats)]
        c_pred = [content_clf.classes[i] for i in content_clf.predict(feats)]
        transfer[name] = {
            "style_of_y": float(np.mean([p == label["style"][b] for p, (_, b) in zip(s_pred, chosen, strict=True)])),
            "style_of_x": float(np.mean([p == label["style"][a] for p, (a, _) in zip(s_pred, chosen, strict=True)])),
            "content_of_x": float(np.mean([p == label["content"][a] for p, (a, _) in zip(c_pred, chosen, strict=True)])),
        }
    report["transfer_pairs"] = len(chosen)
    report["transfer_rates"] = transfer

    report["diversity_m"] = diversity(model, ds, held_out, diversity_contents, samples, rng)
    report["diversity_samples"] = samples
    report["diversity_contents"] = min(diversity_contents, len(held_out))

    report["feasibility_outputs"] = feasibility_of(outputs)
    report["feasibility_real_held_out"] = feasibility_of([ds.window_motion(test_w[a]) for a, _ in chosen])
    report["model"] = model.meta
    return StyleEvaluation(report, classifiers)


def style_feature_plot(models: dict[str, StyleModel], ds: Dataset, out: str, seed: int = 0) -> str:
    """The paper's Fig. 4b: one style-feature dimension over a clip for the style source and for the
    outputs of each model (e.g. with and without L_trn), all read by the first model's style encoder."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    test_w = full_windows(ds, "held_out", "bandai-namco-2")
    _check_styles(ds, test_w, "bandai-namco-2")
    while True:  # ends: two styles are there
        a, b = rng.integers(0, len(test_w), 2)
        if ds.clips[test_w[a].clip].style != ds.clips[test_w[b].clip].style:
            break
    content, style = ds.window_motion(test_w[a]), ds.window_motion(test_w[b])
    reader = next(iter(models.values()))
    source = reader.style_features(style)
    dim = int(np.argmax(source.std(0) + np.abs(source.mean(0))))
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(source[:, dim], label=f"style source ({ds.clips[test_w[b].clip].style})", color="black")
    for name, model in models.items():
        ax.plot(reader.style_features(model.transfer(content, style))[:, dim], label=f"output, {name}")
    ax.set_xlabel("frame (30 fps)")
    ax.set_ylabel(f"style feature {dim}")
    name = lambda w: f"{ds.clips[w.clip].id.rsplit('/', 1)[-1]} @{w.start}"  # noqa: E731
    ax.set_title(f"content {name(test_w[a])}, style {name(test_w[b])}", fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
