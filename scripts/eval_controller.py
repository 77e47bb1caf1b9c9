"""The controller over random scenarios, headless, on one core.

Scenario s (:meth:`hsn_sim.controller.Controller.scenario`): from standing, 3-5 goals, each 2-6 m from
the previous one, turning by at most 90 degrees; time limit twice the path length at 1 m/s plus 5 s.
Completed: every goal reached within 0.5 m and no fall before the last. With ``--hold S`` each run goes
on S seconds past its last goal, and a completed scenario whose character is still up then (pelvis
above 0.7 m, no fall) counts as standing. With ``--push`` a horizontal push on the pelvis comes every
2-4 s (``--push-force`` N for 0.2 s, a random direction; :mod:`hsn_sim.controller.pushes`); a push is
absorbed when no fall (rewound or kept) follows within 2 s. Prints one line per scenario and the
totals (completion, goals reached, falls, rewinds, standing, pushes absorbed, mean tracking error,
real-time factor, planning latency, underruns).

Usage: python scripts/eval_controller.py [--policy DIR|zero] [--seeds 0-19,100-579] [--style LABEL|random]
           [--no-rewind] [--hold 10] [--push] [--exclude-styles A,B] [--json out.json]
       python scripts/eval_controller.py --benchmark   (one 60 s scenario: the real-time factor)
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from hsn_sim.controller import Controller, ControllerConfig
from hsn_sim.controller.pushes import Pushes
from hsn_sim.controller.setup import (
    CONTROLLER_POLICY,
    controller_generator,
    controller_policy,
    excluded_styles_arg,
)
from hsn_sim.paths import cache_dir

STANDING_HEIGHT = 0.7  # m: a pelvis above this after the hold is a character still up


def seed_list(text: str) -> list[int]:
    """'0-19,100-579' -> [0, ..., 19, 100, ..., 579] (single seeds too: '7,9-11')."""
    seeds = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        low, _, high = part.partition("-")
        try:
            a, b = int(low), int(high or low)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--seeds {text!r}: give ranges such as 0-19,100-579") from None
        if b < a:
            raise argparse.ArgumentTypeError(f"--seeds {text!r}: the range {part} runs backwards")
        seeds += range(a, b + 1)
    return seeds


def reproducing_command(argv: list[str]) -> str:
    """The command line of this run without the options that name its output and its policy (which a
    report states apart), e.g. ``python scripts/eval_controller.py --seeds 0-19 --no-rewind``."""
    kept, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in ("--json", "--policy"):
            skip = True
        elif not a.startswith(("--json=", "--policy=")):
            kept.append(a)
    return shlex.join(["python", "scripts/eval_controller.py", *kept])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--policy", help=f"tracker policy folder (default: policies/{CONTROLLER_POLICY}) or 'zero'")
    parser.add_argument("--seeds", type=seed_list, help="scenario seeds, e.g. 0-19,100-579 (choose settings on others)")
    parser.add_argument("--scenarios", type=int, default=20, help="without --seeds: seeds FIRST ... FIRST+SCENARIOS-1")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--style", help="a style label of the bank or 'random' (loads the style model)")
    parser.add_argument("--style-model", help="style model file for --style (default: policies/style/model.pt)")
    parser.add_argument("--benchmark", action="store_true", help="one 60 s scenario for the real-time factor")
    parser.add_argument("--no-rewind", action="store_true", help="keep every fall (ControllerConfig.rewind_seconds = 0)")
    parser.add_argument("--hold", type=float, default=0.0, help="seconds simulated after the last goal, standing")
    parser.add_argument("--push", action="store_true", help="random pushes on the pelvis every 2-4 s")
    parser.add_argument("--push-force", type=float, default=150.0, help="N, held 0.2 s (default 150: 30 N s)")
    parser.add_argument(
        "--exclude-styles",
        type=excluded_styles_arg,
        default=(),
        help="style label prefixes left out of the bank, comma-separated (default: none, every style)",
    )
    parser.add_argument("--cache", default=str(cache_dir()))
    parser.add_argument("--json")
    args = parser.parse_args()
    if args.hold < 0:
        parser.error(f"--hold {args.hold}: give 0 or more seconds")
    if args.style not in (None, "random") and any(args.style.startswith(p) for p in args.exclude_styles):
        parser.error(f"style {args.style!r} is left out of the bank by --exclude-styles {','.join(args.exclude_styles)}")
    torch.set_num_threads(1)
    if args.style_model and not args.style:
        parser.error("--style-model is the model of --style: give --style LABEL or --style random too")
    style_model = None
    if args.style:
        from hsn_sim.generator.style import StyleModel, default_style_model

        style_model = StyleModel.load(args.style_model) if args.style_model else default_style_model()
    generator = controller_generator(Path(args.cache), style_model, args.exclude_styles)
    policy = controller_policy(args.policy)
    config = ControllerConfig(rewind_seconds=0.0) if args.no_rewind else ControllerConfig()
    seeds = [0] if args.benchmark else args.seeds or list(range(args.first_seed, args.first_seed + args.scenarios))
    rows = []
    for seed in seeds:
        if args.benchmark:  # four goals 12 m around the start keep it walking for the whole 60 s, resetting falls
            goals = np.array([[12.0 * np.cos(a), 12.0 * np.sin(a)] for a in (0.0, 1.6, 3.2, 4.8)])
            benchmark = replace(config, reset_on_fall=True)
            c = Controller(generator, policy, goals=goals, style=args.style, seed=seed, duration=60.0, config=benchmark)
        else:
            c = Controller.scenario(generator, policy, seed, style=args.style, config=config)
        limit = c.duration
        pushes = Pushes(seed, force=args.push_force, until=limit + args.hold) if args.push else None
        s = c.run(limit, stop_when_done=not args.benchmark, hold=args.hold, on_step=pushes)
        s.pop("physics_errors")
        s["seed"], s["time_limit_s"] = seed, limit
        # a fall kept after every goal was reached (in the hold) ends the run without undoing the completion
        s["success"] = bool(s["all_goals_reached"] and (s["falls"] == 0 or s["ended"] == "fall_kept"))
        s["standing"] = bool(s["success"] and s["ended"] == "all_goals_reached" and c.log.qpos[-1][2] > STANDING_HEIGHT)
        if pushes is not None:
            s["pushes"] = pushes.report(c)
        rows.append(s)
        extra = f", pushes absorbed {s['pushes']['absorbed']}/{s['pushes']['judged']}" if pushes is not None else ""
        extra += f", standing {s['standing']}" if args.hold else ""
        print(
            f"seed {seed:2d}: {sum(g['reached'] for g in s['goals'])}/{len(s['goals'])} goals, falls {s['falls']}, rewinds {s['rewinds']}, "
            f"error {s['mean_body_error_m'] or 0:.3f} m, rtf {s['real_time_factor']:.1f}, plan max {s['planning_ms']['max']:.0f} ms{extra}",
            flush=True,
        )
    completed = [r for r in rows if r["success"]]
    totals = {
        "scenarios": len(rows),
        "style": args.style,
        "excluded_styles": list(args.exclude_styles),
        "rewinding": not args.no_rewind,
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
    if args.hold:
        totals["hold_s"] = args.hold
        totals["standing_of_completed"] = float(np.mean([r["standing"] for r in completed])) if completed else None
    if args.push:
        totals["pushes"] = {
            **rows[0]["pushes"],
            **{k: sum(r["pushes"][k] for r in rows) for k in ("given", "judged", "absorbed")},
        }
    print(json.dumps(totals, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": reproducing_command(sys.argv[1:]), "totals": totals, "scenarios": rows}, f, indent=1)


if __name__ == "__main__":
    main()
