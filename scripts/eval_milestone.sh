#!/usr/bin/env bash
# Every figure of a tracker milestone's card, into one folder, with the JSON names of docs/:
#
#   scripts/eval_milestone.sh POLICY OUT [PAUSE_PID ...]
#
# The tracker on D_R (Bandai-Namco; CMU's DeepMimic-format clips and DeepMimic's apart), on 102-104 controller-kind and generated
# references made from D_R windows, standing (perturbed, with pushes, the keyframe); the controller
# without and with rewinding over seeds 0-19,100-579 in random styles, per style (seeds
# 20000-20039), --hold 10, --push, without a style. The first controller run is the real-time figure:
# it runs alone (each PAUSE_PID, e.g. a training run, is stopped with SIGSTOP for it and continued after);
# the rest run two at a time (here the tracker half took 15 minutes, the solo run 6; the controller half
# is about 1,700 more scenarios). Needs the imported data.
set -euo pipefail
POLICY=$1
OUT=$2
PAUSE_PIDS=("${@:3}")
mkdir -p "$OUT/libraries" "$OUT/videos"
HERE=$(cd "$(dirname "$0")" && pwd)
EVAL=(hsn-sim eval tracker "$POLICY" --log-folder "$OUT")

# references from D_R windows, made once per folder (the card's seeds)
[ -f "$OUT/libraries/controller_kind.npz" ] || python "$HERE/generated_library.py" -o "$OUT/libraries/controller_kind.npz" \
    --per-style 8 --set held_out --controller --seconds 10 --seed 3
[ -f "$OUT/libraries/validation.npz" ] || python -c "from hsn_sim.paths import cache_dir; from hsn_sim.rl.libraries import build_tracker_library as b; b(cache_dir(), 'validation', '$OUT/libraries/validation.npz')"
[ -f "$OUT/libraries/generated.npz" ] || python "$HERE/generated_library.py" -o "$OUT/libraries/generated.npz" \
    --per-style 8 --set held_out --seconds 10 --real "$OUT/libraries/validation.npz" --seed 1

# the real-time figure, alone
resume() { [ ${#PAUSE_PIDS[@]} -eq 0 ] || kill -CONT "${PAUSE_PIDS[@]}" 2>/dev/null || true; }
[ ${#PAUSE_PIDS[@]} -eq 0 ] || kill -STOP "${PAUSE_PIDS[@]}"
trap resume EXIT
CTRL=(python "$HERE/eval_controller.py" --policy "$POLICY")
"${CTRL[@]}" --seeds 0-19,100-579 --no-rewind --style random --json "$OUT/ctrl_style_random_no_rewind.json" > "$OUT/ctrl_style_random_no_rewind.log" 2>&1
resume

# two at a time
pair() { "$1" & local a=$!; "$2" & local b=$!; wait $a; wait $b; }
real() {
    "${EVAL[@]}" --motions held_out --groups bandai-namco --json "$OUT/tracker_eval_real.json" --videos "$OUT/videos" > "$OUT/tracker_eval_real.log" 2>&1
    "${EVAL[@]}" --motions held_out --groups cmu-humanoid3d,deepmimic --json "$OUT/tracker_eval_other.json" > "$OUT/tracker_eval_other.log" 2>&1
    "${EVAL[@]}" --motions "$OUT/libraries/controller_kind.npz" --json "$OUT/tracker_eval_controller_kind.json" > "$OUT/tracker_eval_controller_kind.log" 2>&1
    "${EVAL[@]}" --motions "$OUT/libraries/generated.npz" --json "$OUT/tracker_eval_generated.json" > "$OUT/tracker_eval_generated.log" 2>&1
    local dr
    dr=$(ls "$OUT"/libraries/eval_held_out_bandai-namco_ik*.npz | tail -1)  # built by the first eval above
    python "$HERE/eval_standing.py" "$POLICY" --library "$dr" --episodes 100 --json "$OUT/tracker_eval_standing.json" > "$OUT/standing.log" 2>&1
    python "$HERE/eval_standing.py" "$POLICY" --library "$dr" --episodes 100 --pushes --json "$OUT/tracker_eval_standing_pushes.json" > "$OUT/standing_pushes.log" 2>&1
    python "$HERE/eval_standing.py" "$POLICY" --episodes 100 --json "$OUT/tracker_eval_standing_keyframe.json" > "$OUT/standing_keyframe.log" 2>&1
}
controller() {
    "${CTRL[@]}" --seeds 0-19,100-579 --style random --json "$OUT/ctrl_style_random_rewind.json" > "$OUT/ctrl_style_random_rewind.log" 2>&1
    "${CTRL[@]}" --seeds 0-19,100-259 --no-rewind --json "$OUT/ctrl_no_style_no_rewind.json" > "$OUT/ctrl_no_style_no_rewind.log" 2>&1
    "${CTRL[@]}" --seeds 0-19 --no-rewind --hold 10 --json "$OUT/ctrl_hold_10.json" > "$OUT/ctrl_hold_10.log" 2>&1
    "${CTRL[@]}" --seeds 0-19 --no-rewind --push --json "$OUT/ctrl_push.json" > "$OUT/ctrl_push.log" 2>&1
    local styles
    styles=$(python -c "from hsn_sim.controller.setup import demo_bank; from hsn_sim.paths import cache_dir; print(' '.join(sorted(set(demo_bank(cache_dir()).styles) - {None})))")
    for s in $styles; do
        "${CTRL[@]}" --seeds 20000-20039 --no-rewind --style "$s" --json "$OUT/ctrl_per_style_$s.json" > "$OUT/ctrl_per_style_$s.log" 2>&1
    done
}
pair real controller
python "$HERE/milestone_summary.py" "$OUT"  # controller_eval.json, and the figures beside docs/
