"""``hsn-sim demo``: its arguments, made into a :class:`hsn_sim.controller.demo.DemoConfig`."""

from __future__ import annotations

from pathlib import Path

from hsn_sim.commands.common import goal_arg, load_motion_or_window
from hsn_sim.controller.setup import CONTROLLER_POLICY, excluded_styles_arg
from hsn_sim.paths import cache_dir


def cmd_demo(args) -> int:
    import json

    from hsn_sim.controller.demo import DemoConfig, run_demo

    cache = Path(args.cache) if args.cache else cache_dir()
    style = args.style
    if style and style != "random" and (Path(style).exists() or "@" in style):
        style = load_motion_or_window(style, cache)
    config = DemoConfig(
        cache=cache,
        goals=args.goal,
        random_goals=args.random_goals,
        style=style,
        seed=args.seed,
        duration=args.duration,
        hold=args.hold,
        video=args.video,
        headless=args.headless,
        summary_only=bool(args.json),
        camera=args.camera,
        policy=args.policy,
        reset_on_fall=args.reset_on_fall,
        rewind=not args.no_rewind,
        save=args.save,
        bvh=args.bvh,
        excluded_styles=args.exclude_styles,
    )
    text = json.dumps(run_demo(config), indent=1)
    if args.json and args.json != "-":
        Path(args.json).write_text(text)
    print(text)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the real-time controller: a simulated humanoid walking to goals")
    p.add_argument(
        "--goal", type=goal_arg, action="append", help="X,Y ground goal in metres; repeat (default: a built-in scenario)"
    )
    p.add_argument("--style", help="motion file, window id, style label or 'random' (default: none)")
    p.add_argument(
        "--random-goals", action="store_true", help="goals keep coming (2-6 m apart, within 15 m of the start) for --duration"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=30.0, help="seconds of simulated time")
    p.add_argument("--video", help="render to this mp4 (default with neither a display, --json nor --headless: demo.mp4)")
    p.add_argument("--headless", action="store_true", help="neither viewer nor video: just the JSON summary")
    p.add_argument("--json", help="also write the summary to this file ('-': stdout only)")
    p.add_argument(
        "--policy",
        help=f"tracker policy folder or packaged name (default: {CONTROLLER_POLICY}), or 'zero' for PD on the reference",
    )
    p.add_argument("--camera", default="track", help="track or fixed")
    p.add_argument("--reset-on-fall", action="store_true", help="put a fallen character back onto the reference")
    p.add_argument(
        "--no-rewind", action="store_true", help="keep every fall instead of rewinding and replanning (see hsn_sim.controller)"
    )
    p.add_argument(
        "--hold", type=float, help="seconds simulated after the last goal is reached, standing (default: 3 in a video, else 0)"
    )
    p.add_argument(
        "--save", help="write what was simulated, with the reference and the goals, to this .npz (hsn-sim play plays it)"
    )
    p.add_argument("--bvh", help="write the simulated motion to this BVH")
    p.add_argument(
        "--exclude-styles",
        type=excluded_styles_arg,
        default=(),
        help="style label prefixes left out of the memory bank, comma-separated (default: none, every style)",
    )
    p.add_argument("--cache")
    p.set_defaults(func=cmd_demo)
