"""All benchmarks in one run: a table of figures and one JSON, each benchmark in its own process
(its peak resident memory measured by the operating system).

- import: BVH archive import (MB/s, frames/s) beside reading the archive alone;
- IK: retargeting frames/s (the first --ik-clips clips of the cache), joint residuals;
- generation: planning 10 segments and generating 4 segments (about 20 s of motion), against the
  controller's 100 ms planning budget and real time;
- env: raw mj_step, Track-v0 and the batched Track-v1 env with random actions, and PPO env steps/s on
  Track-v1's batched env beside Track-v0 (DummyVecEnv x 2) and gymnasium's Humanoid-v5 with the same
  network, all in one process one after the other (scripts/bench_env.py);
- learner: PPO's update alone per env step, Track-v1's settings beside one change each (threads,
  minibatch, epochs, widths; scripts/bench_learner.py);
- controller: the real-time factor of the whole loop over a 60 s scenario.

This machine is noisy: read ratios, which are measured side by side. Another training process on the
machine halves some figures; the JSON records the load average at the start of the run and of each
benchmark. With --only, the named entries of an existing JSON are re-measured and the others kept.

Usage: python scripts/bench.py [--json docs/bench.json] [--ik-clips 300] [--only import,ik,...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def commands(args, out: Path) -> dict[str, list[str]]:
    py = [sys.executable]
    return {
        "import": py + [str(HERE / "bench_import.py"), "--json", str(out / "import.json")],
        "ik": py + [str(HERE / "bench_ik.py"), "--limit", str(args.ik_clips), "--json", str(out / "ik.json")],
        "generation": py + [str(HERE / "bench_generate.py"), "--json", str(out / "generation.json")],
        "env": py
        + [str(HERE / "bench_env.py"), "--json", str(out / "env.json")]
        + (["--library", args.library] if args.library else []),
        "learner": py + [str(HERE / "bench_learner.py"), "--json", str(out / "learner.json")],
        "controller": py + [str(HERE / "eval_controller.py"), "--benchmark", "--json", str(out / "controller.json")],
    }


def run(cmd: list[str]) -> tuple[int, float, float]:
    """Exit status, wall seconds and peak resident memory (MB) of one child process."""
    began = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode:
        sys.stderr.write(child.stderr.read())
    return child.returncode, time.perf_counter() - began, usage.ru_maxrss / 1024  # ru_maxrss is in kB on Linux


def summary(name: str, r: dict) -> list[tuple[str, str]]:
    if name == "import":
        rows = [("import MB/s", f"{r['mb_per_s']:.2f}"), ("import frames/s", f"{r['frames_per_s']:.0f}")]
        if r.get("import_over_decompress"):
            rows.append(("import time / archive read time", f"{r['import_over_decompress']:.1f}x"))
        return rows
    if name == "ik":
        return [
            ("IK frames/s (one core)", f"{r['frames_per_second']:.0f}"),
            ("IK speed / real time (30 fps)", f"{r['frames_per_second'] / 30:.0f}x"),
            ("IK residual mean (mm)", f"{1000 * r['residual_mean_m']:.2f}"),
        ]
    if name == "generation":
        return [
            ("plan 10 segments, median (ms)", f"{r['plan_10_segments_ms_median']:.1f}"),
            ("generate 4 segments, median (s)", f"{r['generate_4_segments_s_median']:.3f}"),
            ("generation speed / real time", f"{r['generated_motion_s_mean'] / r['generate_4_segments_s_median']:.0f}x"),
        ]
    if name == "env":
        b, p = r["batched_v1_random_actions"], r["ppo_track_v1_batched"]
        return [
            ("raw mj_step/s, hsn humanoid", f"{r['raw_mj_step_hsn_humanoid']:.0f}"),
            ("Track-v0 env steps/s (one env, random actions)", f"{r['env_steps_track_v0']:.0f}"),
            ("Track-v1 batched env steps/s (random actions)", f"{b['steps_per_s']:.0f}"),
            ("PPO steps/s: Track-v0, DummyVecEnv x 2", f"{r['ppo_steps_track_v0']:.0f}"),
            ("PPO steps/s: Humanoid-v5, DummyVecEnv x 2", f"{r['ppo_steps_humanoid_v5']:.0f}"),
            ("PPO steps/s: Track-v1, batched", f"{p['steps_per_s']:.0f}"),
            ("PPO Track-v1 batched / Track-v0", f"{r['ppo_ratio_v1_batched_over_v0']:.2f}x"),
            ("the same, Track-v0 with the same update threads", f"{r['ppo_ratio_v1_batched_over_v0_same_threads']:.2f}x"),
            (
                "Track-v1 PPO us/step: physics / env Python / learner",
                f"{p['physics_us_per_step']:.0f} / {p['env_python_us_per_step']:.0f} / {p['learner_us_per_step']:.0f}",
            ),
        ]
    if name == "learner":
        return [
            (
                f"PPO update us/step: {v['threads']} threads, minibatch {v['batch_size']}, {v['n_epochs']} epochs, "
                f"{'-'.join(map(str, v['net_arch']))}",
                f"{v['update_us_per_env_step']:.0f}",
            )
            for v in r["rows"]
        ]
    if name == "controller":
        t = r["totals"]
        return [
            ("controller real-time factor", f"{t['real_time_factor_mean']:.1f}x"),
            ("planning max (ms)", f"{t['planning_ms_max']:.0f}"),
        ]
    raise KeyError(name)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--json", default="docs/bench.json")
    parser.add_argument("--ik-clips", type=int, default=300)
    parser.add_argument("--library", help="motion library for the env benchmark (default: its own)")
    parser.add_argument(
        "--only",
        help="comma-separated: import, ik, generation, env, learner, controller (updates those entries of an existing JSON)",
    )
    args = parser.parse_args()
    figures: dict = {"load_average_at_start": os.getloadavg()[0], "cpus": os.cpu_count()}
    if args.only and Path(args.json).is_file():
        figures = {**json.loads(Path(args.json).read_text()), "cpus": os.cpu_count()}
    table: list[tuple[str, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name, cmd in commands(args, out).items():
            if args.only and name not in args.only.split(","):
                continue
            print(f"running {name} ...", flush=True)
            load = os.getloadavg()[0]
            code, seconds, peak = run(cmd)
            if code:
                raise SystemExit(f"benchmark {name} failed (exit status {code}): {' '.join(cmd)}")
            result = json.loads((out / f"{name}.json").read_text())
            figures[name] = {"figures": result, "wall_seconds": seconds, "peak_memory_mb": peak, "load_average_at_start": load}
            table += summary(name, result) + [(f"{name}: peak memory (MB)", f"{peak:.0f}")]
    width = max(len(k) for k, _ in table)
    for k, v in table:
        print(f"{k:<{width}}  {v}")
    Path(args.json).write_text(json.dumps(figures, indent=1))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
