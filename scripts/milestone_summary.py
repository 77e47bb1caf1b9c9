"""The headline figures of a tracker milestone's evaluation folder (``scripts/eval_milestone.sh``), beside
another folder's (``docs/`` by default: the shipped milestone), and the folder's controller runs
assembled into ``controller_eval.json`` in the layout of ``docs/controller_eval.json``:

    python scripts/milestone_summary.py OUT --policy "policies/tracker (Track-v1, N steps: ...)"
    python scripts/milestone_summary.py OUT --against OTHER_OUT     # two candidates side by side
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

STYLE_RUNS = "ctrl_per_style_"  # per-style runs: ctrl_per_style_<label>.json
CONTROLLER_RUNS = {  # docs name: (file stem, note); each file names the command that made it
    "style_random_no_rewind": ("ctrl_style_random_no_rewind", "alone on the machine: the real-time figure"),
    "style_random_rewind": ("ctrl_style_random_rewind", None),
    "no_style_no_rewind_seeds_0_19_100_259": ("ctrl_no_style_no_rewind", None),
    "no_style_hold_10": ("ctrl_hold_10", None),
    "no_style_push": ("ctrl_push", None),
}
PER_STYLE_KEYS = ("scenarios", "success_rate", "goals_reached", "fall_rate", "real_time_factor_mean", "planning_ms_max")


def controller_eval(folder: Path, policy: str) -> dict:
    """docs/controller_eval.json's layout from the folder's ``eval_controller.py --json`` files."""

    def load(path: Path) -> dict:
        run = json.loads(path.read_text())
        if "command" not in run:
            raise SystemExit(f"{path}: no 'command' (written by an older eval_controller.py): run it again")
        return run

    runs = {}
    for name, (stem, note) in CONTROLLER_RUNS.items():
        run = load(folder / f"{stem}.json")
        runs[name] = {"command": run["command"], **({"note": note} if note else {}), **run["totals"]}
    styles, style_commands = {}, set()
    for path in sorted(folder.glob(f"{STYLE_RUNS}*.json")):
        label = path.stem[len(STYLE_RUNS) :]
        run = load(path)
        styles[label] = {k: run["totals"][k] for k in PER_STYLE_KEYS}
        style_commands.add(run["command"].replace(f"--style {label}", "--style LABEL"))
    if not styles:
        raise SystemExit(f"{folder}: no per-style runs ({STYLE_RUNS}LABEL.json)")
    if len(style_commands) > 1:
        raise SystemExit(f"{folder}: the per-style runs differ in more than their style: {sorted(style_commands)}")
    scenarios = sum(s["scenarios"] for s in styles.values())
    return {
        "policy": policy,
        "bank": "every walking style of the training split (1,170 windows) unless stated",
        "note": "the first run ran alone on the 2-core machine; the others two at a time, so their real-time "
        "factors and planning latencies are those of a shared core",
        "runs": runs,
        "per_style": {
            "command": style_commands.pop(),
            "pooled_success_rate": sum(s["success_rate"] * s["scenarios"] for s in styles.values()) / scenarios,
            "scenarios": scenarios,
            "styles": styles,
        },
        "style_model": "policies/style",
    }


def figures(folder: Path) -> dict[str, str]:
    """Headline figures of an evaluation folder or of docs/ (the same file names)."""

    def load(name):
        path = folder / name
        return json.loads(path.read_text()) if path.is_file() else None

    out = {}
    real = load("tracker_eval_real.json")
    if real:
        rows = [r for table in ("per_content", "per_style") for r in real[table].values() if r["clips"] >= 5]
        out["D_R success / error"] = f"{real['success_rate']:.1%} / {real['mean_joint_error_mm']:.1f} mm"
        out["rows of >= 5 clips at >= 85 %"] = f"{sum(r['success_rate'] >= 0.85 for r in rows)} of {len(rows)}"
        out["D_R runs"] = f"{real['per_content'].get('dataset-2_run', {}).get('success_rate', float('nan')):.1%}"
        out["skating ratio"] = f"{real['skate_speed_ratio']:.2f}"
    for key, name in (("controller-kind", "tracker_eval_controller_kind.json"), ("generated", "tracker_eval_generated.json")):
        if d := load(name):
            out[key] = f"{d['success_rate']:.1%} ({d['mean_joint_error_mm']:.1f} mm)"
    for key, name in (("perturbed", ""), ("with pushes", "_pushes"), ("keyframe", "_keyframe")):
        if d := load(f"tracker_eval_standing{name}.json"):
            out[f"standing: {key}"] = f"{d['held_share']:.0%}"
    ctrl = load("controller_eval.json")
    if ctrl:
        runs = ctrl["runs"]
        r = runs["style_random_no_rewind"]
        out["500 styled, no rewind"] = (
            f"{r['success_rate']:.1%} (goals {r['goals_reached']:.1%}), {r['real_time_factor_mean']:.1f}x, "
            f"plan max {r['planning_ms_max']:.0f} ms, underruns {r['underruns']}"
        )
        out["500 styled, rewinding"] = f"{runs['style_random_rewind']['success_rate']:.1%}"
        out["180 without a style"] = f"{runs['no_style_no_rewind_seeds_0_19_100_259']['success_rate']:.1%}"
        hold = runs["no_style_hold_10"]
        out["--hold 10: still up"] = (
            f"{hold['standing_of_completed']:.0%} of {round(hold['success_rate'] * hold['scenarios'])} completed"
        )
        push = runs["no_style_push"]
        out["--push"] = f"{push['success_rate']:.0%} ({push['pushes']['absorbed']} of {push['pushes']['judged']} absorbed)"
        styles = ctrl["per_style"]["styles"]
        low = min(styles, key=lambda s: styles[s]["success_rate"])
        below = sum(s["success_rate"] < 0.75 for s in styles.values())
        out["per style"] = (
            f"pooled {ctrl['per_style']['pooled_success_rate']:.1%}, lowest {styles[low]['success_rate']:.1%} ({low}), "
            f"{below} of {len(styles)} below 75 %"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--policy", default="policies/tracker", help="the policy line of controller_eval.json")
    parser.add_argument("--against", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    args = parser.parse_args(argv)
    if (args.folder / f"{CONTROLLER_RUNS['style_random_no_rewind'][0]}.json").is_file():
        out = args.folder / "controller_eval.json"
        out.write_text(json.dumps(controller_eval(args.folder, args.policy), indent=1) + "\n")
        print(f"wrote {out}")
    new, old = figures(args.folder), figures(args.against)
    print(f"| measure | {args.folder} | {args.against} |\n|---|---|---|")
    for key in dict.fromkeys([*new, *old]):
        print(f"| {key} | {new.get(key, '-')} | {old.get(key, '-')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
