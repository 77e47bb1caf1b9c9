"""The controller over random scenarios, headless, on one core.

Scenario s (seeds 0-19 by default, :meth:`hsn_sim.controller.Controller.scenario`): 3-5 goals, each
2-6 m from the previous one, turning by at most 90 degrees, from the start's position and heading;
time limit twice the path length at 1 m/s plus 5 s. Success: every goal reached within 0.5 m and no
fall. Prints one line per scenario and the totals (success rate, falls, mean tracking error, real-time factor, planning latency, underruns).

Usage: python scripts/eval_controller.py [--policy DIR|zero] [--scenarios 20] [--first-seed 0] [--no-rewind] [--json out.json]
       python scripts/eval_controller.py --benchmark   (one 60 s scenario: the real-time factor)
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from hsn_sim.cli import CONTROLLER_POLICY, controller_generator
from hsn_sim.controller import Controller, ControllerConfig, ZeroPolicy
from hsn_sim.paths import cache_dir, policies_dir
from hsn_sim.rl.policy import TrackerPolicy


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--policy", help=f"tracker policy folder (default: policies/{CONTROLLER_POLICY}) or 'zero'")
    parser.add_argument("--scenarios", type=int, default=20)
    parser.add_argument(
        "--first-seed", type=int, default=0, help="seeds FIRST ... FIRST+SCENARIOS-1 (choose checkpoints on others than 0-19)"
    )
    parser.add_argument("--benchmark", action="store_true", help="one 60 s scenario for the real-time factor")
    parser.add_argument("--no-rewind", action="store_true", help="keep every fall (ControllerConfig.rewind_seconds = 0)")
    parser.add_argument("--cache", default=str(cache_dir()))
    parser.add_argument("--json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    generator = controller_generator(Path(args.cache))
    policy = ZeroPolicy() if args.policy == "zero" else TrackerPolicy.load(args.policy or policies_dir() / CONTROLLER_POLICY)
    config = ControllerConfig(rewind_seconds=0.0) if args.no_rewind else ControllerConfig()
    rows = []
    for seed in [0] if args.benchmark else range(args.first_seed, args.first_seed + args.scenarios):
        if args.benchmark:  # four goals 12 m around the start keep it walking for the whole 60 s, resetting falls
            start = Controller(generator, policy, seed=seed).positions[-1, 0, :2]
            goals = np.array([start + [12.0 * np.cos(a), 12.0 * np.sin(a)] for a in (0.0, 1.6, 3.2, 4.8)])
            c = Controller(generator, policy, goals=goals, seed=seed, duration=60.0, config=replace(config, reset_on_fall=True))
        else:
            c = Controller.scenario(generator, policy, seed, config=config)
        limit = c.duration
        s = c.run(limit, stop_when_done=not args.benchmark)
        s.pop("physics_errors")
        s["seed"], s["time_limit_s"] = seed, limit
        s["success"] = bool(s["all_goals_reached"] and s["falls"] == 0)
        rows.append(s)
        print(
            f"seed {seed:2d}: {sum(g['reached'] for g in s['goals'])}/{len(s['goals'])} goals, falls {s['falls']}, rewinds {s['rewinds']}, "
            f"error {s['mean_body_error_m'] or 0:.3f} m, rtf {s['real_time_factor']:.1f}, plan max {s['planning_ms']['max']:.0f} ms",
            flush=True,
        )
    totals = {
        "scenarios": len(rows),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "goals_reached": float(np.mean([g["reached"] for r in rows for g in r["goals"]])),
        "fall_rate": float(np.mean([r["falls"] > 0 for r in rows])),
        "rewinds": int(sum(r["rewinds"] for r in rows)),  # falls undone (the controller's ControllerConfig.rewind_*)
        "mean_body_error_m": float(np.mean([r["mean_body_error_m"] for r in rows if r["mean_body_error_m"] is not None])),
        "real_time_factor_mean": float(np.mean([r["real_time_factor"] for r in rows])),
        "planning_ms_max": float(np.max([r["planning_ms"]["max"] for r in rows])),
        "planning_ms_mean": float(np.mean([r["planning_ms"]["mean"] for r in rows])),
        "underruns": int(sum(r["underruns"] for r in rows)),
    }
    print(json.dumps(totals, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"totals": totals, "scenarios": rows}, f, indent=1)


if __name__ == "__main__":
    main()
