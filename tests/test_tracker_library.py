"""scripts/tracker_library.py: the library recipe runs step by step, each step on the previous one's file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsn_sim.envs.library import MotionLibrary
from tests.scripts import load_script


def test_steps_chain_and_a_built_step_is_kept(tmp_path, monkeypatch, capsys):
    script = load_script("tracker_library")
    clips = MotionLibrary.packaged().clips[:3]
    MotionLibrary(clips, np.array([1.0, 2.0, 3.0])).save(tmp_path / "base.npz")  # as if an earlier build made it
    pattern = clips[0].name
    monkeypatch.setattr(script, "STEPS", [("base.npz", None), ("scaled.npz", script.REWEIGHT + ["--scale", f"{pattern}=4"])])
    assert script.main(["--folder", str(tmp_path)]) == 0
    assert "base.npz: exists, kept" in capsys.readouterr().out
    weights = MotionLibrary.load(tmp_path / "scaled.npz").weights
    np.testing.assert_allclose(weights / weights.sum(), np.array([4.0, 2.0, 3.0]) / 9.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["base.npz", "scaled.npz"]  # no partial file left


def test_a_generation_merges_into_the_previous_file():
    script = load_script("tracker_library")
    line = script.command(script.GENERATE + ["--seed", "3"], Path("a.npz"), Path("b.npz"), "CACHE")
    assert line[2:] == ["--seed", "3", "--merge", "a.npz", "-o", "b.npz", "--cache", "CACHE"]
    line = script.command(script.REWEIGHT + ["--scale", "x=2"], Path("a.npz"), Path("b.npz"), "CACHE")
    assert line[2:] == ["a.npz", "-o", "b.npz", "--scale", "x=2"]
