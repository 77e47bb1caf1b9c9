"""scripts/tracker_tables.py: a tracker evaluation's tables, and two evaluations of the same clips compared clip by clip."""

from __future__ import annotations

import pytest

from tests.scripts import load_script


def report(successes: list[bool], errors: list[float], clips: list[str] | None = None) -> dict:
    clips = clips or [f"clip{i}" for i in range(len(successes))]
    rate = sum(successes) / len(successes)
    mean = sum(errors) / len(errors)
    row = {"clips": len(successes), "success_rate": rate, "mean_joint_error_mm": mean}
    return {
        "episodes": len(successes),
        "success_rate": rate,
        "fall_rate": 0.0,
        "mean_joint_error_mm": mean,
        "mean_local_joint_error_mm": 10.0,
        "mean_root_drift_m": 0.1,
        "per_content": {"walk": row},
        "per_clip": [
            {"clip": c, "success": s, "mean_joint_error_mm": e} for c, s, e in zip(clips, successes, errors, strict=True)
        ],
    }


def test_two_evaluations_compared_clip_by_clip():
    script = load_script("tracker_tables")
    new = report([True, True, False, True], [10.0, 20.0, 30.0, 40.0])
    old = report([True, False, False, False], [12.0, 25.0, 30.0, 38.0])
    p = script.paired(new, old)
    assert (p["tracked_by_this_only"], p["tracked_by_other_only"]) == (2, 0)
    assert p["sign_test_p"] == pytest.approx(0.5)  # 2 of 2 discordant clips one way: 2 x 0.5^2
    assert p["error_difference_mm"] == pytest.approx(-1.25)  # differences -2, -5, 0, +2
    assert p["error_difference_se_mm"] == pytest.approx((26.75 / 3) ** 0.5 / 2)
    assert p["lower_error_clips"] == 2
    text = script.tables(new, "T", old, ("new", "old"))
    assert "tracked by new only 2, by old only 0" in text
    assert "| walk | 4 | 75.0 % | 25.0 | 25.0 % | 26.2 |" in text  # under 5 clips: no "below 85 %" mark


def test_evaluations_of_different_clips_are_refused():
    script = load_script("tracker_tables")
    with pytest.raises(SystemExit, match="differ in their clips"):
        script.paired(report([True], [1.0], ["a"]), report([True], [1.0], ["b"]))
