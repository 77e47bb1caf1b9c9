#!/usr/bin/env bash
# The checks that choose a tracker checkpoint (never D_R, never the controller's report seeds):
#
#   scripts/eval_selection.sh POLICY OUT VALIDATION.npz
#
# the whole validation library from each clip's first frame; the controller's selection seeds
# 10000-10039 without rewinding, without a style and in random styles, and 200 more in random styles
# (10040-10239: 40 seeds move by 2-3 scenarios from one checkpoint to the next, too few to tell two
# apart); the model's standing keyframe held 20 s (100 perturbed episodes); with nothing imported,
# random scenarios 0-19 without rewinding and standing 10 s after the last goal (the demo's bank: the
# packaged walks). About 10 minutes on one core.
set -euo pipefail
POLICY=$1
OUT=$2
VALIDATION=$3
HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$OUT" "$OUT/empty_cache"
CTRL=(python "$HERE/eval_controller.py" --policy "$POLICY" --no-rewind)
hsn-sim eval tracker "$POLICY" --motions "$VALIDATION" --json "$OUT/validation.json" --log-folder "$OUT" > "$OUT/validation.log" 2>&1
"${CTRL[@]}" --seeds 10000-10039 --json "$OUT/selection_plain.json" > "$OUT/selection_plain.log" 2>&1
"${CTRL[@]}" --seeds 10000-10039 --style random --json "$OUT/selection_styled.json" > "$OUT/selection_styled.log" 2>&1
"${CTRL[@]}" --seeds 10040-10239 --style random --json "$OUT/selection_styled_200.json" > "$OUT/selection_styled_200.log" 2>&1
python "$HERE/eval_standing.py" "$POLICY" --episodes 100 --json "$OUT/keyframe.json" > "$OUT/keyframe.log" 2>&1
"${CTRL[@]}" --seeds 0-19 --hold 10 --cache "$OUT/empty_cache" --json "$OUT/packaged.json" > "$OUT/packaged.log" 2>&1
python - "$OUT" <<'EOF'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
load = lambda name: json.loads((out / name).read_text())
v = load("validation.json")
print(f"validation: {v['success_rate']:.1%} / {v['mean_joint_error_mm']:.1f} mm ({v['episodes']} clips)")
for name in ("selection_plain", "selection_styled", "selection_styled_200"):
    t = load(f"{name}.json")["totals"]
    print(f"{name}: {round(t['success_rate'] * t['scenarios'])} of {t['scenarios']} completed, goals {t['goals_reached']:.1%}")
print(f"keyframe held: {load('keyframe.json')['held_share']:.0%}")
t = load("packaged.json")["totals"]
up = t["standing_of_completed"]  # None when none completed
print(f"nothing imported: {round(t['success_rate'] * t['scenarios'])} of {t['scenarios']} completed, goals {t['goals_reached']:.1%}, "
      f"still up 10 s after: {'-' if up is None else f'{up:.0%}'}")
EOF
