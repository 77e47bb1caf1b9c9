"""Markdown tables of a tracker evaluation (the JSON of ``hsn-sim eval tracker --json``): pooled figures,
one row per content and per style with its clip count, and the feasibility of the simulated motion
beside that of the references it tracked.

Usage: python scripts/tracker_tables.py eval.json [--title TEXT] [-o tables.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

FEASIBILITY = (
    ("skate_speed", "foot skating (m/s)", 1),
    ("penetration", "penetration (mm)", 1000),
    ("floating", "floating (mm)", 1000),
    ("jerk", "jerk (m/s^3)", 1),
)


def tables(report: dict, title: str) -> str:
    lines = [
        f"### {title}",
        "",
        "| episodes | success | falls | mean joint error, global (mm) | root-relative (mm) | root drift (m) |",
        "|---|---|---|---|---|---|",
        f"| {report['episodes']} | **{100 * report['success_rate']:.1f} %** | {100 * report['fall_rate']:.1f} % | "
        f"**{report['mean_joint_error_mm']:.1f}** | {report['mean_local_joint_error_mm']:.1f} | {report['mean_root_drift_m']:.2f} |",
        "",
    ]
    for key, heading in (("per_content", "content"), ("per_style", "style")):
        rows = report.get(key)
        if not rows:
            continue
        lines += [f"| {heading} | clips | success | joint error (mm) |", "|---|---|---|---|"]
        for name, row in rows.items():
            mark = " (below 85 %)" if row["clips"] >= 5 and row["success_rate"] < 0.85 else ""
            lines.append(
                f"| {name} | {row['clips']} | {100 * row['success_rate']:.1f} %{mark} | {row['mean_joint_error_mm']:.1f} |"
            )
        lines.append("")
    sim, ref = report.get("feasibility_of_simulation"), report.get("feasibility_of_reference")
    if sim and ref:
        lines += ["| feasibility (foot boxes' corners) | simulation | reference | ratio |", "|---|---|---|---|"]
        for key, name, scale in FEASIBILITY:
            ratio = sim[key] / ref[key] if ref[key] else float("nan")
            lines.append(f"| {name} | {scale * sim[key]:.3g} | {scale * ref[key]:.3g} | {ratio:.2f} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("report")
    parser.add_argument("--title", default="Evaluation")
    parser.add_argument("-o", "--output")
    args = parser.parse_args()
    text = tables(json.loads(Path(args.report).read_text()), args.title)
    if args.output:
        Path(args.output).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
