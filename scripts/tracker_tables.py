"""Markdown tables of a tracker evaluation (the JSON of ``hsn-sim eval tracker --json``): pooled figures,
one row per content and per style with its clip count, and the feasibility of the simulated motion
beside that of the references it tracked. With ``--against`` a second evaluation of the same clips (another
policy or checkpoint) stands beside it in every row, and the two are compared clip by clip: the clips
tracked by one and not the other with a two-sided sign test, and the mean difference of the joint error
with its standard error.

Usage: python scripts/tracker_tables.py eval.json [--against other.json [--labels NEW,OLD]] [--title TEXT] [-o tables.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

FEASIBILITY = (
    ("skate_speed", "foot skating (m/s)", 1),
    ("penetration", "penetration (mm)", 1000),
    ("floating", "floating (mm)", 1000),
    ("jerk", "jerk (m/s^3)", 1),
)


def paired(report: dict, other: dict) -> dict:
    """Clip-by-clip comparison of two evaluations of the same clips (their ``per_clip`` lists)."""
    mine, theirs = ({c["clip"]: c for c in r["per_clip"]} for r in (report, other))
    if mine.keys() != theirs.keys():
        raise SystemExit(f"the two evaluations differ in their clips: {sorted(mine.keys() ^ theirs.keys())[:5]} ...")
    only_mine = sum(mine[k]["success"] and not theirs[k]["success"] for k in mine)
    only_theirs = sum(theirs[k]["success"] and not mine[k]["success"] for k in mine)
    diff = np.array([mine[k]["mean_joint_error_mm"] - theirs[k]["mean_joint_error_mm"] for k in mine])
    return {
        "clips": len(diff),
        "tracked_by_this_only": only_mine,
        "tracked_by_other_only": only_theirs,
        "sign_test_p": binomtest(only_mine, only_mine + only_theirs).pvalue if only_mine + only_theirs else 1.0,
        "error_difference_mm": float(diff.mean()),
        "error_difference_se_mm": float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("nan"),
        "lower_error_clips": int((diff < 0).sum()),
    }


def tables(report: dict, title: str, other: dict | None = None, labels: tuple[str, str] = ("this", "other")) -> str:
    def pooled(r: dict, bold: str = "**") -> str:
        return (
            f"| {r['episodes']} | {bold}{100 * r['success_rate']:.1f} %{bold} | {100 * r['fall_rate']:.1f} % | "
            f"{bold}{r['mean_joint_error_mm']:.1f}{bold} | {r['mean_local_joint_error_mm']:.1f} | {r['mean_root_drift_m']:.2f} |"
        )

    def cells(row: dict | None) -> str:
        if row is None:
            return " - | - |"
        mark = " (below 85 %)" if row["clips"] >= 5 and row["success_rate"] < 0.85 else ""
        return f" {100 * row['success_rate']:.1f} %{mark} | {row['mean_joint_error_mm']:.1f} |"

    head = "| episodes | success | falls | mean joint error, global (mm) | root-relative (mm) | root drift (m) |"
    lines = [f"### {title}", "", head if other is None else "| policy " + head, "|---" * (6 if other is None else 7) + "|"]
    lines += (
        [pooled(report)] if other is None else [f"| {labels[0]} " + pooled(report), f"| {labels[1]} " + pooled(other, bold="")]
    )
    lines.append("")
    if other is not None:
        p = paired(report, other)
        lines += [
            f"Clip by clip ({p['clips']} clips): tracked by {labels[0]} only {p['tracked_by_this_only']}, by {labels[1]} only "
            f"{p['tracked_by_other_only']} (sign test p = {p['sign_test_p']:.2g}); joint error {p['error_difference_mm']:+.1f} "
            f"± {p['error_difference_se_mm']:.1f} mm ({labels[0]} minus {labels[1]}, ± its standard error), lower on "
            f"{p['lower_error_clips']} of {p['clips']} clips.",
            "",
        ]
    for key, heading in (("per_content", "content"), ("per_style", "style")):
        rows = report.get(key)
        if not rows:
            continue
        if other is None:
            lines += [f"| {heading} | clips | success | joint error (mm) |", "|---|---|---|---|"]
        else:
            lines += [
                f"| {heading} | clips | {labels[0]}: success | joint error (mm) | {labels[1]}: success | joint error (mm) |",
                "|---" * 6 + "|",
            ]
        for name, row in rows.items():
            lines.append(
                f"| {name} | {row['clips']} |" + cells(row) + ("" if other is None else cells(other.get(key, {}).get(name)))
            )
        lines.append("")

    def ratio(r: dict, key: str) -> float:
        ref = r["feasibility_of_reference"][key]
        return r["feasibility_of_simulation"][key] / ref if ref else float("nan")

    sim, ref = report.get("feasibility_of_simulation"), report.get("feasibility_of_reference")
    if sim and ref:
        compare = other is not None and other.get("feasibility_of_simulation") and other.get("feasibility_of_reference")
        head = "| feasibility (foot boxes' corners) | simulation | reference | ratio |"
        lines += [head + (f" {labels[1]}: ratio |" if compare else ""), "|---" * (5 if compare else 4) + "|"]
        for key, name, scale in FEASIBILITY:
            row = f"| {name} | {scale * sim[key]:.3g} | {scale * ref[key]:.3g} | {ratio(report, key):.2f} |"
            lines.append(row + (f" {ratio(other, key):.2f} |" if compare else ""))
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("report")
    parser.add_argument("--against", help="a second evaluation of the same clips, beside it and compared clip by clip")
    parser.add_argument("--labels", default="this,other", help="names of the two evaluations with --against: THIS,OTHER")
    parser.add_argument("--title", default="Evaluation")
    parser.add_argument("-o", "--output")
    args = parser.parse_args()
    other = json.loads(Path(args.against).read_text()) if args.against else None
    labels = tuple(args.labels.split(","))
    if len(labels) != 2:
        parser.error(f"--labels needs two names, THIS,OTHER: got {args.labels!r}")
    text = tables(json.loads(Path(args.report).read_text()), args.title, other, labels)
    if args.output:
        Path(args.output).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
