"""scripts/milestone_summary.py: an evaluation folder's controller runs in docs/controller_eval.json's layout."""

from __future__ import annotations

import json

import pytest

from tests.scripts import load_script


def totals(success: float, scenarios: int, command: str = "python scripts/eval_controller.py --seeds 0-19", **extra) -> dict:
    return {
        "command": command,
        "totals": {
            "scenarios": scenarios,
            "success_rate": success,
            "goals_reached": 0.9,
            "fall_rate": 1 - success,
            "rewinds": 0,
            "real_time_factor_mean": 21.0,
            "planning_ms_max": 50.0,
            "underruns": 0,
            **extra,
        },
    }


def test_controller_runs_assembled_and_styles_pooled_by_scenarios(tmp_path):
    script = load_script("milestone_summary")
    for stem in ("ctrl_style_random_no_rewind", "ctrl_style_random_rewind", "ctrl_no_style_no_rewind"):
        (tmp_path / f"{stem}.json").write_text(json.dumps(totals(0.5, 500)))
    hold = "python scripts/eval_controller.py --seeds 0-19 --no-rewind --hold 10"
    (tmp_path / "ctrl_hold_10.json").write_text(json.dumps(totals(0.8, 20, hold, standing_of_completed=0.75)))
    pushes = {"given": 30, "judged": 28, "absorbed": 27}
    (tmp_path / "ctrl_push.json").write_text(json.dumps(totals(0.6, 20, pushes=pushes)))
    per_style = "python scripts/eval_controller.py --seeds 20000-20039 --no-rewind --style"
    (tmp_path / "ctrl_per_style_dataset-1_old.json").write_text(json.dumps(totals(0.25, 40, f"{per_style} dataset-1_old")))
    (tmp_path / "ctrl_per_style_dataset-2_normal.json").write_text(json.dumps(totals(1.0, 20, f"{per_style} dataset-2_normal")))
    out = script.controller_eval(tmp_path, "P")
    assert set(out["runs"]) == set(script.CONTROLLER_RUNS)
    assert out["runs"]["no_style_hold_10"]["command"] == hold  # as the file names it
    assert set(out["per_style"]["styles"]) == {"dataset-1_old", "dataset-2_normal"}  # the random-style runs are not styles
    assert out["per_style"]["command"] == f"{per_style} LABEL"
    assert out["per_style"]["scenarios"] == 60
    assert out["per_style"]["pooled_success_rate"] == pytest.approx((0.25 * 40 + 1.0 * 20) / 60)
    (tmp_path / "controller_eval.json").write_text(json.dumps(out))
    figures = script.figures(tmp_path)
    assert figures["--hold 10: still up"] == "75% of 16 completed"
    assert figures["--push"] == "60% (27 of 28 absorbed)"
    assert figures["per style"] == "pooled 50.0%, lowest 25.0% (dataset-1_old), 1 of 2 below 75 %"


def test_a_folder_without_per_style_runs_is_refused(tmp_path):
    script = load_script("milestone_summary")
    for stem, _ in script.CONTROLLER_RUNS.values():
        (tmp_path / f"{stem}.json").write_text(json.dumps(totals(0.5, 20, standing_of_completed=1.0)))
    with pytest.raises(SystemExit, match="no per-style runs"):
        script.controller_eval(tmp_path, "P")


def test_a_run_without_its_command_is_refused(tmp_path):
    script = load_script("milestone_summary")
    for stem, _ in script.CONTROLLER_RUNS.values():
        run = totals(0.5, 20, standing_of_completed=1.0)
        if stem == "ctrl_push":
            del run["command"]
        (tmp_path / f"{stem}.json").write_text(json.dumps(run))
    with pytest.raises(SystemExit, match="ctrl_push.json: no 'command'"):
        script.controller_eval(tmp_path, "P")


def test_the_controller_evaluation_names_its_command_without_output_and_policy():
    script = load_script("eval_controller")
    argv = ["--policy", "P", "--seeds", "0-19,100-579", "--json=out.json", "--no-rewind", "--style", "random"]
    assert script.reproducing_command(argv) == "python scripts/eval_controller.py --seeds 0-19,100-579 --no-rewind --style random"
