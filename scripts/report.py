"""The paper's evaluation on our data, against its baselines, as one report: docs/report.md (+ .json, plots).

Models: ours (policies/style, policies/interp), the baselines of scripts/train_baselines.py
(DeepSyn, QuaterNet, HP-GAN, MT-VAE, default policies/baselines) and linear / per-bone slerp
interpolation. Short-range experiments run on held-out (D_R) windows of 120 frames, transitions on
held-out gaps of 40 frames; every random choice is seeded (--seed, default 0).

- Fig. 4a: diversity (std over outputs for one content and random style windows, of root-relative
  joint coordinates, m) at 10/30/50/100 % of the training files, for each short-range model;
- Table 1: reality classifiers: one per model, trained with real D_T windows as positives and that
  model's outputs from D_T pairs as negatives; the cross matrix gives the share of each model's
  outputs on D_R pairs that each classifier calls real;
- the FVD-inspired score: Frechet distance between real D_R windows and each model's outputs, in the
  feature space of a motion encoder trained on real D_T windows (the content classifier's pooled
  features);
- Fig. 6a: transition error per frame for ours, HP-GAN, MT-VAE, linear and slerp;
- physical feasibility (foot skating, penetration, floating, jerk) of every model's output and of
  real data; and, from the evaluations already in docs/, Fig. 4b, Fig. 6b, full-sequence diversity
  and the imitation demonstration.

Usage: python scripts/report.py [--baselines DIR] [--style-model FILE] [--style-fractions DIR] [--pairs 200] [--out docs]
(--style-fractions: a folder with style_10/, style_30/, style_50/ model.pt of ours for Fig. 4a; a
baseline's fraction model that is not found keeps the figure of the earlier report.json, so that
the baselines need not be retrained when only ours changes; --only fig4a and --no-fig4a run Fig. 4a
alone or the short range without it.)
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from hsn_sim.baselines.long_range import TransitionBaseline
from hsn_sim.baselines.short_range import DeepSyn, QuaterNet
from hsn_sim.data.dataset import Dataset
from hsn_sim.generator.evaluate_interp import linear_transition, per_frame_error, plot_transition_errors, slerp_transition
from hsn_sim.generator.evaluate_style import (
    WindowClassifier,
    _labelled,
    diversity_per_content,
    feasibility_of,
    frechet_distance,
    full_windows,
)
from hsn_sim.generator.features import window_features
from hsn_sim.generator.interp import InterpModel, blend_seams
from hsn_sim.generator.style import StyleModel
from hsn_sim.generator.train_interp import generate, transition_clips
from hsn_sim.metrics import bone_length_error
from hsn_sim.motion import FPS, Motion
from hsn_sim.paths import cache_dir, policies_dir

SHORT_NAMES = {"ours": "ours (HSN style transfer)", "deepsyn": "DeepSyn", "quaternet": "QuaterNet"}
FRACTIONS = (10, 30, 50, 100)
WALL: dict[str, float] = {}


@contextmanager
def timed(name: str):
    began = time.time()
    yield
    WALL[name] = time.time() - began
    print(f"{name}: {WALL[name]:.0f} s", flush=True)


def pairs_of(ds: Dataset, windows, count: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """Content/style window pairs from different clips."""
    out = []
    while len(out) < count:
        a, b = (int(v) for v in rng.integers(0, len(windows), 2))
        if windows[a].clip != windows[b].clip:
            out.append((a, b))
    return out


def outputs_of(model, ds: Dataset, windows, pairs) -> list[Motion]:
    return [model.transfer(ds.window_motion(windows[a]), ds.window_motion(windows[b]), seed=k) for k, (a, b) in enumerate(pairs)]


def features_of(motions: list[Motion]) -> np.ndarray:
    return np.stack([window_features(m) for m in motions]).astype(np.float32)


def short_range(args, ds: Dataset, report: dict, fig4a_part: bool = True, tables: bool = True) -> None:
    rng = np.random.default_rng(args.seed)
    b = Path(args.baselines)
    models = {
        "ours": StyleModel.load(args.style_model or policies_dir() / "style" / "model.pt"),
        "deepsyn": DeepSyn.load(b / "deepsyn" / "model.pt"),
        "quaternet": QuaterNet.load(b / "quaternet" / "model.pt"),
    }
    held_out, train_w = full_windows(ds, "held_out"), full_windows(ds, "train", stride=30)

    if fig4a_part:
        fig4a_diversity(args, ds, report, models, held_out)
    if tables:
        short_tables(args, ds, report, models, held_out, train_w, rng)


def fig4a_diversity(args, ds: Dataset, report: dict, models: dict, held_out) -> None:
    b = Path(args.baselines)
    with timed("fig4a diversity"):
        loaders = {"ours": StyleModel.load, "deepsyn": DeepSyn.load, "quaternet": QuaterNet.load}
        fig4a: dict = {name: {} for name in models}
        at_full: dict[str, np.ndarray] = {}
        for name, load in loaders.items():
            for pct in FRACTIONS:
                if pct == 100:
                    model = models[name]
                else:
                    folder = (
                        (Path(args.style_fractions) / f"style_{pct}")
                        if name == "ours" and args.style_fractions
                        else b / f"{name}_{pct}"
                    )
                    if not (folder / "model.pt").is_file():  # a baseline not here: the earlier report's figure stands
                        earlier = report.get("fig4a_diversity_m", {}).get(name, {}).get(str(pct))
                        if earlier is not None and name != "ours":
                            fig4a[name][pct] = earlier
                        continue
                    model = load(folder / "model.pt")
                spreads = diversity_per_content(
                    model, ds, held_out, args.diversity_contents, args.diversity_samples, np.random.default_rng(args.seed)
                )
                fig4a[name][pct] = float(spreads.mean())
                if pct == 100:
                    at_full[name] = spreads
        report["fig4a_diversity_m"] = fig4a
        report["fig4a_at_100"] = paired_spreads(at_full)
        plot_fig4a(fig4a, Path(args.out) / "images" / "report_fig4a_diversity.png")


def paired_spreads(spreads: dict[str, np.ndarray]) -> dict:
    """Each model's diversity at 100 % with its standard error over the content windows, and ours minus
    each baseline paired per content (the models saw the same content and style windows): the protocol's
    own noise, so that a difference can be read against it."""

    def se(x: np.ndarray) -> float:
        return float(x.std(ddof=1) / np.sqrt(len(x)))

    out: dict = {"contents": len(spreads["ours"])}
    for name, s in spreads.items():
        out[name] = {"mean_m": float(s.mean()), "se_m": se(s)}
        if name != "ours":
            d = spreads["ours"] - s
            out[name].update(ours_minus_m=float(d.mean()), ours_minus_se_m=se(d), ours_higher_share=float(np.mean(d > 0)))
    return out


def short_tables(args, ds: Dataset, report: dict, models: dict, held_out, train_w, rng: np.random.Generator) -> None:
    with timed("short-range outputs"):
        train_pairs, test_pairs = pairs_of(ds, train_w, args.pairs, rng), pairs_of(ds, held_out, args.pairs, rng)
        train_out = {n: outputs_of(m, ds, train_w, train_pairs) for n, m in models.items()}
        test_out = {n: outputs_of(m, ds, held_out, test_pairs) for n, m in models.items()}

    with timed("table1 reality classifiers"):
        real_train = features_of([ds.window_motion(train_w[i]) for i in rng.choice(len(train_w), args.pairs, replace=False)])
        classifiers = {
            n: WindowClassifier.fit(
                np.concatenate([real_train, features_of(o)]), ["real"] * len(real_train) + ["generated"] * len(o), seed=args.seed
            )
            for n, o in train_out.items()
        }
        real_test = features_of([ds.window_motion(w) for w in held_out])
        table: dict = {}
        for row, clf in classifiers.items():
            real_index = clf.classes.index("real")
            table[row] = {col: float(np.mean(clf.predict(features_of(o)) == real_index)) for col, o in test_out.items()}
            table[row]["real D_R windows"] = float(np.mean(clf.predict(real_test) == real_index))
        report["table1_passes_as_real"] = table

    with timed("fvd-like score"):
        feats, labels = _labelled(ds, full_windows(ds, "train", "bandai-namco-2", stride=30), "content")
        encoder = WindowClassifier.fit(feats, labels, seed=args.seed)
        real = encoder.embed(real_test)
        report["fvd_like"] = {n: frechet_distance(real, encoder.embed(features_of(o))) for n, o in test_out.items()}
        half = len(real) // 2
        order = np.random.default_rng(args.seed).permutation(len(real))
        report["fvd_like"]["real D_R half vs half"] = frechet_distance(real[order[:half]], real[order[half:]])

    with timed("short-range feasibility"):
        report["feasibility_short_range"] = {n: feasibility_of(o) for n, o in test_out.items()}
        report["feasibility_short_range"]["real D_R windows"] = feasibility_of(
            [ds.window_motion(held_out[a]) for a, _ in test_pairs]
        )
    report["short_range_pairs"] = args.pairs


def long_range(args, ds: Dataset, report: dict) -> None:
    b = Path(args.baselines)
    ours = InterpModel.load(policies_dir() / "interp" / "model.pt")
    with timed("fig6a transitions"):
        clips_np, _, _ = transition_clips(
            ds, "held_out", ours.frames, stride=ours.frames, max_clips=args.transitions, seed=args.seed
        )
        clips = torch.as_tensor(clips_np)
        n = ours.frames
        with torch.no_grad():
            out, _ = generate(ours.net, clips)
            predictions = {
                "ours (HSN interpolator)": blend_seams(
                    clips[:, 1], clips[:, n], clips[:, 1] - clips[:, 0], clips[:, n + 1] - clips[:, n], out["fused"]
                ),
                "HP-GAN": TransitionBaseline.load(b / "hpgan" / "model.pt", "hpgan").predict(clips),
                "MT-VAE": TransitionBaseline.load(b / "mtvae" / "model.pt", "mtvae").predict(clips),
                "linear": linear_transition(clips),
                "slerp": slerp_transition(clips),
            }
        errors = {k: per_frame_error(v, clips) for k, v in predictions.items()}
        report["fig6a"] = {
            "transitions": len(clips),
            "frames": n,
            "mean_error_mm": {k: 1000 * float(v.mean()) for k, v in errors.items()},
            "per_frame_error_mm": {k: (1000 * v).round(2).tolist() for k, v in errors.items()},
            "max_bone_length_error_mm": {
                k: 1000 * bone_length_error(v.double().numpy().reshape(-1, 21, 3)) for k, v in predictions.items()
            },
        }
        plot_transition_errors(report["fig6a"], str(Path(args.out) / "images" / "report_fig6a_transitions.png"))
    with timed("transition feasibility"):
        rows = {}
        for k, inner in list(predictions.items()) + [("real D_R gaps", clips[:, 2:n])]:
            seqs = torch.cat([clips[:, :2], inner, clips[:, n:]], 1).double().numpy()
            rows[k] = feasibility_of([Motion(s, FPS) for s in seqs])
        report["feasibility_transitions"] = rows


def plot_fig4a(fig4a: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for name, values in fig4a.items():
        pcts = sorted(values)
        ax.plot(pcts, [values[p] for p in pcts], marker="o", label=SHORT_NAMES[name])
    ax.set_xlabel("training files used (%)")
    ax.set_ylabel("diversity: std of joint coordinates (m)")
    ax.set_xticks(FRACTIONS)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--baselines", default=str(policies_dir() / "baselines"))
    parser.add_argument("--style-model", help="ours at 100 % of D_T (default: policies/style/model.pt)")
    parser.add_argument("--style-fractions", help="folder with style_10/, style_30/, style_50/ model.pt (ours at fractions)")
    parser.add_argument("--pairs", type=int, default=200, help="content/style pairs per split for the short-range tables")
    parser.add_argument("--diversity-contents", type=int, default=20)
    parser.add_argument("--diversity-samples", type=int, default=10)
    parser.add_argument("--transitions", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", default=str(cache_dir()))
    parser.add_argument("--out", default="docs")
    parser.add_argument("--only", choices=["short", "long", "fig4a"], help="fig4a: only Fig. 4a of the short range")
    parser.add_argument("--no-fig4a", action="store_true", help="the short range without Fig. 4a")
    args = parser.parse_args()
    torch.set_num_threads(1)
    ds = Dataset.load(args.cache)
    out = Path(args.out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    path = out / "report.json"
    report = json.loads(path.read_text()) if path.is_file() else {}
    if args.only != "long":
        short_range(args, ds, report, fig4a_part=not args.no_fig4a, tables=args.only != "fig4a")
    if args.only is None:
        long_range(args, ds, report)
    report["wall_seconds"] = {**report.get("wall_seconds", {}), **WALL}
    # folders by name only: where they lie is the machine's, not the report's
    settings = {
        k: Path(v).name if isinstance(v, str) and Path(v).is_absolute() else v
        for k, v in vars(args).items()
        if k not in ("only", "no_fig4a")
    }
    parts = {None: ("short", "fig4a", "long"), "short": ("short",) if args.no_fig4a else ("short", "fig4a")}
    for part in parts.get(args.only, (args.only,)):
        report.setdefault("settings", {})[part] = settings
    path.write_text(json.dumps(report, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
