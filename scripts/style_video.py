"""Style transfers side by side: content x, style source y and transfer(x, y) on the humanoid, one
row of three panels per transfer, the transfers one after the other (docs/videos/style_transfers.mp4).

Pairs: held-out (D_R) 120-frame Bandai-Namco dataset-2 windows of different styles, drawn with
--seed; --contents keeps content windows of those actions (default: walking, so that the style
shows in a familiar action). Each motion is retargeted onto the humanoid (IK) and rendered from
the tracking camera; the panel titles name content and style labels.

Usage: python scripts/style_video.py [--model policies/style/model.pt] [--pairs 4] [-o docs/videos/style_transfers.mp4]
       [--frames-png DIR] (also writes the middle frame of each transfer as PNG)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from hsn_sim.data.dataset import Dataset
from hsn_sim.generator.evaluate_style import full_windows
from hsn_sim.generator.style import StyleModel
from hsn_sim.paths import cache_dir, policies_dir
from hsn_sim.sim.reference import ReferenceTrajectory
from hsn_sim.viz.render import OffscreenRenderer, VideoSettings

PANEL = VideoSettings(width=320, height=240, quality="fast")


def label(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    draw.rectangle([0, 0, frame.shape[1], 14], fill=(0, 0, 0))
    draw.text((4, 2), text, fill=(255, 255, 255))
    return np.asarray(image)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", default=str(policies_dir() / "style" / "model.pt"))
    parser.add_argument("--pairs", type=int, default=4)
    parser.add_argument("--contents", default="walk", help="comma-separated words of the content windows' actions")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", default=str(cache_dir()))
    parser.add_argument("-o", "--output", default="docs/videos/style_transfers.mp4")
    parser.add_argument("--frames-png", help="folder for the middle frame of each transfer (PNG)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    import imageio.v2 as imageio

    ds = Dataset.load(args.cache)
    model = StyleModel.load(args.model)
    windows = full_windows(ds, "held_out", "bandai-namco-2")
    clip = lambda w: ds.clips[w.clip]  # noqa: E731
    words = args.contents.split(",")
    contents = [i for i, w in enumerate(windows) if any(word in (clip(w).content or "") for word in words)]
    rng = np.random.default_rng(args.seed)
    pairs, used_styles = [], set()
    while len(pairs) < args.pairs:  # content and style of different styles; a new style source style each time while there are
        a, b = int(rng.choice(contents)), int(rng.integers(len(windows)))
        sa, sb = clip(windows[a]).style, clip(windows[b]).style
        if sa != sb and (sb not in used_styles or len(used_styles) >= 6):
            pairs.append((a, b))
            used_styles.add(sb)
    renderer = OffscreenRenderer(PANEL)
    short = lambda s: (s or "?").replace("dataset-2_", "")  # noqa: E731
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with imageio.get_writer(out, fps=30, codec="libx264", quality=7, macro_block_size=16) as writer:
            for k, (a, b) in enumerate(pairs):
                x, y = ds.window_motion(windows[a]), ds.window_motion(windows[b])
                motions = [x.canonicalized(0), y.canonicalized(0), model.transfer(x, y).canonicalized(0)]
                titles = [
                    f"content: {short(clip(windows[a]).content)}, {short(clip(windows[a]).style)}",
                    f"style: {short(clip(windows[b]).content)}, {short(clip(windows[b]).style)}",
                    f"output: {short(clip(windows[a]).content)} as {short(clip(windows[b]).style)}",
                ]
                refs = [ReferenceTrajectory.from_motion(m) for m in motions]
                for t in range(min(len(r) for r in refs)):
                    row = np.concatenate(
                        [label(renderer.frame(r.qpos[t]), title) for r, title in zip(refs, titles, strict=True)], 1
                    )
                    writer.append_data(row)
                    if args.frames_png and t == 60:
                        Path(args.frames_png).mkdir(parents=True, exist_ok=True)
                        imageio.imwrite(Path(args.frames_png) / f"transfer_{k + 1}.png", row)
                print(f"transfer {k + 1}: {' | '.join(titles)}", flush=True)
    finally:
        renderer.close()
    print(out)


if __name__ == "__main__":
    main()
