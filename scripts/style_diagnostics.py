"""Why a style model transfers as much style as it does: the judges of `hsn-sim eval style` on
self-transfers, the styles the transfers are read as, and linear probes of the codes.

- self-transfer: ``transfer(x, x)`` for 150 pairs of held-out Bandai-Namco dataset-2 windows of
  different styles (drawn with --seed), read by the style and content classifiers of `eval style`
  (the same seed, so the same classifiers): can the model reproduce a style at all?
- transfer(x, y) for the same pairs: how often each style is named (a few names for all outputs
  means the transfers drift to average styles);
- linear probes (softmax regression on standardised codes, trained on D_T windows at stride 60,
  scored on D_R): the clip's mean style code and the content code (every 8th frame, route
  excluded) predicting the style and the content labels. A style code that predicts the content
  carries the action, a content code that predicts the style carries the style.
- exemplar dependence: for 8 held-out contents (drawn with --seed + 1), transfers in the styles of 40
  random labelled held-out windows; the share of the outputs' variance (root-relative joint
  coordinates) that lies within the style sources' style labels (0: one output per label).

Usage: python scripts/style_diagnostics.py MODEL.pt [MODEL.pt ...] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
import torch

from hsn_sim.data.dataset import Dataset
from hsn_sim.generator.evaluate_style import WindowClassifier, _labelled, full_windows, root_relative, variance_within_labels
from hsn_sim.generator.features import window_features
from hsn_sim.generator.style import StyleModel
from hsn_sim.paths import cache_dir

GROUP = "bandai-namco-2"


def probe_accuracy(train: np.ndarray, train_labels: list, test: np.ndarray, test_labels: list, steps: int = 500) -> float:
    """Softmax regression (Adam, 1e-2, weight decay 1e-3, full batch) on standardised features."""
    torch.manual_seed(0)
    classes = sorted(set(train_labels))
    target = torch.tensor([classes.index(v) for v in train_labels])
    a = torch.tensor(train, dtype=torch.float32)
    mu, sd = a.mean(0), a.std(0) + 1e-6
    linear = torch.nn.Linear(a.shape[1], len(classes))
    optimizer = torch.optim.Adam(linear.parameters(), 1e-2, weight_decay=1e-3)
    for _ in range(steps):
        loss = torch.nn.functional.cross_entropy(linear((a - mu) / sd), target)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        predicted = linear((torch.tensor(test, dtype=torch.float32) - mu) / sd).argmax(-1).numpy()
    return float(np.mean([classes[i] == v for i, v in zip(predicted, test_labels, strict=True)]))


@torch.no_grad()
def codes(model: StyleModel, ds: Dataset, windows) -> tuple[np.ndarray, np.ndarray]:
    """(mean style code, content code at every 8th frame flattened) of each window."""
    styles, contents = [], []
    for w in windows:
        x, _, _ = model._content_tensor(ds.window_motion(w))
        h_c, h_s = model.encode(x)
        styles.append(h_s[0].mean(0).numpy())
        contents.append(h_c[0, ::8, : model.net.config.content_channels].flatten().numpy())
    return np.array(styles), np.array(contents)


def exemplar_dependence(model: StyleModel, ds: Dataset, seed: int, contents: int = 8, sources: int = 40) -> tuple[float, float]:
    """(total, within-label) variance (m^2) of transfers of one content in the styles of random labelled
    held-out windows, averaged over contents."""
    windows = [w for w in full_windows(ds, "held_out") if ds.clips[w.clip].style is not None]
    rng = np.random.default_rng(seed)
    rows = []
    for c in rng.choice(len(windows), contents, replace=False):
        picks = rng.choice(len(windows), sources, replace=False)
        x = ds.window_motion(windows[c])
        outs = np.stack([root_relative(model.transfer(x, ds.window_motion(windows[s])).positions) for s in picks])
        rows.append(variance_within_labels(outs, [ds.clips[windows[s].clip].style for s in picks]))
    total, within = np.mean(rows, axis=0)
    return float(total), float(within)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("models", nargs="+")
    parser.add_argument("--pairs", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", default=str(cache_dir()))
    args = parser.parse_args()
    torch.set_num_threads(1)
    ds = Dataset.load(args.cache)
    train_w = full_windows(ds, "train", GROUP, stride=30)
    test_w = full_windows(ds, "held_out", GROUP)
    classifiers = {}
    for key in ("style", "content"):
        feats, labels = _labelled(ds, train_w, key)
        classifiers[key] = WindowClassifier.fit(feats, labels, seed=args.seed)
    label = lambda i, key: getattr(ds.clips[test_w[i].clip], key)  # noqa: E731
    rng = np.random.default_rng(args.seed)
    pairs = []
    while len(pairs) < args.pairs:
        a, b = (int(v) for v in rng.integers(0, len(test_w), 2))
        if label(a, "style") != label(b, "style"):
            pairs.append((a, b))
    probe_train, probe_test = full_windows(ds, "train", GROUP, stride=60), test_w
    for path in args.models:
        model = StyleModel.load(path)
        for name, style_of in (("self-transfer", lambda a, b: a), ("transfer", lambda a, b: b)):
            outs = [
                window_features(model.transfer(ds.window_motion(test_w[a]), ds.window_motion(test_w[style_of(a, b)])))
                for a, b in pairs
            ]
            feats = np.stack(outs).astype(np.float32)
            s_pred = [classifiers["style"].classes[i] for i in classifiers["style"].predict(feats)]
            c_pred = [classifiers["content"].classes[i] for i in classifiers["content"].predict(feats)]
            x_style = np.mean([p == label(a, "style") for p, (a, _) in zip(s_pred, pairs, strict=True)])
            y_style = np.mean([p == label(b, "style") for p, (_, b) in zip(s_pred, pairs, strict=True)])
            x_content = np.mean([p == label(a, "content") for p, (a, _) in zip(c_pred, pairs, strict=True)])
            print(
                f"{path} {name}: x's style {100 * x_style:.1f} %, y's style {100 * y_style:.1f} %, x's content {100 * x_content:.1f} %"
            )
            print(f"  styles named: {collections.Counter(s_pred).most_common()}")
        total, within = exemplar_dependence(model, ds, args.seed + 1)
        print(
            f"{path} output variance {1e4 * total:.2f} cm^2, within style labels {1e4 * within:.2f} ({100 * within / total:.0f} %)"
        )
        s_train, c_train = codes(model, ds, probe_train)
        s_test, c_test = codes(model, ds, probe_test)
        for key in ("style", "content"):
            y_train = [getattr(ds.clips[w.clip], key) for w in probe_train]
            y_test = [getattr(ds.clips[w.clip], key) for w in probe_test]
            for code, a, b in (("style code", s_train, s_test), ("content code", c_train, c_test)):
                print(f"{path} probe: {code} -> {key} label {100 * probe_accuracy(a, y_train, b, y_test):.1f} %")
    print(f"true styles of the style sources: {collections.Counter(label(b, 'style') for _, b in pairs).most_common()}")


if __name__ == "__main__":
    main()
