"""Benchmark: reference search and the full generator on one core.

- search: a 10-segment random plan (sub-goals and window queries) on a memory bank of about
  20,000 windows (every split of the cache, stride 5);
- generate: about 20 s of motion (4 segments, random style) with the pretrained models.

Usage: python scripts/bench_generate.py [--cache DIR] [--style-model F] [--interp-model F] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from hsn_sim.data.dataset import Dataset
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.generator.interp import InterpModel, default_interp_model
from hsn_sim.generator.search import MemoryBank, random_goals
from hsn_sim.generator.style import StyleModel, default_style_model
from hsn_sim.paths import cache_dir


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cache", default=str(cache_dir()))
    parser.add_argument("--style-model")
    parser.add_argument("--interp-model")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    ds = Dataset.load(args.cache)
    began = time.perf_counter()
    big = MemoryBank.from_dataset(ds, split=None, stride=5)
    build = time.perf_counter() - began
    rng = np.random.default_rng(0)
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        goals = random_goals(np.zeros(2), 0.0, 10, big, rng)
        for g in np.linalg.norm(np.diff(np.vstack([np.zeros(2), goals]), axis=0), axis=1):
            big.place(big.query(float(g), rng), np.zeros(2), 0.0, float(g))
        times.append(time.perf_counter() - t)
    interp = InterpModel.load(args.interp_model) if args.interp_model else default_interp_model()
    style = StyleModel.load(args.style_model) if args.style_model else default_style_model()
    generator = HierarchicalGenerator(MemoryBank.from_dataset(ds, "train"), interp, style)
    generator.generate(segments=4, style="random", seed=0)  # warm up
    gen_times, seconds = [], []
    for seed in range(args.repeats):
        t = time.perf_counter()
        m = generator.generate(segments=4, style="random", seed=seed)
        gen_times.append(time.perf_counter() - t)
        seconds.append(m.duration)
    figures = {
        "bank_windows": len(big),
        "bank_build_s": build,
        "plan_10_segments_ms_median": 1000 * float(np.median(times)),
        "plan_10_segments_ms_max": 1000 * float(np.max(times)),
        "generate_4_segments_s_median": float(np.median(gen_times)),
        "generate_4_segments_s_max": float(np.max(gen_times)),
        "generated_motion_s_mean": float(np.mean(seconds)),
        "threads": torch.get_num_threads(),
    }
    for k, v in figures.items():
        print(f"{k:32s} {v:.4g}" if isinstance(v, float) else f"{k:32s} {v}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=1)


if __name__ == "__main__":
    main()
