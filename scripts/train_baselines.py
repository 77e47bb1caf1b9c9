"""Train the paper's baselines on the cache's training split (D_T).

DeepSyn and QuaterNet at 10/30/50/100 % of the training files (the paper's Fig. 4a), HP-GAN and
MT-VAE on the interpolator's transition clips. Models go to OUT/<name>[_<percent>]/model.pt; the
100 % ones are the artifacts shipped in policies/baselines. Wall times go to OUT/timing.json.

Usage: python scripts/train_baselines.py -o OUT [--only deepsyn,quaternet,hpgan,mtvae] [--fractions 0.1,0.3,0.5,1]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from hsn_sim.baselines.long_range import TransitionBaselineConfig, train_transition_baseline
from hsn_sim.baselines.short_range import BaselineTrainConfig, train_deepsyn, train_quaternet
from hsn_sim.data.dataset import Dataset
from hsn_sim.paths import cache_dir

SHORT = {"deepsyn": train_deepsyn, "quaternet": train_quaternet}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("-o", "--output", required=True)
    parser.add_argument("--only", default="deepsyn,quaternet,hpgan,mtvae")
    parser.add_argument("--fractions", default="0.1,0.3,0.5,1")
    parser.add_argument("--cache", default=str(cache_dir()))
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    ds = Dataset.load(args.cache)
    timing_path = out / "timing.json"
    timing = json.loads(timing_path.read_text()) if timing_path.is_file() else {}
    for name in args.only.split(","):
        for fraction in [float(f) for f in args.fractions.split(",")] if name in SHORT else [1.0]:
            tag = name if fraction == 1.0 else f"{name}_{round(100 * fraction)}"
            began = time.time()
            if name in SHORT:
                model = SHORT[name](BaselineTrainConfig(args.cache, fraction=fraction), ds, progress=print)
            else:
                model = train_transition_baseline(name, TransitionBaselineConfig(args.cache), ds, progress=print)
            (out / tag).mkdir(exist_ok=True)
            model.save(out / tag / "model.pt")
            timing[tag] = time.time() - began
            timing_path.write_text(json.dumps(timing, indent=1))
            print(f"{tag}: {timing[tag]:.0f} s -> {out / tag / 'model.pt'}", flush=True)


if __name__ == "__main__":
    main()
