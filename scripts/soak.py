"""A long headless controller run with goals that keep coming, sampling resident memory every simulated minute.

    python scripts/soak.py --duration 3600 --json soak.json

Runs what ``hsn-sim demo --headless --random-goals --reset-on-fall`` runs (falls rewound, a fall kept is
reset onto the reference) and reports the RSS series, its growth after minute 5 and what the log keeps
by design over the same span (296 bytes a step, see :mod:`hsn_sim.controller.log`).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
from pathlib import Path

import numpy as np

from hsn_sim.controller import Controller, ControllerConfig, RandomGoals
from hsn_sim.controller.setup import CONTROLLER_POLICY, controller_generator
from hsn_sim.envs.track import CONTROL_HZ
from hsn_sim.paths import cache_dir, policies_dir
from hsn_sim.rl.policy import TrackerPolicy

LOG_BYTES_PER_STEP = 35 * 8 + 8 + 8  # qpos, reference frame, body error


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> int:
    import torch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", help="dataset cache (default: $HSN_SIM_CACHE)")
    parser.add_argument("--json", help="write the report here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    generator = controller_generator(Path(args.cache) if args.cache else cache_dir())
    policy = TrackerPolicy.load(policies_dir() / CONTROLLER_POLICY)
    controller = Controller(
        generator,
        policy,
        seed=args.seed,
        duration=args.duration,
        goal_feed=RandomGoals(args.seed),
        config=ControllerConfig(reset_on_fall=True),
    )
    series = []  # (simulated minute, RSS MB, log MB)

    def sample(c: Controller) -> None:
        n = len(c.log.qpos)
        if n % (60 * CONTROL_HZ) == 0 and n // (60 * CONTROL_HZ) > len(series) - 1:
            series.append((n // (60 * CONTROL_HZ), rss_mb(), n * LOG_BYTES_PER_STEP / 2**20))
            print(f"minute {series[-1][0]}: RSS {series[-1][1]:.1f} MB, log {series[-1][2]:.1f} MB", file=sys.stderr, flush=True)

    series.append((0, rss_mb(), 0.0))
    summary = controller.run(args.duration, stop_when_done=False, on_step=sample)
    minutes = np.array([m for m, _, _ in series])
    rss = np.array([r for _, r, _ in series])
    log = np.array([g for _, _, g in series])
    after = minutes >= 5
    growth = float(rss[after][-1] - rss[after][0]) if after.sum() >= 2 else None
    by_design = float(log[after][-1] - log[after][0]) if after.sum() >= 2 else None
    report = {
        "simulated_seconds": summary["simulated_seconds"],
        "wall_seconds": summary["wall_seconds"],
        "real_time_factor": summary["real_time_factor"],
        "underruns": summary["underruns"],
        "falls_kept_and_reset": summary["falls"],
        "rewinds": summary["rewinds"],
        "goals": len(summary["goals"]),
        "goals_reached": sum(g["reached"] for g in summary["goals"]),
        "physics_errors": len(summary["physics_errors"]),
        "reference_buffer_frames": len(controller.clip),
        "rss_mb": {int(m): round(float(r), 1) for m, r in zip(minutes, rss, strict=True)},
        "rss_growth_after_minute_5_mb": growth,
        "log_growth_after_minute_5_mb": by_design,
        "growth_beyond_log_mb": growth - by_design if growth is not None else None,
    }
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
